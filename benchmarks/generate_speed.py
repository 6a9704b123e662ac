"""``radsim generate`` speed: one process against ``Simulator.frames`` in the same run, two workers
against one on both engines, Ray against the local engine, memory against sequence length, and
where the time of one process goes.

    python benchmarks/generate_speed.py [--sequences 4] [--frames 250] [--repeats 3] [--no-ray]
                                        [--out benchmarks/results/generate_speed.md]

Targets (2 cores, issue 15):
- radar only, every file written: >= 150 frames/s in one process, i.e. within 1.3x of
  ``Simulator.frames`` over the same sequences; with the lidar >= 25 frames/s per process;
- 2 workers >= 1.8x one worker for >= 1000 frames, with both engines;
- Ray <= 10 % slower than the local engine at 2 CPUs for >= 1000 frames;
- peak RSS at 2000 frames within 10 % of 200 frames (one sequence, one process).

Each figure is the median of ``--repeats`` runs, interleaved (reference, then each variant, per
repeat) so that a drift of the host's speed hits all of them alike; every ratio is formed within a
repeat, then the median taken. Times are from the ``generate()`` call to its return (radsim already
imported; the Ray instance already running, its start and stop reported apart). The machine is
shared: the load average is printed beside the figures.
"""
from __future__ import annotations

import argparse
import cProfile
import json
import os
import platform
import pstats
import resource
import shutil
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import numpy as np

from machine import cpu_model, load_average  # noqa: E402  (benchmarks/machine.py)

from radsim import Simulator
from radsim.datasets.generate import generate
from radsim.engines import RayEngine


LONG_DRIVE_S = 200.5  # s: a scenario long enough for 2000 frames at 10 Hz


def simulate_only(sequences: int, frames: int, lidar: bool, name: str | None = None) -> float:
    """Seconds for ``Simulator.frames`` over the sequences a dataset of this size holds (each
    simulator built, as the generator builds each scene); its CPU seconds kept under ``name``."""
    c0, t0 = _cpu_seconds(), time.perf_counter()
    for s in range(sequences):
        for _ in Simulator("urban", seed=0, sequence=s, frames=frames, lidar=lidar).frames():
            pass
    elapsed = time.perf_counter() - t0
    if name is not None:
        CPU.setdefault(name, []).append(_cpu_seconds() - c0)
    return elapsed


def _burn(n: int = 4_000_000) -> float:
    t0 = time.perf_counter()
    x = 0
    for i in range(n):
        x += i * i
    return time.perf_counter() - t0


def parallelism() -> float:
    """How many cores two CPU-bound processes get right now, in units of one process alone (2.0 on
    an idle 2-core machine): the ceiling of every 2-worker ratio measured beside it."""
    from multiprocessing import get_context

    with get_context("spawn").Pool(2) as pool:
        pool.map(_burn, [1000, 1000])  # started
        one = _burn()
        t0 = time.perf_counter()
        pool.map(_burn, [4_000_000, 4_000_000])
        two = time.perf_counter() - t0
    return 2 * one / two


def _cpu_seconds() -> float:
    """CPU time of this process and of its finished children (the local engine's workers)."""
    me, kids = resource.getrusage(resource.RUSAGE_SELF), resource.getrusage(resource.RUSAGE_CHILDREN)
    return me.ru_utime + me.ru_stime + kids.ru_utime + kids.ru_stime


CPU: dict[str, list[float]] = {}  # run name -> CPU seconds (local engine only: Ray's workers are not our children)


def timed_generate(tmp: Path, name: str | None = None, **kwargs) -> float:
    out = tmp / "ds"
    shutil.rmtree(out, ignore_errors=True)
    c0, t0 = _cpu_seconds(), time.perf_counter()
    generate(out, scenario="urban", seed=0, progress=False, **kwargs)
    elapsed = time.perf_counter() - t0
    if name is not None:
        CPU.setdefault(name, []).append(_cpu_seconds() - c0)
    shutil.rmtree(out, ignore_errors=True)
    return elapsed


_RSS_CHILD = """
import os, sys, threading
from radsim.datasets.generate import generate
page = os.sysconf("SC_PAGE_SIZE")
def rss():
    with open("/proc/self/statm") as fh:
        return int(fh.read().split()[1]) * page
peak, done = [rss()], threading.Event()
def sample():  # the high-water mark of the generation itself (ru_maxrss may be set by the imports)
    while not done.wait(0.005):
        peak.append(rss())
t = threading.Thread(target=sample)
t.start()
options = {"duration": float(sys.argv[3])} if len(sys.argv) > 3 else {}
generate(sys.argv[1], scenario="urban", sequences=1, frames=int(sys.argv[2]), seed=0, lidar=False, progress=False,
         **options)
done.set(); t.join()
print(peak[0], max(peak))
"""


