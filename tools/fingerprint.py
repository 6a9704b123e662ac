"""Fingerprints of what radsim promises to keep exact: frames, a generated tree, score tables.

    python tools/fingerprint.py [--quick] [--out FILE.json]

Prints (and optionally writes) SHA-256 digests of
- ``frames/<preset>/<seed>``: every array of the observation and the truth of the first frames of a
  simulated sequence (radar-only, plus one frame with the lidar);
- ``tree``: every file of a small ``radsim generate`` tree (paths and bytes);
- ``score_ego`` / ``score_accumulation``: the score tables without their timing columns.

Run it before and after a change that must not change behaviour (a refactor) and compare the two
JSON files: equal digests mean equal bytes. Nothing here is part of the test suite; it exists so a
refactor can show it changed nothing.
"""
from __future__ import annotations

import argparse
import hashlib
import json
import sys
import tempfile
from dataclasses import fields, is_dataclass
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))


def _feed(h, obj) -> None:
    """Hash any nesting of dataclasses, dicts, lists, arrays and scalars, in a fixed order."""
    if obj is None:
        h.update(b"None")
    elif isinstance(obj, np.ndarray):
        h.update(str((obj.dtype.str, obj.shape)).encode())
        h.update(np.ascontiguousarray(obj).tobytes())
    elif is_dataclass(obj):
        h.update(type(obj).__name__.encode())
        for f in fields(obj):
            h.update(f.name.encode())
            _feed(h, getattr(obj, f.name))
    elif isinstance(obj, dict):
        for k in sorted(obj, key=str):
            h.update(str(k).encode())
            _feed(h, obj[k])
    elif isinstance(obj, (list, tuple)):
        h.update(f"[{len(obj)}".encode())
        for v in obj:
            _feed(h, v)
    else:
        h.update(repr(obj).encode())


def digest(obj) -> str:
    h = hashlib.sha256()
    _feed(h, obj)
    return h.hexdigest()[:16]


def frame_digests(quick: bool) -> dict:
    from radsim.simulator import Simulator

    out = {}
    n = 6 if quick else 20
    for preset in ("straight", "urban", "intersection"):
        for seed in (0,) if quick else (0, 1):
            sim = Simulator(preset, seed=seed, lidar=False)
            out[f"frames/{preset}/{seed}"] = digest([sim.frame(j) for j in range(n)])
    sim = Simulator("urban", seed=0)
    out["frames/urban/0/lidar"] = digest(sim.frame(3))
    out["frames/urban/0/ideal"] = digest([Simulator("urban", seed=0, lidar=False, radar="ideal").frame(j)
                                          for j in range(3)])
    return out


def tree_digest(quick: bool) -> dict:
    from radsim.datasets.generate import generate

    with tempfile.TemporaryDirectory() as tmp:
        root = Path(tmp) / "tree"
        generate(root, scenario="urban", sequences=2, frames=6 if quick else 12, seed=3, lidar=True,
                 progress=False)
        h = hashlib.sha256()
        for p in sorted(q for q in root.rglob("*") if q.is_file()):
            h.update(str(p.relative_to(root)).encode())
            h.update(p.read_bytes())
        return {"tree": h.hexdigest()[:16]}


def score_digests(quick: bool) -> dict:
    from radsim.simulator import Simulator

    try:  # the evaluation functions, wherever the current layout keeps them
        from accumulate.evaluation.ego import score_methods
        from accumulate.evaluation.accumulation import score_accumulation
    except ImportError:
        from accumulate.ego.score import score_methods
        from accumulate.scoring import score_accumulation

    sim = Simulator("urban", seed=1)
    frames = [sim.frame(j) for j in range(8 if quick else 16)]
    summary, per_frame, _ = score_methods(frames, "all")
    drop = lambda rows: [{k: v for k, v in r.items() if "ms_per_frame" not in k} for r in rows]  # noqa: E731
    rows = score_accumulation([frames], egos=["em-p", "em-vrr", "em-oracle"], dyns="all", scans=[1, 3])
    return {"score_ego": digest(drop(summary)), "score_ego_frames": digest(drop(per_frame)),
            "score_accumulation": digest(drop(rows))}


def main(argv=None) -> int:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--quick", action="store_true", help="fewer frames (about 20 s)")
    p.add_argument("--out", help="also write the digests to this JSON file")
    p.add_argument("--only", choices=("frames", "tree", "scores"), action="append",
                   help="compute only these parts (repeatable)")
    args = p.parse_args(argv)
    parts = args.only or ["frames", "tree", "scores"]
    result = {}
    if "frames" in parts:
        result.update(frame_digests(args.quick))
    if "tree" in parts:
        result.update(tree_digest(args.quick))
    if "scores" in parts:
        result.update(score_digests(args.quick))
    text = json.dumps(result, indent=1, sort_keys=True)
    print(text)
    if args.out:
        Path(args.out).write_text(text + "\n")
    return 0


if __name__ == "__main__":
    sys.exit(main())
