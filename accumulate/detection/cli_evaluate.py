"""``radsim evaluate-detections``: VoD-protocol 3D / BEV AP of prediction files.

::

    radsim evaluate-detections --gt ROOT/lidar/training/label_2 --pred RUN/pred [--protocol vod|paper]

scores the ``val`` split by default (``ROOT/lidar/ImageSets/val.txt`` beside ``--gt``; ``--split``
takes another name, an id file or ``all``): prediction files of frames outside it are left out,
with a note. Prints the table and writes the JSON result (``--json``, default
``PRED/../eval_PROTOCOL.json``).
"""
from __future__ import annotations

import json
from pathlib import Path

from radsim.cli import existing_folder, note
from radsim.datasets.vod_files import atomic_write
from radsim.errors import OptionError

from .data import ALL, read_split, split_file
from .evaluate import PROTOCOLS, evaluate, format_table, without_curves
from .io import load_pairs


def add_arguments(parser) -> None:
    parser.add_argument("--gt", required=True, help="ground-truth label folder (e.g. ROOT/lidar/training/label_2)")
    parser.add_argument("--pred", required=True, help="prediction folder (NNNNN.txt, 16 fields)")
    parser.add_argument("--protocol", default="vod", choices=sorted(PROTOCOLS),
                        help="vod: IoU 0.5/0.25/0.25 (devkit); paper: 0.5 for every class")
    parser.add_argument("--split", default=None,
                        help="ImageSets split name, id-list file, or 'all' (default: val, looked for beside --gt as "
                             "ROOT/lidar/ImageSets/val.txt; every frame when there is none, with a note)")
    parser.add_argument("--missing", default="skip", choices=("skip", "empty"),
                        help="frames with GT but no prediction file: skip them as the devkit does (default), "
                             "or count them as frames with no detections")
    parser.add_argument("--json", default=None, help="where to write the JSON result (default PRED/../eval_PROTOCOL.json)")


def _split_frames(args, gt: Path) -> tuple[list[str] | None, str]:
    """The frame ids to score (None: all) and how to name them."""
    parents = gt.resolve().parents
    root = parents[2] if len(parents) > 2 else gt  # ROOT of ROOT/lidar/training/label_2
    name = args.split if args.split is not None else "val"
    if name == ALL:
        return None, "every frame"
    path = split_file(root, name)
    if path is None:
        if args.split is not None:
            raise OptionError(f"--split {name}: no such id file and no ImageSets/{name}.txt under {root / 'lidar'} "
                              f"or {root / 'radar'}")
        note(args, f"no ImageSets/val.txt beside --gt (under {root}): scoring every frame (--split all to say "
                   "so, --split NAME|FILE to choose)")
        return None, "every frame"
    return read_split(path), f"split {name} ({path})"


def run(args) -> int:
    gt_dir, pred_dir = existing_folder(args.gt, "--gt"), existing_folder(args.pred, "--pred")
    frames, which = _split_frames(args, gt_dir)
    gt, dt, info = load_pairs(gt_dir, pred_dir, args.missing, frames=frames)
    if not gt:
        raise OptionError(f"--pred {args.pred} holds no NNNNN.txt prediction files of {which}")
    if info["outside_split"]:
        note(args, f"left out {info['outside_split']} prediction files of frames outside {which}")
    res = evaluate(gt, dt, args.protocol)
    res["gt_frames_without_predictions"] = len(info["gt_frames_without_predictions"])
    res["missing"] = args.missing
    res["frames"] = which
    print(format_table(res))
    if info["gt_frames_without_predictions"]:
        how = "skipped (as the devkit)" if args.missing == "skip" else "counted as empty"
        print(f"note: {len(info['gt_frames_without_predictions'])} GT frames of {which} have no prediction file: {how}")
    path = Path(args.json) if args.json else pred_dir.resolve().parent / f"eval_{args.protocol}.json"
    atomic_write(path, json.dumps(without_curves(res), indent=1))
    print(f"wrote {path} ({len(gt)} frames; {which})")
    return 0
