"""Simulator speed on ``urban``: lidar sweep, radar returns, the radar model's ``detect()`` and the
full radar frame, each against a bare Embree cast of the same rays measured in the same run.

    python benchmarks/sim_speed.py [--frames 20] [--repeats 3] [--out benchmarks/results/sim_speed.md]

Targets (2 cores): lidar frame (~65k rays) <= 40 ms with an overhead over the bare cast <= 1.5x;
radar frame (default preset) <= 5 ms, i.e. the radar-only simulator at >= 200 frames/s. The
throughput rows time whole runs of the radar-only simulator (``Simulator.frames``) in one process
and with worker processes (``workers=2``, worker start included).

The machine is shared: every per-frame figure is given as wall-clock and as CPU time of this
process (``time.process_time``), which other jobs inflate much less; the load average is printed.
"""
from __future__ import annotations

import argparse
import json
import os
import platform
import time
from pathlib import Path

import numpy as np

from radsim import Simulator
from radsim.sensing import radar_returns
from machine import cpu_model, load_average  # noqa: E402  (benchmarks/machine.py)


def _median_ms(fn, calls):
    """(wall, CPU) median ms of ``fn(arg)`` over the calls."""
    wall, cpu = [], []
    for arg in calls:
        t0, c0 = time.perf_counter(), time.process_time()
        fn(arg)
        wall.append(time.perf_counter() - t0)
        cpu.append(time.process_time() - c0)
    return 1000.0 * float(np.median(wall)), 1000.0 * float(np.median(cpu))


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--frames", type=int, default=20)
    ap.add_argument("--repeats", type=int, default=3, help="runs over the frames; the median run is kept")
    ap.add_argument("--run-frames", type=int, default=800, help="frames per throughput run")
    ap.add_argument("--out", type=Path, default=Path(__file__).parent / "results" / "sim_speed.md")
    args = ap.parse_args(argv)
    load_before = load_average()

    sim = Simulator("urban", seed=0, frames=args.frames + 1, lidar=True)
    sim.frame(0)  # warm-up: caster, caches
    frames = list(range(1, args.frames + 1))
    caster = sim.sensor.caster

    def bare_lidar(j):
        t, T = sim._lidar_pose(j)
        caster.set_actor_poses(sim.scenario.actor_states(t)[0])
        caster.cast(T[:3, 3], sim.lidar.directions @ T[:3, :3].T, max_range=sim.lidar.config.max_range_m)

    def bare_radar(j):
        t = sim.clock.radar_capture_time(j)
        T = sim.scenario.ego.state(t).T_world_body[0] @ sim.rig.T_ego_radar
        caster.set_actor_poses(sim.scenario.actor_states(t)[0])
        caster.cast(T[:3, 3], sim._radar_dirs @ T[:3, :3].T, max_range=sim.radar_rays.max_range_m)

    def returns_only(j):
        t = sim.clock.radar_capture_time(j)
        ego = sim.scenario.ego.state(t)
        T = ego.T_world_body[0] @ sim.rig.T_ego_radar
        v = ego.velocity[0] + np.cross(ego.angular_velocity[0], T[:3, 3] - ego.T_world_body[0, :3, 3])
        sim.sensor._states, sim.sensor._extra, sim.sensor._caster_time = {}, {}, None  # force the actor update, as in a real frame
        radar_returns(sim.sensor, t, T, v, sim.radar_rays, sim._radar_dirs)

    def lidar_frame(j):
        sim.sensor._states, sim.sensor._extra, sim.sensor._caster_time = {}, {}, None
        sim.lidar_sweep(j)

    def radar_frame(j):
        sim.sensor._states, sim.sensor._extra, sim.sensor._caster_time = {}, {}, None
        sim.radar_scan(j)

    # detect() alone: the returns and generator state each frame's scan hands it, replayed
    scans = []
    model_detect = sim.radar_model.detect

    def record(returns, rng, *a, **kw):
        scans.append((returns, rng.bit_generator.state, a, kw))
        return model_detect(returns, rng, *a, **kw)

    sim.radar_model.detect = record
    for j in frames:
        radar_frame(j)
    del sim.radar_model.detect

    def detect_only(i):
        returns, state, a, kw = scans[i]
        rng = np.random.default_rng()
        rng.bit_generator.state = state
        model_detect(returns, rng, *a, **kw)

    radar_only = Simulator("urban", seed=0, frames=args.frames + 1, lidar=False)
    radar_only.frame(0)

    rows = {k: [] for k in ("bare_lidar", "lidar", "bare_radar", "returns", "detect", "radar", "frame_radar_only",
                            "frame_full")}
    for _ in range(args.repeats):
        rows["bare_lidar"].append(_median_ms(bare_lidar, frames))
        rows["lidar"].append(_median_ms(lidar_frame, frames))
        rows["bare_radar"].append(_median_ms(bare_radar, frames))
        rows["returns"].append(_median_ms(returns_only, frames))
        rows["detect"].append(_median_ms(detect_only, range(len(scans))))
        rows["radar"].append(_median_ms(radar_frame, frames))
        rows["frame_radar_only"].append(_median_ms(radar_only.frame, frames))
        rows["frame_full"].append(_median_ms(sim.frame, frames))
    med = {k: float(np.median([w for w, _ in v])) for k, v in rows.items()}
    cpu = {k: float(np.median([c for _, c in v])) for k, v in rows.items()}

    # throughput: whole runs of the radar-only simulator, one process and two worker processes
    long_run = Simulator("urban", seed=0, frames=args.run_frames + 1, lidar=False)
    long_run.frame(0)
    fps = {1: [], 2: [], "2 steady": []}
    cpu_1 = []  # CPU ms per frame of the one-process runs
    for _ in range(args.repeats):
        for workers in (1, 2):
            t0, c0 = time.perf_counter(), time.process_time()
            t_first, n = None, 0
            for _frame in long_run.frames(range(1, args.run_frames + 1), workers=workers):
                n += 1
                t_first = t_first or time.perf_counter()
            t_end = time.perf_counter()
            fps[workers].append(n / (t_end - t0))
            if workers == 1:
                cpu_1.append(1000.0 * (time.process_time() - c0) / n)
            if workers == 2:  # from the first frame on: the workers' start left out
                fps["2 steady"].append((n - 1) / (t_end - t_first))
            long_run._state_block = None  # start the next run cold as well
    fps = {k: float(np.median(v)) for k, v in fps.items()}
    load_after = load_average()
    n_lidar = len(sim.lidar)
    n_radar = len(sim._radar_dirs)

    def row(what, key, rays, ref=None, target="", digits=2):
        ratio = f"{med[key] / med[ref]:.2f}" if ref else ""
        return f"| {what} | {rays} | {med[key]:.{digits}f} | {cpu[key]:.{digits}f} | {ratio} | {target} |"

    lines = [
        "# Simulator speed (`benchmarks/sim_speed.py`)",
        "",
        f"Machine: {os.cpu_count()} cores, {cpu_model()}, Python {platform.python_version()}; load average "
        f"{load_before:.1f} before, {load_after:.1f} after. Scenario `urban` seed 0 ({len(sim.scenario.actors)} "
        f"actors, {len(sim.scenario.static_faces)} static triangles); median over {args.frames} frames, median of "
        f"{args.repeats} runs.",
        "",
        "| what | rays | ms per frame | CPU ms | ratio to bare cast | target |",
        "|---|---|---|---|---|---|",
        row("bare Embree cast, lidar rays (actors moved)", "bare_lidar", n_lidar, "bare_lidar", digits=1),
        row("lidar sweep (cast + kinematics + noise + columns)", "lidar", n_lidar, "bare_lidar",
            "<= 40 ms, <= 1.5x", digits=1),
        row("bare Embree cast, radar rays (actors moved)", "bare_radar", n_radar, "bare_radar"),
        row("radar returns (ideal radar: cast + exact v_r)", "returns", n_radar, "bare_radar"),
        row("`detect()` alone, default `vod` model (those returns in, detections out)", "detect",
            f"{int(np.median([len(r[0].xyz) for r in scans]))} returns"),
        row("radar scan, default `vod` model (its actor states evaluated alone)", "radar", n_radar, "bare_radar"),
        row("whole frame, radar only (`lidar=False`)", "frame_radar_only", n_radar, target="<= 5 ms"),
        row("whole frame with lidar", "frame_full", n_radar + n_lidar, digits=1),
        "",
        f"Radar-only simulator, whole runs of {args.run_frames} frames (`Simulator.frames`, median of "
        f"{args.repeats} runs; mean time per frame, state blocks included; CPU time of this process, so for "
        "one process only):",
        "",
        "| processes | frames/s | ms per frame | CPU ms | ratio to the bare radar cast | target |",
        "|---|---|---|---|---|---|",
        f"| 1 (`workers=1`) | {fps[1]:.0f} | {1000.0 / fps[1]:.2f} | {np.median(cpu_1):.2f} | "
        f"{1000.0 / fps[1] / med['bare_radar']:.2f} | |",
        f"| 2 (`workers=2`, worker start included) | {fps[2]:.0f} | {1000.0 / fps[2]:.2f} | | "
        f"{1000.0 / fps[2] / med['bare_radar']:.2f} | >= 200 frames/s on 2 cores |",
        f"| 2 (`workers=2`, from the first frame on) | {fps['2 steady']:.0f} | {1000.0 / fps['2 steady']:.2f} | | "
        f"{1000.0 / fps['2 steady'] / med['bare_radar']:.2f} | |",
        "",
        "The host's speed drifts by tens of percent over minutes (other VMs): compare the ratios to the "
        "bare cast, measured in the same run, across runs, and the CPU times.",
    ]
    text = "\n".join(lines) + "\n"
    print(text)
    print(json.dumps({"wall_ms": rows, "fps": fps, "cpu_ms_1": cpu_1, "load": [load_before, load_after]}))
    args.out.parent.mkdir(parents=True, exist_ok=True)
    args.out.write_text(text)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
