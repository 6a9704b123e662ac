"""Accumulation speed: ms per frame to accumulate N scans of ~300 points with each dynamic corrector.

Frames: a simulated ``urban`` drive (VoD radar model), each scan cut to its first ``--points``
detections (truth cut alike, for the oracle). Ego-motion is precomputed (``em-p``) and passed in,
so the estimator is excluded, as the target (<= 1 ms per frame on 2 cores) states. Each
configuration runs ``--runs`` times over all frames; the table gives the median over runs of the
mean ms per frame, and the spread (min-max over runs). BLAS is limited to one thread.

    python benchmarks/accumulate_speed.py [--frames 60] [--points 300] [--scans 5] [--runs 7]
"""
from __future__ import annotations

import argparse
import dataclasses
import os
import platform
import sys
import time
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))  # run from a checkout without installing
from accumulate.accumulator import Accumulator, ego_motions  # noqa: E402
from accumulate.registry import CORRECTORS  # noqa: E402
from radsim.simulator import Simulator  # noqa: E402
from machine import cpu_model, load_average  # noqa: E402  (benchmarks/machine.py)


def cut(frame, n):
    """The frame with its radar (and the radar truth) cut to the first n detections."""
    obs = dataclasses.replace(frame.observation, radar=frame.observation.radar[:n])
    t = frame.truth
    truth = dataclasses.replace(t, radar_instance=t.radar_instance[:n], radar_true_xyz=t.radar_true_xyz[:n],
                                radar_body_xyz=t.radar_body_xyz[:n])
    return dataclasses.replace(frame, observation=obs, truth=truth)


def machine() -> str:
    return (f"{cpu_model()}, {os.cpu_count()} cores, Python {platform.python_version()}, numpy {np.__version__}, "
            f"load average {load_average():.1f} at start")


def main(argv=None) -> int:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--frames", type=int, default=60)
    p.add_argument("--points", type=int, default=300)
    p.add_argument("--scans", type=int, default=5)
    p.add_argument("--runs", type=int, default=7)
    p.add_argument("--out", default=str(Path(__file__).resolve().parent / "results" / "accumulate_speed.md"))
    args = p.parse_args(argv)
    sim = Simulator("urban", seed=0, frames=args.frames, lidar=False, radar="vod")
    frames = [cut(sim.frame(i), args.points) for i in range(args.frames)]
    motions = ego_motions(frames, "em-p")
    mean_points = np.mean([len(f.radar) for f in frames])
    header = machine()
    rows = []
    for dyn in CORRECTORS:
        runs, cpu = [], []
        for _ in range(args.runs):
            acc = Accumulator(args.scans, dyn)
            t0, c0 = time.perf_counter(), time.process_time()
            for f, T in zip(frames, motions):
                acc.push(f, T)
            runs.append(1e3 * (time.perf_counter() - t0) / len(frames))
            cpu.append(1e3 * (time.process_time() - c0) / len(frames))
        rows.append((dyn, float(np.median(runs)), min(runs), max(runs), float(np.median(cpu))))
        print(f"{dyn:<12} {rows[-1][1]:.3f} ms/frame wall (runs {min(runs):.3f}-{max(runs):.3f}), "
              f"{rows[-1][4]:.3f} ms CPU")
    lines = [
        "# Accumulation speed", "",
        f"`python benchmarks/accumulate_speed.py --frames {args.frames} --points {args.points} "
        f"--scans {args.scans} --runs {args.runs}`", "",
        f"Machine: {header}.", "",
        f"{args.scans} scans of {mean_points:.0f} points (simulated urban drive, VoD radar model), ego-motion "
        f"precomputed (em-p, excluded); median over {args.runs} runs of the mean time per frame "
        f"(push + correction + assembly of the {args.scans * mean_points:.0f}-point cloud). Target: <= 1 ms.", "",
        "Wall clock is what a user sees; CPU time (process time, one thread) is the work itself and is "
        "less disturbed by other load on a shared machine.", "",
        "| corrector | wall ms per frame (median) | min | max | CPU ms per frame (median) |", "|---|---|---|---|---|",
    ] + [f"| {d} | {m:.3f} | {lo:.3f} | {hi:.3f} | {c:.3f} |" for d, m, lo, hi, c in rows]
    Path(args.out).parent.mkdir(parents=True, exist_ok=True)
    Path(args.out).write_text("\n".join(lines) + "\n")
    print(f"wrote {args.out}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
