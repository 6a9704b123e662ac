"""Odometry as VoD gives it: camera poses in the odom, map and UTM frames, with a noise model.

Noise: the reported ego pose is ``T_true @ exp(drift_j + white_j)`` (6-vector in the ego frame:
translation m, rotation vector rad); ``drift`` is a random walk (sigma grows with the square
root of time), ``white`` is independent per frame. The radar velocity that the radar uses for
``v_r_compensated`` comes from the same odometry (wheel speed + IMU), with white noise.
Each frame's noise comes from its own random stream ``(seed, sequence, odometry, frame)``; the
drift at frame j is the sum of the steps of frames 0..j (computed once per sequence: a few floats
per frame, not per point), so any frame can be regenerated alone.
"""
from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from ..config import Config, finite, require, require_matrix
from ..frame import Poses
from ..geometry import T_from_vec6, T_from_xyz_rpy

ODOMETRY_SENSOR_CODE = 3


# eq=False: Config's value equality (dataclass equality would compare the arrays element-wise)
@dataclass(eq=False)
class OdometryConfig(Config):
    """The odometry noise model and the fixed frame offsets (odom -> map -> UTM).

    A :class:`radsim.config.Config`: validated on construction (``ConfigError`` naming the field),
    ``to_dict`` / ``from_dict`` (the transforms come back as arrays). Presets: ``"default"`` (the
    noise below) and ``"none"`` (exact poses and velocity).
    """

    white_trans_m: float = 0.01  # per-frame jitter of the reported position (1 sigma per axis)
    white_rot_deg: float = 0.03
    drift_trans_m_per_sqrt_s: float = 0.01  # random walk: 1 cm after 1 s, 4.5 cm after 20 s
    drift_rot_deg_per_sqrt_s: float = 0.01
    velocity_noise_mps: float = 0.02  # sensor-velocity noise used for v_r_compensated
    # odom -> map -> UTM offsets, shaped like VoD's (Delft): map ~1 km away, UTM zone 31
    T_map_odom: np.ndarray = field(default_factory=lambda: T_from_xyz_rpy([-750.0, 1020.0, 0.0], [0, 0, 0.4636]))
    T_utm_map: np.ndarray = field(default_factory=lambda: T_from_xyz_rpy([594300.0, 5761800.0, 0.0], [0, 0, 0.0195]))

    @classmethod
    def _preset_table(cls) -> dict[str, dict]:
        return {"default": {}, "none": {name: 0.0 for name in _NOISE_FIELDS}}

    def validate(self) -> None:
        """Raise :class:`~radsim.config.ConfigError` naming the field and what is allowed."""
        for name in _NOISE_FIELDS:
            v = getattr(self, name)
            require(finite(v) and v >= 0, name, f"must be a noise level >= 0, got {v!r}")
        require_matrix(self.T_map_odom, "T_map_odom", (4, 4), rigid=True)
        require_matrix(self.T_utm_map, "T_utm_map", (4, 4), rigid=True)


_NOISE_FIELDS = ("white_trans_m", "white_rot_deg", "drift_trans_m_per_sqrt_s", "drift_rot_deg_per_sqrt_s",
                 "velocity_noise_mps")


class Odometry:
    """Noisy odometry of one sequence of ``n_frames`` frames ``dt`` apart."""

    def __init__(self, config: OdometryConfig, seed: int, sequence: int, n_frames: int, dt: float):
        config.validate()  # again: a field may have been assigned since construction
        self.config = config
        c = config
        sig_drift = np.array([c.drift_trans_m_per_sqrt_s] * 3 + [np.deg2rad(c.drift_rot_deg_per_sqrt_s)] * 3)
        sig_white = np.array([c.white_trans_m] * 3 + [np.deg2rad(c.white_rot_deg)] * 3)
        # planar vehicle: vertical drift and roll/pitch drift are 10x smaller than in-plane drift
        planar = np.array([1.0, 1.0, 0.1, 0.1, 0.1, 1.0])
        # each frame's draws come from its own stream, so frame j's noise does not depend on how
        # many frames the sequence has; the drift is the running sum of the per-frame steps
        draws = np.array([
            np.random.default_rng(np.random.SeedSequence(seed, spawn_key=(sequence, ODOMETRY_SENSOR_CODE, j)))
            .standard_normal(15) for j in range(n_frames)]).reshape(n_frames, 15)
        drift = np.cumsum(draws[:, :6] * sig_drift * planar * np.sqrt(dt), axis=0)
        white = draws[:, 6:12] * sig_white
        self._vel = draws[:, 12:15] * c.velocity_noise_mps
        self._noise_T = T_from_vec6(drift + white)  # (n_frames, 4, 4) ego-frame pose errors
        self.n_frames = n_frames

    def _check(self, j):
        if not 0 <= j < self.n_frames:
            raise IndexError(f"odometry has {self.n_frames} frames, asked for frame {j}")

    def ego_pose(self, j: int, T_world_ego_true: np.ndarray) -> np.ndarray:
        """Reported ego pose (world = odom frame) of frame ``j``."""
        self._check(j)
        return T_world_ego_true @ self._noise_T[j]

    def poses(self, j: int, T_world_ego_true: np.ndarray, T_ego_camera: np.ndarray) -> Poses:
        T_odom_camera = self.ego_pose(j, T_world_ego_true) @ T_ego_camera
        T_map_camera = self.config.T_map_odom @ T_odom_camera
        return Poses(T_odom_camera, T_map_camera, self.config.T_utm_map @ T_map_camera)

    def radar_velocity(self, j: int, v_true: np.ndarray) -> np.ndarray:
        """The radar-frame sensor velocity that the system uses for compensation."""
        self._check(j)
        return np.asarray(v_true, dtype=np.float64) + self._vel[j]

