"""EM-G-Lidar / EM-G-Radar: GICP (small_gicp) between consecutive scans, in the radar frame.

Preprocessing (documented choices, all options):

- lidar: points within ``[min_range, max_range]`` = [3, 80] m (drops returns off the ego vehicle
  and the sparse far field); the ground removed (``ground_clearance`` = 0.3 m above the ground
  height, :func:`above_ground`); voxel downsampling at 0.25 m; covariances from 20 neighbours;
  correspondences up to 0.5 m. Why: a spinning lidar's rings sit at fixed ranges in the sensor
  frame on flat ground, so ground points pull the fit towards *no* motion; with the ground kept
  and small_gicp's 1 m correspondences the simulated urban drive gave 6.8 cm median error (all of
  it a short forward motion), with these settings 0.45 cm / 0.02 deg. Without a prior (first
  pair, or after a failure) a coarse pass at ``coarse_correspondence_distance`` (2 m) comes first.
  Moving objects are not removed (the method sees no truth).
- radar: all detections beyond 0.5 m, downsampling at 0.05 m (a no-op on a sparse scan but never
  0: ``downsampling_resolution=0`` makes small_gicp keep one point and report identity as
  converged), covariances from 8 neighbours, correspondences up to 2 m.

The result is accepted only with ``num_inliers >= max(min_inliers, min_inlier_fraction * source
points)``; otherwise the estimate is None with the reason. The initial guess is the previous
frame's estimate (constant velocity; identity for the first pair). Lidar motion is mapped into
the radar frame with the calibration, ``T_radar = inv(T_lidar_radar) @ T_lidar @ T_lidar_radar``,
and, where capture stamps are exposed (``retime=True``), rescaled from the lidar ticks to the
radar captures (:func:`accumulate.timing.retime_factor`).
"""
from __future__ import annotations

import numpy as np
import small_gicp

from radsim.geometry import inv_T, scale_motion

from ..timing import retime_factor
from .base import EgoEstimate, PairwiseEstimator

DEFAULTS = {
    "lidar": dict(min_range=3.0, max_range=80.0, ground_clearance=0.3, downsampling_resolution=0.25,
                  num_neighbors=20, max_correspondence_distance=0.5, coarse_correspondence_distance=2.0,
                  min_inliers=200, min_inlier_fraction=0.3),
    "radar": dict(min_range=0.5, max_range=np.inf, ground_clearance=None, downsampling_resolution=0.05,
                  num_neighbors=8, max_correspondence_distance=2.0, coarse_correspondence_distance=None,
                  min_inliers=10, min_inlier_fraction=0.1),
}


def crop_range(points: np.ndarray, min_range: float, max_range: float) -> np.ndarray:
    """xyz (float64) of the points whose range lies in [min_range, max_range]."""
    xyz = np.asarray(points[:, :3], dtype=np.float64)
    r2 = np.einsum("ij,ij->i", xyz, xyz)
    return xyz[(r2 >= min_range * min_range) & (r2 <= max_range * max_range) & np.isfinite(r2)]


def above_ground(xyz: np.ndarray, clearance: float | None, near: float = 20.0) -> np.ndarray:
    """Points more than ``clearance`` above the ground height (5th percentile of z within ``near`` m).

    A height cut in the sensor frame: right for a level lidar on roads without steep slopes.
    """
    if clearance is None or len(xyz) == 0:
        return xyz
    close = np.einsum("ij,ij->i", xyz[:, :2], xyz[:, :2]) < near * near
    z_ground = np.percentile(xyz[close, 2] if close.any() else xyz[:, 2], 5)
    return xyz[xyz[:, 2] > z_ground + clearance]


