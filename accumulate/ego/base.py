"""The contract of every ego-motion estimator, and the motion helpers the built-in ones share.

An estimator turns the frames of a sequence, in order, into one :class:`EgoEstimate` per frame:
the radar's relative motion ``T_cur_prev`` or ``None`` with a reason. :class:`EgoEstimator`
states the contract (write a plug-in against it, ``docs/plugins.md``); :class:`PairwiseEstimator`
is the usual shape, a motion from each consecutive pair of scans. Methods read
:class:`radsim.frame.Observation` only: a :class:`radsim.frame.Frame` handed to one is reduced to
its observation at the door, so no method reads the truth by accident. Methods that read it on
purpose (the oracle, the upper bound of every table) say so with ``reads_truth = True`` and are
then handed whole Frames.
"""
from __future__ import annotations

import abc
from dataclasses import dataclass, field

import numpy as np

from radsim.frame import Observation
from radsim.geometry import inv_T, se3_exp

from ..registry import Capabilities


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


def motion_from_twist(v: np.ndarray, w: np.ndarray, dt: float) -> np.ndarray:
    """``T_cur_prev`` of a sensor moving with a constant body twist for ``dt`` seconds.

    ``v`` (m/s) and ``w`` (rad/s) are the sensor's linear and angular velocity in its own frame.
    Its pose after ``dt`` in the old frame is ``T_prev_cur = exp(dt [w, v])``; we return the inverse.
    """
    return inv_T(se3_exp(np.concatenate([np.asarray(w, float) * dt, np.asarray(v, float) * dt])))


def sensor_in_vehicle(T_ego_sensor: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Rotation ``R_ego_sensor`` and the sensor's position in the ego frame (the lever arm)."""
    T_ego_sensor = np.asarray(T_ego_sensor, float)
    return T_ego_sensor[:3, :3], T_ego_sensor[:3, 3]


def default_T_ego_radar() -> np.ndarray:
    """The VoD rig's radar mounting relative to the rear axle (a calibration constant, not truth)."""
    from radsim.sensors.rig import SensorRig

    return SensorRig().T_ego_radar


class EgoEstimator(Capabilities, abc.ABC):
    """An ego-motion estimator: frames of a sequence in, one :class:`EgoEstimate` per frame out.

    Input: :class:`radsim.frame.Observation` objects of one or more sequences, in order
    (``Observation.sequence`` changes at a sequence start; a method must not carry state across).
    An observation holds the radar scan (``radar``: (N, 7) float32 VoD columns x, y, z (m, radar
    frame), RCS (dBsm), ``v_r`` (m/s, negative approaching), ``v_r_compensated``, time), the lidar
    sweep or None (``lidar``: (M, 4), lidar frame), ``calib`` (``T_camera_radar``, ...),
    odometry ``poses`` at the delivery tick, ``labels`` (boxes in the radar frame), the delivery
    ``timestamp`` (s) and, where the data exposes it, the radar's own ``radar_timestamp`` (s).

    Output per frame: ``EgoEstimate.T_cur_prev``, a (4, 4) float64 rigid motion that maps points
    of the previous radar scan's frame into the current scan's radar frame (metres, radians),
    or None with a ``reason`` (always None with ``"first frame"`` at a sequence start). The exact
    answer it is scored against is ``inv(T_world_radar(t_cur)) @ T_world_radar(t_prev)`` at the
    two radar capture times. Never NaN: return None and say why.

    Implement :meth:`update` (one frame in, its estimate out; causal) or subclass
    :class:`PairwiseEstimator` and implement ``estimate(prev, cur, ...)``. A method that needs
    future frames sets ``causal = False`` and overrides :meth:`estimate_sequence` instead.
    :meth:`reset` forgets everything (it is called before each :meth:`estimate_sequence`).

    Capabilities (:class:`accumulate.registry.Capabilities`): ``name``, ``needs_lidar``,
    ``reads_truth`` (then it is handed Frames with ``.truth``), ``causal`` (streaming with
    :meth:`update` and ``Accumulator(ego=...)`` need it).
    """

    def __init__(self) -> None:
        self.reset()

    def reset(self) -> None:
        """Forget the past (start of a new sequence)."""

    @abc.abstractmethod
    def update(self, item) -> EgoEstimate:
        """The estimate of the next frame of the stream (an Observation, or a Frame for truth readers)."""

    def estimate_sequence(self, items) -> list[EgoEstimate]:
        """All frames of one sequence (or several, in order); resets first."""
        self.reset()
        return [self.update(o) for o in items]

    def check_causal(self) -> None:
        """Raise if this method cannot stream (``causal = False``): it needs future frames."""
        if not self.causal:
            raise ValueError(f"{self.name or type(self).__name__} is not causal (it needs future frames): "
                             "run it with estimate_sequence(), not update() or Accumulator(ego=...)")


class PairwiseEstimator(EgoEstimator):
    """An estimator that finds the motion between each pair of consecutive scans.

    Implement :meth:`estimate` (the pair) and, where per-scan work can be kept for the next pair
    (a preprocessed cloud, a velocity fit), :meth:`prepare`. The base class handles the first
    frame of each sequence, the reduction of frames to observations and the finiteness guard.
    """

    def reset(self) -> None:
        self._prev = None
        self._prev_state = None

    def prepare(self, obs: Observation):
        """Per-scan work, kept as ``prev_state`` / ``cur_state`` (default None)."""
        return None

    def first_frame(self, obs: Observation, state) -> EgoEstimate:
        """The estimate at a sequence start (no motion)."""
        return EgoEstimate(None, "first frame")

    @abc.abstractmethod
    def estimate(self, prev: Observation, cur: Observation, prev_state, cur_state) -> EgoEstimate:
        """``T_cur_prev`` from the previous scan ``prev`` to the current one ``cur``."""

    def update(self, item) -> EgoEstimate:
        obs = item if self.reads_truth else as_observation(item)
        state = self.prepare(obs)
        prev, prev_state = self._prev, self._prev_state
        self._prev, self._prev_state = obs, state
        if prev is None or prev.sequence != obs.sequence:
            return self.first_frame(obs, state)
        return finite_or_none(self.estimate(prev, obs, prev_state, state))


def finite_or_none(est: EgoEstimate) -> EgoEstimate:
    if est.T_cur_prev is not None and not np.all(np.isfinite(est.T_cur_prev)):
        return EgoEstimate(None, "non-finite result", None, est.info)
    if est.velocity is not None and not np.all(np.isfinite(est.velocity)):
        est.velocity = None
    return est
