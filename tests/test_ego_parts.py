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


# ----------------------------------------------------------------------------- em-g-*: preprocessing
def test_crop_range_and_ground_cut():
    from accumulate.ego.gicp import above_ground, crop_range

    pts = np.array([[1.0, 0, 0, 7], [3.0, 0, 0, 7], [0, 50.0, 0, 7], [80.0, 0, 0, 7], [81.0, 0, 0, 7],
                    [np.nan, 0, 0, 7]], np.float32)
    xyz = crop_range(pts, 3.0, 80.0)  # both ends inclusive, NaN dropped, the 4th column dropped
    np.testing.assert_array_equal(xyz, [[3.0, 0, 0], [0, 50.0, 0], [80.0, 0, 0]])
    assert xyz.dtype == np.float64
    # ground at z = -1.6 near the sensor, a far hill at z = +2 does not move the ground height
    rng = np.random.default_rng(0)
    ground = np.c_[rng.uniform(-15, 15, (200, 2)), np.full(200, -1.6)]
    wall = np.c_[np.full(50, 10.0), rng.uniform(-5, 5, 50), rng.uniform(-1.2, 2.0, 50)]
    hill = np.c_[rng.uniform(30, 40, (30, 2)), np.full(30, 2.0)]
    low = np.array([[5.0, 0.0, -1.35]])  # 0.25 m above the ground: cut
    xyz = np.r_[ground, wall, hill, low]
    kept = above_ground(xyz, 0.3)
    np.testing.assert_array_equal(kept, xyz[xyz[:, 2] > -1.6 + 0.3])
    assert above_ground(xyz, None) is xyz and len(above_ground(np.zeros((0, 3)), 0.3)) == 0
    far_only = hill.copy()  # nothing within 20 m: the 5th percentile of all heights
    np.testing.assert_array_equal(above_ground(far_only, 0.3), far_only[far_only[:, 2] > 2.3])


def test_gicp_options_and_refusals():
    from accumulate.ego.gicp import DEFAULTS

    g = make_estimator("em-g-radar")
    assert g.name == "em-g-radar" and not g.needs_lidar and g.opt == DEFAULTS["radar"]
    lid = make_estimator("em-g-lidar", max_range=60.0)
    assert lid.needs_lidar and lid.opt["max_range"] == 60.0 and lid.opt["min_range"] == 3.0
    with pytest.raises(ValueError, match="sensor"):
        make_estimator("accumulate.ego.gicp:GicpEgo", sensor="sonar")
    with pytest.raises(ValueError, match="unknown options"):
        make_estimator("em-g-radar", coarse=1.0)
    with pytest.raises(ValueError, match="downsampling_resolution"):
        make_estimator("em-g-radar", downsampling_resolution=0.0)


