"""``radsim generate``: simulated sequences written in the View-of-Delft layout, with exact truth.

::

    radsim generate --scenario urban --sequences 4 --frames 200 --seed 0 --out DIR [--workers N] [--no-lidar]

writes (``NNNNN`` = 5-digit frame number)::

    DIR/radsim.json                                     written first: version, seed, full config,
                                                        frame range, split and timestamps per sequence
    DIR/lidar/training/{calib,velodyne,label_2,pose}/NNNNN.*
    DIR/radar/training/{calib,velodyne}/NNNNN.*
    DIR/radar_3frames/training/velodyne/NNNNN.bin       last 3 / 5 scans of the same sequence,
    DIR/radar_5frames/training/velodyne/NNNNN.bin       in the newest scan's radar frame
    DIR/{lidar,radar,radar_3frames,radar_5frames}/ImageSets/{train,val,test}.txt
    DIR/ground_truth/NNNNN.npz                          exact truth (radsim.datasets.truth_io)

Frame numbers run on across sequences with ``--gap`` unused numbers between sequences (like VoD's
clips), so sequence ``s`` holds frames ``s * (frames + gap)`` onwards. Every frame is regenerated
from its own random streams (the simulator's guarantee), every file is written atomically, and the
bytes do not depend on ``--workers``. An interrupted run resumes: ``radsim.json`` must match, frames
whose files all exist are skipped, stale temporary files are removed.

Stacked radar (``radar_Nframes``): for frame ``j`` the scans of frames ``j, j-1, ..`` (at most N,
never from an earlier sequence, so fewer at a sequence start) are moved into frame ``j``'s radar
frame with the odometry pose chain of the written files (``vod-format.md``)::

    T_rj_ri = inv(T_camera_radar) @ inv(T_odom_camera(j)) @ T_odom_camera(i) @ T_camera_radar

and get ``time = i - j`` (0, -1, ...), newest scan first; RCS and the velocities are kept as
measured (VoD does not rotate them).
"""
from __future__ import annotations

import argparse
import json
import math
import sys
from concurrent.futures import ProcessPoolExecutor
from multiprocessing import get_context
from pathlib import Path

import numpy as np

from ..geometry import apply_T
from . import vod_files as vf
from .truth_io import TRUTH_VERSION, save_truth
from .vod import SPLITS

STACKS = (3, 5)
DEFAULT_SPLIT = (0.6, 0.15, 0.25)  # roughly VoD's 5139 / 1296 / 2247 frames


# ----------------------------------------------------------------------------------- layout
def frame_id(number: int) -> str:
    return f"{number:05d}"


def frame_files(out: Path, fid: str, lidar: bool) -> list[Path]:
    """Every file that frame ``fid`` owns in the first pass (all but the stacked radar)."""
    lid, rad = out / "lidar" / "training", out / "radar" / "training"
    files = [rad / "velodyne" / f"{fid}.bin", rad / "calib" / f"{fid}.txt", lid / "calib" / f"{fid}.txt",
             lid / "pose" / f"{fid}.json", lid / "label_2" / f"{fid}.txt", out / "ground_truth" / f"{fid}.npz"]
    if lidar:
        files.append(lid / "velodyne" / f"{fid}.bin")
    return files


def stacked_file(out: Path, n: int, fid: str) -> Path:
    return out / f"radar_{n}frames" / "training" / "velodyne" / f"{fid}.bin"


def split_sequences(n_sequences: int, fractions=DEFAULT_SPLIT) -> list[str]:
    """Split name of each sequence: the first go to train, then val, then test.

    ``round(f * n)`` sequences (half up) for val and test; train gets the rest, at least one.
    """
    f = np.asarray(fractions, float)
    if f.shape != (3,) or np.any(f < 0) or f.sum() <= 0:
        raise ValueError(f"split fractions must be three non-negative numbers, got {fractions!r}")
    f = f / f.sum()
    n_val, n_test = (int(math.floor(x * n_sequences + 0.5)) for x in f[1:])
    while n_sequences - n_val - n_test < 1 and (n_val or n_test):  # keep one train sequence
        if n_test >= n_val:
            n_test -= 1
        else:
            n_val -= 1
    n_train = n_sequences - n_val - n_test
    return ["train"] * n_train + ["val"] * n_val + ["test"] * n_test


