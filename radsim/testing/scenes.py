"""Exact-answer scenes: tiny simulated drives whose right answers follow in closed form.

::

    from radsim.testing import scenes

    scene = scenes.reflectors()                      # Scene.preset("reflectors"); any field as a keyword
    frames = scene.simulate()                        # 10 frames, ~0.2 s; radsim_frames(scene) caches them
    scene.expected_T_cur_prev(3)                     # (4, 4): what an exact estimator returns for frame 3
    scene.expected_radar_velocity(3)                 # (3,) m/s, radar frame
    scene.replace(radar="vod")                       # the same drive with the realistic radar

Every scene has a flat ground, static reflectors (a field of poles, or a wall) and, in the
``target`` layout, one box-shaped car at a constant velocity. The ego has a constant body twist
(:class:`radsim.scenario.twist.ConstantTwist`: forward ``speed``, ``yaw_rate``; a circle, a
straight line, or a turn in place) from the world origin heading +x; the radar sits on a
:class:`radsim.sensors.rig.SensorRig` (VoD's mounting, or a level one at ``radar_xyz`` with
``radar_yaw_deg``). Odometry is exact (``odometry="none"``) and the radar ``ideal`` (every ray
hit is one detection, exact position and radial velocity) unless asked otherwise.

Closed forms, with ``xi = [0, 0, w, v, 0, 0]`` the ego's body twist (rad/s, m/s), ``T_er`` the
radar mounting ``T_ego_radar = [R_er, r_er]`` and ``t_j`` the capture time of frame j's scan::

    T_world_radar(t_j) = exp(t_j xi) @ T_er                               expected_T_world_radar(j)
    T_cur_prev(j)      = inv(T_er) @ exp((t_{j-1} - t_j) xi) @ T_er       expected_T_cur_prev(j)
    v_radar            = R_er^T (v e_x + w e_z x r_er)   (radar frame)    expected_radar_velocity(j)
    w_radar            = R_er^T (0, 0, w)                                 expected_radar_angular_velocity(j)
    v_r (static point) = -u . v_radar   (u: its unit direction)           expected_v_r(xyz, j)
    target             = TARGET_START + t * target_velocity   (world)     target_position(t)

What an exact method returns on a scene with the ideal radar, noise-free odometry and the
``synchronous`` timing (radar captured at the 10 Hz ticks, capture stamps exposed), as
``tests/test_testing_plugin.py`` measures it:

- ``em-oracle`` (reads the truth): ``T_cur_prev`` equal to :meth:`Scene.expected_T_cur_prev`
  within 1e-12 m and 1e-12 rad (measured: a few 1e-15); ``Truth.radar_velocity`` equal to
  :meth:`Scene.expected_radar_velocity` within 1e-12 m/s. ``em-p`` (exact odometry at the
  capture instants) within 1e-12 too.
- a Doppler least-squares fit (``em-vrr``) on the float32 radar columns: the radar velocity
  within :func:`float32_doppler_bound` (the float32 rounding of x, y, z and ``v_r`` is all that
  separates the data from the model; about 1e-6 m/s at 8 m/s, measured errors ~3e-8 m/s);
  ``T_cur_prev`` within that times the scan interval (plus the lever-arm yaw's share).
- with ``radar="vod"`` (noise, clutter, merging, ghosts off the wall) nothing is exact: the
  scenes test robustness; ``docs/testing.md`` gives the errors the built-in methods reach.

Presets (:meth:`Scene.presets`): ``reflectors`` (a gentle left curve through a field of poles),
``straight``, ``wall`` (past a wall on the left, curving away from it), ``rotation`` (turning in
place about the rear axle), ``target`` (one car ahead in the next lane, 4 m/s faster),
``mounted`` (a corner radar, yawed 35 deg to the right with a lever arm) and ``lever-arm`` (a
level radar 1.5 m ahead, 0.6 m left and 1.2 m up of the rear axle, turning at 0.5 rad/s).
"""
from __future__ import annotations

import dataclasses
import math
from dataclasses import dataclass
from functools import cached_property

import numpy as np

from ..config import Config, ConfigError, finite, require
from ..frame import STATIC
from ..geometry import inv_T, make_T, se3_exp
from .sources import Frames, Spec

