"""Where the sensors sit on the ego vehicle, with View-of-Delft's calibration as the default.

Ego frame: ISO 8855 (x forward, y left, z up), origin at the rear-axle centre on the ground.
The lidar is on the roof, level; the camera and radar follow from VoD's calibration files
(``T_camera_lidar``, ``T_camera_radar``), so the radar sits behind the front bumper with VoD's
small mounting rotation, about (3.5, 0.06, 0.75) m from the rear axle.
"""
from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from ..config import Config, finite, require, require_matrix
from ..frame import Calibration
from ..geometry import inv_T, make_T

# VoD calib files, line 6 (Tr_velo_to_cam) of lidar/ and radar/ calib, frame 00549.
VOD_T_CAMERA_LIDAR = make_T(
    np.array([[-0.0079802, -0.9998541, 0.0151049],
              [0.118497, -0.0159445, -0.9928264],
              [0.9929224, -0.0061331, 0.1186069]]),
    np.array([0.151, -0.461, -0.915]),
)
VOD_T_CAMERA_RADAR = make_T(
    np.array([[-0.013857, -0.9997468, 0.01772762],
              [0.10934269, -0.01913807, -0.99381983],
              [0.99390751, -0.01183297, 0.1095802]]),
    np.array([0.05283124, 0.98100483, 1.44445002]),
)
VOD_P2 = np.array([[1495.468642, 0.0, 961.272442, 0.0],
                   [0.0, 1495.468642, 624.89592, 0.0],
                   [0.0, 0.0, 1.0, 0.0]])
VOD_IMAGE_SIZE = (1936, 1216)  # width, height (px)


def _orthonormalise(T: np.ndarray) -> np.ndarray:
    """VoD's printed rotations are orthonormal to ~1e-7; project them so inverses are exact."""
    u, _, vt = np.linalg.svd(T[:3, :3])
    return make_T(u @ vt, T[:3, 3])


# eq=False: Config's value equality (dataclass equality would compare the arrays element-wise)
@dataclass(eq=False)
class SensorRig(Config):
    """Sensor extrinsics relative to the ego frame, and the camera intrinsics.

    A :class:`radsim.config.Config`: validated on construction (``ConfigError`` naming the field:
    the transforms must be rigid, ``P2`` 3 x 4), ``to_dict`` / ``from_dict`` (matrices come back as
    arrays, ``image_size`` as a tuple); one preset, ``"default"`` (VoD's calibration).
    """

    T_ego_lidar: np.ndarray = field(default_factory=lambda: make_T(t=[1.0, 0.0, 1.9]))
    T_camera_lidar: np.ndarray = field(default_factory=lambda: _orthonormalise(VOD_T_CAMERA_LIDAR))
    T_camera_radar: np.ndarray = field(default_factory=lambda: _orthonormalise(VOD_T_CAMERA_RADAR))
    P2: np.ndarray = field(default_factory=lambda: VOD_P2.copy())
    image_size: tuple[int, int] = VOD_IMAGE_SIZE  # width, height (px)

    def validate(self) -> None:
        """Raise :class:`~radsim.config.ConfigError` naming the field and what is allowed."""
        for name in ("T_ego_lidar", "T_camera_lidar", "T_camera_radar"):
            require_matrix(getattr(self, name), name, (4, 4), rigid=True)
        require_matrix(self.P2, "P2", (3, 4))
        size = self.image_size
        require(isinstance(size, (tuple, list)) and len(size) == 2
                and all(finite(v) and float(v).is_integer() and v > 0 for v in size), "image_size",
                f"must be (width, height) in whole pixels > 0, got {size!r}")

    @property
    def T_ego_camera(self) -> np.ndarray:
        return self.T_ego_lidar @ inv_T(self.T_camera_lidar)

    @property
    def T_ego_radar(self) -> np.ndarray:
        return self.T_ego_camera @ self.T_camera_radar

    @property
    def calibration(self) -> Calibration:
        return Calibration(self.T_camera_radar.copy(), self.T_camera_lidar.copy(), self.P2.copy())
