"""The one data model: a frame is an :class:`Observation` plus, for simulated data, its :class:`Truth`.

Every source (simulator, VoD loader, exported synthetic dataset) yields :class:`Frame` objects.
Methods (``accumulate``) are handed the :class:`Observation` only; scoring reads the :class:`Truth`.
Keeping them in two types is what keeps every score honest.

Units: SI, radians, seconds from the start of the sequence. Poses are float64 ``T_a_b`` (maps
frame b into frame a). Radar columns are VoD's: x, y, z, RCS (dBsm), v_r, v_r_compensated (m/s),
time (scan index: 0 = this scan, -1, -2 ... older), float32, radar frame (x forward, y left, z up).
"""
from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

RADAR_COLUMNS = ("x", "y", "z", "rcs", "v_r", "v_r_compensated", "time")
LIDAR_COLUMNS = ("x", "y", "z", "reflectance")

# radar_instance codes (track ids are >= 0)
STATIC = -1  #: static environment (road, facades, poles, ...) that carries no label
FALSE_ALARM = -2  #: noise detection, no physical reflector
GHOST = -3  #: multipath ghost (mirror image of a real reflector)

# The classes VoD annotates; Car, Pedestrian and Cyclist are the detection classes.
VOD_CLASSES = (
    "Car", "Pedestrian", "Cyclist", "rider", "bicycle", "bicycle_rack", "human_depiction",
    "moped_scooter", "motor", "ride_other", "ride_uncertain", "truck", "vehicle_other",
)


# --- compact reprs ---------------------------------------------------------------------------
# Frames hold ~10^5 numbers; their reprs give shapes, counts and times only (one to three
# lines), so that print(frame) and a debugger's variable view stay readable.
def _shape(a) -> str:
    """``"312 x 7"`` for an array, ``"none"`` for None."""
    if a is None:
        return "none"
    shape = np.shape(a)
    return " x ".join(map(str, shape)) if shape else "scalar"


def _class_counts(cls, most: int = 4) -> str:
    """``"Car 5, Pedestrian 3"``: the classes by count (ties by name), the ``most`` commonest."""
    names, counts = np.unique(np.asarray(cls).astype(str), return_counts=True)
    order = sorted(range(len(names)), key=lambda i: (-counts[i], names[i]))
    parts = [f"{names[i]} {counts[i]}" for i in order[:most]]
    if len(order) > most:
        rest = len(order) - most
        parts.append(f"{rest} more class{'' if rest == 1 else 'es'}")
    return ", ".join(parts)


def _boxes(n: int, cls, one: str = "label", many: str = "labels") -> str:
    """``"9 labels (Car 5, Cyclist 4)"``."""
    return f"{n} {one if n == 1 else many}" + (f" ({_class_counts(cls)})" if n else "")


def _translation(T) -> str:
    """``"(1.00, 0.00, 1.90) m"``: the translation of a 4 x 4 transform."""
    t = np.asarray(T, dtype=np.float64)
    if t.shape != (4, 4):
        return f"shape {t.shape}"
    return "(" + ", ".join(f"{v:.2f}" for v in t[:3, 3]) + ") m"


def _seconds(t) -> str:
    return "none" if t is None else f"{float(t):.4f} s"


@dataclass
class Calibration:
    """Extrinsics and the camera projection as VoD's calib files give them."""

    T_camera_radar: np.ndarray  # (4, 4)
    T_camera_lidar: np.ndarray  # (4, 4)
    P2: np.ndarray  # (3, 4) camera projection (rectified, R0_rect = I in VoD)

    @property
    def T_lidar_radar(self) -> np.ndarray:
        from .geometry import inv_T

        return inv_T(self.T_camera_lidar) @ self.T_camera_radar

    def __repr__(self) -> str:
        fx = float(np.asarray(self.P2)[0, 0]) if np.shape(self.P2) == (3, 4) else float("nan")
        return (f"{type(self).__name__}(radar at {_translation(self.T_camera_radar)} and lidar at "
                f"{_translation(self.T_camera_lidar)} in the camera frame, P2 fx {fx:.1f} px)")


