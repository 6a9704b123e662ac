"""``radsim train-detector``: train PointPillars on a VoD-layout tree (CPU).

::

    radsim train-detector --data ROOT --radar radar_5frames --config slim --epochs 80 --seed 0 --out RUN

trains on the ``train`` split (``ROOT/lidar/ImageSets/train.txt``, as VoD; ``--split`` takes
another name, an id file, or ``all``) and says which frames it uses. ``RUN`` gets ``last.pt``
after every epoch, ``history.json`` and, with ``--save-every N``, ``epoch_NNN.pt``. ``RUN`` must
be new or empty; a run already there is continued with ``--resume`` (the same data, config,
epochs and seed) or started over with ``--force``; a folder holding anything else is refused.
"""
from __future__ import annotations

from pathlib import Path

import torch

from radsim.cli import above, at_least, existing_folder, note

from .config import DetectorConfig
from .data import ALL, DetectionDataset, split_file
from .train import check_resume, check_run_folder, train

INTERRUPTED = "interrupted; run the same command with --resume to continue from the last finished epoch"


def add_arguments(parser) -> None:
    parser.add_argument("--data", required=True, help="VoD-layout root (lidar/training/label_2, radar/training/calib, ...)")
    parser.add_argument("--radar", default="radar_5frames",
                        help="radar flavour under --data (radar, radar_3frames, radar_5frames) or a folder of "
                             "accumulated .bin files / a tree with training/velodyne")
    parser.add_argument("--config", default="slim", choices=DetectorConfig.presets(), help="model preset")
    parser.add_argument("--epochs", type=at_least(1), default=80)
    parser.add_argument("--seed", type=at_least(0), default=0)
    parser.add_argument("--split", default=None,
                        help="ImageSets split name, id-list file, or 'all' (default: train; every labelled frame "
                             "when the tree has no ImageSets/train.txt, with a note)")
    parser.add_argument("--batch-size", type=at_least(1), default=None, help="override the preset's batch size")
    parser.add_argument("--lr", type=above(0), default=None, help="override the one-cycle maximum learning rate")
    parser.add_argument("--threads", type=at_least(1), default=None, help="torch CPU threads (default: torch's choice)")
    parser.add_argument("--save-every", type=at_least(0), default=0, help="also keep epoch_NNN.pt every N epochs")
    parser.add_argument("--resume", action="store_true", help="continue the run in --out")
    parser.add_argument("--force", action="store_true", help="start over, deleting the run in --out")
    parser.add_argument("--no-progress", dest="quiet", action="store_true", help="same as --quiet")
    parser.add_argument("--out", required=True, help="run folder (checkpoints, history.json)")


def resolve_split(args, default: str) -> str:
    """``--split``, or ``default`` when the tree lists it, else ``all`` with a note saying so."""
    if args.split is not None:
        return args.split
    if split_file(args.data, default) is not None:
        return default
    note(args, f"{args.data} has no ImageSets/{default}.txt (in lidar/ or radar/): using every frame "
               f"(--split all to say so, --split NAME|FILE to choose)")
    return ALL


def run(args) -> int:
    existing_folder(args.data, "--data")
    mode = check_run_folder(args.out, args.resume, args.force)  # before reading a frame
    if args.threads:
        torch.set_num_threads(args.threads)
    overrides = {k: v for k, v in (("batch_size", args.batch_size), ("lr", args.lr)) if v is not None}
    cfg = DetectorConfig.preset(args.config, **overrides)
    split = resolve_split(args, "train")
    ds = DetectionDataset(args.data, cfg, radar=args.radar, split=split)
    if len(ds) == 0:
        raise ValueError(f"no labelled frames to train on in {args.data} ({ds.split_source}, radar {ds.velodyne})")
    if mode == "resume":
        check_resume(args.out, ds, cfg, args.epochs, args.seed)
    what = {"new": "training", "resume": "resuming", "restart": "starting over"}[mode]
    note(args, f"{what} on {ds.split_source}: {len(ds)} frames, radar {ds.velodyne}; config {cfg.name}, "
               f"{args.epochs} epochs, seed {args.seed}")
    res = train(ds, cfg, args.epochs, args.out, seed=args.seed, resume=args.resume, force=args.force,
                save_every=args.save_every, progress=not getattr(args, "quiet", False))
    h, out = res["history"][-1], Path(args.out)
    if res["start_epoch"] >= args.epochs:
        print(f"nothing to do: {out / 'last.pt'} has finished all {args.epochs} epochs")
        return 0
    print(f"epoch {h['epoch'] + 1}/{args.epochs}: loss {h['loss']:.4f} (cls {h['cls']:.4f}, loc {h['loc']:.4f}, "
          f"dir {h['dir']:.4f})")
    since = f", resumed after epoch {res['start_epoch']}" if res["start_epoch"] else ""
    print(f"wrote {out / 'last.pt'} (epoch {h['epoch'] + 1} of {args.epochs}{since}) and {out / 'history.json'}")
    return 0
