"""Running a trained model: checkpoint loading and the test-time pipeline of one window.

::

    runner = PcacRunner()                          # the shipped checkpoint, or PcacRunner("RUN/best.pt")
    res = runner.run(window_inputs(observations))  # observations newest first
    res.T_ref_scan, res.tau, res.velocity          # ego head (per scan)
    res.cls, res.instance, res.x_corr              # per point: class, test-time instance, corrected position

A missing or unreadable checkpoint raises :class:`CheckpointError` (a ``ValueError``), one line
naming the file, which the command-line tools print as it is.
"""
from __future__ import annotations

from contextlib import contextmanager
from dataclasses import dataclass
from pathlib import Path

import numpy as np
import torch

from radsim.config import ConfigError

from .clustering import cluster
from .config import PcacConfig
from .data import WindowInputs, collate, scatter_padded
from .model import PcacModel
from .targets import DYNAMIC_CLASS
from .train import FORMAT

CHECKPOINTS = Path(__file__).resolve().parent / "checkpoints"
DEFAULT_CHECKPOINT = CHECKPOINTS / "pcac.pt"
NO_DOPPLER_CHECKPOINT = CHECKPOINTS / "pcac_no_doppler.pt"


class CheckpointError(ValueError):
    """A PCAc checkpoint that is missing, unreadable or does not fit the model (one line)."""


def load_checkpoint(path=None) -> tuple[PcacModel, dict]:
    """The model (eval mode) and the checkpoint's ``meta`` from ``path`` (default: the shipped one)."""
    path = Path(DEFAULT_CHECKPOINT if path is None else path)
    if not path.is_file():
        raise CheckpointError(f"{path}: no such PCAc checkpoint file")
    try:
        ck = torch.load(path, map_location="cpu", weights_only=True)
    except Exception as e:  # torch raises many types for a corrupt or foreign file
        first = str(e).strip().splitlines()[0] if str(e).strip() else type(e).__name__
        raise CheckpointError(f"{path}: not a loadable PCAc checkpoint ({first[:120]})") from None
    if not isinstance(ck, dict) or ck.get("format") != FORMAT or not {"model", "config"} <= set(ck):
        raise CheckpointError(f"{path}: not a radsim PCAc checkpoint (expected format {FORMAT!r} with model "
                              f"and config)")
    try:
        cfg = PcacConfig.from_dict(ck["config"])
    except ConfigError as e:
        raise CheckpointError(f"{path}: bad configuration ({e})") from None
    model = PcacModel(cfg)
    try:
        model.load_state_dict(ck["model"])
    except (RuntimeError, TypeError) as e:
        first = str(e).strip().splitlines()[0]
        raise CheckpointError(f"{path}: weights do not fit the configuration ({first[:120]})") from None
    model.eval()
    return model, dict(ck.get("meta") or {})


@dataclass
class WindowResult:
    """Test-time outputs of one window, arrays in :class:`WindowInputs`' point order (newest scan first)."""

    T_ref_scan: np.ndarray  # (S, 4, 4) the model's ego-motion, scan -> reference radar frame
    tau: np.ndarray  # (S,) s, the interval before the reference it fitted (nominal without Doppler)
    velocity: np.ndarray | None  # (S, 3) m/s radar velocity (Doppler variant only)
    probs: np.ndarray  # (M, 3) static / dynamic / clutter probabilities
    instance: np.ndarray  # (M,) test-time instance, -1 for points left as they are
    x_ref: np.ndarray  # (M, 3) ego-compensated positions (reference radar frame)
    x_corr: np.ndarray  # (M, 3) corrected positions (= x_ref outside instances)
    instance_velocity: np.ndarray  # (K, 2) m/s per instance (reference radar axes)
    instance_omega: np.ndarray  # (K,) rad/s

    @property
    def cls(self) -> np.ndarray:
        return self.probs.argmax(1)


@contextmanager
def torch_threads(n: int | None):
    """Run with ``n`` torch threads (None: as set), restoring the previous count afterwards."""
    before = torch.get_num_threads()
    if n is not None and n != before:
        torch.set_num_threads(n)
    try:
        yield
    finally:
        if torch.get_num_threads() != before:
            torch.set_num_threads(before)