@dataclass
class Poses:
    """Odometry poses as VoD gives them (camera pose in each frame), sampled per delivered frame."""

    T_odom_camera: np.ndarray  # (4, 4)
    T_map_camera: np.ndarray  # (4, 4)
    T_utm_camera: np.ndarray  # (4, 4)

    def __repr__(self) -> str:
        return (f"{type(self).__name__}(camera at {_translation(self.T_odom_camera)} in odom, "
                f"{_translation(self.T_map_camera)} in map, {_translation(self.T_utm_camera)} in UTM)")


@dataclass
class Labels:
    """3D boxes. Centre is the box's geometric centre in the radar frame; yaw about radar z.

    ``size`` is (length, width, height); length lies along the yaw direction.
    """

    cls: np.ndarray  # (K,) str
    track_id: np.ndarray  # (K,) int64
    center: np.ndarray  # (K, 3) float64, radar frame
    size: np.ndarray  # (K, 3) float64
    yaw: np.ndarray  # (K,) float64
    occluded: np.ndarray | None = None  # (K,) int, VoD's occlusion field when known

    def __len__(self) -> int:
        return len(self.track_id)

    def __repr__(self) -> str:
        return f"{type(self).__name__}({_boxes(len(self), self.cls, 'box', 'boxes')})"

    @classmethod
    def empty(cls) -> "Labels":
        return cls(np.zeros(0, dtype="<U16"), np.zeros(0, np.int64), np.zeros((0, 3)),
                   np.zeros((0, 3)), np.zeros(0))

    def subset(self, mask: np.ndarray) -> "Labels":
        occ = None if self.occluded is None else self.occluded[mask]
        return Labels(self.cls[mask], self.track_id[mask], self.center[mask], self.size[mask],
                      self.yaw[mask], occ)


@dataclass
class Observation:
    """What a real dataset gives for one delivered frame. Methods read only this."""

    sequence: int  # clip index
    index: int  # frame index within the sequence
    timestamp: float  # delivery time (s); the lidar tick
    radar: np.ndarray  # (N, 7) float32, VoD columns, radar frame
    lidar: np.ndarray | None  # (M, 4) float32, lidar frame, or None
    labels: Labels
    calib: Calibration
    poses: Poses
    radar_timestamp: float | None = None  # the radar's own capture stamp, only if exposed
    frame_id: str | None = None  # VoD 5-digit frame number when read from / written to disk

    def __repr__(self) -> str:
        return f"{type(self).__name__}({self._where()}; {self._contents()})"

    def _where(self) -> str:
        fid = "" if self.frame_id is None else f", frame {self.frame_id}"
        return f"sequence {self.sequence}, index {self.index}, t {_seconds(self.timestamp)}{fid}"

    def _contents(self) -> str:
        stamp = "" if self.radar_timestamp is None else f", radar stamp {_seconds(self.radar_timestamp)}"
        return (f"radar {_shape(self.radar)}, lidar {_shape(self.lidar)}, "
                f"{_boxes(len(self.labels), self.labels.cls)}{stamp}")


@dataclass
class ObjectStates:
    """Exact state of every simulated object (labelled ones) at one instant, world frame."""

    track_id: np.ndarray  # (K,) int64
    cls: np.ndarray  # (K,) str
    size: np.ndarray  # (K, 3) l, w, h
    T_world_object: np.ndarray  # (K, 4, 4); object frame: box bottom centre, x along length
    velocity: np.ndarray  # (K, 3) linear velocity of the object-frame origin, world frame
    angular_velocity: np.ndarray  # (K, 3) world frame

    def __len__(self) -> int:
        return len(self.track_id)

    def __repr__(self) -> str:
        return f"{type(self).__name__}({_boxes(len(self), self.cls, 'object', 'objects')})"

    def index_of(self, track_ids: np.ndarray) -> np.ndarray:
        """Row of each track id (-1 where absent)."""
        track_ids = np.asarray(track_ids)
        if len(self.track_id) == 0:
            return np.full(track_ids.shape, -1, dtype=np.int64)
        order = np.argsort(self.track_id)
        ids = self.track_id[order]
        pos = np.clip(np.searchsorted(ids, track_ids), 0, len(ids) - 1)
        return np.where(ids[pos] == track_ids, order[pos], -1)


