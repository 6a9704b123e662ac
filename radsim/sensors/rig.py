"""Where the sensors sit on the ego vehicle, with View-of-Delft's calibration as the default.

Ego frame: ISO 8855 (x forward, y left, z up), origin at the rear-axle centre on the ground.
The lidar is on the roof, level; the camera and radar follow from VoD's calibration files
(``T_camera_lidar``, ``T_camera_radar``), so the radar sits behind the front bumper with VoD's
small mounting rotation, about (3.5, 0.06, 0.75) m from the rear axle.

A sensor's place can also be given as a :class:`Mounting` (x, y, z in m, roll, pitch, yaw in deg,
in the ego frame): ``SensorRig().mounted(radar={"y": -0.8, "yaw_deg": -45})`` moves the radar and
keeps the other sensors where they are; the calibration VoD files hold (``T_camera_radar``,
``T_camera_lidar``) is derived from the mountings. A spec file's ``[rig]`` table takes the same
(``[rig.radar]``, ``[rig.lidar]``, ``[rig.camera]``).
"""
from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from ..config import Config, ConfigError, finite, require, require_matrix
from ..frame import Calibration
from ..geometry import T_from_xyz_rpy, inv_T, make_T, rpy_from_R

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


#: the camera's axes (KITTI: x right, y down, z forward) in the ego frame, mounted level facing forward
R_EGO_CAMERA_LEVEL = np.array([[0.0, 0.0, 1.0], [-1.0, 0.0, 0.0], [0.0, -1.0, 0.0]])
SENSORS = ("radar", "lidar", "camera")


def _orthonormalise(T: np.ndarray) -> np.ndarray:
    """VoD's printed rotations are orthonormal to ~1e-7; project them so inverses are exact."""
    u, _, vt = np.linalg.svd(T[:3, :3])
    return make_T(u @ vt, T[:3, 3])


@dataclass
class Mounting(Config):
    """Where a sensor sits on the ego: its origin (m) and orientation (deg) in the ego frame (ISO 8855:
    x forward, y left, z up; origin at the rear-axle centre on the ground). The angles turn the
    sensor from its level, forward-facing pose: yaw (about z, left +), then pitch (about the new y,
    nose down +), then roll (about the new x). Level, forward-facing means for the radar and the
    lidar their x forward, y left, z up; for the camera its z (the optical axis) forward, x right,
    y down."""

    x: float = 0.0  #: m, forward of the rear axle
    y: float = 0.0  #: m, left of the centre line
    z: float = 0.0  #: m, above the ground
    roll_deg: float = 0.0  #: deg, about the sensor's forward axis
    pitch_deg: float = 0.0  #: deg, about its left axis (positive: looks down)
    yaw_deg: float = 0.0  #: deg, about the vertical (positive: looks left)

    def validate(self) -> None:
        for name in ("x", "y", "z", "roll_deg", "pitch_deg", "yaw_deg"):
            v = getattr(self, name)
            require(finite(v), name, f"must be a finite number, got {v!r}")

    def T(self, sensor: str = "radar") -> np.ndarray:
        """``T_ego_sensor`` of this mounting (the camera's axes turned as KITTI's)."""
        T = T_from_xyz_rpy([self.x, self.y, self.z], np.radians([self.roll_deg, self.pitch_deg, self.yaw_deg]))
        if sensor == "camera":
            T[:3, :3] = T[:3, :3] @ R_EGO_CAMERA_LEVEL
        return T

    @classmethod
    def of(cls, T_ego_sensor: np.ndarray, sensor: str = "radar") -> "Mounting":
        """The mounting of a ``T_ego_sensor`` (the inverse of :meth:`T`, to ~1e-12)."""
        R = np.asarray(T_ego_sensor)[:3, :3]
        if sensor == "camera":
            R = R @ R_EGO_CAMERA_LEVEL.T
        roll, pitch, yaw = np.degrees(rpy_from_R(R))
        x, y, z = (float(v) for v in np.asarray(T_ego_sensor)[:3, 3])
        return cls(x, y, z, float(roll), float(pitch), float(yaw))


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

    # --- mountings --------------------------------------------------------------------------------
    def T_ego(self, sensor: str) -> np.ndarray:
        """``T_ego_radar``, ``T_ego_lidar`` or ``T_ego_camera``."""
        return {"radar": self.T_ego_radar, "lidar": self.T_ego_lidar, "camera": self.T_ego_camera}[sensor]

    def mounting(self, sensor: str) -> Mounting:
        """Where ``sensor`` (radar, lidar, camera) sits, as a :class:`Mounting`."""
        return Mounting.of(self.T_ego(sensor), sensor)

    def mounted(self, path: str = "", **mountings) -> "SensorRig":
        """This rig with some sensors moved: ``radar=``, ``lidar=``, ``camera=`` each a
        :class:`Mounting` or a dict of its fields (the fields not given keep this rig's values).
        The other sensors stay where they are in the ego frame; the calibration matrices of
        sensors that did not move relative to the camera are kept as they are (exactly)."""
        unknown = [k for k in mountings if k not in SENSORS]
        if unknown:
            raise ConfigError(f"{path}.{unknown[0]}" if path else unknown[0],
                              f"unknown sensor; the rig's sensors are {', '.join(SENSORS)}")
        new = {}
        for sensor, m in mountings.items():
            key = f"{path}.{sensor}" if path else sensor
            if isinstance(m, dict):
                m = Mounting.from_dict({**self.mounting(sensor).to_dict(), **m}, key)
            elif not isinstance(m, Mounting):
                raise ConfigError(key, f"must be a table of x, y, z (m), roll_deg, pitch_deg, yaw_deg, got "
                                       f"{type(m).__name__}")
            new[sensor] = m.T(sensor)
        cam = new.get("camera", self.T_ego_camera)
        T_ego_lidar = new.get("lidar", self.T_ego_lidar)
        T_camera_lidar = inv_T(cam) @ T_ego_lidar if {"camera", "lidar"} & set(new) else self.T_camera_lidar
        T_camera_radar = (inv_T(cam) @ new.get("radar", self.T_ego_radar) if {"camera", "radar"} & set(new)
                          else self.T_camera_radar)
        return SensorRig(T_ego_lidar.copy(), T_camera_lidar, T_camera_radar, self.P2.copy(), tuple(self.image_size))

    @classmethod
    def coerce(cls, value, path: str = "rig"):
        """None (VoD's rig), a SensorRig, a preset name, or a dict: SensorRig fields (and ``preset``)
        and/or mountings ``radar`` / ``lidar`` / ``camera`` (tables of :class:`Mounting` fields)."""
        if isinstance(value, dict):
            value = dict(value)
            mountings = {k: value.pop(k) for k in SENSORS if k in value}
            rig = cls.from_dict(value, path)
            return rig.mounted(path, **mountings) if mountings else rig
        return super().coerce(value, path)
