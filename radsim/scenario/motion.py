"""Continuous-time motion with exact poses and twists at any time ``t``.

Every mover (ego, car, cyclist, pedestrian) follows a :class:`Route` (a planar centreline made of
smooth turns) at a lateral offset ``d(s)`` from it, advancing along the route's station ``s(t)``
given by a :class:`SpeedProfile`. All derivatives are analytic, so the twist returned with a pose
is the exact time derivative of that pose (checked against finite differences in the tests).

Smoothness: turns and speed changes use the smoothstep ``h(x) = 3x^2 - 2x^3``, so heading,
curvature-free ends, speed and acceleration are continuous (curvature and acceleration start and
end at zero, as with clothoid transitions).
"""
from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

_GL_X, _GL_W = np.polynomial.legendre.leggauss(24)  # exact for polynomials of degree <= 47


def _smoothstep(x):
    x = np.clip(x, 0.0, 1.0)
    return x * x * (3.0 - 2.0 * x), 6.0 * x * (1.0 - x), 6.0 - 12.0 * x  # h, h', h''


@dataclass
class SpeedProfile:
    """Speed along the route: ``v0`` until the first change, then smooth changes.

    ``changes`` is a list of ``(t_start, duration, v_end)`` with non-overlapping, increasing
    windows and ``t_start >= 0``; speeds are >= 0 (nobody reverses). The station ``s(t)`` is the
    exact integral of ``v``, with ``s(0) = 0``; before ``t = 0`` the speed is ``v0``.
    """

    v0: float
    changes: list[tuple[float, float, float]] = field(default_factory=list)

    def __post_init__(self):
        if self.v0 < 0:
            raise ValueError(f"SpeedProfile: v0 must be >= 0, got {self.v0}")
        t_prev = 0.0
        for t0, dur, v in self.changes:
            if t0 < t_prev or dur <= 0 or v < 0:
                raise ValueError(
                    "SpeedProfile: changes must be (t_start >= previous end, duration > 0, v_end >= 0) "
                    f"in increasing order; got {self.changes}")
            t_prev = t0 + dur
        # knots: (t, v, s) at the start of each change and at its end
        self._t0 = np.array([c[0] for c in self.changes])
        self._dur = np.array([c[1] for c in self.changes])
        self._v_end = np.array([c[2] for c in self.changes])
        v_start = np.concatenate([[self.v0], self._v_end[:-1]]) if self.changes else np.zeros(0)
        self._v_start = v_start
        s_start, s = [], 0.0
        t = 0.0
        for i in range(len(self.changes)):
            s += v_start[i] * (self._t0[i] - t)  # constant-speed stretch before change i
            s_start.append(s)
            s += self._dur[i] * (v_start[i] + 0.5 * (self._v_end[i] - v_start[i]))  # integral of h = 1/2
            t = self._t0[i] + self._dur[i]
        self._s_start = np.array(s_start)

    def evaluate(self, t):
        """Station ``s``, speed ``v``, acceleration ``a`` and jerk ``j`` at times ``t``."""
        t = np.asarray(t, dtype=np.float64)
        if not self.changes:
            z = np.zeros_like(t)
            return self.v0 * t, np.full_like(t, self.v0), z, z
        # index of the last change starting at or before t (-1: before the first)
        i = np.searchsorted(self._t0, t, side="right") - 1
        before = i < 0
        ic = np.clip(i, 0, None)
        t0, dur, vs, ve, s0 = self._t0[ic], self._dur[ic], self._v_start[ic], self._v_end[ic], self._s_start[ic]
        x = (t - t0) / dur
        inside = (x >= 0) & (x <= 1)
        xc = np.clip(x, 0.0, 1.0)
        h, dh, ddh = _smoothstep(xc)
        dv = ve - vs
        # inside a change: s = s0 + dur * (vs x + dv (x^3 - x^4 / 2))
        s_in = s0 + dur * (vs * xc + dv * (xc ** 3 - 0.5 * xc ** 4))
        s_after = s0 + dur * (vs + 0.5 * dv) + ve * (t - t0 - dur)
        s = np.where(inside, s_in, s_after)
        v = np.where(inside, vs + dv * h, ve)
        a = np.where(inside, dv * dh / dur, 0.0)
        j = np.where(inside, dv * ddh / dur ** 2, 0.0)
        # before the first change: constant v0 from s(0) = 0
        s = np.where(before, self.v0 * t, s)
        v = np.where(before, self.v0, v)
        a = np.where(before, 0.0, a)
        j = np.where(before, 0.0, j)
        return s, v, a, j


