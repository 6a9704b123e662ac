"""em-dicp (Doppler-ICP on consecutive radar scans) on the simulator.

Ideal radar, exact odometry, exposed capture stamps: the Doppler term of the exact scans fixes the
velocity (em-vrr recovers it to 1e-9 m), and the known interval turns it into the translation, so
what remains is the geometric term's rotation bias. It is the sampling, not the solver: the ideal
radar casts the same ray pattern in the sensor frame every scan, so its detections are not the
same surface points from scan to scan, and the surface-aware cost still leans towards matching
them point to point. Fed two scans that *are* the same surface points, em-dicp is exact to the
float32 columns (:func:`test_same_surface_points_are_exact`). Measured on ``straight`` seed 0
(5 pairs): translation 0.09-0.34 mm, rotation 0.05-0.14 deg.
"""
from __future__ import annotations

import copy

import numpy as np
import pytest

from accumulate.ego import make_estimator
from ego_helpers import frames_of, motion_errors





@pytest.fixture(scope="module")
def ideal_stamped():
    return frames_of("straight", 6, lidar=False, radar="ideal", odometry="none",
                     timing={"expose_radar_timestamp": True})


def test_ideal_radar_with_stamps_recovers_the_motion(ideal_stamped):
    """The bias bounded as measured (0.34 mm, 0.14 deg) with 1.5x headroom: no noise model gives
    it, the ray pattern does (module docstring); the translation is the Doppler term's, the
    rotation the geometric term's. em-vrr on the same frames is exact: em-dicp starts there."""
    err, est = motion_errors("em-dicp", ideal_stamped)
    assert all(e.info["dt_source"] == "radar capture" for e in est[1:])
    assert err[:, 0].max() < 5e-4 and err[:, 1].max() < 0.2, err
    vrr, _ = motion_errors("em-vrr", ideal_stamped)
    assert vrr[:, 0].max() < 1e-8 and vrr[:, 1].max() < 1e-6


def test_same_surface_points_are_exact(ideal_stamped):
    """The current scan built from the previous scan's static detections moved by the exact
    motion, with the radial velocities of a static world (``v_r = -u . v_s``, ``v_s`` from the
    ideal scan's own static points): every residual is zero at the truth, so em-dicp ends there to
    the float32 columns (~1e-7 m relative: 1e-6 m, 1e-5 deg)."""
    from accumulate.ego.oracle import exact_motion
    from radsim.geometry import relative_pose_error

    a, b = ideal_stamped[0], ideal_stamped[1]
    T = exact_motion(a.truth, b.truth)
    prev = a.observation.radar[a.truth.radar_instance < 0]
    static_b = b.truth.radar_instance < 0
    xb = b.observation.radar[static_b, :3].astype(np.float64)
    vs = np.linalg.lstsq(-xb / np.linalg.norm(xb, axis=1)[:, None], b.observation.radar[static_b, 4], rcond=None)[0]
    cur = prev.copy()
    xc = prev[:, :3].astype(np.float64) @ T[:3, :3].T + T[:3, 3]
    cur[:, :3], cur[:, 4], cur[:, 5] = xc, -(xc / np.linalg.norm(xc, axis=1)[:, None]) @ vs, 0.0
    e = run_pair([with_radar(a.observation, prev), with_radar(b.observation, cur)])
    assert e.ok, e.reason
    t, r = relative_pose_error(e.T_cur_prev, T)
    assert t < 1e-6 and np.rad2deg(r) < 1e-5, (t, np.rad2deg(r))


def test_default_radar_beats_gicp_on_radar():
    """urban seed 0, 16 frames: measured em-dicp 3.1 cm vs em-g-radar 5.6 cm median (40 frames:
    3.5 vs 7.4 cm); asserted as at least 1.4x better, a margin under the measured 1.8x."""
    frames = frames_of("urban", 16, lidar=False)
    dicp, _ = motion_errors("em-dicp", frames)
    gicp, _ = motion_errors("em-g-radar", frames)
    assert 1.4 * np.median(dicp[:, 0]) < np.median(gicp[:, 0]), (np.median(dicp[:, 0]), np.median(gicp[:, 0]))


@pytest.fixture(scope="module")
def two_scans():
    return [f.observation for f in frames_of("straight", 2, lidar=False)]


def run_pair(obs, **options):
    out = make_estimator("em-dicp", **options).estimate_sequence(obs)
    assert out[0].reason == "first frame"
    return out[1]


def with_radar(o, radar):
    o = copy.copy(o)
    o.radar = radar
    return o


def test_empty_scan_gives_none_with_reason(two_scans):
    a, b = two_scans
    e = run_pair([a, with_radar(b, b.radar[:0])])
    assert e.T_cur_prev is None and "too few points" in e.reason


def test_few_points_give_none(two_scans):
    a, b = two_scans
    e = run_pair([with_radar(a, a.radar[:5]), b])
    assert e.T_cur_prev is None and "previous scan" in e.reason


def test_no_static_points_gives_none(two_scans):
    """Every detection moving with random radial velocities: no Doppler initialisation."""
    a, b = two_scans
    rng = np.random.default_rng(0)
    moving = []
    for o in (a, b):
        r = o.radar.copy()
        r[:, 4] = rng.uniform(-20, 20, len(r)).astype(r.dtype)
        moving.append(with_radar(o, r))
    e = run_pair(moving)
    assert e.T_cur_prev is None and "no initial velocity" in e.reason, e.reason


def test_degenerate_geometry_gives_none(two_scans):
    """All detections on one line of sight: no velocity, no rotation."""
    a, b = two_scans
    scans = []
    for o in (a, b):
        r = o.radar[:50].copy()
        r[:, :3] = np.linspace(5, 30, 50)[:, None] * np.array([1.0, 0.0, 0.0], dtype=r.dtype)
        scans.append(with_radar(o, r))
    e = run_pair(scans)
    assert e.T_cur_prev is None and "no initial velocity" in e.reason, e.reason


def test_bad_options_raise():
    with pytest.raises(ValueError):
        make_estimator("em-dicp", kernel="cauchy")
    with pytest.raises(ValueError):
        make_estimator("em-dicp", lam=1.5)
    with pytest.raises(ValueError):
        make_estimator("em-dicp", interval="guess")
