"""EM-KF: a causal Kalman filter over the vehicle's speed, acceleration and yaw rate.

State ``x = [v, a, w]`` at each radar capture: rear-axle speed (m/s), longitudinal acceleration
(m/s^2), yaw rate (rad/s); motion model constant acceleration and constant turn rate
(``v += a dt``), driven by white jerk (``jerk_sigma``) and white yaw acceleration
(``yaw_accel_sigma``). Measurements, each ``z = [v, w]``:

- EM-vrr: the radar's Doppler velocity turned into ``(v, w)`` with the single-track lever arm;
  covariance from the fit, propagated by the Jacobian, plus a floor (``vrr_floor``);
- odometry (``use_odometry=True`` and poses present): EM-P's motion between the two delivery
  ticks, expressed at the rear axle, divided by the tick interval; covariance ``odom_sigma``.

Innovations beyond the 99.9 % chi-square gate (13.8 for 2 dof) are rejected, so a Doppler fit
on a crowd of moving points or a localisation glitch does not pull the state. The motion output
integrates the planar radar twist of the posterior states at the previous and current scan
(trapezoid) over the scan interval (capture stamps when exposed, else 0.1 s). It is the
principled causal alternative to EM-mG's moving average.
"""
from __future__ import annotations

import numpy as np
from filterpy.common import Q_discrete_white_noise
from filterpy.kalman import KalmanFilter

from radsim.geometry import inv_T, se3_log

from ..timing import NOMINAL_INTERVAL, scan_interval
from .base import EgoEstimate, EgoEstimator, as_observation, default_T_ego_radar, motion_from_twist, sensor_in_vehicle
from .doppler import DopplerEgo
from .pose import PoseEgo

GATE_CHI2 = 13.8155  # chi-square 99.9 % quantile, 2 dof


class KalmanEgo(EgoEstimator):
    """``em-kf``. Options: ``jerk_sigma`` (m/s^3), ``yaw_accel_sigma`` (rad/s^2), ``vrr_floor``
    ((m/s, rad/s)), ``odom_sigma`` ((m/s, rad/s)), ``use_odometry``, ``T_ego_radar``, ``vrr_options``."""

    name = "em-kf"

    def __init__(self, jerk_sigma: float = 2.0, yaw_accel_sigma: float = 1.0, vrr_floor=(0.02, 0.005),
                 odom_sigma=(0.1, 0.02), use_odometry: bool = True, T_ego_radar: np.ndarray | None = None,
                 nominal_interval: float = NOMINAL_INTERVAL, vrr_options: dict | None = None) -> None:
        self.T_ego_radar = default_T_ego_radar() if T_ego_radar is None else np.asarray(T_ego_radar, float)
        R, r = sensor_in_vehicle(self.T_ego_radar)
        # [v, w] = M @ v_vehicle with w = v_y / x_s, v = v_x + w y_s; J maps radar-frame velocity.
        self.J = np.array([[1.0, r[1] / r[0], 0.0], [0.0, 1.0 / r[0], 0.0]]) @ R
        self.jerk_sigma, self.yaw_accel_sigma = jerk_sigma, yaw_accel_sigma
        self.vrr_floor = np.diag(np.square(vrr_floor))
        self.odom_R = np.diag(np.square(odom_sigma))
        self.use_odometry = use_odometry
        self.nominal_interval = nominal_interval
        self.vrr = DopplerEgo(model="3d", yaw_rate=False, T_ego_radar=self.T_ego_radar, **(vrr_options or {}))
        self.odom = PoseEgo(retime=False)
        super().__init__()

    def reset(self) -> None:
        super().reset()
        self.kf = None
        self._prev_obs = None

    # -- measurements -------------------------------------------------------------------------
    def vrr_measurement(self, obs):
        fit, _ = self.vrr.prepare(obs)
        if not fit.ok:
            return None, fit.reason
        z = self.J @ fit.velocity
        return (z, self.J @ fit.cov @ self.J.T + self.vrr_floor), None

    def odom_measurement(self, prev, cur):
        est = self.odom.estimate(prev, cur, None, None)
        d_tick = float(cur.timestamp) - float(prev.timestamp)
        if not est.ok or not d_tick > 0:
            return None
        T_ego = self.T_ego_radar @ est.T_cur_prev @ inv_T(self.T_ego_radar)  # T_egocur_egoprev
        xi = se3_log(inv_T(T_ego)) / d_tick  # [w, v] body twist
        return np.array([xi[3], xi[2]]), self.odom_R

    # -- filter -------------------------------------------------------------------------------
    def _init_filter(self, z, R):
        kf = KalmanFilter(dim_x=3, dim_z=2)
        kf.x = np.array([z[0], 0.0, z[1]])
        kf.P = np.diag([R[0, 0], 1.0, R[1, 1]])
        kf.H = np.array([[1.0, 0.0, 0.0], [0.0, 0.0, 1.0]])
        return kf

    def _predict(self, dt):
        kf = self.kf
        kf.F = np.array([[1.0, dt, 0.0], [0.0, 1.0, 0.0], [0.0, 0.0, 1.0]])
        Q = np.zeros((3, 3))
        Q[:2, :2] = Q_discrete_white_noise(2, dt=dt, var=self.jerk_sigma ** 2)
        Q[2, 2] = self.yaw_accel_sigma ** 2 * dt
        kf.Q = Q
        kf.predict()

    def _update(self, z, R) -> bool:
        kf = self.kf
        y = z - kf.H @ kf.x
        S = kf.H @ kf.P @ kf.H.T + R
        if y @ np.linalg.solve(S, y) > GATE_CHI2:
            return False
        kf.update(z, R=R)
        return True

    def radar_twist(self, x):
        """Planar radar twist (linear, angular; radar frame) of state ``x``."""
        R, r = sensor_in_vehicle(self.T_ego_radar)
        v, w = x[0], x[2]
        return R.T @ np.array([v - w * r[1], w * r[0], 0.0]), R.T @ np.array([0.0, 0.0, w])

    def update(self, obs) -> EgoEstimate:
        obs = as_observation(obs)
        prev = self._prev_obs
        if prev is not None and prev.sequence != obs.sequence:
            self.reset()
            prev = None
        self._prev_obs = obs
        vrr, vrr_reason = self.vrr_measurement(obs)
        odom = self.odom_measurement(prev, obs) if (prev is not None and self.use_odometry) else None
        info = {"vrr_reason": vrr_reason, "vrr_used": False, "odom_used": False}
        if self.kf is None:
            first = vrr or odom
            if first is None:
                return EgoEstimate(None, "first frame" if prev is None else "not initialised", info=info)
            self.kf = self._init_filter(*first)
            if prev is None:
                return EgoEstimate(None, "first frame", self.radar_twist(self.kf.x)[0], info)
            dt, source = scan_interval(prev, obs, self.nominal_interval)
            x_prev = x = self.kf.x.copy()  # initialised mid-sequence: constant twist over the interval
        else:
            dt, source = scan_interval(prev, obs, self.nominal_interval)
            x_prev = self.kf.x.copy()
            self._predict(dt)
            if vrr is not None:
                info["vrr_used"] = self._update(*vrr)
            if odom is not None:
                info["odom_used"] = self._update(*odom)
            x = self.kf.x.copy()
        v0, w0 = self.radar_twist(x_prev)
        v1, w1 = self.radar_twist(x)
        info.update(dt=dt, dt_source=source, state=x, P=self.kf.P.copy())
        T = motion_from_twist(0.5 * (v0 + v1), 0.5 * (w0 + w1), dt)
        return EgoEstimate(T, None, v1, info)
