"""Training loop: AdamW one-cycle, flip / scale augmentation, seeds, checkpoints and resume.

Reproducibility: the model is initialised from ``torch.manual_seed(seed)``; epoch ``e`` draws its
sample order, augmentation and pillar subsampling from ``numpy.random.default_rng([seed, e])``,
so resuming after epoch ``e`` continues exactly as an uninterrupted run would.

Checkpoints (``RUN/last.pt`` after every epoch, ``RUN/epoch_NNN.pt`` every ``save_every``)
hold only tensors and plain Python values and load with ``torch.load(path, weights_only=True)``:
``{"model", "optimizer", "scheduler", "epoch", "config", "seed", "total_steps", "history"}``.
"""
from __future__ import annotations

import json
import math
import time
from pathlib import Path

import numpy as np
import torch
from tqdm import tqdm

from .config import DetectorConfig
from .data import augment, collate
from .inference import postprocess
from .losses import detection_loss
from .model import PointPillars
from .targets import anchor_classes, assign, make_anchors


class Detector:
    """A :class:`PointPillars` network with its anchors, targets and decoding."""

    def __init__(self, cfg: DetectorConfig):
        self.cfg = cfg
        self.model = PointPillars(cfg)
        self.anchors_np = make_anchors(cfg)
        self.anchor_cls = anchor_classes(cfg)
        self.anchors = torch.from_numpy(self.anchors_np).float()

    def targets(self, samples: list[dict]) -> dict:
        t = [assign(self.cfg, self.anchors_np, self.anchor_cls, s["boxes"], s["classes"]) for s in samples]
        return {k: torch.from_numpy(np.stack([x[k] for x in t])) for k in t[0]}

    def loss(self, batch: dict) -> dict:
        cls, box, dir_ = self.model(batch["features"], batch["mask"], batch["coords"], batch["batch_size"])
        t = self.targets(batch["samples"])
        return detection_loss(self.cfg, cls, box, dir_, t["labels"], t["box_targets"], t["dir_targets"])

    @torch.no_grad()
    def predict(self, samples: list[dict]) -> list[dict]:
        """Boxes ``(K, 7)`` (radar frame), scores and class indices for each sample."""
        self.model.eval()
        batch = collate(samples, self.cfg, train=False)
        with torch.no_grad():
            cls, box, dir_ = self.model(batch["features"], batch["mask"], batch["coords"], batch["batch_size"])
            return postprocess(self.cfg, self.anchors, cls, box, dir_)

    @classmethod
    def load(cls, path) -> "Detector":
        ck = torch.load(path, map_location="cpu", weights_only=True)
        det = cls(DetectorConfig.from_dict(ck["config"]))
        det.model.load_state_dict(ck["model"])
        det.model.eval()
        return det


def _optimiser(model: torch.nn.Module, cfg: DetectorConfig, total_steps: int):
    opt = torch.optim.AdamW(model.parameters(), lr=cfg.lr, betas=(0.95, 0.99), weight_decay=cfg.weight_decay)
    sched = torch.optim.lr_scheduler.OneCycleLR(
        opt, max_lr=cfg.lr, total_steps=max(total_steps, 1), pct_start=cfg.pct_start, div_factor=cfg.div_factor,
        base_momentum=0.85, max_momentum=0.95, cycle_momentum=True)
    return opt, sched


def train(dataset, cfg: DetectorConfig, epochs: int, out_dir, seed: int = 0, resume: bool = False,
          save_every: int = 0, progress: bool = True, max_steps: int | None = None) -> dict:
    """Train on ``dataset`` (a :class:`.data.DetectionDataset`-like sequence of samples).

    Writes ``out_dir/last.pt`` after every epoch (and ``epoch_NNN.pt`` every ``save_every``
    epochs) and ``out_dir/history.json`` (mean losses per epoch). With ``resume`` it continues
    from ``out_dir/last.pt``. ``max_steps`` stops early (benchmarks). Returns the history.
    """
    out_dir = Path(out_dir)
    out_dir.mkdir(parents=True, exist_ok=True)
    torch.manual_seed(seed)
    det = Detector(cfg)
    steps_per_epoch = math.ceil(len(dataset) / cfg.batch_size)
    total_steps = epochs * steps_per_epoch
    opt, sched = _optimiser(det.model, cfg, total_steps)
    start_epoch, history = 0, []
    last = out_dir / "last.pt"
    if resume and last.is_file():
        ck = torch.load(last, map_location="cpu", weights_only=True)
        if ck["total_steps"] != total_steps or ck["seed"] != seed:
            raise ValueError(f"{last}: trained for {ck['total_steps']} steps with seed {ck['seed']}; "
                             f"resume needs the same --epochs, data and --seed")
        det = Detector(DetectorConfig.from_dict(ck["config"]))
        cfg = det.cfg
        opt, sched = _optimiser(det.model, cfg, total_steps)
        det.model.load_state_dict(ck["model"])
        opt.load_state_dict(ck["optimizer"])
        sched.load_state_dict(ck["scheduler"])
        start_epoch, history = ck["epoch"] + 1, list(ck["history"])
    step = start_epoch * steps_per_epoch
    for epoch in range(start_epoch, epochs):
        torch.manual_seed(seed * 100_003 + epoch)
        rng = np.random.default_rng([seed, epoch])
        order = rng.permutation(len(dataset))
        det.model.train()
        sums = {"loss": 0.0, "cls": 0.0, "loc": 0.0, "dir": 0.0}
        n = 0
        t0 = time.perf_counter()
        bar = tqdm(range(steps_per_epoch), desc=f"epoch {epoch + 1}/{epochs}", disable=not progress, leave=False)
        for b in bar:
            idx = order[b * cfg.batch_size:(b + 1) * cfg.batch_size]
            samples = [augment(dataset[int(i)], cfg, rng) for i in idx]
            batch = collate(samples, cfg, train=True, rng=rng)
            losses = det.loss(batch)
            opt.zero_grad(set_to_none=True)
            losses["loss"].backward()
            torch.nn.utils.clip_grad_norm_(det.model.parameters(), cfg.grad_clip)
            opt.step()
            sched.step()
            step += 1
            for k in sums:
                sums[k] += float(losses[k].detach())
            n += 1
            bar.set_postfix(loss=f"{float(losses['loss'].detach()):.3f}", lr=f"{sched.get_last_lr()[0]:.2e}")
            if max_steps is not None and step >= max_steps:
                break
        history.append({"epoch": epoch, **{k: v / max(n, 1) for k, v in sums.items()},
                        "seconds": time.perf_counter() - t0, "steps": n})
        ck = {"model": det.model.state_dict(), "optimizer": opt.state_dict(), "scheduler": sched.state_dict(),
              "epoch": epoch, "config": cfg.to_dict(), "seed": seed, "total_steps": total_steps,
              "history": history}
        torch.save(ck, last)
        if save_every and (epoch + 1) % save_every == 0:
            torch.save(ck, out_dir / f"epoch_{epoch + 1:03d}.pt")
        (out_dir / "history.json").write_text(json.dumps(history, indent=1))
        if progress:
            h = history[-1]
            tqdm.write(f"epoch {epoch + 1}/{epochs}: loss {h['loss']:.4f} (cls {h['cls']:.4f}, "
                       f"loc {h['loc']:.4f}, dir {h['dir']:.4f}), {h['seconds']:.1f} s")
        if max_steps is not None and step >= max_steps:
            break
    return {"history": history, "checkpoint": str(last)}
