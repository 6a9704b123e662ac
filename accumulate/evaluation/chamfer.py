"""The paper's symmetric Chamfer distance (sCD) of an ego-motion estimate, on static lidar points.

- sCD: the previous frame's static lidar points, moved into the current lidar frame by the
  estimated motion, against the current frame's static lidar points: the mean nearest-neighbour
  distance from each cloud to the other, averaged over both directions (m). The radar-frame
  estimate is mapped to the lidar frame with the calibration. Static points: truth instance
  ``STATIC`` where truth exists, else points outside every labelled box grown by 0.2 m (the paper's
  box margin; labels only cover the camera view, so unlabelled movers remain on real data). Points
  within ``[min_range, max_range] = [3, 50] m`` (the ego vehicle's own returns out; VoD's labelled
  range), ground removed: points less than ``ground_clearance`` (0.3 m) above the ground height,
  taken as the 5th percentile of z within 20 m (:func:`accumulate.ego.gicp.above_ground`). The ground must go: a scanning lidar's rings lie at
  fixed ranges in the sensor frame on flat ground, so ground points match better with *no* motion
  than with the true one (on ``straight``, 0.048 m for identity vs 0.082 m for the exact motion
  with the ground kept). Each direction queries a fixed random subset (``query_points``) against the full other
  cloud: an unbiased estimate of the mean at a fraction of the cost.

Note what sCD measures: lidar sweeps are 100 ms apart, so the motion that minimises sCD is the
motion between the two *lidar* instants, not between the two radar captures an accumulator needs.
"""
from __future__ import annotations

import numpy as np
from scipy.spatial import cKDTree

from radsim.boxes import points_in_boxes
from radsim.frame import STATIC
from radsim.geometry import apply_T, inv_T

from ..ego.gicp import above_ground


def static_lidar_points(obs, truth=None, min_range: float = 3.0, max_range: float = 50.0,
                        box_margin: float = 0.2, ground_clearance: float | None = 0.3) -> np.ndarray:
    """Static, non-ground lidar points of one frame (lidar frame, float64 xyz)."""
    if obs.lidar is None:
        return np.zeros((0, 3))
    xyz = np.asarray(obs.lidar[:, :3], dtype=np.float64)
    if truth is not None and len(truth.lidar_instance) == len(xyz):
        static = truth.lidar_instance == STATIC
    else:
        in_radar = apply_T(inv_T(obs.calib.T_lidar_radar), xyz)
        static = ~points_in_boxes(in_radar, obs.labels, box_margin)
    r = np.linalg.norm(xyz, axis=1)
    keep = static & (r >= min_range) & (r <= max_range)
    return above_ground(xyz[keep], ground_clearance)


def symmetric_chamfer(a: np.ndarray, b: np.ndarray) -> float:
    """Mean nearest-neighbour distance a->b and b->a, averaged (m)."""
    if len(a) == 0 or len(b) == 0:
        return float("nan")
    da, _ = cKDTree(b).query(a)
    db, _ = cKDTree(a).query(b)
    return 0.5 * (float(da.mean()) + float(db.mean()))


class LidarChamfer:
    """sCD of many estimates on one sequence; trees and query subsets are built once per frame.

    ``frames``: Frames (truth used for the static mask when present) or Observations.
    ``scd(k, T_cur_prev)`` scores the radar-frame motion from frame ``k-1`` to ``k``.
    """

    def __init__(self, frames, query_points: int = 20000, seed: int = 0, **static_options) -> None:
        self.obs = [getattr(f, "observation", f) for f in frames]
        truths = [getattr(f, "truth", None) for f in frames]
        self.points = [static_lidar_points(o, t, **static_options) for o, t in zip(self.obs, truths)]
        rng = np.random.default_rng(seed)
        self.queries = [p if len(p) <= query_points else p[rng.choice(len(p), query_points, replace=False)]
                        for p in self.points]
        self._trees: dict[int, cKDTree] = {}

    def tree(self, k: int) -> cKDTree:
        if k not in self._trees:
            self._trees[k] = cKDTree(self.points[k])
        return self._trees[k]

    def scd(self, k: int, T_cur_prev: np.ndarray | None) -> float:
        """sCD between frame ``k`` and frame ``k-1`` moved by the radar-frame motion (NaN if none)."""
        if T_cur_prev is None or k < 1 or len(self.points[k]) == 0 or len(self.points[k - 1]) == 0:
            return float("nan")
        T_lr = self.obs[k].calib.T_lidar_radar
        T_lidar = T_lr @ T_cur_prev @ inv_T(T_lr)  # lidar(k) <- lidar(k-1)
        d_prev, _ = self.tree(k).query(apply_T(T_lidar, self.queries[k - 1]))
        d_cur, _ = self.tree(k - 1).query(apply_T(inv_T(T_lidar), self.queries[k]))
        return 0.5 * (float(d_prev.mean()) + float(d_cur.mean()))