@dataclass
class Route:
    """A planar centreline: start pose, then segments ``(length, heading_change)``.

    Within a segment the heading changes by smoothstep in arc length (``heading_change = 0`` is a
    straight). Beyond both ends the route continues straight. Positions are exact integrals of the
    unit tangent (24-point Gauss-Legendre per segment: error ~1e-13 m).
    """

    start: tuple[float, float] = (0.0, 0.0)
    heading: float = 0.0
    segments: list[tuple[float, float]] = field(default_factory=lambda: [(1000.0, 0.0)])

    def __post_init__(self):
        if not self.segments or any(L <= 0 for L, _ in self.segments):
            raise ValueError(f"Route: segments must be a non-empty list of (length > 0, dpsi); got {self.segments}")
        self._L = np.array([s[0] for s in self.segments], dtype=np.float64)
        self._dpsi = np.array([s[1] for s in self.segments], dtype=np.float64)
        self._s0 = np.concatenate([[0.0], np.cumsum(self._L)[:-1]])
        self._psi0 = self.heading + np.concatenate([[0.0], np.cumsum(self._dpsi)[:-1]])
        self.length = float(self._L.sum())
        # positions at segment starts (and the end)
        p = [np.array(self.start, dtype=np.float64)]
        for k in range(len(self._L)):
            p.append(p[-1] + self._integral(np.array([k]), np.array([self._L[k]]))[0])
        self._p0 = np.array(p)

    def _heading_in(self, k, u):
        """Heading, curvature and d(curvature)/ds at local arc length ``u`` in segment ``k``."""
        L, dpsi = self._L[k], self._dpsi[k]
        h, dh, ddh = _smoothstep(u / L)
        return self._psi0[k] + dpsi * h, dpsi * dh / L, dpsi * ddh / L ** 2

    def _integral(self, k, u):
        """Integral of the unit tangent over [0, u] of segment k, vectorised over (k, u)."""
        nodes = 0.5 * u[:, None] * (_GL_X[None, :] + 1.0)
        psi = self._heading_in(k[:, None], nodes)[0]
        w = 0.5 * u[:, None] * _GL_W[None, :]
        return np.stack([(w * np.cos(psi)).sum(1), (w * np.sin(psi)).sum(1)], axis=-1)

    def evaluate(self, s):
        """Position (N, 2), heading, curvature and d(curvature)/ds at stations ``s``."""
        s = np.atleast_1d(np.asarray(s, dtype=np.float64))
        k = np.clip(np.searchsorted(self._s0, s, side="right") - 1, 0, len(self._L) - 1)
        u = s - self._s0[k]
        over = u > self._L[k]  # beyond the route end: straight continuation
        under = u < 0  # before the start
        u_in = np.clip(u, 0.0, self._L[k])
        psi, kappa, dkappa = self._heading_in(k, u_in)
        p = self._p0[k] + self._integral(k, u_in)
        extra = np.where(over, u - self._L[k], np.where(under, u, 0.0))
        p = p + extra[:, None] * np.stack([np.cos(psi), np.sin(psi)], -1)
        straight = over | under
        kappa = np.where(straight, 0.0, kappa)
        dkappa = np.where(straight, 0.0, dkappa)
        return p, psi, kappa, dkappa

    def frame_at(self, s, d):
        """World xy and heading of the point at station ``s``, lateral offset ``d`` (left +)."""
        p, psi, _, _ = self.evaluate(s)
        n = np.stack([-np.sin(psi), np.cos(psi)], -1)
        return p + np.asarray(d, dtype=np.float64)[..., None] * n, psi


@dataclass
class LateralProfile:
    """Lateral offset from the route as a function of station: ``d0`` then smooth shifts.

    ``shifts`` is a list of ``(s_start, length, d_end)`` (lane changes), increasing in ``s``.
    """

    d0: float = 0.0
    shifts: list[tuple[float, float, float]] = field(default_factory=list)

    def evaluate(self, s):
        s = np.asarray(s, dtype=np.float64)
        d = np.full_like(s, self.d0)
        dd = np.zeros_like(s)
        ddd = np.zeros_like(s)
        d_prev = self.d0
        for s0, L, d_end in self.shifts:  # a handful of lane changes, not a loop over points
            x = (s - s0) / L
            h, dh, ddh = _smoothstep(x)
            inside = (x >= 0) & (x <= 1)
            d = np.where(x >= 0, d_prev + (d_end - d_prev) * h, d)
            dd = np.where(inside, (d_end - d_prev) * dh / L, dd)
            ddd = np.where(inside, (d_end - d_prev) * ddh / L ** 2, ddd)
            d_prev = d_end
        return d, dd, ddd