class GicpEgo(PairwiseEstimator):
    """``em-g-lidar`` (``sensor="lidar"``) or ``em-g-radar`` (``sensor="radar"``).

    Options (defaults per sensor in ``DEFAULTS``): ``min_range``, ``max_range``, ``ground_clearance``,
    ``downsampling_resolution`` (> 0), ``num_neighbors``, ``max_correspondence_distance``,
    ``coarse_correspondence_distance``,
    ``min_inliers``, ``min_inlier_fraction``, ``registration_type`` ("GICP"), ``max_iterations``,
    ``num_threads`` (default 1: small_gicp sums in thread order, so 2 threads give results that differ
    in the last bits from run to run; 1 makes a score table reproducible), ``init`` ("previous" or
    "identity"), ``retime``.
    """

    def __init__(self, sensor: str = "lidar", registration_type: str = "GICP", max_iterations: int = 20,
                 num_threads: int = 1, init: str = "previous", retime: bool = True, **options) -> None:
        if sensor not in DEFAULTS:
            raise ValueError(f"sensor must be 'lidar' or 'radar', got {sensor!r}")
        unknown = set(options) - set(DEFAULTS[sensor])
        if unknown:
            raise TypeError(f"unknown options {sorted(unknown)}")
        self.sensor = sensor
        self.name = f"em-g-{sensor}"
        self.needs_lidar = sensor == "lidar"
        self.opt = {**DEFAULTS[sensor], **options}
        if not self.opt["downsampling_resolution"] > 0:
            raise ValueError("downsampling_resolution must be > 0 (0 keeps a single point in small_gicp)")
        self.registration_type = registration_type
        self.max_iterations = max_iterations
        self.num_threads = num_threads
        self.init = init
        self.retime = retime
        super().__init__()

    def reset(self) -> None:
        super().reset()
        self._last = None  # previous estimate in the sensor frame (initial guess), None: no prior

    def sensor_points(self, obs) -> np.ndarray | None:
        cloud = obs.lidar if self.sensor == "lidar" else obs.radar
        if cloud is None or len(cloud) == 0:
            return None
        return above_ground(crop_range(cloud, self.opt["min_range"], self.opt["max_range"]),
                            self.opt["ground_clearance"])

    def prepare(self, obs):
        xyz = self.sensor_points(obs)
        if xyz is None or len(xyz) < self.opt["num_neighbors"]:
            return None
        cloud, tree = small_gicp.preprocess_points(
            xyz, downsampling_resolution=self.opt["downsampling_resolution"],
            num_neighbors=self.opt["num_neighbors"], num_threads=self.num_threads)
        return cloud, tree

    def _align(self, target, source, target_tree, init, max_correspondence_distance):
        return small_gicp.align(target, source, target_tree, init_T_target_source=init,
                                registration_type=self.registration_type,
                                max_correspondence_distance=max_correspondence_distance,
                                num_threads=self.num_threads, max_iterations=self.max_iterations)

    def T_sensor_radar(self, obs) -> np.ndarray:
        return obs.calib.T_lidar_radar if self.sensor == "lidar" else np.eye(4)

    def estimate(self, prev, cur, prev_state, cur_state) -> EgoEstimate:
        if prev_state is None or cur_state is None:
            self._last = None
            return EgoEstimate(None, f"no {self.sensor} points")
        (source, _), (target, target_tree) = prev_state, cur_state
        prior = self.init == "previous" and self._last is not None
        init = self._last if prior else np.eye(4)
        if not prior and self.opt["coarse_correspondence_distance"]:
            init = self._align(target, source, target_tree, init,
                               self.opt["coarse_correspondence_distance"]).T_target_source
        result = self._align(target, source, target_tree, init, self.opt["max_correspondence_distance"])
        n_source = source.size()
        info = {"num_inliers": int(result.num_inliers), "n_source": int(n_source),
                "converged": bool(result.converged), "iterations": int(result.iterations),
                "error": float(result.error)}
        need = max(self.opt["min_inliers"], self.opt["min_inlier_fraction"] * n_source)
        if result.num_inliers < need:
            self._last = None
            return EgoEstimate(None, f"too few inliers ({result.num_inliers} < {need:.0f})", info=info)
        T_sensor = np.asarray(result.T_target_source, dtype=np.float64)
        self._last = T_sensor
        T_sr = self.T_sensor_radar(cur)
        T = inv_T(T_sr) @ T_sensor @ T_sr
        factor = retime_factor(prev, cur) if (self.retime and self.sensor == "lidar") else None
        if factor is not None:
            T = scale_motion(T, factor)
        info["retime_factor"] = factor
        return EgoEstimate(T, info=info)
