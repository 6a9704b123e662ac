"""em-so (static labelled objects), em-p (the pose chain) and the estimator base class on hand-made
observations whose exact answer is known (fast; no simulator)."""
from __future__ import annotations

import copy

import numpy as np
import pytest
from scipy.spatial.transform import Rotation

from accumulate.ego import EgoEstimate, make_estimator
from accumulate.ego.base import PairwiseEstimator, finite_or_none, motion_from_twist, sensor_in_vehicle
from accumulate.ego.objects import STATIC_CLASSES, kabsch, spread
from accumulate.ego.pose import pose_chain
from radsim.frame import Labels, Observation, Poses
from radsim.geometry import apply_T, inv_T, make_T, se3_exp
from radsim.sensors.rig import SensorRig

RIG = SensorRig()
T_MOTION = make_T(Rotation.from_euler("z", 0.04).as_matrix(), [-0.8, 0.05, 0.01])  # T_cur_prev


def _labels(cls, ids, centres):
    n = len(ids)
    return Labels(np.array(cls), np.array(ids), np.asarray(centres, float), np.ones((n, 3)), np.zeros(n))


def _pair(stamps=None, odometry=True, creep=0.3, noise=0.0, seed=0):
    """Two observations: six static objects of static classes, a car that drove 2 m, one that crept
    ``creep`` m, a pedestrian standing still (never used) and a box seen in one frame only."""
    rng = np.random.default_rng(seed)
    c0 = np.c_[rng.uniform(5, 40, 9), rng.uniform(-10, 10, 9), rng.uniform(-1, 1, 9)]
    c1 = apply_T(T_MOTION, c0) + rng.normal(0, noise, c0.shape) if noise else apply_T(T_MOTION, c0)
    c1[6] += [2.0, 0.0, 0.0]
    c1[7] += [creep, 0.0, 0.0]
    cls = ["bicycle_rack", "Car", "human_depiction", "truck", "motor", "bicycle", "Car", "Car", "Pedestrian"]
    ids = list(range(10, 19))
    a = _labels(cls + ["Car"], ids + [40], np.r_[c0, [[9.0, 9.0, 0.0]]])
    b = _labels(cls + ["Car"], ids + [41], np.r_[c1, [[9.0, 9.0, 0.0]]])
    T_cr = RIG.calibration.T_camera_radar
    W0 = make_T(Rotation.from_euler("z", 0.5).as_matrix(), [100.0, 50.0, 0.0]) @ inv_T(T_cr)
    W1 = W0 @ T_cr @ inv_T(T_MOTION) @ inv_T(T_cr)  # so that the pose chain gives T_MOTION
    poses = (Poses(W0, W0, W0), Poses(W1, W1, W1)) if odometry else (Poses(None, None, None),) * 2
    t = (0.0, 0.1)
    s = stamps or (None, None)
    return [Observation(0, k, t[k], np.zeros((0, 7), np.float32), None, (a, b)[k], RIG.calibration, poses[k],
                        radar_timestamp=s[k]) for k in range(2)]


def _run(name, obs, **options):
    out = make_estimator(name, **options).estimate_sequence(obs)
    assert out[0].reason == "first frame"
    return out[1]


def test_em_so_gates_the_mover_and_trims_the_creeper():
    e = _run("em-so", _pair())
    np.testing.assert_allclose(e.T_cur_prev, T_MOTION, atol=1e-12)
    assert e.info["n_matched"] == 8  # the pedestrian and the one-frame boxes are not matched
    assert e.info["n_used"] == 6 and e.info["track_ids"].tolist() == list(range(10, 16))
    assert e.info["retime_factor"] is None
    # without odometry the fit's own gate and the trimming find the same six
    e = _run("em-so", _pair(), use_odometry=False)
    np.testing.assert_allclose(e.T_cur_prev, T_MOTION, atol=1e-12)
    assert e.info["n_used"] == 6
    # a creep of 4 cm stays under the 5 cm trim floor: kept, and the fit is off by less than it
    e = _run("em-so", _pair(creep=0.04))
    assert e.info["n_used"] == 7
    err = np.linalg.norm(e.T_cur_prev[:3, 3] - T_MOTION[:3, 3])
    assert 1e-4 < err < 0.04
    # a creeper 3x above the median residual of noisy statics is trimmed, one within it is kept
    noisy = _run("em-so", _pair(creep=0.3, noise=0.01))
    assert noisy.info["n_used"] == 6
    assert _run("em-so", _pair(creep=0.3, noise=0.01), trim_factor=100.0, trim_floor=1.0).info["n_used"] == 7