@dataclass
class MotionState:
    """Exact state of a rigid mover at times t (leading axis T)."""

    T_world_body: np.ndarray  # (T, 4, 4)
    velocity: np.ndarray  # (T, 3) world velocity of the body origin
    angular_velocity: np.ndarray  # (T, 3) world frame
    speed: np.ndarray  # (T,) along-track speed of the body origin
    accel: np.ndarray  # (T,) longitudinal acceleration (dv/dt)
    station: np.ndarray  # (T,) distance travelled along the path (for wheels and gait)


@dataclass
class Trajectory:
    """A mover on a route: ``s(t) = s_start + direction * profile.s(t)``, offset ``lateral.d(s)``.

    ``direction=-1`` drives the route backwards (oncoming traffic). ``pitch_gain`` (rad per m/s^2
    of longitudinal acceleration) and ``roll_gain`` (rad per m/s^2 of lateral acceleration) give
    the ego body's small pitch/roll response; both 0 for actors. Body frame: x along the motion,
    y left, z up, origin on the ground on the path.
    """

    route: Route
    profile: SpeedProfile
    s_start: float = 0.0
    lateral: LateralProfile = field(default_factory=LateralProfile)
    direction: int = 1
    pitch_gain: float = 0.0
    roll_gain: float = 0.0

    def _station(self, t):
        sig, v_sig, a_sig, _ = self.profile.evaluate(t)
        sgn = float(self.direction)
        return self.s_start + sgn * sig, sgn * v_sig, sgn * a_sig, np.abs(sig)

    def state(self, t) -> MotionState:
        """Exact pose and twist at times ``t`` (scalar or array)."""
        t = np.atleast_1d(np.asarray(t, dtype=np.float64))
        s, sdot, sddot, travelled = self._station(t)
        lat = self.lateral.evaluate(s)
        back = np.full(len(t), self.direction < 0)
        if not (self.pitch_gain or self.roll_gain):
            return _kinematics(self.route, s, sdot, sddot, travelled, lat, back)
        # pitch/roll response; their rates need third derivatives of the path, so take a
        # fourth-order central difference of the analytic accelerations (error ~1e-12 rad/s),
        # evaluating the five time offsets in one vectorised call
        h = 1e-4
        n = len(t)
        t5 = np.concatenate([t, t - 2 * h, t - h, t + h, t + 2 * h])
        s5, sdot5, sddot5, trav5 = self._station(t5)
        m5 = _kinematics(self.route, s5, sdot5, sddot5, trav5, self.lateral.evaluate(s5), np.tile(back, 5))
        pitch5 = -self.pitch_gain * m5.accel
        roll5 = self.roll_gain * m5.speed * m5.angular_velocity[:, 2]
        m = MotionState(m5.T_world_body[:n], m5.velocity[:n], m5.angular_velocity[:n], m5.speed[:n],
                        m5.accel[:n], m5.station[:n])
        pitch, roll = pitch5[:n], roll5[:n]
        p_2, p_1, p1, p2 = (pitch5[k * n:(k + 1) * n] for k in range(1, 5))
        r_2, r_1, r1, r2 = (roll5[k * n:(k + 1) * n] for k in range(1, 5))
        k = 1.0 / (12.0 * h)
        pitch_rate, roll_rate = k * (p_2 - 8 * p_1 + 8 * p1 - p2), k * (r_2 - 8 * r_1 + 8 * r1 - r2)
        yaw = np.arctan2(m.T_world_body[:, 1, 0], m.T_world_body[:, 0, 0])
        yaw_rate = m.angular_velocity[:, 2]
        cy, sy = np.cos(yaw), np.sin(yaw)
        cp, sp = np.cos(pitch), np.sin(pitch)
        cr, sr = np.cos(roll), np.sin(roll)
        # R = Rz(yaw) Ry(pitch) Rx(roll); omega = yaw' e_z + pitch' Rz e_y + roll' Rz Ry e_x
        R = m.T_world_body[:, :3, :3]
        R[:, 0, 0], R[:, 0, 1], R[:, 0, 2] = cy * cp, cy * sp * sr - sy * cr, cy * sp * cr + sy * sr
        R[:, 1, 0], R[:, 1, 1], R[:, 1, 2] = sy * cp, sy * sp * sr + cy * cr, sy * sp * cr - cy * sr
        R[:, 2, 0], R[:, 2, 1], R[:, 2, 2] = -sp, cp * sr, cp * cr
        m.angular_velocity[:] = np.stack([-pitch_rate * sy + roll_rate * cy * cp,
                                          pitch_rate * cy + roll_rate * sy * cp,
                                          yaw_rate - roll_rate * sp], -1)
        return m


