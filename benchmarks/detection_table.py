"""Detection table: train PointPillars per radar input and seed, detect, evaluate; mAP table.

Usage:
  python benchmarks/detection_table.py --data ROOT \
      --input "1 scan=radar" --input "5 scans em-p=ACC_DIR_EM_P" --input "5 scans oracle=ACC_DIR_ORACLE" \
      [--config slim] [--epochs 20] [--seeds 0 1 2] [--train-split train] [--eval-split val] \
      [--out benchmarks/results/detection_table.md] [--work runs/detection_table]

Each ``--input NAME=RADAR`` is a radar flavour under ROOT or a folder of (accumulated) ``.bin``
files (see ``radsim train-detector --radar``); all inputs share ROOT's labels and calibration.
For every input and seed: ``train`` on the train split, ``predict`` the eval split, evaluate with
the ``vod`` and ``paper`` protocols. The table holds mAP (mean of Car / Pedestrian / Cyclist, R11)
in 3D and BEV for the entire area, the driving corridor, SR and LR, as mean +- std over seeds,
and the GT counts, so that small-sample AP (the KITTI sampling caps AP below 41 GT) is visible.
"""
from __future__ import annotations

import argparse
import json
from pathlib import Path

import numpy as np
import torch

from accumulate.detection.config import get_config
from accumulate.detection.data import DetectionDataset
from accumulate.detection.evaluate import EvalBoxes, evaluate
from accumulate.detection.io import detections_to_kitti, write_predictions
from accumulate.detection.train import Detector, train
from radsim.datasets.vod_files import read_labels

COLUMNS = [("entire", "3d"), ("entire", "bev"), ("corridor", "3d"), ("SR", "3d"), ("LR", "3d")]


def run_one(root, radar, cfg, epochs, seed, work: Path, train_split, eval_split) -> dict:
    ds_train = DetectionDataset(root, cfg, radar=radar, split=train_split)
    train(ds_train, cfg, epochs, work, seed=seed, progress=True)
    det = Detector.load(work / "last.pt")
    ds_eval = DetectionDataset(root, cfg, radar=radar, split=eval_split)
    gt, dt = [], []
    for i in range(len(ds_eval)):
        s = ds_eval[i]
        k = detections_to_kitti(det.predict([s])[0], cfg.classes, s["T_camera_radar"], s["P2"], s["T_camera_lidar"])
        write_predictions(work / "pred" / f"{s['frame_id']}.txt", k)
        dt.append(EvalBoxes.from_kitti(k))
        gt.append(EvalBoxes.from_kitti(read_labels(ds_eval.label_dir / f"{s['frame_id']}.txt")))
    return {p: evaluate(gt, dt, p) for p in ("vod", "paper")}


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--data", required=True)
    ap.add_argument("--input", action="append", required=True, help="NAME=RADAR (flavour or folder)")
    ap.add_argument("--config", default="slim")
    ap.add_argument("--epochs", type=int, default=20)
    ap.add_argument("--seeds", type=int, nargs="+", default=[0, 1, 2])
    ap.add_argument("--train-split", default=None)
    ap.add_argument("--eval-split", default=None)
    ap.add_argument("--threads", type=int, default=None)
    ap.add_argument("--work", default="runs/detection_table")
    ap.add_argument("--out", default="benchmarks/results/detection_table.md")
    args = ap.parse_args(argv)
    if args.threads:
        torch.set_num_threads(args.threads)
    cfg = get_config(args.config)
    results = {}
    for spec in args.input:
        name, _, radar = spec.partition("=")
        for seed in args.seeds:
            work = Path(args.work) / name.replace(" ", "_") / f"seed{seed}"
            results.setdefault(name, []).append(run_one(args.data, radar, cfg, args.epochs, seed, work,
                                                        args.train_split, args.eval_split))
    lines = [f"# Detection table ({args.config}, {args.epochs} epochs, seeds {args.seeds})", "",
             f"Data: `{args.data}`; train split {args.train_split or 'all'}, eval split {args.eval_split or 'all'}. "
             "mAP = mean of Car / Pedestrian / Cyclist AP (R11), mean +- std over seeds.", ""]
    for protocol in ("vod", "paper"):
        head = "| input | " + " | ".join(f"{a} {m}" for a, m in COLUMNS) + " |"
        lines += [f"## protocol `{protocol}`", "", head, "|---" * (len(COLUMNS) + 1) + "|"]
        for name, runs in results.items():
            cells = []
            for a, m in COLUMNS:
                v = [r[protocol]["areas"][a][m]["mean"]["ap11"] for r in runs]
                cells.append(f"{np.mean(v):.1f} +- {np.std(v):.1f}")
            lines.append(f"| {name} | " + " | ".join(cells) + " |")
        r0 = next(iter(results.values()))[0][protocol]["areas"]
        lines += ["", "GT counted (Car / Pedestrian / Cyclist): " + "; ".join(
            f"{a}: " + "/".join(str(r0[a]["3d"][c]["num_gt"]) for c in ("Car", "Pedestrian", "Cyclist"))
            for a in ("entire", "corridor", "SR", "LR")), ""]
    text = "\n".join(lines) + "\n"
    Path(args.out).parent.mkdir(parents=True, exist_ok=True)
    Path(args.out).write_text(text)
    Path(args.out).with_suffix(".json").write_text(json.dumps(
        {n: [{p: {a: r[p]["areas"][a] for a in r[p]["areas"]} for p in r} for r in runs] for n, runs in results.items()},
        default=float, indent=1))
    print(text)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
