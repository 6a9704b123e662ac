"""Detection table: train PointPillars per radar input and seed, detect, evaluate; mAP table.

Usage:
  python benchmarks/detection_table.py --data ROOT \
      --input "1 scan=radar" --input "5 scans em-p=radar_5frames" --input "5 scans oracle=ACC_DIR/radar_5frames" \
      [--config slim] [--epochs 20] [--seeds 0 1 2] [--train-split train] [--eval-split val] [--threads 1] \
      [--out benchmarks/results/detection_table.md] [--work runs/detection_table]

Each ``--input NAME=RADAR`` is a radar flavour under ROOT or a folder of (accumulated) ``.bin``
files (see ``radsim train-detector --radar``); all inputs share ROOT's labels and calibration.
For every seed (outer loop) and input: ``train`` on the train split, ``predict`` the eval split,
evaluate with the ``vod`` and ``paper`` protocols. Runs are done one after another; a finished run
(``WORK/NAME/seedS/result.json``) is read back instead of retrained, so an interrupted table
resumes, and the table is rewritten after every run (partial tables say which runs they hold).

The tables hold mAP (mean of Car / Pedestrian / Cyclist, R11) in 3D and BEV for the entire area,
the driving corridor, SR and LR, as mean +- std over seeds, per-class AP for the entire area,
the GT counts (the KITTI sampling caps AP below 41 GT) and the ceiling: the same evaluation with
the ground truth as predictions (a class without GT in an area scores 0, so a mean can be capped
below 100).
"""
from __future__ import annotations

import argparse
import json
import time
from pathlib import Path

import numpy as np
import torch

from accumulate.detection.config import DetectorConfig
from accumulate.detection.data import DetectionDataset
from accumulate.detection.evaluate import CLASSES, EvalBoxes, evaluate, without_curves
from accumulate.detection.io import detections_to_kitti, write_predictions
from accumulate.detection.train import Detector, train
from radsim.datasets.vod_files import read_labels

AREAS = ("entire", "corridor", "SR", "LR")
METRICS = ("3d", "bev")
PROTOCOLS = ("vod", "paper")


def reevaluate(root, radar, cfg, work: Path, eval_split, res: dict) -> dict:
    """Evaluate a finished run's prediction files again (after a change to the evaluation)."""
    ds_eval = DetectionDataset(root, cfg, radar=radar, split=eval_split)
    gt = [EvalBoxes.from_kitti(read_labels(ds_eval.label_dir / f"{fid}.txt")) for fid in ds_eval.frame_ids]
    dt = [EvalBoxes.from_kitti(read_labels(work / "pred" / f"{fid}.txt")) for fid in ds_eval.frame_ids]
    res.update({p: without_curves(evaluate(gt, dt, p)) for p in PROTOCOLS})
    (work / "result.json").write_text(json.dumps(res, default=float, indent=1))
    return res


def run_one(root, radar, cfg, epochs, seed, work: Path, train_split, eval_split, again=False) -> dict:
    done = work / "result.json"
    if done.is_file():
        res = json.loads(done.read_text())
        return reevaluate(root, radar, cfg, work, eval_split, res) if again else res
    t0 = time.time()
    ds_train = DetectionDataset(root, cfg, radar=radar, split=train_split)
    hist = train(ds_train, cfg, epochs, work, seed=seed, progress=True, resume=True)  # an interrupted run continues
    t_train = time.time() - t0
    det = Detector.load(work / "last.pt")
    ds_eval = DetectionDataset(root, cfg, radar=radar, split=eval_split)
    gt, dt = [], []
    t1 = time.time()
    for i in range(len(ds_eval)):
        s = ds_eval[i]
        k = detections_to_kitti(det.predict([s])[0], cfg.classes, s["T_camera_radar"], s["P2"], s["T_camera_lidar"])
        write_predictions(work / "pred" / f"{s['frame_id']}.txt", k)
        dt.append(EvalBoxes.from_kitti(k))
        gt.append(EvalBoxes.from_kitti(read_labels(ds_eval.label_dir / f"{s['frame_id']}.txt")))
    t_pred = time.time() - t1
    out = {p: without_curves(evaluate(gt, dt, p)) for p in PROTOCOLS}
    out["timing"] = {"train_s": t_train, "predict_s": t_pred, "train_frames": len(ds_train),
                     "eval_frames": len(ds_eval), "epochs": epochs,
                     "steps": epochs * int(np.ceil(len(ds_train) / cfg.batch_size))}
    last = hist[-1] if isinstance(hist, list) and hist else hist
    out["final_loss"] = last if isinstance(last, (dict, float, int)) else None
    done.write_text(json.dumps(out, default=float, indent=1))
    return out