def test_em_so_classes_collinear_and_too_few():
    obs = _pair()
    e = _run("em-so", obs, classes=("Car",))  # cars: 11, the mover (gated) and the creeper (0.3 m < gate)
    assert e.T_cur_prev is None and e.reason == "fewer than three static objects (2)"
    assert e.info["n_matched"] == 3
    line = copy.deepcopy(obs)
    for o in line:
        o.labels.center[:, 1:] = 0.0  # every centre on the x axis (a pure x translation keeps them there)
        o.labels.center[:, 0] = np.arange(len(o.labels.center)) * 3.0 + 5.0
    line[1].labels.center[:, 0] -= 0.8
    e = _run("em-so", line, use_odometry=False)
    assert e.T_cur_prev is None and e.reason == "static objects (nearly) collinear"
    assert spread(np.zeros((2, 3))) == 0.0
    tri = np.array([[0.0, 0.0, 0.0], [3.0, 0.0, 0.0], [0.0, 3.0, 0.0]])
    s = np.linalg.svd(tri - tri.mean(0), compute_uv=False)
    assert spread(tri) == pytest.approx(s[1] / np.sqrt(3))
    assert "Pedestrian" not in STATIC_CLASSES and "Cyclist" not in STATIC_CLASSES
    rng = np.random.default_rng(1)
    p = rng.normal(size=(6, 3))
    np.testing.assert_allclose(kabsch(p, apply_T(T_MOTION, p)), T_MOTION, atol=1e-12)


def test_em_so_and_em_p_retime_with_capture_stamps():
    """The labels and the poses are at the ticks (0.1 s apart); the captures here 0.077 s apart:
    the tick motion's twist is scaled by 0.77 (exact for a constant twist)."""
    obs = _pair(stamps=(0.01, 0.087))
    expect = se3_exp(0.77 * _log(T_MOTION))
    for name in ("em-so", "em-p"):
        e = _run(name, obs)
        assert e.info["retime_factor"] == pytest.approx(0.77)
        np.testing.assert_allclose(e.T_cur_prev, expect, atol=1e-12)
        plain = _run(name, obs, retime=False)
        np.testing.assert_allclose(plain.T_cur_prev, T_MOTION, atol=1e-12)


def _log(T):
    from radsim.geometry import se3_log
    return se3_log(T)


def test_em_p_pose_frames_and_missing_poses():
    obs = _pair()
    np.testing.assert_allclose(_run("em-p", obs).T_cur_prev, T_MOTION, atol=1e-12)
    W0, W1 = obs[0].poses.T_odom_camera, obs[1].poses.T_odom_camera
    np.testing.assert_allclose(pose_chain(RIG.calibration.T_camera_radar, W0, W1), T_MOTION, atol=1e-12)
    for name in ("odom", "map", "utm"):
        o = copy.deepcopy(obs)
        for other in {"odom", "map", "utm"} - {name}:  # only the chosen frame is read
            setattr(o[1].poses, f"T_{other}_camera", np.full((4, 4), np.nan))
        np.testing.assert_allclose(_run("em-p", o, pose=name).T_cur_prev, T_MOTION, atol=1e-12)
    o = copy.deepcopy(obs)
    o[0].poses.T_odom_camera = np.full((4, 4), np.nan)
    assert _run("em-p", o).reason == "no odometry pose"
    o = copy.deepcopy(obs)
    o[1].poses.T_odom_camera = None
    assert _run("em-p", o).reason == "no odometry pose"
    with pytest.raises(ValueError, match="pose"):
        make_estimator("em-p", pose="gps")


class _Fixed(PairwiseEstimator):
    name = "em-fixed"

    def __init__(self, T, velocity=None):
        self.T, self.v = T, velocity
        super().__init__()

    def prepare(self, obs):
        return obs.index

    def estimate(self, prev, cur, prev_state, cur_state):
        return EgoEstimate(self.T, info={"states": (prev_state, cur_state)}, velocity=self.v)


def test_pairwise_base_first_frames_states_and_finiteness():
    obs = [Observation(s, k, 0.1 * k, np.zeros((0, 7), np.float32), None, Labels.empty(), RIG.calibration, None)
           for s, k in [(0, 0), (0, 1), (0, 2), (1, 0), (1, 1)]]
    out = _Fixed(np.eye(4)).estimate_sequence(obs)
    assert [e.reason for e in out] == ["first frame", None, None, "first frame", None]
    assert out[2].info["states"] == (1, 2) and out[4].info["states"] == (0, 1)
    bad = np.eye(4)
    bad[0, 3] = np.nan
    e = _Fixed(bad).estimate_sequence(obs[:2])[1]
    assert e.T_cur_prev is None and e.reason == "non-finite result" and "states" in e.info
    e = _Fixed(np.eye(4), velocity=np.array([np.inf, 0, 0])).estimate_sequence(obs[:2])[1]
    assert e.ok and e.velocity is None
    v = np.array([1.0, 2.0, 3.0])
    assert finite_or_none(EgoEstimate(np.eye(4), velocity=v)).velocity is v
    assert EgoEstimate(None).info == {} and not EgoEstimate(None).ok
    # a Frame is reduced to its observation
    from radsim.frame import Frame
    out = _Fixed(np.eye(4)).estimate_sequence([Frame(o) for o in obs[:2]])
    assert out[1].info["states"] == (0, 1)


def test_motion_from_twist_and_lever_arm():
    v, w, dt = np.array([8.0, 0.3, 0.0]), np.array([0.0, 0.0, 0.2]), 0.1
    T = motion_from_twist(v, w, dt)
    np.testing.assert_allclose(inv_T(T), se3_exp(np.r_[w * dt, v * dt]), atol=1e-15)
    R, r = sensor_in_vehicle(RIG.T_ego_radar)
    np.testing.assert_array_equal(R, RIG.T_ego_radar[:3, :3])
    np.testing.assert_array_equal(r, RIG.T_ego_radar[:3, 3])