LAYOUTS = ("reflectors", "wall", "target")
#: timing names -> TimingConfig fields
TIMINGS = {
    "synchronous": {"radar_rate_hz": 10.0, "expose_radar_timestamp": True},  # captures at the ticks, stamps exposed
    "vod-stamps": {"expose_radar_timestamp": True},  # VoD's 13 Hz capture / 10 Hz delivery, capture stamps exposed
    "vod": {},  # VoD as it is: 13 Hz capture, 10 Hz delivery, no capture stamps
}
ODOMETRY = ("none", "default")
RADARS = ("ideal", "vod")

# --- the layout (metres) -------------------------------------------------------------------
POLE_RADIUS_M = 0.15
POLE_HEIGHTS_M = (3.0, 6.0, 4.0, 7.0, 5.0)  # cycled over the poles: elevation spread for 3D Doppler
FIELD_NEAR_M = 10.0  # first row of poles, from the radar at mid-sequence, plus the distance driven
FIELD_ROWS, FIELD_ROW_STEP_M = 6, 6.0
FIELD_HALF_ANGLE_DEG = 40.0  # poles within +-40 deg of the radar's mid-sequence boresight
FIELD_COLUMNS = 7
WALL_OFFSET_M, WALL_X_M, WALL_HEIGHT_M, WALL_THICKNESS_M = 6.0, (-30.0, 120.0), 4.0, 0.3
TARGET_START = (20.0, 3.5)  # world xy of the target's box bottom centre at t = 0 (ego starts at 0, 0)
TARGET_SIZE = (4.5, 1.8, 1.5)  # l, w, h
TARGET_TRACK_ID = 0
TARGET_CORRIDOR_M = 2.5  # poles this close to the target's path are left out of the field
GROUND_HALF_SIZE_M = 200.0
# --- validity --------------------------------------------------------------------------------
CLEARANCE_M = 0.5  # nearest a reflector may come to the ego's footprint
VIEW_AZ_DEG, VIEW_RANGE_M = 59.0, (1.0, 100.0)  # inside the ray grid (+-60 deg) and the vod radar's range
MIN_VISIBLE = 8  # static reflectors (poles, or wall samples every 2 m) in view at every frame
SAMPLE_S = 0.05


def _level_rotation(yaw: float) -> np.ndarray:
    c, s = math.cos(yaw), math.sin(yaw)
    return np.array([[c, -s, 0.0], [s, c, 0.0], [0.0, 0.0, 1.0]])


