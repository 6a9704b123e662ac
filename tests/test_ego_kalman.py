"""em-kf against its own specification (module docstring of accumulate/ego/kalman.py), step by step,
on the hand-made constant-twist drive of test_ego_unit (fast; no simulator)."""
from __future__ import annotations

import copy

import numpy as np
import pytest
from filterpy.common import Q_discrete_white_noise

from accumulate.ego import make_estimator
from accumulate.ego.base import motion_from_twist
from accumulate.ego.kalman import GATE_CHI2
from test_ego_unit import V, W, drive, errors


def _empty(obs):
    o = copy.copy(obs)
    o.radar = obs.radar[:0]
    return o


def test_exact_on_a_noise_free_constant_twist():
    """Noise-free Doppler and exact odometry of a constant twist: the state is (V, 0, W) and the
    motion the exact one (float32 columns: ~1e-6 m/s, 1e-7 m over 0.1 s)."""
    frames = drive(4, radar_offsets=np.zeros(4))
    est = make_estimator("em-kf").estimate_sequence([f.observation for f in frames])
    assert est[0].reason == "first frame" and est[0].T_cur_prev is None
    np.testing.assert_allclose(est[0].velocity, frames[0].truth.radar_velocity, atol=1e-5)
    for e in est[1:]:
        np.testing.assert_allclose(e.info["state"], [V, 0.0, W], atol=1e-5)
        assert e.info["vrr_used"] and e.info["odom_used"] and e.info["dt_source"] == "radar capture"
        np.testing.assert_allclose(e.velocity, frames[1].truth.radar_velocity, atol=1e-5)
    err = errors(est, frames)
    assert err[:, 0].max() < 1e-5 and err[:, 1].max() < 1e-4


def test_prediction_and_update_follow_the_model():
    """Frame 2 has no Doppler and no odometry: the posterior is the prediction, ``x = F x``,
    ``P = F P F^T + Q`` (constant acceleration, white jerk; yaw rate a random walk). Frame 3's
    Doppler update adds ``H^T R^-1 H`` to the information (R from the fit, through J, plus the floor)."""
    frames = drive(4, vr_sigma=0.05, radar_offsets=np.zeros(4))
    obs = [f.observation for f in frames]
    obs[2] = _empty(obs[2])
    kf = make_estimator("em-kf", use_odometry=False, jerk_sigma=1.5, yaw_accel_sigma=0.7)
    est = kf.estimate_sequence(obs)
    x1, P1 = est[1].info["state"], est[1].info["P"]
    dt = 0.1
    F = np.array([[1.0, dt, 0.0], [0.0, 1.0, 0.0], [0.0, 0.0, 1.0]])
    Q = np.zeros((3, 3))
    Q[:2, :2] = Q_discrete_white_noise(2, dt=dt, var=1.5 ** 2)
    Q[2, 2] = 0.7 ** 2 * dt
    assert not est[2].info["vrr_used"] and est[2].info["vrr_reason"]
    np.testing.assert_allclose(est[2].info["state"], F @ x1, rtol=1e-12)
    P2 = F @ P1 @ F.T + Q
    np.testing.assert_allclose(est[2].info["P"], P2, rtol=1e-10)
    # the motion integrates the mean of the two states' radar twists (trapezoid) over dt
    v0, w0 = kf.radar_twist(x1)
    v1, w1 = kf.radar_twist(F @ x1)
    np.testing.assert_allclose(est[2].T_cur_prev, motion_from_twist(0.5 * (v0 + v1), 0.5 * (w0 + w1), dt), atol=1e-12)
    # frame 3: predicted, then the Doppler measurement (z = J v_fit, R = J C J^T + floor)
    fresh = make_estimator("em-kf", use_odometry=False)
    (z, R), _ = fresh.vrr_measurement(obs[3])
    H = np.array([[1.0, 0.0, 0.0], [0.0, 0.0, 1.0]])
    P3_pred = F @ P2 @ F.T + Q
    info = np.linalg.inv(P3_pred) + H.T @ np.linalg.inv(R) @ H
    np.testing.assert_allclose(np.linalg.inv(est[3].info["P"]), info, rtol=1e-8)
    assert est[3].info["vrr_used"]
    # R is the fit's covariance through J plus the floor (0.02 m/s, 0.005 rad/s)
    fit, _ = fresh.vrr.prepare(obs[3])
    np.testing.assert_allclose(R, fresh.J @ fit.cov @ fresh.J.T + np.diag([0.02 ** 2, 0.005 ** 2]), rtol=1e-12)
    np.testing.assert_allclose(z, fresh.J @ fit.velocity, rtol=1e-12)
    np.testing.assert_allclose(z, [V, W], atol=0.05)  # J maps the radar velocity to (v, w)


