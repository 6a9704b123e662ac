"""Speed of every ego-motion estimator on ``urban`` (ms per frame, medians over runs).

Also: ``em-g-lidar`` against a bare ``small_gicp.align`` on the same (cropped, ground-removed)
clouds with the same settings (target overhead <= 1.1x), and ``em-vrr`` per 300-point scan
(target <= 0.5 ms). Writes ``benchmarks/results/ego_speed.md``.
Usage: ``python benchmarks/ego_speed.py [--frames 8 --runs 3]``.
"""
from __future__ import annotations

import argparse
import copy
import os
import platform
import time
from pathlib import Path

import numpy as np
import small_gicp

from accumulate.ego import ESTIMATORS, make_estimator
from radsim.simulator import Simulator
from machine import cpu_model  # noqa: E402  (benchmarks/machine.py)

RESULTS = Path(__file__).resolve().parent / "results"


def per_frame_ms(name, inputs, runs):
    times = []
    for _ in range(runs):
        est = make_estimator(name)
        t0 = time.perf_counter()
        est.estimate_sequence(inputs)
        times.append(1e3 * (time.perf_counter() - t0) / len(inputs))
    return float(np.median(times))


def main() -> int:
    ap = argparse.ArgumentParser()
    ap.add_argument("--frames", type=int, default=8)
    ap.add_argument("--runs", type=int, default=3)
    args = ap.parse_args()
    sim = Simulator("urban", seed=0, frames=args.frames)
    frames = [sim.frame(i) for i in range(len(sim))]
    obs = [f.observation for f in frames]
    rows = [(n, per_frame_ms(n, frames if make_estimator(n).reads_truth else obs, args.runs)) for n in ESTIMATORS]

    # em-g-lidar vs bare small_gicp.align on the same clouds and settings (both preprocess per call
    # in the bare case; the estimator preprocesses each sweep once and reuses it for the next pair).
    g = make_estimator("em-g-lidar")
    clouds = [g.sensor_points(o) for o in obs]
    o = g.opt
    bare = []
    for _ in range(args.runs):
        t0 = time.perf_counter()
        for a, b in zip(clouds, clouds[1:]):
            small_gicp.align(b, a, downsampling_resolution=o["downsampling_resolution"],
                             max_correspondence_distance=o["max_correspondence_distance"],
                             num_threads=g.num_threads, max_iterations=g.max_iterations)
        bare.append(1e3 * (time.perf_counter() - t0) / (len(clouds) - 1))
    bare_ms = float(np.median(bare))
    # ours in steady state: per-frame update (crop + ground cut + one preprocessing + one align),
    # the first pair (coarse pass without a prior) left out
    steady = []
    for _ in range(args.runs):
        g.reset()
        for k, ob in enumerate(obs):
            t0 = time.perf_counter()
            g.update(ob)
            if k >= 2:
                steady.append(1e3 * (time.perf_counter() - t0))
    ours = float(np.median(steady))

    # em-vrr per 300-point scan
    scans = []
    for ob in obs:
        s = copy.copy(ob)
        s.radar = ob.radar[np.random.default_rng(ob.index).permutation(len(ob.radar))[:300]]
        scans.append(s)
    vrr = []
    for _ in range(max(args.runs, 20)):
        est = make_estimator("em-vrr")
        for s in scans:
            t0 = time.perf_counter()
            est.update(s)
            vrr.append(1e3 * (time.perf_counter() - t0))
    vrr_ms = float(np.median(vrr))

    machine = f"{cpu_model()}, {os.cpu_count()} cores, Python {platform.python_version()}"
    lines = ["# Ego-motion estimator speed (`urban`, VoD-like radar, default lidar)", "",
             f"`python benchmarks/ego_speed.py --frames {args.frames} --runs {args.runs}`; machine: {machine}; "
             f"radar {np.mean([len(x.radar) for x in obs]):.0f} points/scan, lidar "
             f"{np.mean([len(x.lidar) for x in obs]):.0f} points/sweep; median of {args.runs} runs.", "",
             "| method | ms per frame |", "|---|---|"]
    lines += [f"| {n} | {ms:.2f} |" for n, ms in rows]
    lines += ["", f"- em-g-lidar per registered pair (steady state, crop and ground cut included): {ours:.1f} ms vs bare `small_gicp.align` on the same clouds "
              f"{bare_ms:.1f} ms: ratio {ours / bare_ms:.2f} (target <= 1.1)",
              f"- em-vrr per 300-point scan (RANSAC 64 hypotheses, LSQ, twist): {vrr_ms:.3f} ms median "
              f"(target <= 0.5 ms)", ""]
    RESULTS.mkdir(parents=True, exist_ok=True)
    (RESULTS / "ego_speed.md").write_text("\n".join(lines))
    print("\n".join(lines))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
