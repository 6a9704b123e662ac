"""Accumulator, correctors and point errors on a hand-made world whose every answer is known.

The radar translates at ``V`` along the world x axis (fixed heading ``PSI``, no rotation, 1 m up);
the world holds static points, a car (track 7) driving at ``V_CAR`` with constant heading, a
parked car (track 3) and one false alarm per scan. Radar columns are exact (``v_r = u . (v_obj -
v_s)``, ``v_rc = u . v_obj``) and so are the labels (boxes at the radar's capture time), so the
errors the tests assert are the closed forms of the module docstrings, to the float32 columns.
Fast: no simulator, no ray casting.
"""
from __future__ import annotations

import numpy as np
import pytest
from scipy.spatial.transform import Rotation

from accumulate import make_corrector
from accumulate.accumulator import Accumulator, accumulate_sequence
from accumulate.dynamic import DEFAULT_MARGIN, DopplerTrackCorrector
from accumulate.evaluation.point_errors import PointErrors, point_errors, summarize
from radsim.frame import FALSE_ALARM, STATIC, Frame, Labels, ObjectStates, Observation, Poses, Truth
from radsim.geometry import apply_T, inv_T, make_T, unit
from radsim.sensors.rig import SensorRig

RIG = SensorRig()
V, PSI = 5.0, 0.1  # radar speed (m/s, world x) and heading (rad)
V_CAR = np.array([-6.0, 1.0, 0.0])  # world frame
CAR_SIZE, PARKED_SIZE = np.array([4.0, 2.0, 1.5]), np.array([4.5, 1.8, 1.4])
R_RADAR = Rotation.from_euler("z", PSI).as_matrix()
CAR_YAW = np.arctan2(V_CAR[1], V_CAR[0])


def T_world_radar(t):
    return make_T(R_RADAR, [V * t, 0.0, 1.0])


def T_world_car(t):
    return make_T(Rotation.from_euler("z", CAR_YAW).as_matrix(), np.array([40.0, -2.0, 0.0]) + V_CAR * t)


T_WORLD_PARKED = make_T(Rotation.from_euler("z", 0.3).as_matrix(), [25.0, 6.0, 0.0])


def world(n_frames=5, dt=0.1, seed=0, stamps=True, noise=0.0):
    """Frames at ``k dt`` (delivery = capture, exposed when ``stamps``); ``noise`` (m) added to the
    measured positions only (truth keeps the noise-free ones)."""
    rng = np.random.default_rng(seed)
    static_world = np.c_[rng.uniform(10, 60, 60), rng.choice([-8.0, 9.0], 60), rng.uniform(0, 3, 60)]
    car_body = np.c_[rng.uniform(-1.9, 1.9, 25), rng.uniform(-0.9, 0.9, 25), rng.uniform(0.1, 1.4, 25)]
    parked_body = np.c_[rng.uniform(-2.2, 2.2, 15), rng.uniform(-0.8, 0.8, 15), rng.uniform(0.1, 1.3, 15)]
    ids, cls = np.array([3, 7]), np.array(["Car", "Car"])
    sizes = np.stack([PARKED_SIZE, CAR_SIZE])
    frames = []
    for k in range(n_frames):
        t = k * dt
        Twr, Twc = T_world_radar(t), T_world_car(t)
        Trw = inv_T(Twr)
        v_s = R_RADAR.T @ np.array([V, 0.0, 0.0])
        p_static = apply_T(Trw, static_world)
        p_car = apply_T(Trw @ Twc, car_body)
        p_parked = apply_T(Trw @ T_WORLD_PARKED, parked_body)
        fa = np.array([[15.0, 1.0, 0.5]])
        xyz = np.r_[p_static, p_car, p_parked, fa]
        v_obj = np.r_[np.zeros((60, 3)), np.tile(R_RADAR.T @ V_CAR, (25, 1)), np.zeros((16, 3))]
        u = unit(xyz)
        v_rc = np.einsum("ni,ni->n", u, v_obj)
        radar = np.zeros((len(xyz), 7), np.float32)
        meas = xyz + (rng.normal(0, noise, xyz.shape) if noise else 0.0)
        radar[:, :3], radar[:, 3], radar[:, 4], radar[:, 5] = meas, 1.0, v_rc - u @ v_s, v_rc
        inst = np.r_[np.full(60, STATIC), np.full(25, 7), np.full(15, 3), [FALSE_ALARM]]
        body = np.r_[static_world, car_body, parked_body, np.full((1, 3), np.nan)]
        T_wo = np.stack([T_WORLD_PARKED, Twc])
        centres = apply_T(Trw, np.einsum("kij,kj->ki", T_wo[:, :3, :3], np.c_[np.zeros((2, 2)), sizes[:, 2] / 2])
                          + T_wo[:, :3, 3])
        yaw = np.array([0.3, CAR_YAW]) - PSI
        labels = Labels(cls, ids, centres, sizes, yaw)
        T_oc = Twr @ inv_T(RIG.calibration.T_camera_radar)
        obs = Observation(0, k, t, radar, None, labels, RIG.calibration, Poses(T_oc, T_oc, T_oc),
                          radar_timestamp=t if stamps else None)
        objects = ObjectStates(ids, cls, sizes, T_wo, np.stack([np.zeros(3), V_CAR]), np.zeros((2, 3)))
        truth = Truth(t, Twr, v_s, np.zeros(3), inst, xyz, body, t, Twr, np.zeros(0, np.int64), objects)
        frames.append(Frame(obs, truth))
    return frames


