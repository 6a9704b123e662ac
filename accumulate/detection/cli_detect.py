"""``radsim detect``: run a trained detector over a VoD-layout tree and write prediction files."""
from __future__ import annotations

import time
from pathlib import Path

import torch
from tqdm import tqdm

from .data import DetectionDataset
from .io import detections_to_kitti, write_predictions
from .train import Detector


def add_arguments(parser) -> None:
    parser.add_argument("--checkpoint", required=True, help="a checkpoint written by train-detector (last.pt)")
    parser.add_argument("--data", required=True, help="VoD-layout root")
    parser.add_argument("--radar", default="radar_5frames", help="radar flavour or folder, as for train-detector")
    parser.add_argument("--split", default=None, help="ImageSets split name or id-list file (default: every frame)")
    parser.add_argument("--batch-size", type=int, default=4)
    parser.add_argument("--threads", type=int, default=None)
    parser.add_argument("--out", required=True, help="folder for NNNNN.txt prediction files")


def run(args) -> int:
    if args.threads:
        torch.set_num_threads(args.threads)
    det = Detector.load(args.checkpoint)
    ds = DetectionDataset(args.data, det.cfg, radar=args.radar, split=args.split, require_labels=False)
    out = Path(args.out)
    out.mkdir(parents=True, exist_ok=True)
    t0, n_boxes = time.perf_counter(), 0
    for start in tqdm(range(0, len(ds), args.batch_size), desc="detect"):
        samples = [ds[i] for i in range(start, min(start + args.batch_size, len(ds)))]
        for s, d in zip(samples, det.predict(samples)):
            k = detections_to_kitti(d, det.cfg.classes, s["T_camera_radar"], s["P2"], s["T_camera_lidar"])
            write_predictions(out / f"{s['frame_id']}.txt", k)
            n_boxes += len(k)
    dt = time.perf_counter() - t0
    print(f"detect: {len(ds)} frames, {n_boxes} boxes -> {out} ({1000 * dt / max(len(ds), 1):.1f} ms/frame)")
    return 0
