"""The estimator interface shared by every ego-motion method, and the motion helpers they reuse.

An estimator turns observations, in order, into one :class:`EgoEstimate` per frame: the radar's
relative motion ``T_cur_prev`` (maps points of the previous radar scan's frame into the current
one's), or ``None`` with a reason. Methods read :class:`radsim.frame.Observation` only; a
:class:`radsim.frame.Frame` handed to them is reduced to its observation at the door, so no
method can read the truth by accident (only :class:`accumulate.ego.oracle.OracleEgo` reads it).
"""
from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np
from scipy.spatial.transform import RigidTransform

from radsim.frame import Observation
from radsim.geometry import inv_T

NOMINAL_INTERVAL = 0.1  #: VoD's delivery period (s): frames follow the 10 Hz lidar


@dataclass
class EgoEstimate:
    """One frame's result.

    ``T_cur_prev``: (4, 4) radar-frame motion from the previous scan to this one, or ``None``.
    ``reason``: why there is no motion (``"first frame"``, ``"too few static points"``, ...).
    ``velocity``: the radar's own velocity (m/s, radar frame) at this scan, where the method
    measures it (Doppler methods), else ``None``. ``info``: method-specific diagnostics.
    """

    T_cur_prev: np.ndarray | None
    reason: str | None = None
    velocity: np.ndarray | None = None
    info: dict = field(default_factory=dict)

    @property
    def ok(self) -> bool:
        return self.T_cur_prev is not None


def as_observation(item) -> Observation:
    """Accept an Observation or a Frame; hand the method the observation only."""
    return getattr(item, "observation", item)


def radar_interval(prev: Observation, cur: Observation, nominal: float = NOMINAL_INTERVAL) -> tuple[float, str]:
    """Time between the two radar scans and where it came from.

    The radar's own capture stamps when both observations expose them (``"radar capture"``),
    else the nominal delivery interval (``"nominal"``). VoD does not expose capture stamps, so on
    VoD-like data every frame gets the nominal 0.1 s although the scans are 77 or 154 ms apart.
    """
    if prev.radar_timestamp is not None and cur.radar_timestamp is not None:
        dt = float(cur.radar_timestamp) - float(prev.radar_timestamp)
        if np.isfinite(dt) and dt > 0:
            return dt, "radar capture"
    return float(nominal), "nominal"


def retime_factor(prev: Observation, cur: Observation) -> float | None:
    """Ratio (radar capture interval) / (delivery interval), or None when capture stamps are hidden.

    Motion measured between delivery ticks (odometry poses, lidar sweeps) becomes radar motion by
    scaling its twist with this factor (exact for a constant twist over the two intervals).
    """
    if prev.radar_timestamp is None or cur.radar_timestamp is None:
        return None
    d_tick = float(cur.timestamp) - float(prev.timestamp)
    d_radar = float(cur.radar_timestamp) - float(prev.radar_timestamp)
    if not (np.isfinite(d_tick) and np.isfinite(d_radar)) or d_tick <= 0 or d_radar <= 0:
        return None
    return d_radar / d_tick


def scale_motion(T: np.ndarray, factor: float) -> np.ndarray:
    """``exp(factor * log(T))``: the same constant twist applied for ``factor`` times as long."""
    xi = RigidTransform.from_matrix(T).as_exp_coords()
    return RigidTransform.from_exp_coords(xi * factor).as_matrix()


def se3_exp(rotvec: np.ndarray, rho: np.ndarray) -> np.ndarray:
    """SE(3) exponential of one twist (closed form; same as ``RigidTransform.from_exp_coords``)."""
    th2 = float(rotvec @ rotvec)
    K = np.array([[0.0, -rotvec[2], rotvec[1]], [rotvec[2], 0.0, -rotvec[0]], [-rotvec[1], rotvec[0], 0.0]])
    K2 = K @ K
    if th2 < 1e-12:  # Taylor: error O(theta^4)
        a, b, c = 1.0 - th2 / 6.0, 0.5 - th2 / 24.0, 1.0 / 6.0 - th2 / 120.0
    else:
        th = np.sqrt(th2)
        a, b, c = np.sin(th) / th, (1.0 - np.cos(th)) / th2, (th - np.sin(th)) / (th2 * th)
    T = np.eye(4)
    T[:3, :3] = np.eye(3) + a * K + b * K2
    T[:3, 3] = (np.eye(3) + b * K + c * K2) @ rho
    return T


def motion_from_twist(v: np.ndarray, w: np.ndarray, dt: float) -> np.ndarray:
    """``T_cur_prev`` of a sensor moving with a constant body twist for ``dt`` seconds.

    ``v`` (m/s) and ``w`` (rad/s) are the sensor's linear and angular velocity in its own frame.
    Its pose after ``dt`` in the old frame is ``T_prev_cur = exp(dt [w, v])``; we return the inverse.
    """
    return inv_T(se3_exp(np.asarray(w, float) * dt, np.asarray(v, float) * dt))


def sensor_in_vehicle(T_ego_sensor: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Rotation ``R_ego_sensor`` and the sensor's position in the ego frame (the lever arm)."""
    T_ego_sensor = np.asarray(T_ego_sensor, float)
    return T_ego_sensor[:3, :3], T_ego_sensor[:3, 3]


def default_T_ego_radar() -> np.ndarray:
    """The VoD rig's radar mounting relative to the rear axle (a calibration constant, not truth)."""
    from radsim.sensors.rig import SensorRig

    return SensorRig().T_ego_radar


class EgoEstimator:
    """Base class: causal, streaming estimators over consecutive pairs of observations.

    Subclasses implement :meth:`prepare` (per-frame work kept for the next pair, e.g. a
    preprocessed cloud or a velocity fit) and :meth:`estimate` (the pair). The base class handles
    the first frame of each sequence, the reduction of frames to observations and the final
    finite-ness guard (an estimator never returns NaN).
    """

    name = "base"
    causal = True

    def __init__(self) -> None:
        self.reset()

    def reset(self) -> None:
        """Forget the past (start of a new sequence)."""
        self._prev: Observation | None = None
        self._prev_state = None

    def prepare(self, obs: Observation):
        return None

    def first_frame(self, obs: Observation, state) -> EgoEstimate:
        return EgoEstimate(None, "first frame")

    def estimate(self, prev: Observation, cur: Observation, prev_state, cur_state) -> EgoEstimate:
        raise NotImplementedError

    def update(self, obs) -> EgoEstimate:
        """Process the next observation of the stream; returns the motion from the previous one."""
        obs = as_observation(obs)
        state = self.prepare(obs)
        prev, prev_state = self._prev, self._prev_state
        self._prev, self._prev_state = obs, state
        if prev is None or prev.sequence != obs.sequence:
            return self.first_frame(obs, state)
        return finite_or_none(self.estimate(prev, obs, prev_state, state))

    def estimate_sequence(self, observations) -> list[EgoEstimate]:
        """All frames of one sequence (or several, in order); resets first."""
        self.reset()
        return [self.update(o) for o in observations]


def finite_or_none(est: EgoEstimate) -> EgoEstimate:
    if est.T_cur_prev is not None and not np.all(np.isfinite(est.T_cur_prev)):
        return EgoEstimate(None, "non-finite result", None, est.info)
    if est.velocity is not None and not np.all(np.isfinite(est.velocity)):
        est.velocity = None
    return est