CAR = slice(60, 85)
PARKED = slice(85, 100)


def car_rows(cloud):
    return (cloud.point >= 60) & (cloud.point < 85)


@pytest.fixture(scope="module")
def frames():
    return world()


# ----------------------------------------------------------------------------- accumulator
def test_pose_chain_stack_and_columns(frames):
    """em-p + none: past scans moved by the odometry chain, points and columns in order."""
    clouds = accumulate_sequence(frames, "em-p", "none", scans=3)
    assert [c.frames for c in clouds] == [[0], [1, 0], [2, 1, 0], [3, 2, 1], [4, 3, 2]]
    assert [c.dropped for c in clouds] == ["sequence start"] * 2 + [None] * 3
    c = clouds[4]
    n = len(frames[0].observation.radar)
    assert len(c) == 3 * n and c.sequence == 0
    np.testing.assert_array_equal(c.frame, np.repeat([4, 3, 2], n))
    np.testing.assert_array_equal(c.point, np.tile(np.arange(n), 3))
    np.testing.assert_array_equal(c.age, np.repeat([0, 1, 2], n))
    for age, k in enumerate(c.frames):
        sel = c.frame == k
        T = inv_T(T_world_radar(0.4)) @ T_world_radar(0.1 * k)
        np.testing.assert_allclose(c.T_ref_scan[age], T, atol=1e-12)
        src = frames[k].observation.radar
        np.testing.assert_allclose(c.xyz[sel], apply_T(T, src[:, :3].astype(np.float64)), atol=1e-12)
        np.testing.assert_array_equal(c.points[sel, 3:6], src[:, 3:6])
        np.testing.assert_array_equal(c.points[sel, :3], c.xyz[sel].astype(np.float32))
    # the static world lands where the newest scan saw it (float32 columns: 1e-5 m at 60 m)
    static = c.point < 60
    np.testing.assert_allclose(c.xyz[static], frames[4].observation.radar[c.point[static], :3], atol=2e-5)


def test_missing_motion_drops_older_scans_and_a_new_sequence_restarts(frames):
    acc = Accumulator(5, "none")
    acc.push(frames[0], None)
    acc.push(frames[1], inv_T(T_world_radar(0.1)) @ T_world_radar(0.0))
    c = acc.push(frames[2], None)
    assert c.frames == [2] and c.dropped == "no ego-motion estimate at frame 2: older scans dropped"
    other = Frame(Observation(1, 0, 0.0, frames[3].observation.radar, None, frames[3].observation.labels,
                              RIG.calibration, frames[3].observation.poses), frames[3].truth)
    c = acc.push(other, np.eye(4))  # a new sequence ignores the motion
    assert c.frames == [0] and c.sequence == 1 and c.dropped == "sequence start"
    np.testing.assert_array_equal(c.xyz, frames[3].observation.radar[:, :3].astype(np.float64))
    with pytest.raises(TypeError, match="T_cur_prev"):
        acc.push(frames[4])
    with pytest.raises(ValueError, match="scans"):
        Accumulator(1.5)
    with pytest.raises(ValueError, match="2 motions for 3 frames"):
        accumulate_sequence(frames[:3], motions=[None, None])


def test_streaming_ego_equals_batch(frames):
    acc = Accumulator(4, "dyn-gt", ego="em-p")
    batch = accumulate_sequence(frames, "em-p", "dyn-gt", scans=4)
    for f, b in zip(frames, batch):
        c = acc.push(f.observation)
        np.testing.assert_array_equal(c.points, b.points)


