"""Ego-motion estimators on the simulator, scored against the exact radar motion.

Tolerances: ``straight`` drives at constant velocity on flat ground, so with the ideal radar,
exact odometry and exposed capture times every constant-twist model is exact; what is left is
float64 round-off (1e-9 m), acos resolution near 1 (1e-5 deg) and, for Doppler, the float32 VoD
columns (relative 1e-7 of 4 m/s over 0.15 s: < 1e-6 m).
"""
from __future__ import annotations

import csv

import numpy as np
import pytest

from accumulate.ego import make_estimator
from ego_helpers import frames_of, motion_errors
from accumulate.ego.average import MovingAverageEgo


EXPOSED = {"expose_radar_timestamp": True}




@pytest.fixture(scope="module")
def straight_ideal():
    return frames_of("straight", 6, lidar=False, radar="ideal", odometry="none", timing=EXPOSED)


@pytest.mark.parametrize("name,trans_tol", [("em-p", 1e-9), ("em-so", 1e-9), ("em-vrr", 1e-6), ("em-kf", 1e-6)])
def test_exact_on_straight_with_ideal_sensors(straight_ideal, name, trans_tol):
    err = motion_errors(name, straight_ideal)[0]
    assert err[:, 0].max() < trans_tol and err[:, 1].max() < 1e-5, err


def test_vod_timing_without_stamps_is_what_the_paper_saw(straight_ideal):
    """Same drive, stamps hidden: 0.1 s assumed while scans are 75/150 ms apart -> up to 0.23 m."""
    hidden = [f for f in frames_of("straight", 6, lidar=False, radar="ideal", odometry="none")]
    err = motion_errors("em-vrr", hidden)[0]
    speed = np.linalg.norm(hidden[1].truth.radar_velocity)
    dts = np.diff([f.truth.radar_capture_time for f in hidden])
    np.testing.assert_allclose(err[:, 0], speed * np.abs(dts - 0.1), atol=1e-5)


def test_em_p_with_poses_at_capture_time_needs_no_retiming():
    frames = frames_of("urban", 5, lidar=False, radar="ideal", odometry="none",
                       timing={"pose_timing": "radar", **EXPOSED})
    err = motion_errors("em-p", frames, retime=False)[0]
    assert err[:, 0].max() < 1e-9 and err[:, 1].max() < 1e-5


def test_em_mg_equals_input_on_constant_velocity(straight_ideal):
    obs = [f.observation for f in straight_ideal]
    base = make_estimator("em-p").estimate_sequence(obs)
    for centred in (True, False):
        mg = MovingAverageEgo(base="em-p", window=6, centred=centred).estimate_sequence(obs)
        for a, b in zip(base[1:], mg[1:]):
            np.testing.assert_allclose(b.T_cur_prev, a.T_cur_prev, atol=1e-12)


def test_urban_ideal_lidar_gicp_doppler_and_objects():
    frames = frames_of("urban", 4, radar="ideal", odometry="none", timing=EXPOSED)
    # GICP on the lidar: 0.25 m voxels, 2 cm range noise; the scan-pattern bias that remains after
    # the ground is removed is about a tenth of a voxel (measured 0.2-2.3 cm, <= 0.08 deg over
    # urban seeds 0-3): bound it at 3 cm and 0.1 deg.
    err = motion_errors("em-g-lidar", frames)[0]
    assert np.median(err[:, 0]) < 0.02 and err[:, 0].max() < 0.03 and err[:, 1].max() < 0.1
    # Doppler: exact translation up to the change of twist within one interval (grade changes);
    # the pitch rate is unobservable from one radar, so the rotation error is at most |q| dt.
    err = motion_errors("em-vrr", frames)[0]
    q_dt = [np.rad2deg(np.linalg.norm(b.truth.radar_angular_velocity))
            * (b.truth.radar_capture_time - a.truth.radar_capture_time) for a, b in zip(frames, frames[1:])]
    assert err[:, 0].max() < 0.003 and np.all(err[:, 1] <= np.array(q_dt) + 0.01)
    # Labelled static objects: exact centres, tick-timed then retimed (acceleration <= 1.5 m/s^2,
    # 0.1 s ticks, <= 40 ms capture offset -> < 6 mm).
    assert motion_errors("em-so", frames)[0][:, 0].max() < 0.006


def test_default_radar_vrr_speed_within_noise_model_bound():
    """VoD-like radar: v_r noise sigma = v_res * hypot(1/sqrt(2 SNR), 0.05) >= 0.0117 m/s, plus
    angle noise; the LSQ covariance from the residuals bounds the speed error (4 sigma)."""
    frames = frames_of("urban", 12, lidar=False)
    est = make_estimator("em-vrr").estimate_sequence([f.observation for f in frames])
    z = []
    for f, e in zip(frames, est):
        assert e.velocity is not None, e.reason
        v = f.truth.radar_velocity
        u = v / np.linalg.norm(v)
        sigma_speed = np.sqrt(u @ e.info["velocity_cov"] @ u)
        z.append((np.linalg.norm(e.velocity) - np.linalg.norm(v)) / sigma_speed)
        assert 0.234 * 0.05 <= e.info["sigma"] < 0.06  # residual within the noise model's range
    z = np.array(z)
    assert np.all(np.abs(z) < 4) and np.sqrt(np.mean(z ** 2)) < 2, z


def test_score_ego_cli(tmp_path):
    from radsim.cli import main

    rc = main(["score-ego", "--scenario", "straight", "--frames", "4", "--seed", "0",
               "--methods", "em-p", "em-vrr", "em-oracle", "--out", str(tmp_path)])
    assert rc == 0
    rows = list(csv.DictReader(open(tmp_path / "ego_results.csv")))
    assert [r["method"] for r in rows] == ["em-p", "em-vrr", "em-oracle", "no-correction"]
    for col in ("frames", "rpe_trans_median_m", "rpe_trans_mean_m", "rpe_rot_median_deg", "scd_mean_m", "ms_per_frame"):
        assert col in rows[0]
    oracle = next(r for r in rows if r["method"] == "em-oracle")
    assert float(oracle["rpe_trans_median_m"]) < 1e-9
    assert (tmp_path / "ego_results.md").read_text().count("|") > 10