def ceiling(root, radar, cfg, eval_split) -> dict:
    """The evaluation with the eval split's ground truth as predictions (score 1)."""
    ds = DetectionDataset(root, cfg, radar=radar, split=eval_split)
    gt = [EvalBoxes.from_kitti(read_labels(ds.label_dir / f"{fid}.txt")) for fid in ds.frame_ids]
    return {p: without_curves(evaluate(gt, gt, p)) for p in PROTOCOLS}


def _cell(v) -> str:
    return f"{np.mean(v):.1f} +- {np.std(v):.1f}" if len(v) > 1 else f"{v[0]:.1f}"


def render(args, results: dict, ceil: dict, expected: int) -> str:
    n_runs = sum(len(r) for r in results.values())
    status = "complete" if n_runs == expected else f"PARTIAL: {n_runs} of {expected} runs"
    lines = [f"# Detection table ({args.config}, {args.epochs} epochs, seeds {args.seeds}; {status})", "",
             f"Data: `{args.data}`; train split `{args.train_split or 'all'}`, eval split "
             f"`{args.eval_split or 'all'}`. mAP = mean of Car / Pedestrian / Cyclist AP (R11), "
             "mean +- std (population) over the seeds that ran; `n` = seeds.", ""]
    if args.notes:
        lines += [Path(args.notes).read_text().rstrip(), ""]
    cols = [(a, m) for a in AREAS for m in METRICS]
    for protocol in PROTOCOLS:
        thr = ceil[protocol]["iou_thresholds"]
        lines += [f"## mAP, protocol `{protocol}` (IoU " + ", ".join(f"{c} {t}" for c, t in thr.items()) + ")", "",
                  "| input | n | " + " | ".join(f"{a} {m.upper()}" for a, m in cols) + " |",
                  "|---|---" + "|---" * len(cols) + "|"]
        for name, runs in results.items():
            cells = [_cell([r[protocol]["areas"][a][m]["mean"]["ap11"] for r in runs]) for a, m in cols]
            lines.append(f"| {name} | {len(runs)} | " + " | ".join(cells) + " |")
        lines.append("| *ceiling (GT as predictions)* | - | " + " | ".join(
            f"{ceil[protocol]['areas'][a][m]['mean']['ap11']:.1f}" for a, m in cols) + " |")
        lines += ["", f"Per class, entire area, protocol `{protocol}` (AP R11, 3D / BEV):", "",
                  "| input | " + " | ".join(CLASSES) + " |", "|---" * (len(CLASSES) + 1) + "|"]
        for name, runs in results.items():
            cells = [_cell([r[protocol]["areas"]["entire"]["3d"][c]["ap11"] for r in runs]) + " / " +
                     _cell([r[protocol]["areas"]["entire"]["bev"][c]["ap11"] for r in runs]) for c in CLASSES]
            lines.append(f"| {name} | " + " | ".join(cells) + " |")
        lines.append("")
    a0 = ceil["vod"]["areas"]
    lines += ["GT counted in the eval split (Car / Pedestrian / Cyclist): " + "; ".join(
        f"{a}: " + "/".join(str(a0[a]["3d"][c]["num_gt"]) for c in CLASSES) for a in AREAS), ""]
    lines += ["Wall time per run (train + predict, s): " + "; ".join(
        f"{name}: " + ", ".join(f"{r['timing']['train_s']:.0f}+{r['timing']['predict_s']:.0f}" for r in runs)
        for name, runs in results.items()), ""]
    return "\n".join(lines) + "\n"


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
    ap.add_argument("--reevaluate", action="store_true",
                    help="evaluate finished runs again from their prediction files (no training)")
    ap.add_argument("--only-finished", action="store_true", help="skip runs that have not finished")
    ap.add_argument("--notes", default=None, help="markdown file put after the title (dataset, settings, reading)")
    args = ap.parse_args(argv)
    if args.threads:
        torch.set_num_threads(args.threads)
    cfg = DetectorConfig.preset(args.config)
    specs = [s.partition("=")[::2] for s in args.input]
    ceil = ceiling(args.data, specs[0][1], cfg, args.eval_split)
    results = {name: [] for name, _ in specs}
    out = Path(args.out)
    out.parent.mkdir(parents=True, exist_ok=True)
    for seed in args.seeds:  # seeds outer: a table cut short still has every input
        for name, radar in specs:
            work = Path(args.work) / name.replace(" ", "_").replace("+", "") / f"seed{seed}"
            if args.only_finished and not (work / "result.json").is_file():
                continue
            print(f"== {name} seed {seed} ({radar})", flush=True)
            results[name].append(run_one(args.data, radar, cfg, args.epochs, seed, work,
                                         args.train_split, args.eval_split, args.reevaluate))
            done = {n: r for n, r in results.items() if r}
            text = render(args, done, ceil, len(specs) * len(args.seeds))
            out.write_text(text)
            out.with_suffix(".json").write_text(json.dumps({"runs": done, "ceiling": ceil}, default=float, indent=1))
    print(text)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
