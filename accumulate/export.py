"""Write an accumulated ``radar_Nframes`` copy of a VoD-layout tree (``radsim accumulate``).

::

    accumulate_tree(VOD_ROOT, OUT, ego="em-p", dyn="dyn-gt", scans=5)

reads the single scans of ``VOD_ROOT`` (real VoD, or a ``radsim generate`` tree), accumulates each
frame's last N scans of its clip (:class:`accumulate.accumulator.Accumulator`; fewer at a clip
start, and at a break in the ego-motion) and writes::

    OUT/radar_{N}frames/training/velodyne/NNNNN.bin   float32 N x 7 VoD columns, newest scan's radar
                                                      frame, time = 0, -1, ... (as VoD's radar_5frames)
    OUT/radar_{N}frames/training/calib/NNNNN.txt      the radar calib (a copy)
    OUT/radar_{N}frames/training/provenance/NNNNN.npz source frame id and point row of every point
    OUT/radar_{N}frames/accumulation.json             settings, per-frame scans used and reasons
    OUT/lidar, OUT/radar, OUT/ground_truth, OUT/radsim.json, OUT/radar_{3,5}frames (when present):
                                                      symbolic links to VOD_ROOT's (``--copy`` copies)

so ``OUT`` is a VoD root: the devkit and OpenPCDet read ``OUT/radar_5frames`` like VoD's own
(``VodDataset(OUT, radar="radar_5frames")``). When ``OUT/radar_{N}frames`` would shadow a linked
one (N = 3 or 5), the link to the source's is not made. Every file goes through ``atomic_write``.
"""
from __future__ import annotations

import io
import json
import shutil
import sys
from pathlib import Path

import numpy as np

from radsim.datasets import vod_files as vf

from .accumulator import Accumulator, ego_motions
from .registry import make_corrector, make_estimator

LINKED = ("lidar", "radar", "radar_3frames", "radar_5frames", "ground_truth", "radsim.json")


def accumulate_tree(root, out, ego="em-p", dyn="none", scans: int = 5, copy: bool = False,
                    lidar: bool | None = None, progress: bool = False, **dyn_options) -> dict:
    """Write ``out/radar_{scans}frames`` from ``root``'s single scans; returns the manifest (a dict).

    ``ego``, ``dyn``: the estimator and the corrector, each a registered name,
    ``package.module:Class[?key=value]`` or an instance. ``lidar``: read the lidar (default:
    when either method needs it).
    """
    from radsim.datasets.vod import VodDataset

    root, out = Path(root).resolve(), Path(out).resolve()
    if root == out:
        raise ValueError("--out must differ from --data (the source tree is never modified)")
    ego, corrector = make_estimator(ego), make_corrector(dyn, **dyn_options)
    if lidar is None:
        lidar = bool(getattr(ego, "needs_lidar", False) or getattr(corrector, "needs_lidar", False))
    ds = VodDataset(root, lidar=lidar)
    folder = out / f"radar_{scans}frames" / "training"
    manifest = {"source": str(root), "ego": ego.name, "dyn": corrector.name, "scans": int(scans),
                "dyn_options": dyn_options, "frames": {}}
    clips = ds.sequences()
    for c, clip in enumerate(clips):
        frames = [ds[i] for i in clip.indices]
        for method in (ego, corrector):
            if getattr(method, "reads_truth", False) and any(f.truth is None for f in frames):
                raise ValueError(f"{method.name} reads the truth and {root} has none (real data): it runs on "
                                 "radsim generate trees only")
        motions = ego_motions(frames, ego)
        acc = Accumulator(scans, corrector)
        for f, T in zip(frames, motions):
            cloud = acc.push(f, T)
            fid = f.observation.frame_id
            ids = [frames[k].observation.frame_id for k in cloud.frames]
            vf.write_bin(folder / "velodyne" / f"{fid}.bin", cloud.points)
            buf = io.BytesIO()
            np.savez(buf, frame_id=np.array([int(frames[k].observation.frame_id) for k in cloud.frame]),
                     point=cloud.point)
            vf.atomic_write(folder / "provenance" / f"{fid}.npz", buf.getvalue())
            src_calib = root / "radar" / "training" / "calib" / f"{fid}.txt"
            vf.atomic_write(folder / "calib" / f"{fid}.txt", src_calib.read_bytes())
            manifest["frames"][fid] = {"sequence": clip.sequence, "scans": ids, "dropped": cloud.dropped}
        if progress:
            print(f"\rclip {c + 1}/{len(clips)}", end="", file=sys.stderr, flush=True)
    if progress:
        print(file=sys.stderr)
    vf.atomic_write(out / f"radar_{scans}frames" / "accumulation.json", json.dumps(manifest, indent=1))
    _link_rest(root, out, f"radar_{scans}frames", copy)
    return manifest


def _link_rest(root: Path, out: Path, written: str, copy: bool) -> None:
    for name in LINKED:
        src, dst = root / name, out / name
        if name == written or not src.exists() or dst.exists() or dst.is_symlink():
            continue
        if copy:
            (shutil.copytree if src.is_dir() else shutil.copy2)(src, dst)
        else:
            dst.symlink_to(src, target_is_directory=src.is_dir())


__all__ = ["LINKED", "accumulate_tree"]
