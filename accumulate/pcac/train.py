"""Training loop: AdamW with an exponential decay, true instances, checkpoints, history and resume.

Reproducibility: the model is initialised from ``torch.manual_seed(seed)``; epoch ``e`` draws its
window order and which windows are compensated by the odometry chain from
``numpy.random.default_rng([seed, e])``, so a run resumed after epoch ``e`` continues exactly as
an uninterrupted one would (up to torch's CPU kernels).

A run folder holds ``last.pt`` (after every epoch), ``best.pt`` (lowest validation loss, or
training loss without validation windows) and ``history.json``. Checkpoints hold only tensors
and JSON-able values and load with ``torch.load(path, weights_only=True)``:
``{"format", "model", "config", "optimizer", "scheduler", "epoch", "epochs", "seed", "data",
"history"}``. :func:`export` keeps ``{"format", "model", "config", "meta"}`` (the shipped file).
"""
from __future__ import annotations

import json
import math
import os
import time
from pathlib import Path

import numpy as np
import torch
from tqdm import tqdm

from .config import PcacConfig
from .data import collate
from .losses import pcac_loss
from .model import PcacModel, count_parameters
from .targets import collate_targets

FORMAT = "radsim-pcac-1"


def _save(obj, path: Path) -> None:
    """Atomic ``torch.save`` (a temporary file, then a rename)."""
    tmp = path.with_name(path.name + ".tmp")
    torch.save(obj, tmp)
    os.replace(tmp, path)


def _write_json(obj, path: Path) -> None:
    tmp = path.with_name(path.name + ".tmp")
    tmp.write_text(json.dumps(obj, indent=1))
    os.replace(tmp, path)


def batches(dataset, order, batch_size: int, use_given: np.ndarray):
    """Collated (inputs, targets) batches in ``order``."""
    for b in range(math.ceil(len(order) / batch_size)):
        idx = order[b * batch_size:(b + 1) * batch_size]
        items = [dataset[int(i)] for i in idx]
        batch = collate([x[0] for x in items], [bool(use_given[i]) for i in idx])
        yield batch, collate_targets([x[1] for x in items], batch["index"])


def run_batch(model: PcacModel, batch: dict, targets: dict) -> dict:
    """Forward with the true instances of the dynamic points, and the losses."""
    out = model(batch, instances=targets["instance"])
    return pcac_loss(model.cfg, batch, targets, out)


@torch.no_grad()
def evaluate(model: PcacModel, dataset, batch_size: int) -> dict:
    """Mean loss terms over ``dataset`` (no compensation by the odometry chain)."""
    model.eval()
    sums, n = {}, 0
    for batch, targets in batches(dataset, np.arange(len(dataset)), batch_size, np.zeros(len(dataset), bool)):
        res = run_batch(model, batch, targets)
        k = len(batch["points"])
        for key, v in {"loss": float(res["loss"]), **res["terms"]}.items():
            sums[key] = sums.get(key, 0.0) + v * k
        n += k
    model.train()
    return {k: v / max(n, 1) for k, v in sums.items()}


def _optimiser(model: PcacModel, cfg: PcacConfig):
    opt = torch.optim.AdamW(model.parameters(), lr=cfg.lr, weight_decay=cfg.weight_decay)
    return opt, torch.optim.lr_scheduler.ExponentialLR(opt, gamma=cfg.lr_decay)


