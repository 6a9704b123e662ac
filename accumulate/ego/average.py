"""EM-mG: moving average of another estimator's motions (the paper averages EM-G-Lidar over 6 frames).

Translation: arithmetic mean of the window's translations. Rotation: Markley's quaternion mean
(``scipy`` ``Rotation.mean``: the eigenvector of the largest eigenvalue of ``sum q q^T``,
insensitive to quaternion signs). Frames whose base estimate is None are left out of every
window; a frame whose own base estimate is None stays None (its reason kept), because averaging
cannot tell which scan interval (75 or 150 ms) that frame spans.

Timing: the average is taken over the base's motions between delivery ticks (a named base is
built with ``retime=False``); where capture stamps are exposed the averaged motion is then
rescaled to this frame's radar interval (``retime=True``). Averaging already-retimed motions
would mix 75 and 150 ms intervals.

``centred=True`` (default, as the paper's offline smoothing) uses frames
``k - (window-1)//2 ... k + window//2`` and needs :meth:`estimate_sequence`; ``centred=False`` is
causal (``k - window + 1 ... k``) and also streams with :meth:`update`.
"""
from __future__ import annotations

from collections import deque

import numpy as np
from scipy.spatial.transform import Rotation

from radsim.geometry import make_T, scale_motion

from ..timing import retime_factor
from .base import EgoEstimate, EgoEstimator, as_observation


def average_motions(Ts: list[np.ndarray]) -> np.ndarray:
    """Mean translation and Markley mean rotation of (4, 4) motions."""
    Ts = np.asarray(Ts, dtype=np.float64)
    R = Rotation.from_matrix(Ts[:, :3, :3]).mean().as_matrix()
    return make_T(R, Ts[:, :3, 3].mean(axis=0))


class MovingAverageEgo(EgoEstimator):
    """``em-mg-lidar``. Options: ``base`` (estimator name or instance, default "em-g-lidar"),
    ``window`` (6), ``centred`` (True), ``retime`` (True), ``base_options`` (dict for a named base)."""

    def __init__(self, base="em-g-lidar", window: int = 6, centred: bool = True, retime: bool = True,
                 base_options: dict | None = None) -> None:
        from ..registry import make_estimator

        if window < 1:
            raise ValueError("window must be >= 1")
        if isinstance(base, str):
            base = make_estimator(base, **{"retime": False, **(base_options or {})})
        self.base = base
        self.retime = retime
        self.name = "em-mg-" + (getattr(self.base, "name", None) or "base").removeprefix("em-g-").removeprefix("em-")
        self.window = window
        self.centred = centred
        self.causal = not centred and getattr(base, "causal", True)
        self.needs_lidar = getattr(base, "needs_lidar", False)
        self.reads_truth = getattr(base, "reads_truth", False)
        super().__init__()

    def reset(self) -> None:
        self._prev = None
        self.base.reset()
        self._recent = deque(maxlen=self.window)

    def window_bounds(self, k: int, n: int) -> tuple[int, int]:
        if self.centred:
            return max(0, k - (self.window - 1) // 2), min(n, k + self.window // 2 + 1)
        return max(0, k - self.window + 1), k + 1

    def _smooth(self, own: EgoEstimate, window: list[EgoEstimate], factor: float | None) -> EgoEstimate:
        if not own.ok:
            return own
        good = [e.T_cur_prev for e in window if e.ok]
        T = average_motions(good)
        if factor is not None and self.retime:
            T = scale_motion(T, factor)
        return EgoEstimate(T, None, own.velocity,
                           {"n_averaged": len(good), "base": own.T_cur_prev, "retime_factor": factor})

    @staticmethod
    def _factor(prev, cur):
        if prev is None or not hasattr(cur, "radar_timestamp"):
            return None
        return retime_factor(prev, cur)

    def update(self, obs) -> EgoEstimate:
        self.check_causal()  # centred: it needs future frames (use estimate_sequence, or centred=False)
        item, obs = obs, as_observation(obs)
        est = self.base.update(item if self.reads_truth else obs)
        if est.reason == "first frame":
            self._recent.clear()
        self._recent.append(est)
        prev, self._prev = self._prev, obs
        return self._smooth(est, list(self._recent), self._factor(prev, obs))

    def estimate_sequence(self, observations) -> list[EgoEstimate]:
        self.reset()
        items = list(observations)
        observations = [as_observation(o) for o in items]
        base = self.base.estimate_sequence(items if self.reads_truth else observations)
        return self.smooth_sequence(base, observations)

    def smooth_sequence(self, base: list[EgoEstimate], observations=None) -> list[EgoEstimate]:
        """Smooth precomputed base estimates (windows never cross a sequence boundary)."""
        obs = [None] * len(base) if observations is None else list(observations)
        seq = np.array([getattr(o, "sequence", 0) for o in obs])
        out = []
        for k, own in enumerate(base):
            lo, hi = self.window_bounds(k, len(base))
            window = [base[i] for i in range(lo, hi) if seq[i] == seq[k]]
            factor = self._factor(obs[k - 1], obs[k]) if k > 0 and obs[k] is not None else None
            out.append(self._smooth(own, window, factor))
        return out
