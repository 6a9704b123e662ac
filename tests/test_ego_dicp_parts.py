"""em-dicp's pieces on hand-made scans (fast; no simulator): kernels, covariances, options, the
solver on scans of the same surface points (exact, with and without the interval as an unknown)
and every refusal with its reason."""
from __future__ import annotations

import copy

import numpy as np
import pytest
from scipy.spatial import cKDTree
from scipy.spatial.transform import Rotation

from accumulate.ego import make_estimator
from accumulate.ego.doppler_icp import (detection_covariance, neighbourhood_covariance, robust_cost,
                                        robust_weight)
from radsim.frame import Labels, Observation
from radsim.geometry import apply_T, inv_T, make_T, relative_pose_error, se3_log, unit
from radsim.sensors.rig import SensorRig

RIG = SensorRig()
T_MOTION = make_T(Rotation.from_euler("z", 0.01).as_matrix(), [-0.45, 0.01, 0.0])  # T_cur_prev
DT = 0.075


def test_kernels():
    r = np.array([0.0, 1.0, 2.9, 3.0, 5.0])
    np.testing.assert_allclose(robust_weight(r, 3.0), [1.0, (1 - 1 / 9) ** 2, (1 - (2.9 / 3) ** 2) ** 2, 0.0, 0.0])
    np.testing.assert_allclose(robust_weight(-r, 3.0), robust_weight(r, 3.0))
    np.testing.assert_allclose(robust_weight(r, 3.0, "huber"), [1.0, 1.0, 1.0, 1.0, 3.0 / 5.0])
    c = 3.0
    np.testing.assert_allclose(robust_cost(r, c), [0.0, c * c / 6 * (1 - (1 - 1 / 9) ** 3),
                                                   c * c / 6 * (1 - (1 - (2.9 / 3) ** 2) ** 3), c * c / 6, c * c / 6])
    np.testing.assert_allclose(robust_cost(r, c, "huber"), [0.0, 0.5, 0.5 * 2.9 ** 2, 4.5, c * (5.0 - 0.5 * c)])
    with pytest.raises(ValueError, match="kernel"):
        robust_weight(r, 3.0, "cauchy")
    # the weight is the cost's derivative over r (IRLS): check numerically
    x = np.linspace(0.1, 4.0, 40)
    for kern in ("tukey", "huber"):
        dc = (robust_cost(x + 1e-6, c, kern) - robust_cost(x - 1e-6, c, kern)) / 2e-6
        np.testing.assert_allclose(dc, x * robust_weight(x, c, kern), atol=1e-6)


def test_detection_covariance_closed_form():
    """At (r, 0, 0): diag(s_r^2, (r s_az)^2, (r s_el)^2) + floor^2 I; rotated with the azimuth."""
    C = detection_covariance(np.array([[20.0, 0.0, 0.0]]), 0.15, 0.01, 0.03, 0.1)[0]
    np.testing.assert_allclose(C, np.diag([0.15 ** 2, 0.2 ** 2, 0.6 ** 2]) + 0.01 * np.eye(3), atol=1e-15)
    az = 0.7
    R = Rotation.from_euler("z", az).as_matrix()
    C2 = detection_covariance(np.array([[20.0 * np.cos(az), 20.0 * np.sin(az), 0.0]]), 0.15, 0.01, 0.03, 0.1)[0]
    np.testing.assert_allclose(C2, R @ C @ R.T, atol=1e-14)


def test_neighbourhood_covariance():
    line = np.c_[np.arange(6.0), np.zeros(6), np.zeros(6)]
    lone = np.array([[50.0, 0.0, 0.0], [50.5, 0.0, 0.0]])
    xyz = np.r_[line, lone]
    C = neighbourhood_covariance(xyz, cKDTree(xyz), k=3, radius=1.5)
    # point 0: itself and x = 1 within 1.5 m (x = 2 is at 2 m): only 2 -> no covariance
    np.testing.assert_array_equal(C[0], np.zeros((3, 3)))
    # point 2: x = 1, 2, 3: variance (1 + 0 + 1) / 2 along x
    np.testing.assert_allclose(C[2], np.diag([1.0, 0.0, 0.0]), atol=1e-15)
    np.testing.assert_array_equal(C[6], np.zeros((3, 3)))  # two points only
    C = neighbourhood_covariance(xyz, cKDTree(xyz), k=50, radius=10.0)  # k capped at the points
    np.testing.assert_allclose(C[0], np.diag([np.var(line[:, 0], ddof=1), 0, 0]), atol=1e-12)