@dataclass(frozen=True)
class Scene(Config):
    """One exact-answer scene (a :class:`radsim.config.Config`: validated on construction,
    ``Scene.preset(name, **changes)``, ``replace``, ``to_dict`` / ``from_dict``; frozen and
    hashable, so it keys caches).

    Fields:
        layout: ``"reflectors"`` (a field of poles around the radar's view), ``"wall"`` (a
            150 m wall 6 m left of the start, parallel to the initial heading) or ``"target"``
            (the pole field and one moving car).
        speed: forward speed of the ego's rear axle (m/s, 0..30).
        yaw_rate: ego yaw rate (rad/s, left positive, |w| <= 1).
        frames: delivered frames (2..200).
        radar: ``"ideal"`` (exact detections) or ``"vod"``.
        seed: seeds the radar's noise (with ``radar="vod"``) and the odometry noise; the layout
            does not depend on it.
        radar_xyz: the radar's position on the ego (m, ego frame: x forward, y left, z up), or
            None for VoD's mounting. With it or ``radar_yaw_deg`` the radar is mounted level.
        radar_yaw_deg: the radar's mounting yaw (deg, left positive, |yaw| <= 90), or None.
        target_velocity: world velocity (m/s, xy) of the ``target`` layout's car.
        timing: ``"synchronous"`` (radar captured at the 10 Hz delivery ticks, stamps exposed),
            ``"vod-stamps"`` (VoD's 13 Hz capture, 10 Hz delivery, capture stamps exposed) or
            ``"vod"`` (no stamps: methods that assume 0.1 s between scans are off by the timing).
        odometry: ``"none"`` (exact poses and velocity) or ``"default"`` (VoD-like noise).
        lidar: simulate the lidar too (for lidar methods; slower).

    A scene whose ego would come within 0.5 m of a reflector (or of the target), or whose radar
    would see fewer than 8 reflectors in some frame, is refused with a ``ConfigError`` naming a
    field to change.
    """

    layout: str = "reflectors"
    speed: float = 8.0
    yaw_rate: float = 0.2
    frames: int = 10
    radar: str = "ideal"
    seed: int = 0
    radar_xyz: tuple | None = None
    radar_yaw_deg: float | None = None
    target_velocity: tuple = (12.0, 0.0)
    timing: str = "synchronous"
    odometry: str = "none"
    lidar: bool = False

    @classmethod
    def _preset_table(cls) -> dict[str, dict]:
        return {
            "reflectors": {},
            "straight": {"yaw_rate": 0.0},
            "wall": {"layout": "wall", "yaw_rate": -0.1},
            "rotation": {"speed": 0.0, "yaw_rate": 0.5},
            "target": {"layout": "target", "yaw_rate": 0.0, "target_velocity": (12.0, 0.0)},
            "mounted": {"radar_xyz": (3.6, -0.8, 0.5), "radar_yaw_deg": -35.0, "yaw_rate": -0.2},
            "lever-arm": {"radar_xyz": (1.5, 0.6, 1.2), "radar_yaw_deg": 0.0, "speed": 5.0, "yaw_rate": 0.5},
        }

    # --- validation ----------------------------------------------------------------------------
    def validate(self) -> None:
        """Raise :class:`~radsim.config.ConfigError` naming the field and what is allowed."""
        for name in ("radar_xyz", "target_velocity"):  # lists (from a dict, a spec file) as tuples: hashable
            value = getattr(self, name)
            if isinstance(value, (list, np.ndarray)):
                object.__setattr__(self, name, tuple(np.asarray(value).tolist()))
        require(self.layout in LAYOUTS, "layout", f"must be one of {', '.join(LAYOUTS)}, got {self.layout!r}")
        require(finite(self.speed) and 0 <= self.speed <= 30, "speed", f"must be in [0, 30] m/s, got {self.speed!r}")
        require(finite(self.yaw_rate) and abs(self.yaw_rate) <= 1.0, "yaw_rate",
                f"must be in [-1, 1] rad/s, got {self.yaw_rate!r}")
        require(isinstance(self.frames, (int, np.integer)) and not isinstance(self.frames, bool)
                and 2 <= self.frames <= 200, "frames", f"must be an integer in [2, 200], got {self.frames!r}")
        require(self.radar in RADARS, "radar", f"must be one of {', '.join(RADARS)}, got {self.radar!r}")
        require(isinstance(self.seed, (int, np.integer)) and not isinstance(self.seed, bool) and self.seed >= 0,
                "seed", f"must be a non-negative integer, got {self.seed!r}")
        if self.radar_xyz is not None:
            xyz = self.radar_xyz
            require(isinstance(xyz, (tuple, list)) and len(xyz) == 3 and all(finite(v) for v in xyz), "radar_xyz",
                    f"must be (x, y, z) in m or None, got {xyz!r}")
            require(-1.0 <= xyz[0] <= 5.0 and abs(xyz[1]) <= 1.5 and 0.2 <= xyz[2] <= 2.5, "radar_xyz",
                    f"must lie on the car: x in [-1, 5], |y| <= 1.5, z in [0.2, 2.5] m, got {tuple(xyz)}")
        require(self.radar_yaw_deg is None or (finite(self.radar_yaw_deg) and abs(self.radar_yaw_deg) <= 90),
                "radar_yaw_deg", f"must be in [-90, 90] deg or None, got {self.radar_yaw_deg!r}")
        tv = self.target_velocity
        require(isinstance(tv, (tuple, list)) and len(tv) == 2 and all(finite(v) for v in tv)
                and math.hypot(*tv) <= 30, "target_velocity", f"must be (vx, vy) with speed <= 30 m/s, got {tv!r}")
        require(self.timing in TIMINGS, "timing", f"must be one of {', '.join(TIMINGS)}, got {self.timing!r}")
        require(self.odometry in ODOMETRY, "odometry", f"must be one of {', '.join(ODOMETRY)}, got {self.odometry!r}")
        require(isinstance(self.lidar, (bool, np.bool_)), "lidar", f"must be true or false, got {self.lidar!r}")
        self._check_geometry()

    def _check_geometry(self) -> None:
        """The ego never comes near a reflector, and the radar always sees enough of them."""
        from ..scenario.clearance import EGO_CENTER_AHEAD_M, EGO_LENGTH_M, EGO_WIDTH_M, footprints

        times = np.arange(min(0.0, self.capture_times[0]), self.duration + SAMPLE_S, SAMPLE_S)
        fp = footprints(self.ego, times, EGO_LENGTH_M, EGO_WIDTH_M, EGO_CENTER_AHEAD_M)
        hint = "lower speed or |yaw_rate|, or fewer frames"
        if self.layout == "wall":
            signs = ((1, 1), (1, -1), (-1, 1), (-1, -1))
            corners = fp.center[:, None, :] + np.stack(
                [sx * fp.half[0] * fp.axes[:, 0] + sy * fp.half[1] * fp.axes[:, 1] for sx, sy in signs], axis=1)
            gap = WALL_OFFSET_M - WALL_THICKNESS_M / 2 - corners[..., 1].max()
            require(gap >= CLEARANCE_M, "yaw_rate", f"the ego would come within {max(gap, 0):.2f} m of the wall "
                                                    f"(at least {CLEARANCE_M} m): {hint}")
            xs = np.arange(WALL_X_M[0], WALL_X_M[1] + 1e-9, 2.0)  # samples of the wall every 2 m
            probes = np.column_stack([xs, np.full(len(xs), WALL_OFFSET_M)])
        else:
            probes = self._poles[:, :2]
            rel = probes[None, :, :] - fp.center[:, None, :]  # (S, P, 2)
            local = np.abs(np.einsum("sij,spj->spi", fp.axes, rel)) - fp.half
            dist = np.linalg.norm(np.maximum(local, 0.0), axis=-1) - POLE_RADIUS_M
            require(dist.min() >= CLEARANCE_M, "speed", f"the ego would pass within {max(dist.min(), 0):.2f} m "
                                                        f"of a pole (at least {CLEARANCE_M} m): {hint}")
        seen = self._in_view(probes)
        worst = int(np.argmin(seen.sum(axis=1)))
        require(seen[worst].sum() >= MIN_VISIBLE, "radar_yaw_deg" if self.radar_yaw_deg is not None else "yaw_rate",
                f"the radar sees only {int(seen[worst].sum())} {'wall samples' if self.layout == 'wall' else 'poles'} "
                f"at frame {worst} (at least {MIN_VISIBLE}): point the radar at the {self.layout}, "
                "or lower |yaw_rate| or the frame count")
        if self.layout == "target":
            if self._build_target(None) is None:
                raise ConfigError("target_velocity", "the target would come within 0.3 m of the ego: "
                                                     "give it a velocity that keeps it in its lane ahead")
            vis = self._in_view(self.target_position(self.capture_times)[:, :2], per_time=True)
            require(vis.all(), "target_velocity", f"the target leaves the radar's view at frame {int(np.argmin(vis))}: "
                                                  "make it slower relative to the ego, or use fewer frames")

    def _in_view(self, xy: np.ndarray, per_time: bool = False) -> np.ndarray:
        """Whether ground points ``xy`` (P, 2) lie in the radar's view at each capture: (T, P),
        or (T,) with ``per_time`` (point t at capture t)."""
        T = self.expected_T_world_radar_all()
        Rt = np.swapaxes(T[:, :2, :2], -1, -2)
        if per_time:
            rel = np.einsum("tij,tj->ti", Rt, xy - T[:, :2, 3])
        else:
            rel = np.einsum("tij,tpj->tpi", Rt, xy[None] - T[:, None, :2, 3])
        az = np.degrees(np.arctan2(rel[..., 1], rel[..., 0]))
        rng = np.linalg.norm(rel, axis=-1)
        return (np.abs(az) <= VIEW_AZ_DEG) & (rng >= VIEW_RANGE_M[0]) & (rng <= VIEW_RANGE_M[1])

    # --- what the scene is ------------------------------------------------------------------
    def nearest_preset(self) -> tuple[str, dict]:
        """The preset this scene differs least from, and the fields that differ (``("reflectors",
        {"radar": "vod"})``): how messages, test ids and reproduce lines name it."""
        def changes(name):
            base = Scene.preset(name)
            return {f.name: getattr(self, f.name) for f in dataclasses.fields(self)
                    if getattr(self, f.name) != getattr(base, f.name)}

        name = min(self.presets(), key=lambda n: len(changes(n)))
        return name, changes(name)

    def python(self) -> str:
        """A Python expression that rebuilds the scene: ``Scene.preset('reflectors', radar='vod')``."""
        name, changes = self.nearest_preset()
        return f"Scene.preset({', '.join([repr(name)] + [f'{k}={v!r}' for k, v in changes.items()])})"

    def describe(self) -> str:
        """One line for messages: ``scene 'reflectors' (speed 8 m/s, yaw rate 0.2 rad/s, ideal radar, 10 frames)``."""
        parts = [f"speed {self.speed:g} m/s", f"yaw rate {self.yaw_rate:g} rad/s", f"{self.radar} radar",
                 f"{self.frames} frames"]
        if self.radar_xyz is not None or self.radar_yaw_deg is not None:
            xyz = tuple(self.T_ego_radar[:3, 3].round(3))
            parts.append(f"radar at {xyz} m, yaw {self.radar_yaw_deg or 0:g} deg")
        if self.layout == "target":
            parts.append(f"target at {tuple(self.target_velocity)} m/s")
        if self.timing != "synchronous":
            parts.append(f"timing {self.timing}")
        if self.odometry != "none":
            parts.append(f"odometry {self.odometry}")
        if self.radar == "vod" or self.odometry != "none":
            parts.append(f"seed {self.seed}")
        return f"scene {self.layout!r} ({', '.join(parts)})"

    @cached_property
    def ego(self):
        """The ego's motion: :class:`radsim.scenario.twist.ConstantTwist` from the origin heading +x."""
        from ..scenario.twist import ConstantTwist

        return ConstantTwist.planar(self.speed, self.yaw_rate)

    @cached_property
    def rig(self):
        """The :class:`~radsim.sensors.rig.SensorRig`: VoD's, or with ``T_camera_radar`` changed so
        that the radar sits level at ``radar_xyz`` with ``radar_yaw_deg``."""
        from ..sensors.rig import SensorRig

        rig = SensorRig()
        if self.radar_xyz is None and self.radar_yaw_deg is None:
            return rig
        xyz = rig.T_ego_radar[:3, 3] if self.radar_xyz is None else np.asarray(self.radar_xyz, float)
        T_ego_radar = make_T(_level_rotation(math.radians(self.radar_yaw_deg or 0.0)), xyz)
        return SensorRig(T_camera_radar=inv_T(rig.T_ego_camera) @ T_ego_radar)

    @property
    def T_ego_radar(self) -> np.ndarray:
        """(4, 4) the radar's mounting on the ego (a calibration constant: pass it to methods
        that need the lever arm, e.g. ``em-vrr``'s ``T_ego_radar=``)."""
        return self.rig.T_ego_radar

    @cached_property
    def timing_config(self):
        from ..sensors.timing import TimingConfig

        return TimingConfig(**TIMINGS[self.timing])

    @cached_property
    def capture_times(self) -> np.ndarray:
        """(frames,) radar capture time of each frame's scan (s): the Clock's schedule
        (``j / 10`` with the synchronous timing)."""
        from ..sensors.timing import Clock

        clock = Clock(self.timing_config, self.seed, 0)
        return np.array([clock.radar_capture_time(j) for j in range(self.frames)])

    @property
    def duration(self) -> float:
        """Seconds from t = 0 to the last delivery tick or radar capture, whichever is later."""
        return max((self.frames - 1) / self.timing_config.lidar_rate_hz, float(self.capture_times[-1]))

    # --- closed-form answers ----------------------------------------------------------------------
    def _frame(self, j: int) -> int:
        if int(j) != j or not 0 <= j < self.frames:
            raise IndexError(f"frame index {j!r} out of range 0..{self.frames - 1}")
        return int(j)

    def expected_T_world_radar(self, j: int) -> np.ndarray:
        """(4, 4) ``exp(t_j xi) @ T_ego_radar``: the radar's pose at frame j's capture."""
        return se3_exp(self.capture_times[self._frame(j)] * self.ego.twist) @ self.T_ego_radar

    def expected_T_world_radar_all(self) -> np.ndarray:
        """(frames, 4, 4) :meth:`expected_T_world_radar` of every frame."""
        return se3_exp(self.capture_times[:, None] * self.ego.twist) @ self.T_ego_radar

    def expected_motion(self, i: int, j: int) -> np.ndarray:
        """(4, 4) ``T_j_i = inv(T_er) @ exp((t_i - t_j) xi) @ T_er``: maps points of scan i's radar
        frame into scan j's (the ego-motion an accumulator composes from scan i to j)."""
        dt = self.capture_times[self._frame(i)] - self.capture_times[self._frame(j)]
        return inv_T(self.T_ego_radar) @ se3_exp(dt * self.ego.twist) @ self.T_ego_radar

    def expected_T_cur_prev(self, j: int) -> np.ndarray:
        """(4, 4) the exact ``T_cur_prev`` of frame j >= 1: :meth:`expected_motion` ``(j - 1, j)``."""
        if self._frame(j) == 0:
            raise IndexError("frame 0 has no previous scan: T_cur_prev starts at frame 1")
        return self.expected_motion(j - 1, j)

    def expected_radar_velocity(self, j: int) -> np.ndarray:
        """(3,) m/s, radar frame: ``R_er^T (v e_x + w e_z x r_er)`` (the same at every frame)."""
        self._frame(j)
        R, r = self.T_ego_radar[:3, :3], self.T_ego_radar[:3, 3]
        return R.T @ (self.ego.velocity + np.cross(self.ego.angular_velocity, r))

    def expected_radar_angular_velocity(self, j: int) -> np.ndarray:
        """(3,) rad/s, radar frame: ``R_er^T (0, 0, w)``."""
        self._frame(j)
        return self.T_ego_radar[:3, :3].T @ self.ego.angular_velocity

    def expected_v_r(self, xyz: np.ndarray, j: int) -> np.ndarray:
        """(N,) radial velocity (m/s, VoD sign) of static points at radar-frame positions ``xyz`` (N, 3)."""
        xyz = np.asarray(xyz, dtype=np.float64).reshape(-1, 3)
        u = xyz / np.linalg.norm(xyz, axis=1, keepdims=True)
        return -(u @ self.expected_radar_velocity(j))

    def target_position(self, t) -> np.ndarray:
        """(T, 3) world position of the target's box bottom centre at times ``t`` (layout ``target``)."""
        t = np.atleast_1d(np.asarray(t, dtype=np.float64))
        v = np.array([*self.target_velocity, 0.0])
        return np.array([*TARGET_START, 0.0]) + t[:, None] * v

    def expected_object_velocity(self, j: int) -> np.ndarray:
        """(3,) the target's velocity over ground in frame j's radar frame (m/s; layout ``target``)."""
        if self.layout != "target":
            raise ValueError(f"scene {self.layout!r} has no target (layout 'target' has)")
        return self.expected_T_world_radar(j)[:3, :3].T @ np.array([*self.target_velocity, 0.0])

    def expected_target_point(self, xyz: np.ndarray, i: int, j: int) -> np.ndarray:
        """(N, 3) where points of the target seen in scan i (radar frame i) are at scan j's capture,
        in scan j's radar frame: carried with the target's constant velocity (what an exact
        dynamic corrector returns)."""
        Ti, Tj = self.expected_T_world_radar(i), self.expected_T_world_radar(j)
        shift = np.array([*self.target_velocity, 0.0]) * (self.capture_times[j] - self.capture_times[i])
        world = np.asarray(xyz, dtype=np.float64) @ Ti[:3, :3].T + Ti[:3, 3] + shift
        return (world - Tj[:3, 3]) @ Tj[:3, :3]

    # --- the simulation -----------------------------------------------------------------------------
    @cached_property
    def _poles(self) -> np.ndarray:
        """(P, 3) world x, y of each pole and its height: rows of poles across the radar's view at
        mid-sequence, staggered so that they do not hide each other."""
        mid = 0.5 * (self.capture_times[0] + self.capture_times[-1])
        T = se3_exp(mid * self.ego.twist) @ self.T_ego_radar
        heading = math.atan2(T[1, 0], T[0, 0])
        near = FIELD_NEAR_M + self.speed * self.duration
        half = math.radians(FIELD_HALF_ANGLE_DEG)
        cols = np.linspace(-half, half, FIELD_COLUMNS)
        mids = 0.5 * (cols[1:] + cols[:-1])
        xy = []
        for row in range(FIELD_ROWS):  # a loop over rows of poles
            r = near + row * FIELD_ROW_STEP_M
            for a in (cols if row % 2 == 0 else mids):
                xy.append(T[:2, 3] + r * np.array([math.cos(heading + a), math.sin(heading + a)]))
        xy = np.array(xy)
        if self.layout == "target":  # keep the target's lane free
            p0 = np.array(TARGET_START)
            d = np.array(self.target_velocity) * (self.capture_times[-1] - min(0.0, self.capture_times[0]))
            s = np.clip(((xy - p0) @ d) / max(float(d @ d), 1e-12), 0.0, 1.0) if d.any() else np.zeros(len(xy))
            xy = xy[np.linalg.norm(xy - (p0 + s[:, None] * d), axis=1) > TARGET_CORRIDOR_M]
        heights = np.resize(np.array(POLE_HEIGHTS_M), len(xy))
        return np.column_stack([xy, heights])

    def _build_target(self, builder):
        """Add the target to ``builder`` (None: a fresh builder that only checks its clearance)."""
        from ..scenario import meshes as M
        from ..scenario.motion import Route, SpeedProfile, Trajectory
        from ..scenario.world import SceneBuilder
        from ..sensors.returns import Material

        if builder is None:
            builder = SceneBuilder(self.ego, self.duration)
        vx, vy = self.target_velocity
        route = Route(TARGET_START, math.atan2(vy, vx), [(1000.0, 0.0)])
        l, w, h = TARGET_SIZE
        mesh = M.PartMesh.build([(M.box((l, w, h), (0.0, 0.0, h / 2)), Material.METAL, M.PART_BODY)])
        return builder.add_actor("Car", TARGET_SIZE, Trajectory(route, SpeedProfile(math.hypot(vx, vy))), mesh)

    def scenario(self):
        """The :class:`radsim.scenario.Scenario` (ground, reflectors, target) with the ego's motion."""
        from ..scenario import meshes as M
        from ..scenario.world import SceneBuilder
        from ..sensors.returns import Material, ReflectingPlane

        b = SceneBuilder(self.ego, self.duration)
        c, g = self.ego.state(0.5 * self.duration).T_world_body[0, :2, 3], GROUND_HALF_SIZE_M
        ground = np.array([[c[0] - g, c[1] - g, 0.0], [c[0] + g, c[1] - g, 0.0], [c[0] + g, c[1] + g, 0.0],
                           [c[0] - g, c[1] + g, 0.0]])
        b.add_triangles(ground, np.array([[0, 1, 2], [0, 2, 3]]), Material.ROAD, "road")
        if self.layout == "wall":
            length = WALL_X_M[1] - WALL_X_M[0]
            T = make_T(t=[0.5 * (WALL_X_M[0] + WALL_X_M[1]), WALL_OFFSET_M, 0.0])
            mesh = M.PartMesh.build([(M.box((length, WALL_THICKNESS_M, WALL_HEIGHT_M), (0, 0, WALL_HEIGHT_M / 2)),
                                      Material.CONCRETE, M.PART_BODY)])
            b.add_static(mesh, T, "facade")
            face = T[:3, 3] - np.array([0.0, WALL_THICKNESS_M / 2, 0.0])
            b.planes.append(ReflectingPlane(point=face, normal=np.array([0.0, -1.0, 0.0]),
                                            center=face + np.array([0.0, 0.0, WALL_HEIGHT_M / 2]),
                                            half_extent=np.array([length / 2, WALL_HEIGHT_M / 2]),
                                            along=np.array([1.0, 0.0, 0.0])))
        else:
            for x, y, h in self._poles:  # a loop over poles (tens)
                pole = M.PartMesh.build([(M.cylinder(POLE_RADIUS_M, h, (0, 0, h / 2), segments=12),
                                          Material.METAL, M.PART_BODY)])
                b.add_static(pole, make_T(t=[x, y, 0.0]), "pole")
        if self.layout == "target" and self._build_target(b) is None:
            raise ConfigError("target_velocity", "the target would come within 0.3 m of the ego")
        return b.build(f"exact-{self.layout}", self.seed, self.duration, self.ego)

    def simulator(self, **options):
        """A :class:`radsim.Simulator` of this scene (``options``: other Simulator keywords)."""
        from ..simulator import Simulator

        return Simulator(self.scenario(), seed=self.seed, frames=self.frames, lidar=self.lidar, radar=self.radar,
                         timing=self.timing_config, odometry=self.odometry, rig=self.rig, **options)

    def simulate(self) -> Frames:
        """All frames, simulated now (``radsim_frames(scene)`` in pytest simulates once per session)."""
        sim = self.simulator()
        return Frames([sim.frame(i) for i in range(len(sim))], Spec("scene", self))


