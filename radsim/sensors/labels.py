"""Annotations as VoD makes them: every labelled object within 50 m of the lidar and at least
partly inside the camera's horizontal field of view, boxed at the lidar (delivery) time.

Boxes are given in the radar frame (geometric centre, l/w/h, yaw about radar z). Label noise
(dropped boxes, centre jitter, size error) is off by default.
"""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from ..boxes import box_corners
from ..config import Config, finite, require
from ..frame import Labels, ObjectStates
from ..geometry import apply_T, inv_T

LABELS_SENSOR_CODE = 4


@dataclass
class LabelConfig(Config):
    """The annotated area and the label noise knobs (off by default).

    A :class:`radsim.config.Config`: validated on construction (``ConfigError`` naming the field),
    ``to_dict`` / ``from_dict``; one preset, ``"default"``.
    """

    max_distance_m: float = 50.0  # VoD annotated area: within 50 m of the lidar
    camera_half_fov_deg: float = 32.0  # and at least partly inside +-32 deg (horizontal)
    drop_probability: float = 0.0  # each box dropped independently with this probability
    center_sigma_m: float = 0.0  # Gaussian centre error (1 sigma per axis)
    size_sigma_fraction: float = 0.0  # relative Gaussian size error (1 sigma)

    @property
    def noisy(self) -> bool:
        """Whether labels draw random numbers (any noise knob on)."""
        return self.drop_probability > 0 or self.center_sigma_m > 0 or self.size_sigma_fraction > 0

    def validate(self) -> None:
        """Raise :class:`~radsim.config.ConfigError` naming the field and what is allowed."""
        require(finite(self.max_distance_m) and self.max_distance_m > 0, "max_distance_m",
                f"must be > 0 m, got {self.max_distance_m!r}")
        require(finite(self.camera_half_fov_deg) and 0 < self.camera_half_fov_deg <= 90, "camera_half_fov_deg",
                f"must be in (0, 90] deg, got {self.camera_half_fov_deg!r}")
        require(finite(self.drop_probability) and 0 <= self.drop_probability <= 1, "drop_probability",
                f"must be in [0, 1], got {self.drop_probability!r}")
        for name in ("center_sigma_m", "size_sigma_fraction"):
            v = getattr(self, name)
            require(finite(v) and v >= 0, name, f"must be >= 0, got {v!r}")


def make_labels(objects: ObjectStates, T_world_lidar: np.ndarray, T_lidar_radar: np.ndarray,
                T_camera_lidar: np.ndarray, config: LabelConfig, rng: np.random.Generator | None = None) -> Labels:
    """Labels of the objects (states at the lidar time) that fall in the annotated area."""
    if len(objects) == 0:
        return Labels.empty()
    T_lidar_obj = inv_T(T_world_lidar) @ objects.T_world_object
    corners = box_corners(objects.size)  # (K, 8, 3)
    T_cam_obj = T_camera_lidar @ T_lidar_obj
    corners_cam = np.einsum("kij,kcj->kci", T_cam_obj[:, :3, :3], corners) + T_cam_obj[:, None, :3, 3]
    half = np.deg2rad(config.camera_half_fov_deg)
    in_fov = (corners_cam[..., 2] > 0) & (np.abs(np.arctan2(corners_cam[..., 0], corners_cam[..., 2])) <= half)
    center_lidar = apply_T(T_lidar_obj, np.column_stack([np.zeros((len(objects), 2)), objects.size[:, 2] / 2]))
    keep = in_fov.any(axis=1) & (np.linalg.norm(center_lidar, axis=1) <= config.max_distance_m)
    if rng is not None and config.drop_probability > 0:
        keep &= rng.random(len(objects)) >= config.drop_probability
    T_radar_obj = inv_T(T_lidar_radar) @ T_lidar_obj[keep]
    size = objects.size[keep].copy()
    center = T_radar_obj[:, :3, 3] + T_radar_obj[:, :3, 2] * (size[:, 2:3] / 2)
    yaw = np.arctan2(T_radar_obj[:, 1, 0], T_radar_obj[:, 0, 0])
    if rng is not None and config.center_sigma_m > 0:
        center = center + rng.normal(0.0, config.center_sigma_m, center.shape)
    if rng is not None and config.size_sigma_fraction > 0:
        size = size * (1.0 + rng.normal(0.0, config.size_sigma_fraction, size.shape))
    return Labels(objects.cls[keep].copy(), objects.track_id[keep].copy(), center, size, yaw,
                  np.zeros(int(keep.sum()), np.int64))
