"""em-vrr's pieces on hand-made scans: the RANSAC + least-squares fit, its models and rejections,
the lever-arm rates and the interval integration (fast; no simulator)."""
from __future__ import annotations

import numpy as np
import pytest

from accumulate.ego import make_estimator
from accumulate.ego.base import motion_from_twist
from accumulate.ego.doppler import VelocityFit, design_matrix, fit_radar_velocity, rates_from_lever_arm
from radsim.geometry import unit
from radsim.sensors.rig import SensorRig
from test_ego_unit import RIG, drive, radar_velocity

V_S = np.array([6.0, -0.4, 0.1])  # a radar velocity (m/s, radar frame)


def static_scan(n, rng, v_s=V_S, sigma=0.0, elevation=0.15):
    """``n`` static targets ahead (azimuth +-60 deg, elevation +-``elevation`` rad), ``v_r = -u . v_s``."""
    az, el = rng.uniform(-1.05, 1.05, n), rng.uniform(-elevation, elevation, n)
    r = rng.uniform(3, 60, n)
    xyz = r[:, None] * np.c_[np.cos(el) * np.cos(az), np.cos(el) * np.sin(az), np.sin(el)]
    return xyz, -unit(xyz) @ v_s + (rng.normal(0, sigma, n) if sigma else 0.0)


def test_velocity_fit_defaults():
    f = VelocityFit(None, "why")
    assert not f.ok and f.inliers.shape == (0,) and f.inliers.dtype == bool and np.isnan(f.sigma)


def test_design_matrix_models():
    xyz = np.array([[10.0, 5.0, 3.0], [4.0, -8.0, -1.0]])
    d = xyz / np.linalg.norm(xyz, axis=1)[:, None]
    np.testing.assert_allclose(design_matrix(xyz, "3d"), -d, atol=1e-15)
    az = np.arctan2(xyz[:, 1], xyz[:, 0])  # Kellner's planar model: the azimuth only, elevation dropped
    np.testing.assert_allclose(design_matrix(xyz, "2d"), -np.c_[np.cos(az), np.sin(az)], atol=1e-15)
    np.testing.assert_allclose(design_matrix(xyz, "angle"), -d[:, :1], atol=1e-15)
    with pytest.raises(ValueError, match="model"):
        design_matrix(xyz, "4d")


def test_planar_model_is_exact_on_a_flat_scan():
    """All targets in the radar's x-y plane and no vertical velocity: the 2D model is the 3D one."""
    rng = np.random.default_rng(0)
    v = np.array([5.0, 0.7, 0.0])
    xyz, v_r = static_scan(200, rng, v, elevation=0.0)
    fit = fit_radar_velocity(xyz, v_r, "2d")
    np.testing.assert_allclose(fit.velocity, v, atol=1e-12)
    assert fit.cov.shape == (2, 2) and fit.inliers.all()


def test_rejections_at_their_limits():
    rng = np.random.default_rng(1)
    xyz, v_r = static_scan(6, rng)
    # six static points are min_inliers: accepted; five are not (each with 2 movers: fraction >= 0.25)
    movers = np.array([[20.0, 1.0, 0.0], [15.0, -3.0, 0.5]]), np.array([8.0, -9.0])
    ok = fit_radar_velocity(np.r_[xyz, movers[0]], np.r_[v_r, movers[1]])
    assert ok.ok and ok.inliers.tolist() == [True] * 6 + [False] * 2
    np.testing.assert_allclose(ok.velocity, V_S, atol=1e-10)
    bad = fit_radar_velocity(np.r_[xyz[:5], movers[0]], np.r_[v_r[:5], movers[1]])
    assert not bad.ok and bad.reason == "too few static points (5 of 7)" and not bad.inliers.any()
    # every line of sight within 0.1 deg of one direction: no 3D velocity (cond(H^T H) >> 1e3)
    d = np.deg2rad(rng.uniform(-0.1, 0.1, (40, 2)))
    xyz = 30 * np.c_[np.cos(d[:, 0]), np.sin(d[:, 0]), np.sin(d[:, 1])]
    fit = fit_radar_velocity(xyz, -unit(xyz) @ V_S)
    assert fit.velocity is None and fit.reason == "ill-conditioned geometry"
    # points inside min_range or with NaN are not used
    xyz, v_r = static_scan(30, rng)
    xyz[:3] *= 0.005  # ranges 3-60 m -> under 0.3 m
    v_r[3] = np.nan
    fit = fit_radar_velocity(xyz, v_r)
    assert fit.ok and not fit.inliers[:4].any() and fit.inliers[4:].all()
    assert fit_radar_velocity(xyz[4:6], v_r[4:6]).reason == "too few points (2)"


