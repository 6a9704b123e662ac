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
    OUT/radar_{N}frames/ImageSets/*.txt               the source's splits (a copy, when it has them)
    OUT/radar_{N}frames/accumulation.json             settings, per-frame scans used and reasons, links
    OUT/lidar, OUT/radar, OUT/ground_truth, OUT/radsim.json, OUT/radar_{3,5}frames (when present):
                                                      symbolic links to VOD_ROOT's (``copy=True`` copies)

so ``OUT`` is a VoD root: the devkit and OpenPCDet read ``OUT/radar_5frames`` like VoD's own
(``VodDataset(OUT, radar="radar_5frames")``). ``OUT/radar_{N}frames`` replaces a link to the
source's folder of that name.

What it writes, and what it never touches:

- The folder is built as ``OUT/.radar_{N}frames.partial`` and renamed into place at the end, so
  ``OUT/radar_{N}frames`` is complete or absent. After each clip the partial folder records the
  clips done; ``resume=True`` continues an interrupted run of the same job from there.
- ``OUT`` must be new, empty, or hold only what ``accumulate_tree`` wrote from the same source
  (other horizons, the links): anything else (a real ``lidar/``, files of another tree, an
  accumulation of another source) is refused, whatever the flags, and never modified.
- An existing ``OUT/radar_{N}frames`` (or partial run) is replaced only with ``force=True``.
"""
from __future__ import annotations

import io
import json
import re
import shutil
from pathlib import Path

import numpy as np

from radsim.datasets import vod_files as vf
from radsim.errors import OutputError
from radsim.outputs import check_separate, swap_in

from .accumulator import Accumulator, ego_motions
from .registry import make_corrector, make_estimator

LINKED = ("lidar", "radar", "radar_3frames", "radar_5frames", "ground_truth", "radsim.json")
MANIFEST = "accumulation.json"
PROGRESS = "progress.json"  # in the partial folder: the job and the clips done so far
_OURS = re.compile(r"^(radar_[1-9]\d*frames|\.radar_[1-9]\d*frames\.(partial|old))$")


def accumulate_tree(root, out, ego="em-p", dyn="none", scans: int = 5, copy: bool = False,
                    lidar: bool | None = None, progress: bool = False, resume: bool = False,
                    force: bool = False, **dyn_options) -> dict:
    """Write ``out/radar_{scans}frames`` from ``root``'s single scans; returns the manifest (a dict).

    ``ego``, ``dyn``: the estimator and the corrector, each a registered name,
    ``package.module:Class[?key=value]`` or an instance. ``lidar``: read the lidar (default:
    when either method needs it). ``progress``: a progress bar on stderr (when it is a terminal).
    ``resume``: continue an interrupted run of the same job in ``out``; ``force``: replace an
    earlier result (or partial run) in ``out`` (module docstring). Everything is checked before
    the first frame is read.
    """
    from radsim.datasets.vod import VodDataset

    if isinstance(scans, bool) or int(scans) != scans or scans < 1:
        raise ValueError(f"scans must be an integer >= 1, got {scans!r}")
    scans = int(scans)
    root, out = Path(root).resolve(), Path(out).resolve()
    check_separate(out, root)
    ego, corrector = make_estimator(ego), make_corrector(dyn, **dyn_options)
    needing = [m.name for m in (ego, corrector) if getattr(m, "needs_lidar", False)]
    lidar = bool(needing) if lidar is None else bool(lidar)
    if needing and not lidar:
        raise ValueError(f"{needing[0]} needs lidar; lidar=False")
    if lidar and not (root / "lidar" / "training" / "velodyne").is_dir():
        raise ValueError(f"{needing[0] if needing else 'lidar=True'}: {root} has no lidar (no lidar/training/velodyne)")
    ds = VodDataset(root, lidar=lidar)  # the layout, every file's presence
    ds.check_sizes()
    for method in (ego, corrector):
        if getattr(method, "reads_truth", False) and not all(ds.has_truth(i) for i in range(len(ds))):
            raise ValueError(f"{method.name} reads the truth and {root} has none (no ground_truth/: real data); "
                             "it runs on radsim generate trees only")
    name = f"radar_{scans}frames"
    job = json.loads(json.dumps({"source": str(root), "ego": ego.name, "dyn": corrector.name, "scans": scans,
                                 "dyn_options": dyn_options, "copy": bool(copy)}))
    done, state = _plan(out, root, name, job, resume, force)
    if done is not None:
        return done

    partial = out / f".{name}.partial"
    folder = partial / "training"
    clips = ds.sequences()
    from tqdm import tqdm

    finished = {int(c) for c in state["clips"]}
    bar = tqdm(total=len(ds), initial=sum(len(c) for c in clips if c.sequence in finished), unit="frame",
               desc=f"accumulate {name}", disable=None if progress else True, leave=False)
    with bar:
        for clip in clips:
            if clip.sequence in finished:
                continue
            bar.set_postfix_str(f"clip {clip.sequence}")
            frames = [ds[i] for i in clip.indices]
            motions = ego_motions(frames, ego)
            acc = Accumulator(scans, corrector)
            for f, T in zip(frames, motions):
                cloud = acc.push(f, T)
                fid = f.observation.frame_id
                vf.write_bin(folder / "velodyne" / f"{fid}.bin", cloud.points)
                buf = io.BytesIO()
                np.savez(buf, frame_id=np.array([int(frames[k].observation.frame_id) for k in cloud.frame]),
                         point=cloud.point)
                vf.atomic_write(folder / "provenance" / f"{fid}.npz", buf.getvalue())
                src_calib = root / "radar" / "training" / "calib" / f"{fid}.txt"
                vf.atomic_write(folder / "calib" / f"{fid}.txt", src_calib.read_bytes())
                ids = [frames[k].observation.frame_id for k in cloud.frames]
                state["frames"][fid] = {"sequence": clip.sequence, "scans": ids, "dropped": cloud.dropped}
                bar.update()
            state["clips"].append(clip.sequence)
            vf.atomic_write(partial / PROGRESS, json.dumps(state))
    _copy_image_sets(root, partial)
    linked = _link_rest(root, out, name, copy)
    manifest = {"source": job["source"], "ego": job["ego"], "dyn": job["dyn"], "scans": scans,
                "dyn_options": job["dyn_options"], "copy": job["copy"], "linked": linked,
                "frames": {fid: state["frames"][fid] for fid in ds.frame_ids}}
    vf.atomic_write(partial / MANIFEST, json.dumps(manifest, indent=1))
    (partial / PROGRESS).unlink()
    swap_in(partial, out / name)
    return manifest


# --------------------------------------------------------------------------------------------
# what OUT holds, and what may be done with it
# --------------------------------------------------------------------------------------------
def _read_json(path: Path) -> dict | None:
    try:
        value = json.loads(path.read_text())
    except (OSError, ValueError):
        return None
    return value if isinstance(value, dict) else None


def _job(manifest: dict) -> dict:
    return {k: manifest.get(k) for k in ("source", "ego", "dyn", "scans", "dyn_options", "copy")}


def _describe(job: dict) -> str:
    return f"ego {job.get('ego')}, dyn {job.get('dyn')}, {job.get('scans')} scans, from {job.get('source')}"


def _check_owned(out: Path, root: Path) -> None:
    """OutputError unless everything in ``out`` is what accumulate_tree wrote from ``root``."""
    if out.exists() and not out.is_dir():
        raise OutputError(f"--out {out} is a file, expected a folder")
    entries = sorted(out.iterdir()) if out.is_dir() else []
    manifests = [m for m in (_read_json(p / MANIFEST) for p in entries if _OURS.match(p.name) and p.is_dir()
                             and not p.is_symlink()) if m is not None]
    for m in manifests:
        if m.get("source") != str(root):
            raise OutputError(f"--out {out} holds an accumulation of another tree ({m.get('source')}); choose "
                              "another --out")
    copies = {k for m in manifests for k, how in (m.get("linked") or {}).items() if how == "copy"}
    for p in entries:
        if p.name in LINKED:
            if p.is_symlink():
                if p.resolve() != (root / p.name).resolve():
                    raise OutputError(f"{p} links to {p.resolve()}, not to {root / p.name}: --out holds another "
                                      "tree's links; choose another --out")
                continue
            if p.name in copies:
                continue
            if re.match(r"^radar_\d+frames$", p.name) and (p / MANIFEST).is_file():
                continue
        elif _OURS.match(p.name) and p.is_dir() and not p.is_symlink():
            if p.name.startswith(".") or (p / MANIFEST).is_file():
                continue
        elif p.name.startswith(".") and (p.name.endswith(".tmp")  # an interrupted atomic_write
                                         or p.name[1:].removesuffix(".copy") in LINKED):  # or copy
            continue
        raise OutputError(f"--out {out} holds {p.name}, which radsim accumulate did not write; it is never "
                          "modified: choose a new or empty --out")


def _plan(out: Path, root: Path, name: str, job: dict, resume: bool, force: bool):
    """``(manifest, None)`` when the result is there already, else ``(None, state to continue)``."""
    _check_owned(out, root)
    final, partial = out / name, out / f".{name}.partial"
    fresh = {"job": job, "clips": [], "frames": {}}
    if final.is_dir() and not final.is_symlink():
        old = _read_json(final / MANIFEST) or {}
        if not force:
            if _job(old) == job:
                if resume:
                    return {**old, "status": "already complete"}, None
                raise OutputError(f"{final} already holds this result ({_describe(job)}): --resume accepts it, "
                                  "--force rebuilds it")
            raise OutputError(f"{final} holds an earlier result ({_describe(old)}): --force replaces it, or "
                              "choose another --out")
    if partial.exists():
        state = _read_json(partial / PROGRESS)
        same = state is not None and state.get("job") == job
        if same and resume and not force:
            state.setdefault("clips", []), state.setdefault("frames", {})
            return None, state
        if not force:
            if same:
                raise OutputError(f"{partial} holds an interrupted run of this job ({len(state['clips'])} clips "
                                  "done): --resume continues it, --force starts over")
            raise OutputError(f"{partial} holds an interrupted run of another job: --force discards it")
        shutil.rmtree(partial)
    stale = out / f".{name}.old"
    if stale.is_dir():  # a swap interrupted after the old result was moved aside
        shutil.rmtree(stale)
    return None, fresh


# --------------------------------------------------------------------------------------------
# the rest of the tree
# --------------------------------------------------------------------------------------------
def _copy_image_sets(root: Path, partial: Path) -> None:
    """VoD keeps ``ImageSets/`` in every sensor folder: the source radar's (or lidar's) splits."""
    for sensor in ("radar", "lidar"):
        src = root / sensor / "ImageSets"
        if src.is_dir():
            for p in sorted(src.glob("*.txt")):
                vf.atomic_write(partial / "ImageSets" / p.name, p.read_bytes())
            return


def _link_rest(root: Path, out: Path, written: str, copy: bool) -> dict:
    """Links (or copies) to the source's folders that ``out`` lacks; returns ``{name: "link" | "copy"}``.

    A link already there points at the source (checked by :func:`_check_owned`); a folder of the
    same name that accumulate wrote itself (another horizon) is kept and not shadowed.
    """
    done = {}
    for name in LINKED:
        src, dst = root / name, out / name
        if name == written or not src.exists():
            continue
        if dst.is_symlink():
            done[name] = "link"
            continue
        if dst.exists():
            if not (dst / MANIFEST).is_file():
                done[name] = "copy"
            continue
        if copy:
            tmp = out / f".{name}.copy"
            if tmp.exists():
                (shutil.rmtree if tmp.is_dir() else Path.unlink)(tmp)
            (shutil.copytree if src.is_dir() else shutil.copy2)(src, tmp)
            tmp.rename(dst)
            done[name] = "copy"
        else:
            dst.symlink_to(src, target_is_directory=src.is_dir())
            done[name] = "link"
    return done


__all__ = ["LINKED", "accumulate_tree"]