def _radar_pair(n=400, seed=0):
    """The same static points seen before and after ``T_MOTION`` (radar scans)."""
    rng = np.random.default_rng(seed)
    world = np.r_[np.c_[rng.uniform(5, 40, n // 2), np.full(n // 2, 6.0), rng.uniform(-1, 3, n // 2)],
                  np.c_[rng.uniform(5, 40, n // 4), np.full(n // 4, -7.0), rng.uniform(-1, 3, n // 4)],
                  np.c_[np.full(n // 4, 42.0), rng.uniform(-7, 6, n // 4), rng.uniform(-1, 3, n // 4)]]
    obs = []
    for k, T in enumerate((np.eye(4), T_MOTION)):
        radar = np.zeros((len(world), 7), np.float32)
        radar[:, :3] = apply_T(T, world)
        obs.append(Observation(0, k, 0.1 * k, radar, None, Labels.empty(), RIG.calibration, None))
    return obs


def test_gicp_radar_exact_inliers_and_refusals():
    obs = _radar_pair()
    e = _run("em-g-radar", obs)
    n = e.info["n_source"]  # 400 points, a couple merged by the 5 cm voxels
    assert e.ok and e.info["converged"] and 390 <= n <= 400 and e.info["num_inliers"] >= 0.97 * n
    np.testing.assert_allclose(e.T_cur_prev, T_MOTION, atol=1e-4)
    assert e.info["retime_factor"] is None  # radar scans are already at the captures
    # too few inliers: the requirement names both numbers
    e = _run("em-g-radar", obs, min_inliers=1000)
    assert e.T_cur_prev is None and e.reason == "too few inliers (%d < 1000)" % e.info["num_inliers"]
    e = _run("em-g-radar", obs, min_inlier_fraction=1.01)
    assert e.T_cur_prev is None and e.reason.endswith(f"< {1.01 * n:.0f})")
    # fewer points than num_neighbors: no radar points to register
    few = copy.copy(obs[1])
    few.radar = obs[1].radar[:7]
    assert _run("em-g-radar", [obs[0], few]).reason == "no radar points"
    empty = copy.copy(obs[1])
    empty.radar = obs[1].radar[:0]
    assert _run("em-g-radar", [obs[0], empty]).reason == "no radar points"


def test_gicp_prior_is_the_previous_estimate():
    """After a failure (no points) the prior is dropped: the next pair starts from identity again,
    and from the previous estimate otherwise; with ``init="identity"`` always from identity."""
    a, b = _radar_pair()
    c = copy.copy(b)  # the same motion once more
    c.index, c.radar = 2, b.radar.copy()
    c.radar[:, :3] = apply_T(T_MOTION, b.radar[:, :3].astype(np.float64))
    g = make_estimator("em-g-radar")
    out = g.estimate_sequence([a, b, c])
    np.testing.assert_allclose(out[2].T_cur_prev, T_MOTION, atol=1e-4)
    np.testing.assert_allclose(g._last, out[2].T_cur_prev, atol=1e-12)
    # a prior of the exact motion converges at once
    assert out[2].info["iterations"] <= out[1].info["iterations"]
    empty = copy.copy(b)
    empty.radar = b.radar[:0]
    g.estimate_sequence([a, empty])
    assert g._last is None


def test_gicp_lidar_maps_into_the_radar_frame_and_retimes():
    """The lidar's motion ``T_l`` is the radar's ``inv(T_lidar_radar) T_l T_lidar_radar``; with
    capture stamps it is rescaled by the capture / tick ratio."""
    rng = np.random.default_rng(2)
    T_lr = RIG.calibration.T_lidar_radar
    T_lidar = T_lr @ T_MOTION @ inv_T(T_lr)
    world = np.r_[np.c_[rng.uniform(-30, 30, (6000, 2)), rng.uniform(-1.0, 4.0, 6000)]]
    world = world[np.abs(world[:, 1]) > 5]  # two walls of boxes either side, no ground
    obs = []
    for k, (T, stamp) in enumerate(((np.eye(4), 0.01), (T_lidar, 0.087))):
        cloud = np.c_[apply_T(T, world), np.zeros(len(world))].astype(np.float32)
        obs.append(Observation(0, k, 0.1 * k, np.zeros((0, 7), np.float32), cloud, Labels.empty(), RIG.calibration,
                               None, radar_timestamp=stamp))
    e = _run("em-g-lidar", obs, ground_clearance=None, retime=False)
    np.testing.assert_allclose(e.T_cur_prev, T_MOTION, atol=2e-3)
    r = _run("em-g-lidar", obs, ground_clearance=None)
    assert r.info["retime_factor"] == pytest.approx(0.77)
    np.testing.assert_allclose(r.T_cur_prev, se3_exp(0.77 * _log(e.T_cur_prev)), atol=1e-9)


def test_every_causal_estimator_streams_from_its_first_update():
    """A fresh estimator (no estimate_sequence first) takes update() at once: its constructor has
    reset it, so the first frame is reported as such (the Accumulator streams estimators this way)."""
    from accumulate.ego import ESTIMATORS

    obs = _radar_pair()[0]
    obs.poses = _pair()[0].poses
    for name in ESTIMATORS:
        est = make_estimator(name)
        if not getattr(est, "causal", True) or getattr(est, "reads_truth", False) or getattr(est, "needs_lidar", False):
            continue
        e = est.update(obs)
        assert e.T_cur_prev is None and e.reason == "first frame", name


def test_lever_arm_from_nested_lists():
    """A mounting given as nested lists (a config file's) reads as the array."""
    R, r = sensor_in_vehicle(RIG.T_ego_radar.tolist())
    np.testing.assert_array_equal(R, RIG.T_ego_radar[:3, :3])
    np.testing.assert_array_equal(r, RIG.T_ego_radar[:3, 3])


def test_estimate_sequence_restarts_and_causality_is_checked():
    obs = _pair()
    est = make_estimator("em-p")
    first = est.estimate_sequence(obs)
    again = est.estimate_sequence(obs)  # resets: the first frame again, the same motion
    assert again[0].reason == "first frame"
    np.testing.assert_array_equal(first[1].T_cur_prev, again[1].T_cur_prev)
    make_estimator("em-p").check_causal()  # causal: no error
    with pytest.raises(ValueError, match="em-mg-lidar is not causal"):
        make_estimator("em-mg-lidar").check_causal()


def test_em_so_second_pass_gate_exactly_three_and_tick_timed_prediction():
    # no odometry and no trimming: the fit's own gate alone drops the car that drove 2 m
    e = _run("em-so", _pair(creep=0.0), use_odometry=False, trim_factor=1e9)
    np.testing.assert_allclose(e.T_cur_prev, T_MOTION, atol=1e-12)
    assert e.info["n_used"] == 7
    # exactly three static objects are enough
    e = _run("em-so", _pair(), classes=("bicycle_rack", "truck", "motor"))
    assert e.info["n_used"] == 3
    np.testing.assert_allclose(e.T_cur_prev, T_MOTION, atol=1e-12)
    # the odometry prediction is compared with the labels at the ticks, not retimed: captures 30 ms
    # apart (ticks 100 ms) scale only the result, not the gate (a retimed prediction would miss
    # every centre by 0.7 x 0.8 m, beyond the 0.5 m gate)
    e = _run("em-so", _pair(stamps=(0.0, 0.03)))
    assert e.info["n_used"] == 6 and e.info["retime_factor"] == pytest.approx(0.3)
    np.testing.assert_allclose(e.T_cur_prev, se3_exp(0.3 * _log(T_MOTION)), atol=1e-12)


def _relabel(obs, row, cls):
    out = copy.deepcopy(obs)
    for o in out:
        o.labels.cls = o.labels.cls.astype("<U16")
        o.labels.cls[row] = cls
    return out


def test_em_so_refit_on_three_and_trimming_down_to_three():
    # three static objects and the car that drove 2 m (its own class): the fit of all four leaves
    # residuals 0.35, 0.50, 0.69 and 1.39 m; a 0.8 m gate keeps the three, whose refit is exact
    # (no odometry, no trimming)
    obs = _relabel(_pair(creep=0.0), 6, "vehicle_other")
    e = _run("em-so", obs, classes=("bicycle_rack", "truck", "motor", "vehicle_other"), use_odometry=False,
             trim_factor=1e9, gate=0.8)
    assert e.info["n_used"] == 3
    np.testing.assert_allclose(e.T_cur_prev, T_MOTION, atol=1e-12)
    # three static objects and the creeper (0.3 m, within the gate; residual 0.22 m against a median
    # of 0.085 m): trimmed at twice the median, down to the three
    obs = _relabel(_pair(creep=0.3), 7, "moped_scooter")
    e = _run("em-so", obs, classes=("bicycle_rack", "truck", "motor", "moped_scooter"), trim_factor=2.0)
    assert e.info["n_used"] == 3 and sorted(e.info["track_ids"].tolist()) == [10, 13, 14]
    np.testing.assert_allclose(e.T_cur_prev, T_MOTION, atol=1e-12)


def test_gicp_documented_defaults_and_point_counts():
    """The preprocessing choices the module docstring documents, and the point-count limits."""
    from accumulate.ego.gicp import DEFAULTS

    assert DEFAULTS["lidar"] == dict(min_range=3.0, max_range=80.0, ground_clearance=0.3, downsampling_resolution=0.25,
                                     num_neighbors=20, max_correspondence_distance=0.5,
                                     coarse_correspondence_distance=2.0, min_inliers=200, min_inlier_fraction=0.3)
    assert DEFAULTS["radar"] == dict(min_range=0.5, max_range=np.inf, ground_clearance=None,
                                     downsampling_resolution=0.05, num_neighbors=8, max_correspondence_distance=2.0,
                                     coarse_correspondence_distance=None, min_inliers=10, min_inlier_fraction=0.1)
    g = make_estimator("em-g-radar")
    obs = _radar_pair()[0]
    eight = copy.copy(obs)
    eight.radar = obs.radar[:8]  # exactly num_neighbors points: enough to preprocess
    assert g.prepare(eight) is not None
    eight.radar = obs.radar[:7]
    assert g.prepare(eight) is None
    no_lidar = copy.copy(obs)
    no_lidar.lidar = None
    assert make_estimator("em-g-lidar").prepare(no_lidar) is None
    assert _run("em-g-lidar", [no_lidar, no_lidar]).reason == "no lidar points"
