"""Simulator speed on ``urban``: lidar sweep, radar returns and the full radar frame, each against a
bare Embree cast of the same rays measured in the same run.

    python benchmarks/sim_speed.py [--frames 20] [--repeats 3] [--out benchmarks/results/sim_speed.md]

Targets (2 cores): lidar frame (~65k rays) <= 40 ms with an overhead over the bare cast <= 1.5x;
radar frame (default preset) <= 5 ms, i.e. the radar-only simulator at >= 200 frames/s. The
throughput rows time whole runs of the radar-only simulator (``Simulator.frames``) in one process
and with worker processes (``workers=2``, worker start included).
"""
from __future__ import annotations

import argparse
import os
import platform
import time
from pathlib import Path

import numpy as np

from radsim import Simulator
from radsim.sensing import radar_returns
from machine import cpu_model  # noqa: E402  (benchmarks/machine.py)


def _median_ms(fn, calls):
    times = []
    for arg in calls:
        t0 = time.perf_counter()
        fn(arg)
        times.append(time.perf_counter() - t0)
    return 1000.0 * float(np.median(times))


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--frames", type=int, default=20)
    ap.add_argument("--repeats", type=int, default=3, help="runs over the frames; the median run is kept")
    ap.add_argument("--run-frames", type=int, default=800, help="frames per throughput run")
    ap.add_argument("--out", type=Path, default=Path(__file__).parent / "results" / "sim_speed.md")
    args = ap.parse_args(argv)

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

    radar_only = Simulator("urban", seed=0, frames=args.frames + 1, lidar=False)
    radar_only.frame(0)

    rows = {k: [] for k in ("bare_lidar", "lidar", "bare_radar", "returns", "radar", "frame_radar_only",
                            "frame_full")}
    for _ in range(args.repeats):
        rows["bare_lidar"].append(_median_ms(bare_lidar, frames))
        rows["lidar"].append(_median_ms(lidar_frame, frames))
        rows["bare_radar"].append(_median_ms(bare_radar, frames))
        rows["returns"].append(_median_ms(returns_only, frames))
        rows["radar"].append(_median_ms(radar_frame, frames))
        rows["frame_radar_only"].append(_median_ms(radar_only.frame, frames))
        rows["frame_full"].append(_median_ms(sim.frame, frames))
    med = {k: float(np.median(v)) for k, v in rows.items()}

    # throughput: whole runs of the radar-only simulator, one process and two worker processes
    long_run = Simulator("urban", seed=0, frames=args.run_frames + 1, lidar=False)
    long_run.frame(0)
    fps = {1: [], 2: [], "2 steady": []}
    for _ in range(args.repeats):
        for workers in (1, 2):
            t0 = time.perf_counter()
            t_first, n = None, 0
            for _frame in long_run.frames(range(1, args.run_frames + 1), workers=workers):
                n += 1
                t_first = t_first or time.perf_counter()
            t_end = time.perf_counter()
            fps[workers].append(n / (t_end - t0))
            if workers == 2:  # from the first frame on: the workers' start left out
                fps["2 steady"].append((n - 1) / (t_end - t_first))
            long_run._state_block = None  # start the next run cold as well
    fps = {k: float(np.median(v)) for k, v in fps.items()}
    n_lidar = len(sim.lidar)
    n_radar = len(sim._radar_dirs)
    lines = [
        "# Simulator speed (`benchmarks/sim_speed.py`)",
        "",
        f"Machine: {os.cpu_count()} cores, {cpu_model()}, Python {platform.python_version()}. "
        f"Scenario `urban` seed 0 ({len(sim.scenario.actors)} actors, {len(sim.scenario.static_faces)} static "
        f"triangles); median over {args.frames} frames, median of {args.repeats} runs.",
        "",
        "| what | rays | ms per frame | ratio to bare cast | target |",
        "|---|---|---|---|---|",
        f"| bare Embree cast, lidar rays (actors moved) | {n_lidar} | {med['bare_lidar']:.1f} | 1.00 | |",
        f"| lidar sweep (cast + kinematics + noise + columns) | {n_lidar} | {med['lidar']:.1f} | "
        f"{med['lidar'] / med['bare_lidar']:.2f} | <= 40 ms, <= 1.5x |",
        f"| bare Embree cast, radar rays (actors moved) | {n_radar} | {med['bare_radar']:.2f} | 1.00 | |",
        f"| radar returns (ideal radar: cast + exact v_r) | {n_radar} | {med['returns']:.2f} | "
        f"{med['returns'] / med['bare_radar']:.2f} | |",
        f"| radar scan, default `vod` model (its actor states evaluated alone) | {n_radar} | {med['radar']:.2f} | "
        f"{med['radar'] / med['bare_radar']:.2f} | |",
        f"| whole frame, radar only (`lidar=False`) | {n_radar} | {med['frame_radar_only']:.2f} | | <= 5 ms |",
        f"| whole frame with lidar | {n_radar + n_lidar} | {med['frame_full']:.1f} | | |",
        "",
        f"Radar-only simulator, whole runs of {args.run_frames} frames (`Simulator.frames`, median of "
        f"{args.repeats} runs; mean time per frame, state blocks included):",
        "",
        "| processes | frames/s | ms per frame | ratio to the bare radar cast | target |",
        "|---|---|---|---|---|",
        f"| 1 (`workers=1`) | {fps[1]:.0f} | {1000.0 / fps[1]:.2f} | {1000.0 / fps[1] / med['bare_radar']:.2f} | |",
        f"| 2 (`workers=2`, worker start included) | {fps[2]:.0f} | {1000.0 / fps[2]:.2f} | "
        f"{1000.0 / fps[2] / med['bare_radar']:.2f} | >= 200 frames/s on 2 cores |",
        f"| 2 (`workers=2`, from the first frame on) | {fps['2 steady']:.0f} | {1000.0 / fps['2 steady']:.2f} | "
        f"{1000.0 / fps['2 steady'] / med['bare_radar']:.2f} | |",
        "",
        "The host's speed drifts by tens of percent over minutes (other VMs): compare the ratios to the "
        "bare cast, measured in the same run, across runs.",
    ]
    text = "\n".join(lines) + "\n"
    print(text)
    args.out.parent.mkdir(parents=True, exist_ok=True)
    args.out.write_text(text)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
