"""EM-P: ego-motion from the odometry poses with VoD's pose chain.

``T_rj_ri = inv(T_camera_radar) @ inv(T_odom_camera(j)) @ T_odom_camera(i) @ T_camera_radar``.
The poses are sampled at the delivery tick (the lidar time), so this is the radar's motion
between two *ticks*. Where the observation exposes the radar's capture stamps
(``retime=True``, the default), the tick motion is rescaled to the capture interval
(:func:`accumulate.timing.retime_factor`); VoD exposes none, so on VoD this is the paper's EM-P.
"""
from __future__ import annotations

import numpy as np

from radsim.geometry import inv_T, scale_motion

from ..timing import retime_factor
from .base import EgoEstimate, PairwiseEstimator

POSE_FRAMES = {"odom": "T_odom_camera", "map": "T_map_camera", "utm": "T_utm_camera"}


def pose_chain(T_camera_radar: np.ndarray, T_x_camera_i: np.ndarray, T_x_camera_j: np.ndarray) -> np.ndarray:
    """Radar motion from frame i to frame j (``T_rj_ri``) from camera poses in one world frame X."""
    return inv_T(T_camera_radar) @ inv_T(T_x_camera_j) @ T_x_camera_i @ T_camera_radar


class PoseEgo(PairwiseEstimator):
    """``em-p``. Options: ``pose`` ("odom", "map" or "utm"), ``retime`` (use exposed capture stamps)."""

    name = "em-p"

    def __init__(self, pose: str = "odom", retime: bool = True) -> None:
        if pose not in POSE_FRAMES:
            raise ValueError(f"pose must be one of {sorted(POSE_FRAMES)}, got {pose!r}")
        self.attr = POSE_FRAMES[pose]
        self.retime = retime
        super().__init__()

    def estimate(self, prev, cur, prev_state, cur_state) -> EgoEstimate:
        Ti, Tj = getattr(prev.poses, self.attr), getattr(cur.poses, self.attr)
        if Ti is None or Tj is None or not (np.all(np.isfinite(Ti)) and np.all(np.isfinite(Tj))):
            return EgoEstimate(None, "no odometry pose")
        T = pose_chain(cur.calib.T_camera_radar, Ti, Tj)
        factor = retime_factor(prev, cur) if self.retime else None
        if factor is not None:
            T = scale_motion(T, factor)
        return EgoEstimate(T, info={"retime_factor": factor})
