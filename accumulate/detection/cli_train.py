"""``radsim train-detector``: train PointPillars on a VoD-layout tree (CPU)."""
from __future__ import annotations

import json

import torch

from .config import DetectorConfig
from .data import DetectionDataset
from .train import train


def add_arguments(parser) -> None:
    parser.add_argument("--data", required=True, help="VoD-layout root (lidar/training/label_2, radar/training/calib, ...)")
    parser.add_argument("--radar", default="radar_5frames",
                        help="radar flavour under --data (radar, radar_3frames, radar_5frames) or a folder of "
                             "accumulated .bin files / a tree with training/velodyne (default radar_5frames)")
    parser.add_argument("--config", default="slim", choices=DetectorConfig.presets(),
                        help="model preset (default slim)")
    parser.add_argument("--epochs", type=int, default=80)
    parser.add_argument("--seed", type=int, default=0)
    parser.add_argument("--split", default=None, help="ImageSets split name (train, val, ...) or id-list file")
    parser.add_argument("--batch-size", type=int, default=None, help="override the preset's batch size")
    parser.add_argument("--lr", type=float, default=None, help="override the one-cycle maximum learning rate")
    parser.add_argument("--threads", type=int, default=None, help="torch CPU threads (default: torch's choice)")
    parser.add_argument("--save-every", type=int, default=0, help="also keep epoch_NNN.pt every N epochs")
    parser.add_argument("--resume", action="store_true", help="continue from RUN/last.pt")
    parser.add_argument("--no-progress", action="store_true", help="no progress bar")
    parser.add_argument("--out", required=True, help="run folder (checkpoints, history.json)")


def run(args) -> int:
    if args.threads:
        torch.set_num_threads(args.threads)
    overrides = {k: v for k, v in (("batch_size", args.batch_size), ("lr", args.lr)) if v is not None}
    cfg = DetectorConfig.preset(args.config, **overrides)
    ds = DetectionDataset(args.data, cfg, radar=args.radar, split=args.split)
    if len(ds) == 0:
        print(f"train-detector: no labelled frames under {args.data} (radar {args.radar!r})")
        return 1
    print(f"train-detector: {len(ds)} frames from {ds.velodyne}, config {cfg.name}, {args.epochs} epochs, seed {args.seed}")
    res = train(ds, cfg, args.epochs, args.out, seed=args.seed, resume=args.resume,
                save_every=args.save_every, progress=not args.no_progress)
    print(json.dumps({"checkpoint": res["checkpoint"], "final": res["history"][-1] if res["history"] else None}))
    return 0