# ----------------------------------------------------------------------------- correctors
def test_no_correction_leaves_the_car_where_it_was(frames):
    """Exact ego-motion, no correction: a car point from scan i is off by the car's displacement
    ``V_CAR (t_ref - t_i)``; the static world, the parked car and the false alarm have no error."""
    clouds = accumulate_sequence(frames, "em-oracle", "none", scans=5)
    c = clouds[4]
    err = point_errors(c, frames)
    car = car_rows(c)
    expect = np.linalg.norm(V_CAR) * 0.1 * c.age
    np.testing.assert_allclose(err.motion[car], expect[car], atol=2e-5)
    assert np.nanmax(err.motion[~car]) < 2e-5
    np.testing.assert_array_equal(err.scored, c.point != 100)  # the false alarm is not scored
    np.testing.assert_array_equal(err.dynamic, car)  # parked: static for the metric
    # the car moved beyond its box grown by 0.2 m once it has moved more than ~ half its length
    ref = inv_T(T_world_car(0.4)) @ T_world_radar(0.4)
    q = apply_T(ref, c.xyz[car])
    half = CAR_SIZE / 2 + 0.2
    out = (np.abs(q[:, 0]) > half[0]) | (np.abs(q[:, 1]) > half[1]) | (q[:, 2] < -0.2) | (q[:, 2] > CAR_SIZE[2] + 0.2)
    np.testing.assert_array_equal(err.outside[car], out)
    assert err.outside[car & (c.age == 4)].any() and not err.outside[car & (c.age == 0)].any()
    assert not err.outside[~car].any()
    s = summarize(err)
    past = c.age >= 1
    assert s["static_points"] == int((past & ~car & (c.point != 100)).sum())
    assert s["dynamic_points"] == int((past & car).sum()) == 100
    assert s["dynamic_err_median_m"] == pytest.approx(np.median(expect[car & past]), abs=2e-5)
    assert s["dynamic_err_mean_m"] == pytest.approx(np.linalg.norm(V_CAR) * 0.25, abs=2e-5)
    assert s["dynamic_err_p90_m"] == pytest.approx(np.percentile(expect[car & past], 90), abs=2e-5)
    assert s["tail_fraction"] == pytest.approx(err.outside[car & past].mean())
    assert s["static_err_median_m"] < 2e-5 and s["static_err_p90_m"] < 2e-5
    assert s["current_total_median_m"] < 2e-5


@pytest.mark.parametrize("dyn", ["dyn-gt", "dyn-oracle"])
def test_box_and_oracle_correctors_are_exact_on_exact_labels(frames, dyn):
    c = accumulate_sequence(frames, "em-oracle", dyn, scans=5)[4]
    err = point_errors(c, frames)
    assert np.nanmax(err.motion) < 3e-5 and not err.outside.any()


def test_dyn_vrr_is_exact_along_the_line_of_sight_only(frames):
    """dyn-vrr shifts a moving point by ``u v_rc dt``: the line-of-sight part of the car's
    displacement; what is left is the tangential part, ``|V_CAR - (u . V_CAR) u| dt``. Static
    points (``|v_rc| = 0``) are untouched."""
    c = accumulate_sequence(frames, "em-oracle", "dyn-vrr", scans=3)[4]
    err = point_errors(c, frames)
    car = car_rows(c)
    for age, k in enumerate(c.frames):
        sel = car & (c.frame == k)
        u = unit(frames[k].observation.radar[c.point[sel], :3].astype(np.float64))
        v = R_RADAR.T @ V_CAR
        tangential = np.linalg.norm(v - (u @ v)[:, None] * u, axis=1) * 0.1 * age
        np.testing.assert_allclose(err.motion[sel], tangential, atol=3e-5)
    assert np.nanmax(err.motion[~car]) < 2e-5
    with pytest.raises(ValueError):
        make_corrector("dyn-vrr", threshold="x")


def test_dyn_vkf_recovers_the_car_velocity_and_corrects(frames):
    """Exact Doppler of a rigid translation and an exact heading: the filter's velocity after five
    scans is the car's (the prior's pull toward 0 along the heading has information 1/10^2 against
    ~25 points x u_x^2 / 0.15^2 ~ 1e3 per scan: < 1e-4 relative), and the accumulated car is in place
    to that error times the age (<= 0.4 s)."""
    frames6 = world(6)
    corr = DopplerTrackCorrector()
    acc = Accumulator(5, corr)
    T = [None] + [inv_T(T_world_radar(0.1 * k)) @ T_world_radar(0.1 * (k - 1)) for k in range(1, 6)]
    for f, Tk in zip(frames6, T):
        c = acc.push(f.observation, Tk)
    state = acc._stack[-1].state
    np.testing.assert_array_equal(state["ids"], [3, 7])
    v_true = R_RADAR.T @ V_CAR
    assert np.linalg.norm(state["vel"][1, :2] - v_true[:2]) < 1e-3 * np.linalg.norm(V_CAR)
    assert np.linalg.norm(state["vel"][0]) < 1e-3  # the parked car: no Doppler, no motion
    err = point_errors(c, frames6)
    car = car_rows(c)
    assert np.nanmax(err.motion[car]) < 0.4 * 1e-3 * np.linalg.norm(V_CAR) + 3e-5
    assert np.nanmax(err.motion[~car]) < 2e-5  # the parked car stays (|v| < min_speed)
    np.testing.assert_array_equal(state["track_of_point"], np.r_[np.full(60, -1), np.full(25, 7),
                                                                 np.full(15, 3), [-1]])