class PcacRunner:
    """A loaded model and its test-time pipeline (see the module docstring).

    ``threads``: torch threads during inference (default 1). A window is a few thousand points:
    more threads do not help, and on a loaded 2-core machine two threads made a frame 10-20x slower
    (1-3 s instead of 20-140 ms, measured), as OpenMP workers wait for each other."""

    def __init__(self, checkpoint=None, threads: int | None = 1):
        self.checkpoint = Path(DEFAULT_CHECKPOINT if checkpoint is None else checkpoint)
        self.model, self.meta = load_checkpoint(self.checkpoint)
        self.cfg: PcacConfig = self.model.cfg
        self.threads = threads

    def encode(self, inputs: WindowInputs) -> list[dict]:
        """Part 1 per scan of ``inputs``: a list (newest first) of ``{name: (n_s, ...) tensor}``.
        Streaming callers keep these, so a scan is encoded once, not once per window it is in."""
        with torch_threads(self.threads), torch.no_grad():
            return self._encode(inputs)

    def _encode(self, inputs: WindowInputs) -> list[dict]:
        batch = collate([inputs])
        enc = self.model.encode(batch)
        n = batch["mask"][0].sum(-1).tolist()
        return [{k: v[0, s, :n[s]] for k, v in enc.items()} for s in range(len(n))]

    @staticmethod
    def _pad(encoded: list[dict], batch: dict) -> dict:
        S, N = batch["mask"].shape[1:]
        out = {}
        for k, v in encoded[0].items():
            full = torch.zeros((1, S, N) + tuple(v.shape[1:]))
            for s, e in enumerate(encoded):
                full[0, s, :len(e[k])] = e[k]
            out[k] = full
        return out

    def ego(self, inputs: WindowInputs, encoded: list[dict] | None = None) -> dict:
        """The ego head only (encoder + Doppler + matching): ``T_ref_scan``, ``tau``, ``velocity``.
        ``encoded``: :meth:`encode`'s output for these scans, when known."""
        with torch_threads(self.threads), torch.no_grad():
            return self._ego(inputs, encoded)

    def _ego(self, inputs: WindowInputs, encoded: list[dict] | None) -> dict:
        batch = collate([inputs])
        out = self.model.ego_only(batch, None if encoded is None else self._pad(encoded, batch))
        return {"T_ref_scan": out["T_ref_scan"][0].double().numpy(), "tau": out["tau"][0].double().numpy(),
                "velocity": out["velocity"][0].double().numpy() if "velocity" in out else None}

    def run(self, inputs: WindowInputs, compensate: str = "model", encoded: list[dict] | None = None) -> WindowResult:
        """The whole pipeline; ``compensate="given"`` uses ``inputs.T_given`` for the ego-compensation.
        ``encoded``: :meth:`encode`'s output for these scans, when known."""
        with torch_threads(self.threads), torch.no_grad():
            return self._run(inputs, compensate, encoded)

    def _run(self, inputs: WindowInputs, compensate: str, encoded: list[dict] | None) -> WindowResult:
        if compensate not in ("model", "given"):
            raise ValueError(f"compensate must be 'model' or 'given', got {compensate!r}")
        if compensate == "given" and inputs.T_given is None:
            raise ValueError("compensate='given' needs inputs with T_given")
        cfg = self.cfg
        batch = collate([inputs], [compensate == "given"])
        out = self.model(batch, enc=None if encoded is None else self._pad(encoded, batch))
        mask = batch["mask"]
        probs = torch.softmax(out["seg_logits"], -1)
        cand = mask & (probs[..., DYNAMIC_CLASS] > cfg.dynamic_threshold)
        inst = torch.full(mask.shape, -1, dtype=torch.long)
        if cand.any():
            # each point carried to the reference time by its own velocity, then to its instance's centre
            shifted = out["x_ref"][..., :2] + out["point_velocity"] * out["tau"][:, :, None, None] + out["offset"]
            xy = shifted[cand].double().numpy()
            inst[cand] = torch.from_numpy(cluster(xy, cfg.cluster_radius, cfg.cluster_min_points))
        mot = self.model.motion(out, inst, mask, weight=probs[..., DYNAMIC_CLASS])
        n = [len(inputs)]
        idx = batch["index"]
        inst_np = scatter_padded(inst[..., None].float(), idx, n)[0][:, 0].astype(np.int64)
        return WindowResult(
            T_ref_scan=out["ego"]["T_ref_scan"][0].double().numpy(), tau=out["ego"]["tau"][0].double().numpy(),
            velocity=out["ego"]["velocity"][0].double().numpy() if "velocity" in out["ego"] else None,
            probs=scatter_padded(probs, idx, n)[0], instance=inst_np, x_ref=scatter_padded(out["x_ref"], idx, n)[0],
            x_corr=scatter_padded(mot["x_corr"], idx, n)[0],
            instance_velocity=mot["velocity"].double().numpy(), instance_omega=mot["omega"].double().numpy())


__all__ = ["PcacRunner", "WindowResult", "load_checkpoint", "CheckpointError", "DEFAULT_CHECKPOINT",
           "NO_DOPPLER_CHECKPOINT"]