def peak_rss_mb(tmp: Path, frames: int, duration: float | None = None) -> tuple[float, float]:
    """(RSS after the imports, peak RSS while generating) in MB, in a fresh process (Linux);
    ``duration``: the scenario's length in seconds (default: the preset's, longer for more frames)."""
    out = tmp / f"rss{frames}"
    shutil.rmtree(out, ignore_errors=True)
    extra = [] if duration is None else [str(duration)]
    proc = subprocess.run([sys.executable, "-c", _RSS_CHILD, str(out), str(frames)] + extra, capture_output=True,
                          text=True, check=True)
    shutil.rmtree(out, ignore_errors=True)
    base, peak = (int(x) / 1024.0 ** 2 for x in proc.stdout.split()[-2:])
    return base, peak


def profile_one_process(tmp: Path, frames: int) -> list[tuple[str, float]]:
    """Seconds per frame spent in the parts of a one-process radar-only run (cProfile, cumulative)."""
    out = tmp / "prof"
    shutil.rmtree(out, ignore_errors=True)
    prof = cProfile.Profile()
    prof.enable()
    generate(out, scenario="urban", sequences=1, frames=frames, seed=0, lidar=False, progress=False)
    prof.disable()
    shutil.rmtree(out, ignore_errors=True)
    stats = pstats.Stats(prof).stats
    def cum(file_part, name):
        return sum(v[3] for (f, _, fn), v in stats.items() if fn == name and f.endswith(file_part))
    total = cum("generate.py", "generate")
    parts = [
        ("whole run (`generate`)", total),
        ("radsim.json: each sequence's scenario built (`_describe_sequence`)", cum("generate.py", "_describe_sequence")),
        ("simulating the frames (`Simulator.frame`)", cum("simulator.py", "frame")),
        ("history scans recomputed radar-only (`radar_and_poses`)", cum("simulator.py", "radar_and_poses")),
        ("encoding and staging a frame's files (`_stage_frame`)", cum("generate.py", "_stage_frame")),
        ("  of which the truth sidecar (`truth_bytes`)", cum("truth_io.py", "truth_bytes")),
        ("  of which labels (`labels_to_kitti` + `labels_text`)",
         cum("vod_files.py", "labels_to_kitti") + cum("vod_files.py", "labels_text")),
        ("  of which the stacked clouds (`_moved_scans`)", cum("generate.py", "_moved_scans")),
        ("  of which writing temporary files (`StagedFiles.stage`)", cum("vod_files.py", "stage")),
        ("durability: syncfs, renames (`StagedFiles.commit`)", cum("vod_files.py", "commit")),
    ]
    return [(name, 1e3 * sec / frames) for name, sec in parts]


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--sequences", type=int, default=4)
    ap.add_argument("--frames", type=int, default=250, help="frames per sequence (radar-only runs)")
    ap.add_argument("--lidar-frames", type=int, default=100, help="frames of the one-sequence lidar run")
    ap.add_argument("--repeats", type=int, default=3)
    ap.add_argument("--no-ray", action="store_true", help="skip the Ray rows")
    ap.add_argument("--out", type=Path, default=Path(__file__).parent / "results" / "generate_speed.md")
    args = ap.parse_args(argv)
    n_seq, n = args.sequences, args.frames
    total = n_seq * n
    tmp = Path(tempfile.mkdtemp(prefix="radsim_genspeed_"))
    load_before = load_average()
    runs = {k: [] for k in ("parallelism", "sim", "local1", "local2", "ray1", "ray2", "sim_lidar", "lidar1")}
    ray_engine = None
    ray_start = ray_stop = float("nan")
    try:
        simulate_only(1, 20, False)  # warm-up: imports, caches
        if not args.no_ray:
            t0 = time.perf_counter()
            ray_engine = RayEngine(address="local", workers=2)
            ray_engine.connect()
            ray_start = time.perf_counter() - t0
            timed_generate(tmp, sequences=2, frames=20, lidar=False, engine=ray_engine)  # workers import radsim
        for _ in range(args.repeats):
            runs["parallelism"].append(parallelism())
            runs["sim"].append(simulate_only(n_seq, n, False, "sim"))
            runs["local1"].append(timed_generate(tmp, "local1", sequences=n_seq, frames=n, lidar=False, workers=1))
            runs["local2"].append(timed_generate(tmp, "local2", sequences=n_seq, frames=n, lidar=False, workers=2))
            if ray_engine is not None:
                ray_engine.window = 1  # one task at a time: one CPU's worth
                runs["ray1"].append(timed_generate(tmp, sequences=n_seq, frames=n, lidar=False, engine=ray_engine))
                ray_engine.window = None
                runs["ray2"].append(timed_generate(tmp, sequences=n_seq, frames=n, lidar=False, engine=ray_engine))
            runs["sim_lidar"].append(simulate_only(1, args.lidar_frames, True, "sim_lidar"))
            runs["lidar1"].append(timed_generate(tmp, "lidar1", sequences=1, frames=args.lidar_frames, lidar=True))
        if ray_engine is not None:
            t0 = time.perf_counter()
            ray_engine.close()
            ray_stop = time.perf_counter() - t0
            ray_engine = None
        # the same 200 s street for both lengths (what the generator holds), and each length's own
        # street (urban's street, so its scene, grows with the drive: 5x the triangles for 10x the time)
        rss = {f: [peak_rss_mb(tmp, f, LONG_DRIVE_S)] for f in (200, 2000)}
        rss_own = {f: [peak_rss_mb(tmp, f)] for f in (200, 2000)}
        profile = profile_one_process(tmp, 200)
    finally:
        if ray_engine is not None:
            ray_engine.close()
        shutil.rmtree(tmp, ignore_errors=True)
    load_after = load_average()

    med = {k: float(np.median(v)) for k, v in runs.items() if v}
    ratio = lambda a, b: float(np.median(np.array(runs[a]) / np.array(runs[b])))  # noqa: E731  (per repeat)
    fps = lambda k, frames=total: frames / med[k]  # noqa: E731
    rss_med = {f: float(np.median([p for _, p in v])) for f, v in rss.items()}
    own_med = {f: float(np.median([p for _, p in v])) for f, v in rss_own.items()}
    rss_base = float(np.median([b for v in rss.values() for b, _ in v]))
    ok = lambda good: "yes" if good else "**no**"  # noqa: E731
    lines = [
        "# Dataset generation speed (`benchmarks/generate_speed.py`)",
        "",
        f"Machine: {os.cpu_count()} cores, {cpu_model()}, Python {platform.python_version()}; load average "
        f"{load_before:.1f} before, {load_after:.1f} after (the machine is shared: other jobs slow every "
        f"figure, the ratios less). `urban`, seed 0, {n_seq} sequences x {n} frames = {total} frames radar-only "
        f"(every file written: scans, calib, poses, labels, truth, `radar_3frames`, `radar_5frames`, ImageSets, "
        f"radsim.json); medians of {args.repeats} interleaved repeats, ratios formed within a repeat.",
        "",
        f"Two CPU-bound Python processes got {med['parallelism']:.2f} x the throughput of one during these runs "
        f"(median of {args.repeats} probes, {', '.join(f'{x:.2f}' for x in runs['parallelism'])}; 2.00 on an idle "
        "machine): no 2-worker ratio below can exceed that.",
        "",
        "| run | seconds | frames/s | ratio | target | met |",
        "|---|---|---|---|---|---|",
        f"| `Simulator.frames`, same sequences, one process (reference) | {med['sim']:.2f} | {fps('sim'):.0f} | 1.00 | | |",
        f"| generate, local engine, 1 process | {med['local1']:.2f} | {fps('local1'):.0f} | "
        f"{ratio('local1', 'sim'):.2f} x reference | >= 150 frames/s, <= 1.3 x | "
        f"{ok(fps('local1') >= 150 and ratio('local1', 'sim') <= 1.3)} |",
        f"| generate, local engine, 2 workers | {med['local2']:.2f} | {fps('local2'):.0f} | "
        f"{ratio('local1', 'local2'):.2f} x faster than 1 | >= 1.8 x | {ok(ratio('local1', 'local2') >= 1.8)} |",
    ]
    if runs["ray2"]:
        lines += [
            f"| generate, Ray engine, 1 task at a time | {med['ray1']:.2f} | {fps('ray1'):.0f} | "
            f"{ratio('ray1', 'local1'):.2f} x local 1 | | |",
            f"| generate, Ray engine, 2 CPUs | {med['ray2']:.2f} | {fps('ray2'):.0f} | "
            f"{ratio('ray1', 'ray2'):.2f} x faster than 1 | >= 1.8 x | {ok(ratio('ray1', 'ray2') >= 1.8)} |",
            f"| Ray overhead over local, 2 CPUs | | | {100 * (ratio('ray2', 'local2') - 1):+.0f} % | <= 10 % | "
            f"{ok(ratio('ray2', 'local2') <= 1.10)} |",
        ]
    cpu1, cpu2 = (float(np.median(CPU[k])) for k in ("local1", "local2"))
    cpu_ms = {k: 1e3 * float(np.median(v)) / (args.lidar_frames if "lidar" in k else total) for k, v in CPU.items()}
    lines += [
        f"| CPU ms per frame, one process: `Simulator.frames` / generate (radar only) | "
        f"{cpu_ms['sim']:.2f} / {cpu_ms['local1']:.2f} | {1e3 / cpu_ms['local1']:.0f} per CPU second | "
        f"{cpu_ms['local1'] / cpu_ms['sim']:.2f} | | |",
        f"| CPU ms per frame, one process: `Simulator.frames` / generate (with lidar) | "
        f"{cpu_ms['sim_lidar']:.1f} / {cpu_ms['lidar1']:.1f} | {1e3 / cpu_ms['lidar1']:.1f} per CPU second | "
        f"{cpu_ms['lidar1'] / cpu_ms['sim_lidar']:.2f} | | |",
        f"| CPU seconds of the local engine, 2 workers / 1 process (all processes) | {cpu2:.2f} / {cpu1:.2f} | | "
        f"{cpu2 / cpu1:.2f} | | |",
    ]
    lines += [
        f"| `Simulator.frames` with lidar, 1 x {args.lidar_frames} frames (reference) | {med['sim_lidar']:.2f} | "
        f"{fps('sim_lidar', args.lidar_frames):.1f} | 1.00 | | |",
        f"| generate with lidar, 1 process | {med['lidar1']:.2f} | {fps('lidar1', args.lidar_frames):.1f} | "
        f"{ratio('lidar1', 'sim_lidar'):.2f} x reference | >= 25 frames/s | {ok(fps('lidar1', args.lidar_frames) >= 25)} |",
        f"| peak RSS, 1 x 200 / 1 x 2000 frames of the same {LONG_DRIVE_S:.0f} s drive, 1 process | | | "
        f"{rss_med[200]:.0f} MB / {rss_med[2000]:.0f} MB = {rss_med[2000] / rss_med[200]:.3f} | <= 1.10 | "
        f"{ok(rss_med[2000] <= 1.10 * rss_med[200])} |",
        f"| peak RSS, 1 x 200 / 1 x 2000 frames, each its own drive (20 s / 200 s street) | | | "
        f"{own_med[200]:.0f} MB / {own_med[2000]:.0f} MB = {own_med[2000] / own_med[200]:.3f} | (scene size) | |",
    ]
    lines += ["", f"The CPU seconds say what the load hides: the two-worker run does {cpu2 / cpu1:.2f} x the work of "
                  f"the one-process run, so on two free cores it would take about {cpu2 / cpu1 / 2:.2f} of its time, "
                  f"{2 * cpu1 / cpu2:.2f} x faster, less the serial first pass and the tail.", ""]
    lines += [f"RSS after importing radsim, before generating: {rss_base:.0f} MB (sampled every 5 ms from "
                  "`/proc/self/statm`)."]
    if runs["ray2"]:
        lines += ["", f"Ray, not in the times above: starting a fresh local instance (2 CPUs) took {ray_start:.1f} s, "
                      f"stopping it {ray_stop:.1f} s; its two workers imported radsim in a warm-up run."]
    lines += ["", "Where the time of one process goes (cProfile of a 1 x 200-frame radar-only run; cumulative ms "
                  "per frame, profiler overhead included):", "", "| part | ms per frame |", "|---|---|"]
    lines += [f"| {name} | {ms:.2f} |" for name, ms in profile]
    text = "\n".join(lines) + "\n"
    print(text)
    print(json.dumps({"runs": runs, "cpu_s": CPU, "rss_mb": rss, "rss_own_mb": rss_own}, indent=None))
    args.out.parent.mkdir(parents=True, exist_ok=True)
    args.out.write_text(text)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