def _kinematics(route: Route, s, sdot, sddot, travelled, lateral, backwards) -> MotionState:
    """Planar pose and twist of movers at stations ``s`` on one route (vectorised over rows)."""
    d, dd, ddd = lateral
    p, psi, kap, dkap = route.evaluate(s)
    # offset curve q(s) = p(s) + d(s) n(s): tangent q' = (1 - d kappa) t + d' n
    a_t = 1.0 - d * kap
    a_n = dd
    g = np.hypot(a_t, a_n)
    cos_p, sin_p = np.cos(psi), np.sin(psi)
    n_rows = len(s)
    q = p + d[:, None] * np.stack([-sin_p, cos_p], -1)
    vel = np.zeros((n_rows, 3))
    vel[:, 0] = sdot * (a_t * cos_p - a_n * sin_p)
    vel[:, 1] = sdot * (a_t * sin_p + a_n * cos_p)
    # heading of motion: psi + atan2(d', 1 - d kappa) (+ pi when driving the route backwards)
    yaw = psi + np.arctan2(a_n, a_t) + np.where(backwards, np.pi, 0.0)
    da_t = -(dd * kap + d * dkap)
    yaw_rate = (kap + (a_t * ddd - a_n * da_t) / g ** 2) * sdot
    speed = np.abs(sdot) * g
    accel = np.sign(sdot) * sddot * g + np.abs(sdot) * sdot * (a_t * da_t + a_n * ddd) / g
    cy, sy = np.cos(yaw), np.sin(yaw)
    T = np.zeros((n_rows, 4, 4))
    T[:, 0, 0], T[:, 0, 1], T[:, 1, 0], T[:, 1, 1] = cy, -sy, sy, cy
    T[:, 2, 2] = T[:, 3, 3] = 1.0
    T[:, :2, 3] = q
    omega = np.zeros((n_rows, 3))
    omega[:, 2] = yaw_rate
    return MotionState(T, vel, omega, speed, accel, travelled)


def states_at(trajectories: list[Trajectory], t: float) -> MotionState:
    """State of many planar movers (no pitch/roll) at one time, one row each, batched per route."""
    return states_at_times(trajectories, [t])[0]


def states_at_times(trajectories: list[Trajectory], times) -> list[MotionState]:
    """:func:`states_at` at several times, one state per time, in one batched evaluation.

    The per-mover work is scalar-sized numpy calls whose cost does not depend on the number of
    times, so evaluating a frame's radar and lidar instants together costs about one call.
    """
    tt = np.asarray(times, dtype=np.float64).reshape(-1)
    n_t, n = len(tt), len(trajectories)
    outs = [MotionState(np.zeros((n, 4, 4)), np.zeros((n, 3)), np.zeros((n, 3)), np.zeros(n), np.zeros(n),
                        np.zeros(n)) for _ in range(n_t)]
    if n == 0:
        return outs
    rows = np.zeros((5, n, n_t))  # s, sdot, sddot, travelled, backwards
    lat = np.zeros((3, n, n_t))
    groups: dict[int, list[int]] = {}  # movers by route
    for i, tr in enumerate(trajectories):  # per mover (tens), work over the few times only
        s, sdot, sddot, trav = tr._station(tt)
        rows[:4, i] = s, sdot, sddot, trav
        rows[4, i] = tr.direction < 0
        lat[:, i] = tr.lateral.evaluate(s)
        groups.setdefault(id(tr.route), []).append(i)
    for idx in groups.values():
        idx = np.array(idx)
        # rows of this group mover-major, time-minor: row r is mover idx[r // n_t] at time r % n_t
        g_rows, g_lat = rows[:, idx].reshape(5, -1), lat[:, idx].reshape(3, -1)
        m = _kinematics(trajectories[idx[0]].route, g_rows[0], g_rows[1], g_rows[2], g_rows[3], g_lat,
                        g_rows[4] > 0)
        for k, out in enumerate(outs):
            sl = slice(k, None, n_t)
            out.T_world_body[idx], out.velocity[idx], out.angular_velocity[idx] = \
                m.T_world_body[sl], m.velocity[sl], m.angular_velocity[sl]
            out.speed[idx], out.accel[idx], out.station[idx] = m.speed[sl], m.accel[sl], m.station[sl]
    return outs
