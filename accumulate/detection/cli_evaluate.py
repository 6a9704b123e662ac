"""``radsim evaluate-detections``: VoD-protocol 3D / BEV AP of prediction files."""
from __future__ import annotations

import json
from pathlib import Path

from .evaluate import PROTOCOLS, evaluate, format_table, without_curves
from .io import load_pairs


def add_arguments(parser) -> None:
    parser.add_argument("--gt", required=True, help="ground-truth label folder (e.g. lidar/training/label_2)")
    parser.add_argument("--pred", required=True, help="prediction folder (NNNNN.txt, 16 fields)")
    parser.add_argument("--protocol", default="vod", choices=sorted(PROTOCOLS),
                        help="vod: IoU 0.5/0.25/0.25 (devkit); paper: 0.5 for every class")
    parser.add_argument("--missing", default="skip", choices=("skip", "empty"),
                        help="frames with GT but no prediction file: skip them as the devkit does (default), "
                             "or count them as frames with no detections")
    parser.add_argument("--json", default=None, help="where to write the JSON result (default PRED/../eval_PROTOCOL.json)")


def run(args) -> int:
    gt, dt, info = load_pairs(args.gt, args.pred, args.missing)
    if not gt:
        print(f"evaluate-detections: no NNNNN.txt prediction files in {args.pred}")
        return 1
    res = evaluate(gt, dt, args.protocol)
    res["gt_frames_without_predictions"] = len(info["gt_frames_without_predictions"])
    res["missing"] = args.missing
    print(format_table(res))
    if info["gt_frames_without_predictions"]:
        how = "skipped (as the devkit)" if args.missing == "skip" else "counted as empty"
        print(f"note: {len(info['gt_frames_without_predictions'])} GT frames have no prediction file: {how}")
    path = Path(args.json) if args.json else Path(args.pred).resolve().parent / f"eval_{args.protocol}.json"
    path.write_text(json.dumps(without_curves(res), indent=1))
    print(f"wrote {path}")
    return 0