# ----------------------------------------------------------------------------------- metadata
def _simulator(spec: dict, sequence: int):
    from ..simulator import Simulator

    return Simulator(spec["scenario"], seed=spec["seed"], sequence=sequence, frames=spec["frames"],
                     lidar=spec["lidar"], **spec["options"])


def build_meta(spec: dict, sims: dict | None = None) -> dict:
    """The ``radsim.json`` content (JSON-able; floats round-trip exactly through ``json``).

    The simulators it builds are left in ``sims`` (sequence -> Simulator) for reuse.
    """
    import radsim

    splits = split_sequences(spec["sequences"], spec["split"])
    sims = {} if sims is None else sims
    seqs = []
    for s in range(spec["sequences"]):
        sim = sims[s] = _simulator(spec, s)
        first = s * (spec["frames"] + spec["gap"])
        seqs.append({
            "sequence": s, "split": splits[s], "first_frame": first, "last_frame": first + len(sim) - 1,
            "frames": len(sim),
            "timestamps": [sim.clock.delivery_time(j) for j in range(len(sim))],
            "radar_timestamps": [sim.clock.radar_timestamp(j) for j in range(len(sim))],
            "config": sim.config,
        })
    meta = {"format": "radsim-vod", "radsim_version": radsim.__version__, "truth_version": TRUTH_VERSION,
            "generator": {k: spec[k] for k in ("scenario", "sequences", "frames", "seed", "lidar", "gap",
                                               "split", "options")},
            "sequences": seqs}
    return json.loads(json.dumps(meta))  # normalise (tuples -> lists) so resume compares like with like


def _write_or_check_meta(out: Path, meta: dict) -> None:
    path = out / "radsim.json"
    if path.exists():
        try:
            old = json.loads(path.read_text())
        except (json.JSONDecodeError, UnicodeDecodeError) as e:
            raise vf.VodFormatError(path, f"cannot resume: existing radsim.json is not JSON ({e})") from None
        if old != meta:
            diff = sorted(k for k in set(old) | set(meta) if old.get(k) != meta.get(k))
            raise vf.VodFormatError(path, f"cannot resume: {out} holds a different dataset (radsim.json "
                                          f"differs in {', '.join(diff)}); use a new --out folder")
        return
    vf.atomic_write(path, json.dumps(meta, indent=1) + "\n")


def _write_image_sets(out: Path, meta: dict) -> None:
    ids = {name: [] for name in SPLITS}
    for s in meta["sequences"]:
        ids[s["split"]] += [frame_id(n) for n in range(s["first_frame"], s["last_frame"] + 1)]
    for tree in ("lidar", "radar") + tuple(f"radar_{n}frames" for n in STACKS):
        for name in SPLITS:
            vf.atomic_write(out / tree / "ImageSets" / f"{name}.txt", "".join(f"{i}\n" for i in ids[name]))


def _remove_stale_temp_files(out: Path) -> int:
    """Temporary files an interrupted run left behind (``atomic_write``'s ``.NAME.XXXX.tmp``)."""
    n = 0
    for p in out.rglob(".*.tmp"):
        if p.is_file():
            p.unlink()
            n += 1
    return n


# ----------------------------------------------------------------------------------- one frame
_SIMS: dict[int, object] = {}  # per process: sequence -> Simulator (scene built once)
_SPEC: dict | None = None


def _init_worker(spec: dict) -> None:
    global _SPEC
    _SPEC = spec
    _SIMS.clear()


