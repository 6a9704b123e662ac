"""``em-pcac`` (an ego-motion estimator) and ``dyn-pcac`` (a dynamic corrector) on a trained model.

Both keep the last observations of the current sequence (em-pcac two, dyn-pcac ``window``,
default the scans the checkpoint was trained with) and run the model on them, newest first, once
per new scan, each scan encoded once; both read observations only. ``checkpoint=`` names a checkpoint (``RUN/best.pt`` of
``radsim train-accumulator``, or an exported one); the default is the one shipped in
``accumulate/pcac/checkpoints/``. A bad or missing checkpoint raises one line naming the file.

``dyn-pcac`` options: ``compensate="given"`` (default) compensates the window with the accumulator's
ego-motion and corrects the dynamic points relative to it, so the static points and the dynamic
ones share one ego-motion; ``compensate="model"`` replaces, for the points it corrects, the given
ego-motion by the model's own (PCAc's pipeline as the seed paper ran it, where part of Dyn-PCAc's
gain is its ego-motion). Points of scans older than the window are left as the accumulator put them.
"""
from __future__ import annotations

import numpy as np

from ..dynamic import Corrector
from ..ego.base import EgoEstimate, EgoEstimator, as_observation, finite_or_none
from .data import scan_velocity, window_inputs
from .inference import NO_DOPPLER_CHECKPOINT, PcacRunner


class _Window:
    """The last ``size`` observations of one sequence, newest last, with what is computed once per
    scan: its RANSAC velocity and its encoding (part 1 of the model), and the given ego chain."""

    def __init__(self, size: int, runner: PcacRunner):
        self.size, self.runner = size, runner
        self.reset()

    def reset(self) -> None:
        self.obs, self.vel, self.enc, self.T = [], [], [], []

    def push(self, obs, T_cur_prev=None) -> None:
        if self.obs and obs.sequence != self.obs[-1].sequence:
            self.reset()
        if T_cur_prev is not None:
            self.T = [T_cur_prev @ T for T in self.T]
        v = scan_velocity(obs)
        self.obs.append(obs)
        self.vel.append(v)
        self.enc.append(self.runner.encode(window_inputs([obs], velocities=[v]))[0])
        self.T.append(np.eye(4))
        for lst in (self.obs, self.vel, self.enc, self.T):
            del lst[:-self.size]

    def inputs(self, given: bool):
        return window_inputs(self.obs[::-1], np.stack(self.T[::-1]) if given else None, self.vel[::-1])

    def encoded(self) -> list[dict]:
        return self.enc[::-1]


class PcacEgo(EgoEstimator):
    """``em-pcac``: ``T_cur_prev`` from the model's ego head (Doppler twist x fitted interval, or
    planar Kabsch without Doppler). The head registers every past scan to the newest on its own,
    so the previous scan's motion needs those two scans only: the window is 2 (the same
    ``T_ref_scan[1]`` a 5-scan window gives, at a quarter of the matching). Options:
    ``checkpoint``, ``doppler=False`` for the shipped geometry-only checkpoint, ``threads`` (torch
    threads during inference, default 1)."""

    name = "em-pcac"

    def __init__(self, checkpoint=None, doppler: bool = True, threads: int | None = 1):
        if checkpoint is None and not doppler:
            checkpoint = NO_DOPPLER_CHECKPOINT
        self.runner = PcacRunner(checkpoint, threads)
        self.window = _Window(2, self.runner)
        super().__init__()

    def reset(self) -> None:
        super().reset()
        if hasattr(self, "window"):
            self.window.reset()

    def update(self, obs) -> EgoEstimate:
        obs = as_observation(obs)
        self.window.push(obs)
        if len(self.window.obs) == 1:
            return EgoEstimate(None, "first frame")
        res = self.runner.ego(self.window.inputs(given=False), self.window.encoded())
        v = None if res["velocity"] is None else res["velocity"][0]
        info = {"tau": float(res["tau"][1]), "scans": len(self.window.obs)}
        return finite_or_none(EgoEstimate(res["T_ref_scan"][1], None, v, info))


class PcacCorrector(Corrector):
    """``dyn-pcac``: segmentation, test-time instances and a constant twist per instance (see the
    module docstring). Options: ``checkpoint``, ``compensate`` ("given" or "model"), ``window``,
    ``doppler=False`` for the shipped geometry-only checkpoint, ``threads`` (default 1)."""

    name = "dyn-pcac"

    def __init__(self, checkpoint=None, compensate: str = "given", window: int | None = None, doppler: bool = True,
                 threads: int | None = 1):
        if compensate not in ("given", "model"):
            raise ValueError(f"dyn-pcac: compensate must be 'given' or 'model', got {compensate!r}")
        if checkpoint is None and not doppler:
            checkpoint = NO_DOPPLER_CHECKPOINT
        self.runner = PcacRunner(checkpoint, threads)
        self.compensate = compensate
        self.window = _Window(int(window or self.runner.cfg.scans), self.runner)

    def reset(self) -> None:
        self.window.reset()

    def prepare(self, obs, T_cur_prev, dt):
        if T_cur_prev is None:
            self.window.reset()
        self.window.push(obs, T_cur_prev)
        frames = [(o.sequence, o.index) for o in self.window.obs[::-1]]
        if len(frames) == 1:
            return {"frames": frames, "result": None, "starts": None}
        inputs = self.window.inputs(given=True)
        res = self.runner.run(inputs, compensate=self.compensate, encoded=self.window.encoded())
        starts = np.r_[0, np.cumsum(np.bincount(inputs.scan, minlength=inputs.scans))]
        return {"frames": frames, "result": res, "starts": starts}

    def correct(self, xyz, scan, ref):
        st = ref.state
        key = (scan.obs.sequence, scan.obs.index)
        if st["result"] is None or key not in st["frames"]:
            return xyz
        s = st["frames"].index(key)
        a, b = st["starts"][s], st["starts"][s + 1]
        res = st["result"]
        moved = res.instance[a:b] >= 0
        if not moved.any():
            return xyz
        out = xyz.copy()
        if self.compensate == "given":  # the model's correction on top of the accumulator's own float64 points
            out[moved] += res.x_corr[a:b][moved] - res.x_ref[a:b][moved]
        else:
            out[moved] = res.x_corr[a:b][moved]
        return out


__all__ = ["PcacEgo", "PcacCorrector"]