def train(dataset, cfg: PcacConfig, epochs: int, out_dir, seed: int = 0, resume: bool = False, val=None,
          progress: bool = True, data_info: dict | None = None, max_steps: int | None = None,
          verbose: bool = True) -> dict:
    """Train on ``dataset`` (a :class:`accumulate.pcac.dataset.PcacWindows`); see the module docstring.

    Refuses an ``out_dir`` that already holds another run's checkpoint unless ``resume``; a
    resumed run must have the same configuration, seed and data (``epochs`` may cut it short or
    extend it). ``val``: optional validation windows (choose ``best.pt`` by their loss).
    ``progress``: a bar per epoch; ``verbose``: one line per epoch. Returns the history and the paths.
    """
    out_dir = Path(out_dir)
    last, best = out_dir / "last.pt", out_dir / "best.pt"
    data_info = dict(data_info or {"windows": len(dataset)})
    if last.exists() and not resume:
        raise FileExistsError(f"{last}: another run is in this folder; pass --resume to continue it, "
                              f"or choose a new --out")
    out_dir.mkdir(parents=True, exist_ok=True)
    torch.manual_seed(seed)
    model = PcacModel(cfg)
    opt, sched = _optimiser(model, cfg)
    start, history, best_loss = 0, [], float("inf")
    if resume and last.exists():
        ck = torch.load(last, map_location="cpu", weights_only=True)
        # --epochs may differ: the learning rate decays per epoch whatever the total, so a run cut
        # short after e epochs is the run of e epochs, and one resumed with more extends it
        mismatch = [k for k, mine in (("config", cfg.to_dict()), ("seed", seed), ("data", data_info))
                    if ck.get(k) != mine]
        if mismatch:
            raise ValueError(f"{last}: this run was started with a different {', '.join(mismatch)}; "
                             f"resume needs the same --data, --scans, --seed and variant")
        model.load_state_dict(ck["model"])
        opt.load_state_dict(ck["optimizer"])
        sched.load_state_dict(ck["scheduler"])
        start, history = ck["epoch"] + 1, list(ck["history"])
        best_loss = min((h.get("val_loss", h["loss"]) for h in history), default=float("inf"))
    steps_per_epoch = math.ceil(len(dataset) / cfg.batch_size)
    step = start * steps_per_epoch
    model.train()
    for epoch in range(start, epochs):
        torch.manual_seed(seed * 100_003 + epoch)
        rng = np.random.default_rng([seed, epoch])
        order = rng.permutation(len(dataset))
        use_given = rng.random(len(dataset)) < cfg.given_ego_share
        sums, n, t0 = {}, 0, time.perf_counter()
        bar = tqdm(batches(dataset, order, cfg.batch_size, use_given), total=steps_per_epoch,
                   desc=f"epoch {epoch + 1}/{epochs}", disable=not progress, leave=False)
        for batch, targets in bar:
            res = run_batch(model, batch, targets)
            opt.zero_grad(set_to_none=True)
            res["loss"].backward()
            torch.nn.utils.clip_grad_norm_(model.parameters(), cfg.grad_clip)
            opt.step()
            step += 1
            for key, v in {"loss": float(res["loss"].detach()), **res["terms"]}.items():
                sums[key] = sums.get(key, 0.0) + v
            n += 1
            bar.set_postfix(loss=f"{float(res['loss'].detach()):.3f}", ego=f"{res['terms']['ego']:.3f}",
                            motion=f"{res['terms']['motion']:.3f}")
            if max_steps is not None and step >= max_steps:
                break
        lr = sched.get_last_lr()[0]
        sched.step()
        entry = {"epoch": epoch, **{k: v / max(n, 1) for k, v in sums.items()}, "lr": lr,
                 "seconds": time.perf_counter() - t0, "steps": n}
        if val is not None and len(val):
            entry.update({f"val_{k}": v for k, v in evaluate(model, val, cfg.batch_size).items()})
        history.append(entry)
        ck = {"format": FORMAT, "model": model.state_dict(), "config": cfg.to_dict(), "optimizer": opt.state_dict(),
              "scheduler": sched.state_dict(), "epoch": epoch, "epochs": epochs, "seed": seed, "data": data_info,
              "history": history}
        score = entry.get("val_loss", entry["loss"])
        if score < best_loss:
            best_loss = score
            _save(ck, best)
        _save(ck, last)
        _write_json(history, out_dir / "history.json")
        if verbose:
            msg = ", ".join(f"{k} {entry[k]:.4f}" for k in ("loss", "ego", "motion", "seg") if k in entry)
            if "val_loss" in entry:
                msg += f"; val loss {entry['val_loss']:.4f} (ego {entry['val_ego']:.4f}, motion {entry['val_motion']:.4f})"
            tqdm.write(f"epoch {epoch + 1}/{epochs}: {msg}, {entry['seconds']:.0f} s")
        if max_steps is not None and step >= max_steps:
            break
    return {"history": history, "last": str(last), "best": str(best), "parameters": count_parameters(model)}


def export(checkpoint, path, meta: dict | None = None, config_overrides: dict | None = None) -> Path:
    """A small inference checkpoint (model weights, config, ``meta``) from a run's checkpoint;
    ``config_overrides``: test-time settings to store with it (e.g. the clustering chosen on val)."""
    ck = torch.load(checkpoint, map_location="cpu", weights_only=True)
    config = PcacConfig.from_dict({**ck["config"], **(config_overrides or {})}).to_dict()  # validated
    small = {"format": FORMAT, "model": {k: v.clone() for k, v in ck["model"].items()}, "config": config,
             "meta": {"epoch": ck.get("epoch"), "epochs": ck.get("epochs"), "seed": ck.get("seed"),
                      "data": ck.get("data"), **(meta or {})}}
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    _save(small, path)
    return path


__all__ = ["train", "evaluate", "export", "FORMAT"]
