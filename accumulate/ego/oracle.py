"""EM-oracle: the exact radar motion between the two capture times, read from the truth.

The upper bound of every table, and the only estimator that reads :class:`radsim.frame.Truth`.
It therefore takes :class:`radsim.frame.Frame` objects (``frame.truth`` must be set), not bare
observations: ``OracleEgo().estimate_sequence(frames)``.
"""
from __future__ import annotations

from radsim.geometry import inv_T

from .base import EgoEstimate, EgoEstimator


def exact_motion(prev_truth, cur_truth):
    """``T_cur_prev = inv(T_world_radar(cur capture)) @ T_world_radar(prev capture)``."""
    return inv_T(cur_truth.T_world_radar) @ prev_truth.T_world_radar


class OracleEgo(EgoEstimator):
    """``em-oracle``: exact motion and exact radar velocity (needs frames with truth)."""

    name = "em-oracle"

    def update(self, frame) -> EgoEstimate:
        truth = getattr(frame, "truth", None)
        if truth is None:
            raise TypeError("em-oracle reads the truth: pass radsim Frames with .truth (simulated data only)")
        obs = frame.observation
        prev, self._prev = self._prev, frame
        velocity = truth.radar_velocity.copy()
        if prev is None or prev.observation.sequence != obs.sequence:
            return EgoEstimate(None, "first frame", velocity)
        return EgoEstimate(exact_motion(prev.truth, truth), velocity=velocity)
