"""Training loop: AdamW one-cycle, flip / scale augmentation, seeds, checkpoints and resume.

Reproducibility: the model is initialised from ``torch.manual_seed(seed)``; epoch ``e`` draws its
sample order, augmentation and pillar subsampling from ``numpy.random.default_rng([seed, e])``,
so resuming after epoch ``e`` continues exactly as an uninterrupted run would.

Checkpoints (``RUN/last.pt`` after every epoch, ``RUN/epoch_NNN.pt`` every ``save_every``)
hold only tensors and plain Python values and load with ``torch.load(path, weights_only=True)``:
``{"model", "optimizer", "scheduler", "epoch", "config", "seed", "total_steps", "history", "data"}``
(``data``: the frames trained on, so that a resume on other data is refused). Every file is
written atomically, so an interrupted run leaves the last finished epoch's checkpoint.

The run folder: :func:`train` writes into a new or empty folder, continues the run in it with
``resume=True`` (same data, config, epochs and seed) or starts it over with ``force=True``
(deleting its ``last.pt``, ``history.json`` and ``epoch_NNN.pt``); a folder that holds no
training run is refused.
"""
from __future__ import annotations

import hashlib
import io
import json
import math
import time
from pathlib import Path

import numpy as np
import torch
from tqdm import tqdm

from radsim.config import ConfigError
from radsim.datasets.vod_files import atomic_write
from radsim.errors import OutputError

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
        """The detector of a checkpoint :func:`train` wrote; ValueError naming the file otherwise."""
        ck = load_checkpoint(path)
        det = cls(ck["_config"])
        try:
            det.model.load_state_dict(ck["model"])
        except RuntimeError as e:
            raise ValueError(f"{path}: its weights do not fit the {det.cfg.name} model it names "
                             f"({_first_line(e)})") from e
        det.model.eval()
        return det


def _first_line(e: BaseException, limit: int = 100) -> str:
    text = (str(e).strip().splitlines() or [type(e).__name__])[0]
    return text if len(text) <= limit else text[: limit - 3] + "..."


def load_checkpoint(path) -> dict:
    """A checkpoint of :func:`train` (``torch.load(weights_only=True)``, never unpickling code),
    its config parsed into ``ck["_config"]``; ValueError ``PATH is not a radsim detector checkpoint
    (why)`` for anything else (a JSON file, a truncated file, another program's weights)."""
    path = Path(path)
    if not path.is_file():
        raise FileNotFoundError(2, "no such file" if not path.exists() else "is a folder, expected a file", str(path))
    try:
        ck = torch.load(path, map_location="cpu", weights_only=True)
    except Exception as e:  # noqa: BLE001 - torch raises UnpicklingError, RuntimeError, EOFError, ... on non-checkpoints
        why = {"UnpicklingError": "not a file of plain tensors and values", "EOFError": "the file ends early"}
        raise ValueError(f"{path} is not a radsim detector checkpoint (torch.load: "
                         f"{why.get(type(e).__name__) or type(e).__name__ + ': ' + _first_line(e)})") from e
    missing = [k for k in ("model", "config", "epoch") if not isinstance(ck, dict) or k not in ck]
    if missing:
        raise ValueError(f"{path} is not a radsim detector checkpoint (no {', '.join(repr(k) for k in missing)} "
                         "entry; radsim train-detector writes RUN/last.pt)")
    try:
        ck["_config"] = DetectorConfig.from_dict(ck["config"])
    except (ConfigError, TypeError) as e:
        raise ValueError(f"{path}: the checkpoint's config is not a detector config ({e})") from e
    return ck


RUN_FILES = ("last.pt", "history.json")  # a folder holding either is a training run


def _run_files(out_dir: Path) -> list[Path]:
    return [out_dir / n for n in RUN_FILES if (out_dir / n).exists()] + sorted(out_dir.glob("epoch_[0-9][0-9][0-9]*.pt"))


def check_run_folder(out_dir, resume: bool = False, force: bool = False) -> str:
    """What :func:`train` may do with ``out_dir``: ``"new"``, ``"resume"`` or ``"restart"``.

    OutputError for a file, a non-empty folder without a training run (whatever the flags), and
    a training run without ``resume`` or ``force``.
    """
    out_dir = Path(out_dir)
    if out_dir.exists() and not out_dir.is_dir():
        raise OutputError(f"{out_dir} is a file, expected a run folder")
    entries = sorted(out_dir.iterdir()) if out_dir.is_dir() else []
    if not entries:
        return "new"
    if not any((out_dir / n).exists() for n in RUN_FILES):
        raise OutputError(f"{out_dir} is not empty and holds no training run (it has {entries[0].name}); it is "
                          "never written into: choose a new or empty folder")
    if resume:
        return "resume" if (out_dir / "last.pt").is_file() else "new"
    if force:
        return "restart"
    last = out_dir / "last.pt"
    where = ""
    if last.is_file():
        try:
            ck = load_checkpoint(last)
            where = f" (epoch {ck['epoch'] + 1} done)"
        except ValueError:
            where = " (its last.pt does not load)"
    raise OutputError(f"{out_dir} holds a training run{where}: --resume continues it, --force starts over "
                      "(deleting its checkpoints)")