def float32_doppler_bound(frame) -> float:
    """Largest radar-velocity error (m/s) a least-squares fit of ``v_r = -u . v`` on all static
    points of ``frame`` (range > 0.5 m) can have when the data are exact but rounded to float32.

    With the ideal radar every static point satisfies ``v_r = -u . v`` exactly; the columns round
    x, y, z and ``v_r`` to float32, leaving residuals ``r = b - H v_true`` (``H = -U``, one unit
    direction per row, from the rounded positions). The least-squares solution differs from the
    truth by ``(H^T H)^-1 H^T r``, whose norm is at most ``|r| / sigma_min(H)``: this bound,
    computed from the frame itself (its truth gives ``v_true`` and which points are static).
    """
    xyz = frame.observation.radar[:, :3].astype(np.float64)
    v_r = frame.observation.radar[:, 4].astype(np.float64)
    rng = np.linalg.norm(xyz, axis=1)
    keep = (frame.truth.radar_instance == STATIC) & (rng > 0.5)
    H = -xyz[keep] / rng[keep, None]
    r = v_r[keep] - H @ frame.truth.radar_velocity
    sigma_min = np.linalg.svd(H, compute_uv=False)[-1]
    return float(np.linalg.norm(r) / sigma_min)


def reflectors(**changes) -> Scene:
    """``Scene.preset("reflectors", **changes)``: a gentle left curve (8 m/s, 0.2 rad/s) through a field of poles."""
    return Scene.preset("reflectors", **changes)