def write_frame(out: Path, spec: dict, sequence: int, index: int, number: int) -> None:
    """Simulate frame ``index`` of ``sequence`` and write all its first-pass files."""
    sim = _SIMS.get(sequence)
    if sim is None:
        sim = _SIMS[sequence] = _simulator(spec, sequence)
    frame = sim.frame(index)
    obs, fid = frame.observation, frame_id(number)
    files = frame_files(out, fid, spec["lidar"])
    calib = obs.calib
    kitti = vf.labels_to_kitti(obs.labels, calib.T_camera_radar, calib.P2, sim.rig.image_size,
                               T_camera_lidar=calib.T_camera_lidar)
    vf.write_bin(files[0], obs.radar)
    vf.write_calib(files[1], calib.T_camera_radar, calib.P2)
    vf.write_calib(files[2], calib.T_camera_lidar, calib.P2)  # repr numbers: exact (see write_calib)
    vf.write_pose(files[3], obs.poses)
    vf.write_labels(files[4], kitti)
    save_truth(files[5], frame.truth)
    if spec["lidar"]:
        vf.write_bin(files[6], obs.lidar)


def _work(task) -> int:
    out, sequence, index, number = task
    write_frame(Path(out), _SPEC, sequence, index, number)
    return number


def stack_radar(out: Path, first: int, number: int, n: int) -> np.ndarray:
    """The ``radar_{n}frames`` cloud of frame ``number`` from the written single scans and poses."""
    rad, pose = out / "radar" / "training", out / "lidar" / "training" / "pose"
    fid = frame_id(number)
    T_cr_j, _ = vf.read_calib(rad / "calib" / f"{fid}.txt")
    T_rj_odom = np.linalg.inv(T_cr_j) @ np.linalg.inv(vf.read_pose(pose / f"{fid}.json").T_odom_camera)
    parts = []
    for i in range(number, max(first, number - n + 1) - 1, -1):
        scan = vf.read_bin(rad / "velodyne" / f"{frame_id(i)}.bin", vf.RADAR_WIDTH)
        T_cr_i, _ = vf.read_calib(rad / "calib" / f"{frame_id(i)}.txt")
        T = T_rj_odom @ vf.read_pose(pose / f"{frame_id(i)}.json").T_odom_camera @ T_cr_i
        moved = scan.astype(np.float64)
        moved[:, :3] = apply_T(T, moved[:, :3])
        moved[:, 6] = i - number
        parts.append(moved.astype(np.float32))
    return np.concatenate(parts, axis=0)