def _scans(n=500, seed=0, stamps=True, dt=DT):
    """A static scene (walls, posts) seen before and after T_MOTION, the same points in both, with
    the radial velocities of the constant body twist over DT (``v_r = -u . rho / dt``)."""
    rng = np.random.default_rng(seed)
    m = n // 4
    world = np.r_[np.c_[rng.uniform(5, 40, m), np.full(m, 6.0), rng.uniform(-1, 3, m)],
                  np.c_[rng.uniform(5, 40, m), np.full(m, -7.0), rng.uniform(-1, 3, m)],
                  np.c_[np.full(m, 42.0), rng.uniform(-7, 6, m), rng.uniform(-1, 3, m)],
                  np.c_[rng.uniform(5, 40, m), rng.uniform(-7, 6, m), np.full(m, -1.5)]]
    rho = se3_log(inv_T(T_MOTION))[3:]
    obs = []
    for k, T in enumerate((np.eye(4), T_MOTION)):
        xyz = apply_T(T, world)
        radar = np.zeros((len(xyz), 7), np.float32)
        radar[:, :3], radar[:, 4] = xyz, -unit(xyz) @ rho / dt
        obs.append(Observation(0, k, 0.1 * k, radar, None, Labels.empty(), RIG.calibration, None,
                               radar_timestamp=(0.0, dt)[k] if stamps else None))
    return obs


def _pair(obs, **options):
    out = make_estimator("em-dicp", **options).estimate_sequence(obs)
    assert out[0].reason == "first frame" and out[0].velocity is not None  # em-vrr's first-frame fit
    return out[1]


def _err(e):
    t, r = relative_pose_error(e.T_cur_prev, T_MOTION)
    return t, np.rad2deg(r)


@pytest.mark.parametrize("kernel", ["tukey", "huber"])
def test_same_points_are_exact_with_stamps(kernel):
    """Every residual is zero at the truth: exact to the float32 columns (1e-6 m, 1e-5 deg)."""
    e = _pair(_scans(), kernel=kernel)
    assert e.ok and e.info["dt_source"] == "radar capture" and e.info["init"] == "em-vrr"
    assert e.info["dt"] == pytest.approx(DT) and e.info["n"] == 500 and e.info["n_geometric"] >= 490
    t, r = _err(e)
    assert t < 1e-6 and r < 1e-5, (t, r)
    np.testing.assert_allclose(e.velocity, se3_log(inv_T(T_MOTION))[3:] / DT, atol=1e-4)
    # 100 more static detections 20 m up in free space: no previous detection within 1 m, so they
    # carry Doppler weight but no geometric weight, and the count of geometric inliers says so
    a, b = _scans()
    rng = np.random.default_rng(5)
    sky = np.c_[rng.uniform(10, 30, (100, 2)), np.full(100, 20.0)]
    rho = se3_log(inv_T(T_MOTION))[3:]
    extra = np.zeros((100, 7), np.float32)
    extra[:, :3], extra[:, 4] = sky, -unit(sky) @ rho / DT
    extra[:20, 4] += 5.0  # 20 of them moving: rejected by the Doppler kernel too
    b.radar = np.r_[b.radar, extra]
    e = _pair([a, b], kernel=kernel)
    assert e.info["n"] == 600 and 490 <= e.info["n_geometric"] <= 500
    if kernel == "tukey":  # Tukey gives the movers weight 0 (Huber only less weight, and a bias)
        assert 570 <= e.info["n_doppler"] <= 580
        assert _err(e)[0] < 1e-6


def test_interval_estimated_without_stamps():
    """No stamps: ``estimate`` fits 1/dt too (Doppler gives the velocity, geometry the distance),
    so the 75 ms interval and the motion come out exact; ``auto`` takes the nominal 0.1 s, and the
    Doppler term then stretches the translation by 0.1 / 0.075."""
    obs = _scans(stamps=False)
    e = _pair(obs)
    assert e.info["dt_source"] == "nominal" and e.info["dt"] == pytest.approx(DT, rel=1e-5)
    t, r = _err(e)
    assert t < 1e-5 and r < 1e-4, (t, r)
    a = _pair(obs, interval="auto")
    assert a.info["dt"] == 0.1
    assert np.linalg.norm(a.T_cur_prev[:3, 3]) > 1.2 * np.linalg.norm(T_MOTION[:3, 3])
    # an interval the bounds exclude is refused (bounds 0.9-3 x nominal: 75 ms is below)
    b = _pair(obs, dt_bounds=(0.9, 3.0))
    assert b.T_cur_prev is None and b.reason.startswith("interval out of bounds (0.0")