def straight(**changes) -> Scene:
    """``Scene.preset("straight", **changes)``: straight ahead at 8 m/s through the field of poles."""
    return Scene.preset("straight", **changes)


def wall(**changes) -> Scene:
    """``Scene.preset("wall", **changes)``: past a wall on the left at 8 m/s, curving away (-0.1 rad/s)."""
    return Scene.preset("wall", **changes)


def rotation(**changes) -> Scene:
    """``Scene.preset("rotation", **changes)``: turning in place about the rear axle at 0.5 rad/s."""
    return Scene.preset("rotation", **changes)


def target(**changes) -> Scene:
    """``Scene.preset("target", **changes)``: one car ahead in the next lane at 12 m/s, the ego at 8 m/s."""
    return Scene.preset("target", **changes)


def mounted(**changes) -> Scene:
    """``Scene.preset("mounted", **changes)``: a corner radar at (3.6, -0.8, 0.5) m, yawed -35 deg."""
    return Scene.preset("mounted", **changes)


def lever_arm(**changes) -> Scene:
    """``Scene.preset("lever-arm", **changes)``: a level radar at (1.5, 0.6, 1.2) m, turning at 0.5 rad/s."""
    return Scene.preset("lever-arm", **changes)


__all__ = ["LAYOUTS", "TARGET_TRACK_ID", "TIMINGS", "Scene", "float32_doppler_bound", "lever_arm", "mounted",
           "reflectors", "rotation", "straight", "target", "wall"]