def test_default_margin_is_the_papers_box_extension():
    """Points 0.15 m outside a box side belong to it, 0.25 m outside do not (0.2 m per side)."""
    assert DEFAULT_MARGIN == 0.2
    labels = Labels(np.array(["Car"]), np.array([5]), np.array([[10.0, 0.0, 0.0]]), np.array([[4.0, 2.0, 1.5]]),
                    np.zeros(1))
    radar = np.zeros((2, 7), np.float32)
    radar[:, :3] = [[12.15, 0.0, 0.0], [12.25, 0.0, 0.0]]
    obs = Observation(0, 0, 0.0, radar, None, labels, RIG.calibration, None)
    for name in ("dyn-gt", "dyn-vkf"):
        st = make_corrector(name).prepare(obs, None, None)
        got = st["assign"] if name == "dyn-gt" else st["track_of_point"]
        np.testing.assert_array_equal(got, [0, -1] if name == "dyn-gt" else [5, -1])


def test_dyn_gt_boxes_unmatched_in_the_reference_stay(frames):
    """A track labelled in the old scan only (here: track ids above and below the reference's)
    gets no correction; the matched car still does."""
    from accumulate.accumulator import Scan

    corr = make_corrector("dyn-gt")
    old, new = frames[0].observation, frames[2].observation
    for ids in ([9, 7], [1, 7]):  # the parked car (row 0) renamed
        o = Observation(0, 0, old.timestamp, old.radar, None,
                        Labels(old.labels.cls, np.array(ids), old.labels.center, old.labels.size, old.labels.yaw),
                        old.calib, old.poses, old.radar_timestamp)
        s = Scan(o, None, corr.prepare(o, None, None), 0.0, o.radar[:, :3].astype(float),
                 inv_T(T_world_radar(0.2)) @ T_world_radar(0.0))
        r = Scan(new, None, corr.prepare(new, None, None), 0.2, new.radar[:, :3].astype(float))
        D = corr.motions(s, r)
        np.testing.assert_array_equal(D[0], np.eye(4))  # not in the reference
        car = 1
        T_obj = inv_T(T_world_radar(0.2)) @ T_world_car(0.2) @ inv_T(T_world_car(0.0)) @ T_world_radar(0.2)
        np.testing.assert_allclose(D[car], T_obj, atol=1e-9)


def test_point_errors_total_adds_the_measurement_noise():
    """With 5 cm of position noise the motion error is the noise carried along (the target is the
    *measured* point moved exactly), the total error is against the noise-free position: in the
    newest scan motion is 0 and total the noise itself."""
    noisy = world(3, noise=0.05)
    c = accumulate_sequence(noisy, "em-oracle", "dyn-oracle", scans=3)[2]
    err = point_errors(c, noisy)
    cur = (c.age == 0) & err.scored
    assert np.nanmax(err.motion[err.scored]) < 3e-5
    np.testing.assert_allclose(err.total[cur], np.linalg.norm(noisy[2].observation.radar[c.point[cur], :3]
                                                              - noisy[2].truth.radar_true_xyz[c.point[cur]], axis=1),
                               atol=1e-5)
    assert 0.05 < np.median(err.total[err.scored]) < 0.12  # chi with 3 dof: median 1.54 sigma = 0.077
    s = summarize(err)
    assert s["static_total_median_m"] == pytest.approx(np.median(err.total[(c.age >= 1) & err.scored & ~err.dynamic]))
    assert s["dynamic_total_median_m"] == pytest.approx(np.median(err.total[(c.age >= 1) & err.dynamic]))
    # frames given as a mapping (sequence, index) -> Frame give the same
    same = point_errors(c, {(0, k): f for k, f in enumerate(noisy)})
    np.testing.assert_array_equal(same.total, err.total)
    parts = PointErrors.concatenate([err, same])
    assert len(parts.motion) == 2 * len(err.motion) and parts.scored.dtype == bool
    assert len(PointErrors.concatenate([]).motion) == 0
    assert np.isnan(summarize(PointErrors.concatenate([]))["static_err_median_m"])
    with pytest.raises(ValueError, match="no truth"):
        point_errors(c, [Frame(f.observation) for f in noisy])


def test_moving_speed_and_tail_margin_options(frames):
    c = accumulate_sequence(frames, "em-oracle", "none", scans=5)[4]
    fast = point_errors(c, frames, moving_speed=10.0)  # the car's 6.1 m/s is not "moving" then
    assert not fast.dynamic.any() and not fast.outside.any()
    wide = point_errors(c, frames, tail_margin=5.0)  # 2.4 m of motion stays within a 5 m margin
    assert wide.dynamic.any() and not wide.outside.any()