def check_resume(out_dir, dataset, cfg: DetectorConfig, epochs: int, seed: int) -> dict:
    """The checkpoint ``out_dir/last.pt``, or ValueError unless it is the same job: the same
    data (frames and their ids), config, epochs (its one-cycle schedule) and seed."""
    last = Path(out_dir) / "last.pt"
    ck = load_checkpoint(last)
    total_steps = epochs * math.ceil(len(dataset) / cfg.batch_size)
    if ck["total_steps"] != total_steps or ck["seed"] != seed:
        raise ValueError(f"{last}: trained for {ck['total_steps']} steps with seed {ck['seed']}; "
                         f"resume needs the same --epochs, data and --seed")
    if ck["config"] != cfg.to_dict():
        changed = sorted(k for k, v in cfg.to_dict().items() if ck["config"].get(k) != v)
        raise ValueError(f"{last}: trained with another config ({', '.join(changed)} differ); resume needs the "
                         "same --config, --batch-size and --lr")
    old, data = ck.get("data"), dataset_identity(dataset)
    if old is not None and (old["frames"], old["frame_ids_sha1"]) != (data["frames"], data["frame_ids_sha1"]):
        raise ValueError(f"{last}: trained on other frames ({old['frames']} of {old['split']}, now "
                         f"{data['frames']} of {data['split']}); resume needs the same --data, --radar and --split")
    return ck


def dataset_identity(dataset) -> dict:
    """What a checkpoint records of the data it was trained on (frames, their ids, the radar folder)."""
    ids = list(getattr(dataset, "frame_ids", []))
    return {"frames": len(dataset), "frame_ids_sha1": hashlib.sha1(" ".join(ids).encode()).hexdigest()[:16],
            "velodyne": str(getattr(dataset, "velodyne", "")), "split": getattr(dataset, "split_source", None)}


def _save(obj, path: Path) -> None:
    buf = io.BytesIO()
    torch.save(obj, buf)
    atomic_write(path, buf.getvalue())


def _optimiser(model: torch.nn.Module, cfg: DetectorConfig, total_steps: int):
    opt = torch.optim.AdamW(model.parameters(), lr=cfg.lr, betas=(0.95, 0.99), weight_decay=cfg.weight_decay)
    sched = torch.optim.lr_scheduler.OneCycleLR(
        opt, max_lr=cfg.lr, total_steps=max(total_steps, 1), pct_start=cfg.pct_start, div_factor=cfg.div_factor,
        base_momentum=0.85, max_momentum=0.95, cycle_momentum=True)
    return opt, sched


def train(dataset, cfg: DetectorConfig, epochs: int, out_dir, seed: int = 0, resume: bool = False,
          save_every: int = 0, progress: bool = True, max_steps: int | None = None, force: bool = False) -> dict:
    """Train on ``dataset`` (a :class:`.data.DetectionDataset`-like sequence of samples).

    Writes ``out_dir/last.pt`` after every epoch (and ``epoch_NNN.pt`` every ``save_every``
    epochs) and ``out_dir/history.json`` (mean losses per epoch). ``resume``: continue the run in
    ``out_dir`` (the same data, config, epochs and seed; a new folder simply starts);
    ``force``: start over in a folder that holds a run (module docstring). ``progress``: a bar
    on stderr when it is a terminal. ``max_steps`` stops early (benchmarks). Returns
    ``{"history", "checkpoint", "start_epoch"}``.
    """
    if isinstance(epochs, bool) or int(epochs) != epochs or epochs < 1:
        raise ValueError(f"epochs must be an integer >= 1, got {epochs!r}")
    if len(dataset) == 0:
        raise ValueError("no frames to train on")
    out_dir = Path(out_dir)
    mode = check_run_folder(out_dir, resume, force)
    torch.manual_seed(seed)
    det = Detector(cfg)
    steps_per_epoch = math.ceil(len(dataset) / cfg.batch_size)
    total_steps = epochs * steps_per_epoch
    opt, sched = _optimiser(det.model, cfg, total_steps)
    start_epoch, history = 0, []
    last = out_dir / "last.pt"
    data = dataset_identity(dataset)
    if mode == "resume":
        ck = check_resume(out_dir, dataset, cfg, epochs, seed)
        det = Detector(ck["_config"])
        cfg = det.cfg
        opt, sched = _optimiser(det.model, cfg, total_steps)
        det.model.load_state_dict(ck["model"])
        opt.load_state_dict(ck["optimizer"])
        sched.load_state_dict(ck["scheduler"])
        start_epoch, history = ck["epoch"] + 1, list(ck["history"])
    elif mode == "restart":
        for p in _run_files(out_dir):
            p.unlink()
    out_dir.mkdir(parents=True, exist_ok=True)
    step = start_epoch * steps_per_epoch
    for epoch in range(start_epoch, epochs):
        torch.manual_seed(seed * 100_003 + epoch)
        rng = np.random.default_rng([seed, epoch])
        order = rng.permutation(len(dataset))
        det.model.train()
        sums = {"loss": 0.0, "cls": 0.0, "loc": 0.0, "dir": 0.0}
        n = 0
        t0 = time.perf_counter()
        bar = tqdm(range(steps_per_epoch), desc=f"epoch {epoch + 1}/{epochs}", disable=None if progress else True,
                   leave=False)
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
              "history": history, "data": data}
        _save(ck, last)
        if save_every and (epoch + 1) % save_every == 0:
            _save(ck, out_dir / f"epoch_{epoch + 1:03d}.pt")
        atomic_write(out_dir / "history.json", json.dumps(history, indent=1))
        if progress and not bar.disable:
            h = history[-1]
            tqdm.write(f"epoch {epoch + 1}/{epochs}: loss {h['loss']:.4f} (cls {h['cls']:.4f}, "
                       f"loc {h['loc']:.4f}, dir {h['dir']:.4f}), {h['seconds']:.1f} s")
        if max_steps is not None and step >= max_steps:
            break
    return {"history": history, "checkpoint": str(last), "start_epoch": start_epoch}
