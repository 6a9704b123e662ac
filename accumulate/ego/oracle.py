"""EM-oracle: the exact radar motion between the two capture times, read from the truth.

The upper bound of every table, and the only built-in estimator that reads
:class:`radsim.frame.Truth` (``reads_truth = True``): it takes :class:`radsim.frame.Frame` objects
with ``frame.truth`` set, not bare observations, so it runs on simulated data and generated
trees only: ``OracleEgo().estimate_sequence(frames)``.
"""
from __future__ import annotations

from radsim.geometry import inv_T

from .base import EgoEstimate, PairwiseEstimator


def exact_motion(prev_truth, cur_truth):
    """``T_cur_prev = inv(T_world_radar(cur capture)) @ T_world_radar(prev capture)``."""
    return inv_T(cur_truth.T_world_radar) @ prev_truth.T_world_radar


class OracleEgo(PairwiseEstimator):
    """``em-oracle``: exact motion and exact radar velocity (needs frames with truth)."""

    name = "em-oracle"
    reads_truth = True

    def prepare(self, frame):
        if getattr(frame, "truth", None) is None:
            raise ValueError("em-oracle reads the truth: pass radsim Frames with .truth (simulated data only)")
        return frame.truth.radar_velocity.copy()

    def first_frame(self, frame, velocity) -> EgoEstimate:
        return EgoEstimate(None, "first frame", velocity)

    def estimate(self, prev, cur, prev_velocity, velocity) -> EgoEstimate:
        return EgoEstimate(exact_motion(prev.truth, cur.truth), velocity=velocity)