def test_initialisation_and_sequence_restart():
    frames = drive(4, radar_offsets=np.zeros(4))
    obs = [f.observation for f in frames]
    # nothing to initialise from in frames 0 and 1: first frame, then "not initialised"
    est = make_estimator("em-kf", use_odometry=False).estimate_sequence([_empty(obs[0]), _empty(obs[1]), obs[2], obs[3]])
    assert est[0].reason == "first frame" and est[0].velocity is None
    assert est[1].reason == "not initialised" and est[1].T_cur_prev is None
    # initialised mid-sequence from frame 2's fit: that state over the interval (constant twist)
    kf = make_estimator("em-kf", use_odometry=False)
    e = kf.estimate_sequence([_empty(obs[0]), _empty(obs[1]), obs[2]])[2]
    x = e.info["state"]
    np.testing.assert_allclose(x[[0, 2]], kf.J @ kf.vrr.prepare(obs[2])[0].velocity, rtol=1e-12)
    assert x[1] == 0.0
    np.testing.assert_allclose(e.T_cur_prev, motion_from_twist(*kf.radar_twist(x), 0.1), atol=1e-12)
    np.testing.assert_allclose(e.info["P"], np.diag([kf.vrr_measurement(obs[2])[0][1][0, 0], 1.0,
                                                     kf.vrr_measurement(obs[2])[0][1][1, 1]]), rtol=1e-12)
    # a new sequence starts afresh
    o = copy.copy(obs[3])
    o.sequence = 1
    est = make_estimator("em-kf").estimate_sequence([obs[0], obs[1], o])
    assert est[2].reason == "first frame" and est[2].T_cur_prev is None


def test_gate_rejects_an_inconsistent_odometry():
    """A localisation glitch (the pose jumps a whole step ahead: 16 m/s instead of 8) gives an
    odometry innovation of ~8 m/s against a predicted sigma of ~0.1 m/s, far beyond the 99.9 %
    gate: rejected, and the Doppler-only state stays (V, 0, W)."""
    assert GATE_CHI2 == pytest.approx(13.8155, abs=1e-4)  # chi-square 99.9 % quantile, 2 dof
    frames = drive(4, radar_offsets=np.zeros(4))
    obs = [f.observation for f in frames]
    bad = copy.deepcopy(obs[3])
    bad.poses.T_odom_camera[:3, 3] += obs[3].poses.T_odom_camera[:3, 3] - obs[2].poses.T_odom_camera[:3, 3]
    est = make_estimator("em-kf").estimate_sequence([obs[0], obs[1], obs[2], bad])
    assert est[3].info["vrr_used"] and not est[3].info["odom_used"]
    np.testing.assert_allclose(est[3].info["state"], [V, 0.0, W], atol=1e-5)


def test_odometry_measurement_is_the_pose_chain_over_the_tick():
    frames = drive(2, radar_offsets=np.zeros(2))
    kf = make_estimator("em-kf")
    z, R = kf.odom_measurement(frames[0].observation, frames[1].observation)
    np.testing.assert_allclose(z, [V, W], atol=1e-9)  # the rear axle's speed and yaw rate
    np.testing.assert_allclose(R, np.diag([0.1 ** 2, 0.02 ** 2]), rtol=1e-12)
    same = copy.copy(frames[1].observation)
    same.timestamp = frames[0].observation.timestamp
    assert kf.odom_measurement(frames[0].observation, same) is None  # no tick interval