@dataclass
class Truth:
    """Exact ground truth of a simulated frame. Only scoring reads it."""

    radar_capture_time: float
    T_world_radar: np.ndarray  # (4, 4) at radar capture
    radar_velocity: np.ndarray  # (3,) radar frame, at capture
    radar_angular_velocity: np.ndarray  # (3,) radar frame, at capture
    radar_instance: np.ndarray  # (N,) int64: track id >= 0, STATIC, FALSE_ALARM, GHOST
    radar_true_xyz: np.ndarray  # (N, 3) noise-free position, radar frame (NaN for false alarms)
    radar_body_xyz: np.ndarray  # (N, 3) in the hit object's frame (world frame for STATIC; NaN else)
    lidar_time: float
    T_world_lidar: np.ndarray  # (4, 4) at the lidar capture (sweep deskewed to one instant)
    lidar_instance: np.ndarray  # (M,) int64 (empty when no lidar)
    objects: ObjectStates  # every labelled object's exact state at radar capture time
    T_world_ego: np.ndarray = field(default_factory=lambda: np.eye(4))  # at radar capture
    # (M,) capture time of each lidar point: all lidar_time for a deskewed sweep (the default);
    # with a rolling sweep each point is in the lidar frame of its own firing time
    lidar_point_time: np.ndarray = field(default_factory=lambda: np.zeros(0))

    def __repr__(self) -> str:
        return f"{type(self).__name__}({self._summary()})"

    def _summary(self) -> str:
        inst = np.asarray(self.radar_instance)
        kinds = [("on objects", int((inst >= 0).sum())), ("static", int((inst == STATIC).sum())),
                 ("false alarms", int((inst == FALSE_ALARM).sum())), ("ghosts", int((inst == GHOST).sum()))]
        radar = ", ".join(f"{what} {n}" for what, n in kinds if n)
        n_obj = len(self.objects)
        return (f"radar captured at {_seconds(self.radar_capture_time)}: {len(inst)} points"
                + (f" ({radar})" if radar else "") + f"; lidar at {_seconds(self.lidar_time)}: "
                f"{len(np.asarray(self.lidar_instance))} points; {n_obj} object{'' if n_obj == 1 else 's'}")


@dataclass
class Frame:
    """One delivered frame: the observation and (simulated data only) the exact truth."""

    observation: Observation
    truth: Truth | None = None

    def __repr__(self) -> str:
        obs = self.observation
        truth = "none (real data)" if self.truth is None else self.truth._summary()
        return (f"{type(self).__name__}({obs._where()}\n  observation: {obs._contents()}\n"
                f"  truth: {truth})")

    # Read-through accessors so that ``frame.radar`` works as in VoD code.
    @property
    def sequence(self) -> int:
        return self.observation.sequence

    @property
    def index(self) -> int:
        return self.observation.index

    @property
    def timestamp(self) -> float:
        return self.observation.timestamp

    @property
    def radar(self) -> np.ndarray:
        return self.observation.radar

    @property
    def lidar(self) -> np.ndarray | None:
        return self.observation.lidar

    @property
    def labels(self) -> Labels:
        return self.observation.labels

    @property
    def calib(self) -> Calibration:
        return self.observation.calib

    @property
    def poses(self) -> Poses:
        return self.observation.poses