def test_noisy_fit_inliers_are_the_fixed_point_and_sigma_is_unbiased():
    """With noise the refinement ends where the inlier set no longer changes: the inliers returned
    are those within the threshold of the returned velocity. ``sigma^2`` is the residual sum over
    ``n - p`` (unbiased), the covariance ``sigma^2 inv(H^T H)``."""
    rng = np.random.default_rng(2)
    xyz, v_r = static_scan(300, rng, sigma=0.08)
    fit = fit_radar_velocity(xyz, v_r, threshold=0.15, refine=20)
    H = design_matrix(xyz, "3d")
    res = H @ fit.velocity - v_r
    np.testing.assert_array_equal(fit.inliers, np.abs(res) < 0.15)
    n = fit.inliers.sum()
    e = res[fit.inliers]
    assert fit.sigma == pytest.approx(np.sqrt(e @ e / (n - 3)), rel=1e-12)
    HtH = H[fit.inliers].T @ H[fit.inliers]
    np.testing.assert_allclose(fit.cov, (e @ e / (n - 3)) * np.linalg.inv(HtH), rtol=1e-10)
    # four points and min_inliers=4: one degree of freedom
    xyz, v_r = static_scan(4, rng, sigma=0.01)
    fit = fit_radar_velocity(xyz, v_r, min_inliers=4)
    e = design_matrix(xyz, "3d") @ fit.velocity - v_r
    assert fit.sigma == pytest.approx(np.sqrt(e @ e / 1), rel=1e-9)


def test_rates_from_lever_arm_with_pitch():
    """Rear axle velocity (v, 0, 0), angular velocity (0, q, w): the radar at lever arm r moves with
    ``v + omega x r`` in the vehicle frame; the inversion gives v, q and w back exactly."""
    rig = SensorRig()
    R, r = rig.T_ego_radar[:3, :3], rig.T_ego_radar[:3, 3]
    v, q, w = 7.0, 0.03, -0.2
    v_radar = R.T @ (np.array([v, 0, 0]) + np.cross([0, q, w], r))
    assert rates_from_lever_arm(v_radar, rig.T_ego_radar, pitch=True) == pytest.approx((v, q, w), abs=1e-12)
    v0, q0, w0 = rates_from_lever_arm(v_radar, rig.T_ego_radar)  # no pitch: q is taken as 0
    assert q0 == 0.0 and w0 == pytest.approx(w, abs=1e-12) and v0 == pytest.approx(v + q * r[2], abs=1e-12)


def test_estimator_options():
    assert make_estimator("em-vrr", pitch_rate=True).pitch_rate is True
    assert make_estimator("em-vrr").pitch_rate is False
    assert make_estimator("em-vrr", model="2d", pitch_rate=True).pitch_rate is False  # 3D only
    assert make_estimator("em-vrr", yaw_rate=False, pitch_rate=True).pitch_rate is False
    angle = make_estimator("em-vrr", model="angle", yaw_rate=True, pitch_rate=True)
    assert angle.yaw_rate is False and angle.pitch_rate is False
    with pytest.raises(ValueError, match="integrate"):
        make_estimator("em-vrr", integrate="simpson")
    with pytest.raises(ValueError, match="model"):
        make_estimator("em-vrr", model="4d")


def test_trapezoid_averages_the_two_scans_twists():
    """Two scans at different speeds: ``trapezoid`` integrates the mean of their twists over the
    interval, ``current`` the newest scan's only (noise-free: exact to the float32 columns)."""
    a, b = drive(2, v=6.0, w=0.1)[0].observation, drive(2, v=10.0, w=0.3)[1].observation
    est = make_estimator("em-vrr")
    va, wa, _ = est.twist(radar_velocity(6.0, 0.1))
    vb, wb, _ = est.twist(radar_velocity(10.0, 0.3))
    T = est.estimate_sequence([a, b])[1].T_cur_prev
    np.testing.assert_allclose(T, motion_from_twist(0.5 * (va + vb), 0.5 * (wa + wb), 0.1), atol=1e-6)
    T = make_estimator("em-vrr", integrate="current").estimate_sequence([a, b])[1].T_cur_prev
    np.testing.assert_allclose(T, motion_from_twist(vb, wb, 0.1), atol=1e-6)


def test_refinement_count_and_minimal_inlier_count():
    """``refine=2`` (default): the least-squares fit and its inlier set are recomputed twice after
    RANSAC, not until convergence. On this noisy scan (0.1 m/s noise, 30 % of the points off by up
    to 1 m/s, near the 0.15 m/s threshold) each refinement still moves the set, so 1, 2 and 3
    refinements give three different answers, and the default is the second."""
    rng = np.random.default_rng(0)
    xyz, v_r = static_scan(60, rng, sigma=0.1)
    m = rng.random(60) < 0.3
    v_r[m] += rng.uniform(-1, 1, m.sum())
    fits = [fit_radar_velocity(xyz, v_r, refine=k) for k in (1, 2, 3)]
    assert not np.array_equal(fits[0].inliers, fits[1].inliers)
    assert not np.array_equal(fits[1].inliers, fits[2].inliers)
    np.testing.assert_array_equal(fit_radar_velocity(xyz, v_r).inliers, fits[1].inliers)
    # a 3-unknown fit needs at least 4 inliers whatever min_inliers says (one degree of freedom)
    xyz, v_r = static_scan(3, rng)
    assert fit_radar_velocity(xyz, v_r, min_inliers=1).reason == "too few static points (3 of 3)"
    assert fit_radar_velocity(*static_scan(4, rng, elevation=0.6), min_inliers=1).ok  # spread in elevation: well conditioned
