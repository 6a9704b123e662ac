"""PointPillars CPU speed: ms per frame for inference and per training step (slim and vod presets).

Usage: python benchmarks/detection_speed.py [--threads 1 2] [--repeats 7] [--out benchmarks/results/detection_speed.md]

Input: synthetic frames of ~1.5k radar points (the size of a 5-scan VoD cloud) in the camera FoV.
Inference = voxelisation + network + decoding + rotated NMS for one frame (batch 1, eval mode).
Training step = augmentation + voxelisation + targets + forward + backward + AdamW step, batch 4.
Each figure is the median over ``--repeats`` timed runs after one warm-up. The machine and its load
average are written with the table: on a shared machine other processes inflate the figures.
"""
from __future__ import annotations

import argparse
import os
import platform
import time
from pathlib import Path

import numpy as np
import torch

from accumulate.detection.config import DetectorConfig
from accumulate.detection.data import augment, collate
from accumulate.detection.model import count_parameters
from accumulate.detection.synthetic import make_frame
from accumulate.detection.train import Detector
from machine import cpu_model  # noqa: E402  (benchmarks/machine.py)


def samples(n: int, seed: int = 0) -> list[dict]:
    rng = np.random.default_rng(seed)
    out = []
    for _ in range(n):
        pts, lab = make_frame(rng, n_objects=12, n_clutter=1200)
        out.append({"points": pts, "boxes": np.column_stack([lab.center, lab.size, lab.yaw]),
                    "classes": np.array([("Car", "Pedestrian", "Cyclist").index(c) for c in lab.cls])})
    return out


def _median_ms(fn, repeats: int) -> float:
    fn()
    t = []
    for _ in range(repeats):
        t0 = time.perf_counter()
        fn()
        t.append(time.perf_counter() - t0)
    return 1000 * float(np.median(t))


def bench(name: str, threads: int, repeats: int, data: list[dict]) -> dict:
    torch.set_num_threads(threads)
    torch.manual_seed(0)
    cfg = DetectorConfig.preset(name)
    det = Detector(cfg)
    det.model.eval()
    infer = _median_ms(lambda: det.predict([data[0]]), repeats)
    det.model.train()
    opt = torch.optim.AdamW(det.model.parameters(), lr=1e-4)
    rng = np.random.default_rng(0)

    def step():
        batch = collate([augment(s, cfg, rng) for s in data[:4]], cfg, train=True, rng=rng)
        loss = det.loss(batch)["loss"]
        opt.zero_grad()
        loss.backward()
        opt.step()

    train_ms = _median_ms(step, repeats)
    return {"config": name, "threads": threads, "grid": f"{cfg.grid[1]}x{cfg.grid[0]}",
            "params": count_parameters(det.model), "infer_ms": infer, "train_ms": train_ms}


def machine() -> str:
    return f"{cpu_model()}, {os.cpu_count()} logical CPUs, torch {torch.__version__}, Python {platform.python_version()}"


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--threads", type=int, nargs="+", default=[1, 2])
    ap.add_argument("--repeats", type=int, default=7)
    ap.add_argument("--configs", nargs="+", default=["slim", "vod"])
    ap.add_argument("--out", default="benchmarks/results/detection_speed.md")
    args = ap.parse_args(argv)
    data = samples(4)
    load0 = os.getloadavg()
    rows = [bench(c, t, args.repeats, data) for c in args.configs for t in args.threads]
    load1 = os.getloadavg()
    lines = ["# PointPillars CPU speed (plain torch)", "",
             f"Machine: {machine()}.",
             f"Load average (1 min) before / after: {load0[0]:.2f} / {load1[0]:.2f}.",
             f"Input: {np.mean([len(s['points']) for s in data]):.0f} radar points per frame (synthetic, camera FoV). "
             f"Median of {args.repeats} runs after a warm-up. Inference: one frame, batch 1, including "
             "voxelisation, decoding and rotated NMS. Training step: batch 4 (augmentation, voxelisation, targets, "
             "forward, backward, AdamW).", "",
             "| config | grid | params | threads | inference ms/frame | train step ms (batch 4) | train ms/sample |",
             "|---|---|---|---|---|---|---|"]
    for r in rows:
        lines.append(f"| {r['config']} | {r['grid']} | {r['params'] / 1e6:.2f}M | {r['threads']} | "
                     f"{r['infer_ms']:.1f} | {r['train_ms']:.0f} | {r['train_ms'] / 4:.0f} |")
    lines += ["", "Reproduce: `python benchmarks/detection_speed.py` (same options as above)."]
    text = "\n".join(lines) + "\n"
    Path(args.out).parent.mkdir(parents=True, exist_ok=True)
    Path(args.out).write_text(text)
    print(text)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