def test_refusals_name_the_reason():
    obs = _scans()
    few = copy.copy(obs[1])
    few.radar = obs[1].radar[:9]
    assert _pair([obs[0], few]).reason == "too few points in the current scan (9 < 10)"
    assert _pair([few, obs[1]]).reason == "too few points in the previous scan (9 < 10)"
    empty = copy.copy(obs[1])
    empty.radar = obs[1].radar[:0]
    assert _pair([obs[0], empty]).reason == "too few points in the current scan (0 < 10)"
    # the limit is the option; nine points then fall short of min_inliers instead
    assert _pair([obs[0], few], min_points=5).reason == "too few geometric inliers (9 < 10)"
    # a previous scan whose radial velocities disagree with the current one's velocity: no targets
    moving = copy.copy(obs[0])
    moving.radar = obs[0].radar.copy()
    moving.radar[:, 4] += 5.0
    e = _pair([moving, obs[1]])
    assert e.T_cur_prev is None and e.reason.startswith("too few static points in the previous scan")
    # too few geometric inliers: the requirement (fraction of n) is in the reason
    e = _pair(obs, min_inlier_fraction=1.5)
    assert e.T_cur_prev is None and e.reason == "too few geometric inliers (%d < 750)" % e.info["n_geometric"]
    # Doppler alone cannot see the rotation: singular normal equations
    e = _pair(obs, lam=1.0)
    assert e.T_cur_prev is None and e.reason == "singular normal equations"
    # no em-vrr velocity and no previous estimate: nothing to start from
    noisy = copy.copy(obs[1])
    noisy.radar = obs[1].radar.copy()
    noisy.radar[:, 4] = np.random.default_rng(0).uniform(-20, 20, len(noisy.radar)).astype(np.float32)
    e = _pair([obs[0], noisy])
    assert e.T_cur_prev is None and e.reason.startswith("no initial velocity (em-vrr: too few static points")
    # ... but after a good pair the previous estimate starts the next one
    third = copy.copy(noisy)
    third.index = 2
    est = make_estimator("em-dicp").estimate_sequence([obs[0], obs[1], third])
    assert est[1].info["init"] == "em-vrr" and est[2].info["init"] == "previous"
    # (every radial velocity is rejected, and with them the geometry: doppler_gates_geometry)
    assert est[2].reason == "singular normal equations"


def test_options_are_checked():
    for bad in ({"kernel": "cauchy"}, {"interval": "guess"}, {"lam": -0.1}, {"lam": 1.1}):
        with pytest.raises(ValueError):
            make_estimator("em-dicp", **bad)
    for ok in (0.0, 1.0):
        assert make_estimator("em-dicp", lam=ok).lam == ok
    d = make_estimator("em-dicp", sigma_az_deg=2.0, sigma_el_deg=4.0)
    assert d.sigmas == (0.15, pytest.approx(np.deg2rad(2.0)), pytest.approx(np.deg2rad(4.0)), 0.1)


def test_interval_bounds_iterations_and_no_stale_prior():
    # the same motion over 0.35 s read as 0.1 s: 3.5 x nominal is above the default bound (3 x)
    slow = _scans(stamps=False, dt=0.35)
    e = _pair(slow)
    assert e.T_cur_prev is None and e.reason == "interval out of bounds (0.350 s)"
    assert _pair(slow, dt_bounds=(0.3, 4.0)).info["dt"] == pytest.approx(0.35, rel=1e-5)
    # at least one iteration (0 used to fail inside the solver)
    for bad in (0, 2.5):
        with pytest.raises(ValueError, match="max_iterations must be an integer >= 1"):
            make_estimator("em-dicp", max_iterations=bad)
    assert _pair(_scans(), max_iterations=1).info["iterations"] == 1
    # a refused pair forgets the previous estimate: after it, a pair without an em-vrr velocity has
    # nothing to start from
    a, b = _scans()
    few = copy.copy(b)
    few.index, few.radar = 2, b.radar[:5]
    again = copy.copy(b)
    again.index = 3
    noisy = copy.copy(b)
    noisy.index, noisy.radar = 4, b.radar.copy()
    noisy.radar[:, 4] = np.random.default_rng(1).uniform(-20, 20, len(noisy.radar)).astype(np.float32)
    est = make_estimator("em-dicp").estimate_sequence([a, b, few, again, noisy])
    assert est[1].ok and est[2].reason.startswith("too few points in the current scan")
    assert est[3].reason.startswith("too few points in the previous scan")
    assert est[4].reason.startswith("no initial velocity")
