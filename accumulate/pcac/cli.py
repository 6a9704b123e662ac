"""``radsim train-accumulator``: train the PCAc-style model on generated trees (CPU).

::

    radsim train-accumulator --data DIR [DIR ...] --out RUN [--scans 5] [--epochs E] [--seed S] [--no-doppler]

Reads the ``train`` split of each tree (``lidar/ImageSets/train.txt``) for training and its
``val`` split, where there is one, to choose ``RUN/best.pt``; the trees need the exact truth
(``radsim generate`` writes it). Writes ``RUN/last.pt`` after every epoch, ``RUN/best.pt`` and
``RUN/history.json``; ``--resume`` continues an interrupted run; an ``--out`` holding another
run is refused.
"""
from __future__ import annotations

import json

from radsim.cli import at_least, existing_folder, note

INTERRUPTED = "interrupted; run the same command with --resume to continue from the last finished epoch"


def add_arguments(parser) -> None:
    parser.add_argument("--data", nargs="+", required=True, help="generated VoD-layout tree(s) with ground_truth/")
    parser.add_argument("--out", required=True, help="run folder (checkpoints, history.json)")
    parser.add_argument("--scans", type=at_least(2), default=5, help="scans per window (default 5)")
    parser.add_argument("--epochs", type=at_least(1), default=30)
    parser.add_argument("--seed", type=at_least(0), default=0)
    parser.add_argument("--no-doppler", action="store_true", help="geometry only: x, y, z, RCS, scan age (no v_r)")
    parser.add_argument("--config", default=None, help="preset (default, no-doppler, tiny); --no-doppler overrides")
    parser.add_argument("--threads", type=at_least(1), default=None, help="torch CPU threads (default: torch's choice)")
    parser.add_argument("--resume", action="store_true", help="continue the run in --out")
    parser.add_argument("--no-progress", dest="quiet", action="store_true", help="same as --quiet")


def run(args) -> int:
    """Bad input raises (radsim.cli prints it as one line, exit 2)."""
    from pathlib import Path

    import torch

    from .config import PcacConfig
    from .dataset import PcacWindows
    from .train import train

    for root in args.data:
        existing_folder(root, "--data")
    if args.threads:
        torch.set_num_threads(args.threads)
    preset = args.config or ("no-doppler" if args.no_doppler else "default")
    cfg = PcacConfig.preset(preset, scans=args.scans, **({"doppler": False} if args.no_doppler else {}))
    ds = PcacWindows.from_trees(args.data, "train", cfg.scans)
    if len(ds) == 0:
        raise ValueError(f"{', '.join(args.data)}: no train-split sequence has {cfg.scans} frames")
    val = None
    if all((Path(r) / "lidar" / "ImageSets" / "val.txt").is_file() for r in args.data):
        val = PcacWindows.from_trees(args.data, "val", cfg.scans)
    note(args, f"{len(ds)} training windows ({len(ds.sources)} sequences), {len(val) if val else 0} validation "
               f"windows, config {preset}, {args.epochs} epochs, seed {args.seed}")
    info = {"windows": len(ds), "sources": [str(s) for s in ds.sources]}
    res = train(ds, cfg, args.epochs, args.out, seed=args.seed, resume=args.resume, val=val,
                progress=not getattr(args, "quiet", False), data_info=info)
    print(json.dumps({"best": res["best"], "last": res["last"], "parameters": res["parameters"],
                      "final": res["history"][-1] if res["history"] else None}))
    return 0
