"""Relative pose error (RPE) of an ego-motion estimate against the exact radar motion.

Per frame ``E = inv(T_gt) @ T_est`` with ``T_gt = inv(T_world_radar(t_cur)) @ T_world_radar(t_prev)``
at the two radar capture times (:func:`accumulate.ego.oracle.exact_motion`): the translation
``|t_E|`` (m) and the rotation angle of ``R_E`` (deg).
"""
from __future__ import annotations

import numpy as np

from radsim.geometry import relative_pose_error


def rpe(T_est: np.ndarray, T_gt: np.ndarray) -> tuple[float, float]:
    """Relative pose error of one estimate: (translation m, rotation deg)."""
    t, r = relative_pose_error(T_est, T_gt)
    return float(t), float(np.rad2deg(r))


__all__ = ["rpe"]
