"""Test an ego-motion estimator against radsim's exact truth: copy this file into your tests.

    pip install radsim hypothesis                   # radsim brings the pytest plugin: nothing to configure
    pytest test_my_estimator.py                     # about 10 s on 2 cores
    pytest test_my_estimator.py --radsim-seeds 0-9  # the noisy checks over ten seeds (a nightly job)

``MyDopplerEgo`` stands for your method: replace it by yours (an instance, a class, a registered
name or ``"my_pkg.methods:MyEgo"``). It estimates the radar's velocity by least squares on the
radial velocities (``v_r = -u . v`` for static points, moving ones trimmed away), the yaw rate
from the lever arm (no side slip at the rear axle) and integrates the twist over the scan
interval. Four kinds of check, from exact to statistical:

1. exact-answer scenes with the ideal radar: the answer is known in closed form, so the bound is
   the float32 rounding of the radar columns, not a guess;
2. the radar velocity itself against the closed form, within the rounding bound of each frame;
3. the same drive with the realistic radar over ``--radsim-seeds``, and the scenario presets
   over ``--radsim-presets``: robustness, with bounds from what the method reaches;
4. a property test: for any constant twist and radar mounting hypothesis draws, exact again.

A failure names the frames, shows your estimate and the exact motion side by side and prints
the command that reproduces it (docs/testing.md in radsim).
"""
import numpy as np
import pytest
from hypothesis import given, settings

from accumulate import EgoEstimate, PairwiseEstimator
from accumulate.timing import scan_interval
from radsim.geometry import inv_T, se3_exp
from radsim.sensors.rig import SensorRig
from radsim.testing import assert_accumulation_accuracy, assert_ego_accuracy, ego_errors, scenes, strategies


class MyDopplerEgo(PairwiseEstimator):
    """Doppler least squares with trimming; yaw rate from the radar's lever arm."""

    name = "my-doppler"

    def __init__(self, T_ego_radar=None, inlier_mps: float = 0.2):
        self.T_ego_radar = SensorRig().T_ego_radar if T_ego_radar is None else np.asarray(T_ego_radar, float)
        self.inlier_mps = inlier_mps
        super().__init__()

    def prepare(self, obs):  # the radar's velocity (m/s, radar frame) from one scan
        xyz, v_r = obs.radar[:, :3].astype(float), obs.radar[:, 4].astype(float)
        H = -xyz / np.linalg.norm(xyz, axis=1, keepdims=True)
        keep = np.ones(len(v_r), bool)
        for _ in range(8):  # refit on the points that agree: moving objects and clutter drop out
            v = np.linalg.lstsq(H[keep], v_r[keep], rcond=None)[0]
            res = np.abs(H @ v - v_r)
            new = res < max(self.inlier_mps, 3.0 * np.median(res[keep]))
            if np.array_equal(new, keep):
                break
            keep = new
        return v

    def first_frame(self, obs, v):  # no motion yet, but the velocity is measured
        return EgoEstimate(None, "first frame", velocity=v)

    def estimate(self, prev, cur, v_prev, v):
        R, r = self.T_ego_radar[:3, :3], self.T_ego_radar[:3, 3]
        w = (R @ v)[1] / r[0]  # the radar's lateral velocity in the car frame is w * x_radar
        dt, _ = scan_interval(prev, cur)  # capture stamps when exposed, else 0.1 s
        return EgoEstimate(inv_T(se3_exp(dt * np.concatenate([R.T @ [0.0, 0.0, w], v]))), velocity=v)


STATIC_SCENES = ["reflectors", "straight", "wall", "rotation", "mounted", "lever-arm"]


# 1. Exact on the ideal radar. The only error left is the float32 rounding of x, y, z and v_r: it
# moves the fitted velocity by at most ~2e-6 m/s at these speeds (radsim.testing.scenes.
# float32_doppler_bound), i.e. < 1e-6 m over a 0.1 s scan interval and < 1e-5 deg of yaw through a
# lever arm of 1.5 m or more. A wrong sign, frame or interval is off by centimetres.
@pytest.mark.radsim(scenes=STATIC_SCENES)
def test_exact_on_the_ideal_radar(radsim_scene, radsim_frames):
    est = MyDopplerEgo(T_ego_radar=radsim_scene.T_ego_radar)  # a calibration constant, as on a real car
    assert_ego_accuracy(est, radsim_frames(radsim_scene), trans_m=1e-6, rot_deg=1e-5, stat="max")


# 2. The velocity itself, frame by frame, against the closed form.
def test_radar_velocity_is_the_closed_form(radsim_frames):
    scene = scenes.mounted()
    frames = radsim_frames(scene)
    errs = ego_errors(MyDopplerEgo(T_ego_radar=scene.T_ego_radar), frames)
    for j, (frame, est) in enumerate(zip(frames, errs.estimates)):
        error = np.linalg.norm(est.velocity - scene.expected_radar_velocity(j))
        assert error <= scenes.float32_doppler_bound(frame), (j, error)


# 3. Robustness: the realistic radar (noise, clutter, resolution cells) on the same drive, for each
# --radsim-seeds; and whole scenario presets (moving traffic, pitch and roll) for each
# --radsim-presets, with the capture stamps exposed so that the timing is not what is tested.
# The bounds are ~2x what this method reaches (median 2-5 mm, 0.1 deg worst over seeds 0-9).
def test_robust_on_the_vod_radar(radsim_seed, radsim_frames):
    scene = scenes.lever_arm(radar="vod", seed=radsim_seed)
    assert_ego_accuracy(MyDopplerEgo(T_ego_radar=scene.T_ego_radar), radsim_frames(scene),
                        trans_m=0.01, rot_deg=0.2)


def test_presets(radsim_preset, radsim_seed, radsim_frames):
    frames = radsim_frames(radsim_preset, seed=radsim_seed, frames=20, timing={"expose_radar_timestamp": True})
    assert_ego_accuracy(MyDopplerEgo(), frames, trans_m=0.02, rot_deg=0.1)


# The estimator inside an accumulation: with the exact box motion (dyn-oracle) every past scan of
# the target scene lands on itself, so static and moving points are off only by the rounding.
def test_accumulation_on_the_target_scene(radsim_frames):
    assert_accumulation_accuracy(MyDopplerEgo(), "dyn-oracle", radsim_frames(scenes.target()), scans=5,
                                 static_m=1e-5, dynamic_m=1e-5, stat="max")


# 4. Any constant twist, any mounting (hypothesis draws valid scenes only): exact again. The drawn
# scenes reach 15 m/s, 150 ms scan intervals and lever arms of 0.5 m, so the same rounding bound
# (~3e-6 m/s) allows up to ~5e-6 m and ~5e-5 deg.
@settings(max_examples=6, deadline=None)
@given(strategies.scenes(layouts=["reflectors", "wall"]))
def test_any_constant_twist(scene):
    assert_ego_accuracy(MyDopplerEgo(T_ego_radar=scene.T_ego_radar), scene, trans_m=1e-5, rot_deg=1e-4, stat="max")
