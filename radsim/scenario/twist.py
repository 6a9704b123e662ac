"""Motion with a constant body twist: the mover whose exact answers follow in closed form.

A rigid body whose velocity and angular velocity are constant *in its own frame* moves on a
screw; in the plane (yaw rate only) on a circle, or straight when the yaw rate is zero, or turns
in place when the speed is zero::

    T_world_body(t) = T_world_body(0) @ exp(t * xi),    xi = [angular_velocity, velocity]  (body frame)

so the relative motion between any two instants is ``exp((t_b - t_a) * xi)`` whatever ``t_a``,
and a sensor mounted on the body at ``T_body_sensor`` moves by
``inv(T_body_sensor) @ exp((t_a - t_b) * xi) @ T_body_sensor`` from ``t_a`` to ``t_b``: the
closed forms :mod:`radsim.testing.scenes` checks methods against. :class:`ConstantTwist` has the
interface a scenario's ego (and :mod:`radsim.scenario.clearance`) use: ``state(t) ->
MotionState``, vectorised over ``t``.
"""
from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from ..geometry import make_T, se3_exp
from .motion import MotionState


@dataclass
class ConstantTwist:
    """A mover with a constant body twist, from the pose ``start`` at ``t = 0``.

    Args:
        velocity: (3,) linear velocity of the body origin in the body frame (m/s); ``(v, 0, 0)``
            drives forward without side slip (the rear axle of a car).
        angular_velocity: (3,) angular velocity in the body frame (rad/s); ``(0, 0, w)`` is a yaw rate.
        start: (4, 4) ``T_world_body`` at ``t = 0`` (identity by default).

    ``state(t)`` is exact: the pose is the closed-form SE(3) exponential, the velocity
    ``R(t) @ velocity`` and the angular velocity ``R(t) @ angular_velocity`` (world frame) are its
    exact time derivatives; the speed is ``|velocity|``, the acceleration 0, the station
    ``|velocity| * |t|``. Times may be negative (the motion extends backwards).
    """

    velocity: np.ndarray = field(default_factory=lambda: np.zeros(3))
    angular_velocity: np.ndarray = field(default_factory=lambda: np.zeros(3))
    start: np.ndarray = field(default_factory=lambda: np.eye(4))

    def __post_init__(self):
        self.velocity = np.asarray(self.velocity, dtype=np.float64).reshape(3)
        self.angular_velocity = np.asarray(self.angular_velocity, dtype=np.float64).reshape(3)
        self.start = np.asarray(self.start, dtype=np.float64)
        if not (np.all(np.isfinite(self.velocity)) and np.all(np.isfinite(self.angular_velocity))):
            raise ValueError(f"ConstantTwist: velocity and angular_velocity must be finite, got "
                             f"{self.velocity.tolist()}, {self.angular_velocity.tolist()}")
        R = self.start[:3, :3] if self.start.shape == (4, 4) else None
        if R is None or not np.all(np.isfinite(self.start)) or np.abs(R @ R.T - np.eye(3)).max() > 1e-9 \
                or np.linalg.det(R) <= 0 or not np.array_equal(self.start[3], [0.0, 0.0, 0.0, 1.0]):
            raise ValueError("ConstantTwist: start must be a rigid 4 x 4 transform (T_world_body at t = 0)")

    @classmethod
    def planar(cls, speed: float = 0.0, yaw_rate: float = 0.0, x: float = 0.0, y: float = 0.0,
               heading: float = 0.0) -> "ConstantTwist":
        """Forward ``speed`` (m/s) and ``yaw_rate`` (rad/s, left positive) in the ground plane, from
        ``(x, y)`` with ``heading`` (rad): a circle of radius ``speed / yaw_rate``."""
        c, s = np.cos(heading), np.sin(heading)
        start = make_T(np.array([[c, -s, 0.0], [s, c, 0.0], [0.0, 0.0, 1.0]]), [x, y, 0.0])
        return cls(np.array([speed, 0.0, 0.0]), np.array([0.0, 0.0, yaw_rate]), start)

    @property
    def twist(self) -> np.ndarray:
        """(6,) ``[angular_velocity, velocity]`` (body frame): the order of :func:`radsim.geometry.se3_exp`."""
        return np.concatenate([self.angular_velocity, self.velocity])

    def relative_motion(self, t_from, t_to) -> np.ndarray:
        """``T_from_to = inv(T_world_body(t_from)) @ T_world_body(t_to) = exp((t_to - t_from) xi)``."""
        dt = np.asarray(t_to, dtype=np.float64) - np.asarray(t_from, dtype=np.float64)
        return se3_exp(dt[..., None] * self.twist)

    def state(self, t) -> MotionState:
        """Exact pose and twist at times ``t`` (scalar or array): one row per time."""
        t = np.atleast_1d(np.asarray(t, dtype=np.float64))
        T = self.start @ se3_exp(t[:, None] * self.twist)
        R = T[:, :3, :3]
        speed = float(np.linalg.norm(self.velocity))
        return MotionState(T, R @ self.velocity, R @ self.angular_velocity, np.full(len(t), speed),
                           np.zeros(len(t)), speed * np.abs(t))


__all__ = ["ConstantTwist"]