# ----------------------------------------------------------------------------------- driver
def generate(out, scenario: str = "urban", sequences: int = 1, frames: int = 200, seed: int = 0,
             workers: int = 1, lidar: bool = True, gap: int = 100, split=DEFAULT_SPLIT,
             progress: bool = True, **options) -> dict:
    """Write (or finish writing) a dataset; returns the ``radsim.json`` content.

    ``options`` go to :class:`radsim.simulator.Simulator` (e.g. ``odometry="none"``) and must be
    JSON-able, since they are recorded in ``radsim.json``. With ``workers > 1`` the workers are
    spawned processes, so a calling script needs the usual ``if __name__ == "__main__":`` guard.
    """
    from tqdm import tqdm

    for name, v, lo in (("sequences", sequences, 1), ("frames", frames, 1), ("workers", workers, 1),
                        ("gap", gap, 1), ("seed", seed, 0)):
        if int(v) != v or v < lo:
            raise ValueError(f"{name} must be an integer >= {lo}, got {v!r}")
    out = Path(out)
    spec = {"scenario": scenario, "sequences": int(sequences), "frames": int(frames), "seed": int(seed),
            "lidar": bool(lidar), "gap": int(gap), "split": [float(x) for x in split], "options": options}
    try:
        json.dumps(options)
    except TypeError as e:
        raise ValueError(f"simulator options must be JSON-able to be recorded in radsim.json: {e}") from None
    sims: dict = {}
    meta = build_meta(spec, sims)
    out.mkdir(parents=True, exist_ok=True)
    _write_or_check_meta(out, meta)
    _remove_stale_temp_files(out)
    _write_image_sets(out, meta)

    tasks, total = [], 0
    for s in meta["sequences"]:
        for j, number in enumerate(range(s["first_frame"], s["last_frame"] + 1)):
            total += 1
            if not all(p.exists() for p in frame_files(out, frame_id(number), spec["lidar"])):
                tasks.append((str(out), s["sequence"], j, number))
    bar = tqdm(total=total, initial=total - len(tasks), unit="frame", desc=f"radsim generate {out.name}",
               disable=not progress)
    try:
        if workers == 1 or len(tasks) <= 1:
            _init_worker(spec)
            _SIMS.update(sims)  # reuse the scenes built for radsim.json
            for t in tasks:
                _work(t)
                bar.update()
        else:
            sims.clear()  # the workers build their own; free the parent's scenes
            # spawn, not fork: the parent holds ray-casting scenes and maybe threads
            with ProcessPoolExecutor(max_workers=workers, mp_context=get_context("spawn"),
                                     initializer=_init_worker, initargs=(spec,)) as pool:
                for _ in pool.map(_work, tasks, chunksize=max(1, min(8, len(tasks) // (4 * workers)))):
                    bar.update()
    finally:
        bar.close()
        _SIMS.clear()

    for s in meta["sequences"]:
        for number in range(s["first_frame"], s["last_frame"] + 1):
            for n in STACKS:
                path = stacked_file(out, n, frame_id(number))
                if not path.exists():
                    vf.write_bin(path, stack_radar(out, s["first_frame"], number, n))
    return meta


def add_arguments(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("--out", required=True, help="output folder (created; an existing one is resumed)")
    parser.add_argument("--scenario", default="urban", help="scenario preset: straight, urban, intersection")
    parser.add_argument("--sequences", type=int, default=1, help="number of sequences (clips)")
    parser.add_argument("--frames", type=int, default=200, help="frames per sequence (10 Hz)")
    parser.add_argument("--seed", type=int, default=0, help="dataset seed (same seed, same bytes)")
    parser.add_argument("--workers", type=int, default=1, help="processes (the bytes do not depend on it)")
    parser.add_argument("--no-lidar", action="store_true", help="skip the lidar (much faster; no lidar/velodyne)")
    parser.add_argument("--odometry", default="default", choices=("default", "none"),
                        help="odometry noise preset ('none': exact poses)")
    parser.add_argument("--gap", type=int, default=100, help="unused frame numbers between sequences")
    parser.add_argument("--split", default=",".join(map(str, DEFAULT_SPLIT)),
                        help="train,val,test fractions of the sequences (default %(default)s)")
    parser.add_argument("--option", action="append", default=[], metavar="KEY=JSON",
                        help="extra Simulator keyword, value as JSON (e.g. timing='{\"radar_jitter_s\": 0.002}')")
    parser.add_argument("--no-progress", action="store_true", help="no progress bar")


def _parse_options(items: list[str]) -> dict:
    options = {}
    for item in items:
        key, sep, value = item.partition("=")
        if not sep or not key.isidentifier():
            raise ValueError(f"--option expects KEY=JSON, got {item!r}")
        try:
            options[key] = json.loads(value)
        except json.JSONDecodeError:
            options[key] = value  # a bare word, e.g. raycaster=embree
    return options


def run(args) -> int:
    try:
        split = [float(x) for x in args.split.split(",")]
        options = _parse_options(args.option)
        if args.odometry != "default":
            options["odometry"] = args.odometry
        meta = generate(args.out, scenario=args.scenario, sequences=args.sequences, frames=args.frames,
                        seed=args.seed, workers=args.workers, lidar=not args.no_lidar, gap=args.gap,
                        split=split, progress=not args.no_progress, **options)
    except (ValueError, OSError) as e:
        print(f"radsim generate: {e}", file=sys.stderr)
        return 2
    n = sum(s["frames"] for s in meta["sequences"])
    print(f"wrote {n} frames in {len(meta['sequences'])} sequences to {args.out}")
    return 0
