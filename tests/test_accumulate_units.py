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


# ----------------------------------------------------------------------------- dyn-vkf, step by step
def _box_obs(points, vrc, yaw=0.3, cls="Car", track=4, centre=(20.0, 3.0, 0.0), t=0.0):
    labels = Labels(np.array([cls]), np.array([track]), np.array([centre]), np.array([[4.0, 2.0, 1.5]]),
                    np.array([yaw]))
    radar = np.zeros((len(points), 7), np.float32)
    radar[:, :3], radar[:, 5] = points, vrc
    return Observation(0, 0, t, radar, None, labels, RIG.calibration, None)


def _info_update(v, P, U, z, n, s_vr, s_lat):
    """The docstring's update: P+ = inv(inv(P) + U^T U / s^2 + n n^T / s_lat^2), v+ = P+ (inv(P) v + U^T z / s^2)."""
    Pn = np.linalg.inv(np.linalg.inv(P) + U.T @ U / s_vr ** 2 + np.outer(n, n) / s_lat ** 2)
    return Pn @ (np.linalg.inv(P) @ v + U.T @ z / s_vr ** 2), Pn


@pytest.mark.parametrize("cls,s_lat", [("Car", 0.3), ("Pedestrian", 1.0)])
def test_dyn_vkf_first_two_updates_follow_the_docstring(cls, s_lat):
    """The filter against its own specification (class docstring): prior about the box heading,
    information-form update with the heading pseudo-measurement, prediction by the ego rotation
    plus ``(accel_sigma dt)^2 I``, and the gate against the prediction (a ground return with
    ``v_rc = 0`` inside the box is left out)."""
    rng = np.random.default_rng(3)
    yaw = 0.3
    h, n = np.array([np.cos(yaw), np.sin(yaw)]), np.array([-np.sin(yaw), np.cos(yaw)])
    v_true = 4.0 * h + 0.2 * n  # a little side-slip: the pseudo-measurement's pull is visible
    pts = np.c_[20 + rng.uniform(-1.5, 1.5, 12), 3 + rng.uniform(-0.8, 0.8, 12), rng.uniform(-0.5, 0.5, 12)]
    pts = pts.astype(np.float32).astype(np.float64)
    r = np.linalg.norm(pts, axis=1)
    U = pts[:, :2] / r[:, None]
    z = (U @ v_true).astype(np.float32).astype(np.float64)
    corr = DopplerTrackCorrector()
    st = corr.prepare(_box_obs(pts, z, yaw, cls), None, None)
    Rh = np.array([[h[0], n[0]], [h[1], n[1]]])
    P0 = Rh @ np.diag([10.0 ** 2, s_lat ** 2]) @ Rh.T
    v1, P1 = _info_update(np.zeros(2), P0, U, z, n, 0.15, s_lat)
    np.testing.assert_allclose(st["vel"][0, :2], v1, rtol=1e-9, atol=1e-12)
    np.testing.assert_allclose(corr.tracks[4][1], P1, rtol=1e-9, atol=1e-15)
    assert corr.tracks[4][2:] == [0, 1] and st["vel"][0, 2] == 0.0
    # scan 2, 0.08 s later, after an ego yaw of 0.05 rad; one ground return (v_rc = 0) in the box
    a = 0.05
    T = make_T(Rotation.from_euler("z", a).as_matrix(), [0.3, 0.0, 0.0])
    R = T[:2, :2]
    pts2 = np.r_[pts + [0.2, 0.1, 0.0], [[20.0, 3.0, -0.6]]].astype(np.float32).astype(np.float64)
    U2 = pts2[:, :2] / np.linalg.norm(pts2, axis=1)[:, None]
    z2 = np.r_[U2[:-1] @ (R @ v_true), 0.0].astype(np.float32).astype(np.float64)
    st = corr.prepare(_box_obs(pts2, z2, yaw + a, cls), T, 0.08)
    v_pred, P_pred = R @ v1, R @ P1 @ R.T + (3.0 * 0.08) ** 2 * np.eye(2)
    n2 = np.array([-np.sin(yaw + a), np.cos(yaw + a)])
    v2, P2 = _info_update(v_pred, P_pred, U2[:-1], z2[:-1], n2, 0.15, s_lat)  # the ground return gated out
    np.testing.assert_allclose(st["vel"][0, :2], v2, rtol=1e-9, atol=1e-12)
    np.testing.assert_allclose(corr.tracks[4][1], P2, rtol=1e-9, atol=1e-15)
    assert corr.tracks[4][2:] == [0, 2]
    # without a motion the filter starts again
    st = corr.prepare(_box_obs(pts, z, yaw, cls), None, None)
    np.testing.assert_allclose(st["vel"][0, :2], v1, rtol=1e-9, atol=1e-12)


def test_dyn_vkf_refits_without_outliers_and_drops_old_tracks():
    """First scan (nothing to gate against yet): points off the first fit by more than ``gate``
    (1 m/s) are left out and the fit repeated; a track unseen for more than ``max_age`` scans is
    forgotten; a box without points keeps its prior."""
    rng = np.random.default_rng(4)
    pts = np.c_[20 + rng.uniform(-1.5, 1.5, 15), 3 + rng.uniform(-0.8, 0.8, 15), np.zeros(15)]
    U = pts[:, :2] / np.linalg.norm(pts, axis=1)[:, None]
    v_true = 5.0 * np.array([np.cos(0.3), np.sin(0.3)])
    z = U @ v_true
    z[:3] += [-8.0, 7.0, 1.5]  # three outliers, one of them only 1.5 m/s off (beyond the 1 m/s gate)
    z = z.astype(np.float32).astype(np.float64)
    corr = DopplerTrackCorrector()
    st = corr.prepare(_box_obs(pts.astype(np.float32), z), None, None)
    n = np.array([-np.sin(0.3), np.cos(0.3)])
    Rh = np.array([[np.cos(0.3), n[0]], [np.sin(0.3), n[1]]])
    P0 = Rh @ np.diag([100.0, 0.09]) @ Rh.T
    v_all, _ = _info_update(np.zeros(2), P0, U, z, n, 0.15, 0.3)
    keep = np.abs(z - U @ v_all) <= 1.0
    assert 0 < keep.sum() < len(z) and not keep[:3].any()
    v_keep, _ = _info_update(np.zeros(2), P0, U[keep], z[keep], n, 0.15, 0.3)
    np.testing.assert_allclose(st["vel"][0, :2], v_keep, rtol=1e-9, atol=1e-12)
    # an empty box: the track exists with its prior, velocity 0; unseen for 11 scans: gone
    corr = DopplerTrackCorrector(max_age=10)
    corr.prepare(_box_obs(np.zeros((0, 3)), np.zeros(0)), None, None)
    assert corr.tracks[4][3] == 0 and np.array_equal(corr.tracks[4][0], np.zeros(2))
    np.testing.assert_allclose(corr.tracks[4][1], P0, rtol=1e-12)
    far = _box_obs(np.zeros((0, 3)), np.zeros(0), track=5)
    for k in range(10):
        corr.prepare(far, np.eye(4), 0.1)
        assert 4 in corr.tracks
    corr.prepare(far, np.eye(4), 0.1)
    assert 4 not in corr.tracks and 5 in corr.tracks


def test_dyn_vkf_correction_applies_the_reference_velocity_above_min_speed():
    from accumulate.accumulator import Scan

    corr = DopplerTrackCorrector(min_speed=0.3)
    xyz = np.array([[1.0, 2.0, 0.0], [3.0, 4.0, 0.0], [5.0, 6.0, 0.0], [7.0, 8.0, 0.0], [9.0, 1.0, 0.0]])
    scan = Scan(None, None, {"track_of_point": np.array([4, 9, -1, 2, 1]), "ids": np.array([], np.int64),
                             "vel": np.zeros((0, 3))}, 0.1, xyz)
    ref = Scan(None, None, {"track_of_point": np.zeros(0, np.int64), "ids": np.array([1, 2, 4, 6]),
                            "vel": np.array([[0.0, 2.0, 0.0], [0.2, 0.0, 0.0], [3.0, -1.0, 0.0], [5.0, 5.0, 0.0]])},
               0.35, xyz)
    out = corr.correct(xyz, scan, ref)
    np.testing.assert_allclose(out[0], xyz[0] + np.array([3.0, -1.0, 0.0]) * 0.25)  # track 4 moved
    np.testing.assert_allclose(out[4], xyz[4] + np.array([0.0, 2.0, 0.0]) * 0.25)  # track 1 (row 0) too
    np.testing.assert_array_equal(out[1:4], xyz[1:4])  # 9: not in the reference; -1: none; 2: below min_speed
    ref.state["ids"] = np.array([], np.int64)
    ref.state["vel"] = np.zeros((0, 3))
    np.testing.assert_array_equal(corr.correct(xyz, scan, ref), xyz)


def test_dyn_vrr_leaves_static_scans_and_the_origin_alone():
    from accumulate.accumulator import Scan

    c = make_corrector("dyn-vrr")
    radar = np.zeros((3, 7), np.float32)
    radar[:, :3] = [[0.0, 0.0, 0.0], [10.0, 0.0, 0.0], [0.5, 0.5, 0.0]]
    radar[:, 5] = [3.0, 0.2, -2.0]  # a "moving" point at the origin has no line of sight
    obs = Observation(0, 0, 0.0, radar, None, Labels.empty(), RIG.calibration, None)
    st = c.prepare(obs, None, None)
    np.testing.assert_array_equal(st["idx"], [2])
    xyz = radar[:, :3].astype(np.float64)
    out = c.correct(xyz, Scan(obs, None, st, 0.0, xyz), Scan(obs, None, None, 0.5, xyz))
    np.testing.assert_allclose(out[2], xyz[2] + np.array([0.5, 0.5, 0]) / np.sqrt(0.5) * -2.0 * 0.5)
    np.testing.assert_array_equal(out[:2], xyz[:2])
    radar[:, 5] = 0.0
    st = c.prepare(obs, None, None)
    out = c.correct(xyz, Scan(obs, None, st, 0.0, xyz), Scan(obs, None, None, 0.5, xyz))
    assert out is xyz or np.array_equal(out, xyz)
    assert out is not None


def test_accumulator_contract_with_a_plug_in_corrector(frames):
    """The corrector is reset at a sequence start and at a break in the ego-motion (its contract),
    prepared once per scan in order with the motion and the scan interval; the paper's 5 scans are
    the default horizon; non-causal methods are refused."""
    from accumulate.dynamic import Corrector

    class Recorder(Corrector):
        name = "recorder"

        def __init__(self):
            self.log = []

        def reset(self):
            self.log.append("reset")

        def prepare(self, obs, T_cur_prev, dt):
            self.log.append((obs.index, T_cur_prev is None, None if dt is None else round(dt, 9)))
            return obs.index

        def correct(self, xyz, scan, ref):
            return xyz

    rec = Recorder()
    acc = Accumulator(dyn=rec)
    assert acc.scans == 5 and acc.corrector is rec
    rec.log.clear()
    T = np.eye(4)
    for k, motion in enumerate([T, T, None, T]):
        acc.push(frames[k].observation, motion)
    assert rec.log == ["reset", (0, True, None), (1, False, 0.1), "reset", (2, True, None), (3, False, 0.1)]
    assert [s.state for s in acc._stack] == [2, 3]

    class Later(Recorder):
        causal = False

    with pytest.raises(ValueError, match="not causal"):
        Accumulator(3, Later())
    with pytest.raises(ValueError, match="not causal"):
        Accumulator(3, "none", ego="em-mg-lidar")
    assert Accumulator(3, "none", ego="em-p").ego.name == "em-p"


def test_dyn_gt_without_poses_and_without_retiming():
    """Without odometry poses the box motion uses the accumulator's own ego-motion (``B_ref inv(B_i)``
    then carries the ego-motion back out): with the exact ego-motion the car is exact again. With
    stamps at a capture offset (captures 25 ms after the label ticks in the newest frame only) and
    ``retime=False`` the car keeps ``|V_CAR| x 25 ms`` of error; retimed it is exact."""
    frames = world(3)
    c = accumulate_sequence(frames, "em-oracle", "dyn-gt", scans=3, use_poses=False)[2]
    assert np.nanmax(point_errors(c, frames).motion) < 3e-5
    for f in frames:
        f.observation.poses = None
    c = accumulate_sequence(frames, "em-oracle", "dyn-gt", scans=3)[2]
    assert np.nanmax(point_errors(c, frames).motion) < 3e-5
    # stamps say the newest scan was captured 25 ms after its tick (labels and poses at the ticks):
    # dyn-gt's tick motion of the car is rescaled to the capture interval, (0.1 age + 0.025) s
    # instead of 0.1 age s, so retiming moves each past car point by the car's extra 25 ms of travel
    shifted = world(3)
    shifted[2].observation.radar_timestamp = shifted[2].observation.timestamp + 0.025
    plain = accumulate_sequence(shifted, "em-p", "dyn-gt", scans=3, retime=False)[2]
    retimed = accumulate_sequence(shifted, "em-p", "dyn-gt", scans=3)[2]
    car = car_rows(plain) & (plain.age > 0)
    d = np.linalg.norm(retimed.xyz[car] - plain.xyz[car], axis=1)
    np.testing.assert_allclose(d, np.linalg.norm(V_CAR) * 0.025, atol=1e-4)
    assert set(plain.age[car].tolist()) == {1, 2}
    np.testing.assert_allclose(retimed.xyz[~car], plain.xyz[~car], atol=1e-9)  # the rest: no box motion


def test_dyn_oracle_leaves_unlabelled_and_vanished_objects():
    """Points of no object (static, false alarm) and of an object missing from the reference frame's
    truth are not moved; a scan without object points comes back unchanged."""
    from accumulate.accumulator import Scan

    frames = world(2)
    corr = make_corrector("dyn-oracle")
    s, r = frames[0], frames[1]
    xyz = s.observation.radar[:, :3].astype(np.float64)
    scan, ref = Scan(s.observation, s.truth, None, 0.0, xyz), Scan(r.observation, r.truth, None, 0.1, xyz)
    out = corr.correct(xyz, scan, ref)
    car = slice(60, 85)
    # the parked car's motion is the identity to rounding, the rest is not touched
    np.testing.assert_allclose(np.delete(out, np.s_[60:85], axis=0), np.delete(xyz, np.s_[60:85], axis=0), atol=1e-12)
    np.testing.assert_array_equal(out[:60], xyz[:60])
    np.testing.assert_allclose(out[car] - xyz[car], np.tile(R_RADAR.T @ V_CAR * 0.1, (25, 1)), atol=1e-9)
    gone = copy_truth_without_car(r.truth)
    out = corr.correct(xyz, scan, Scan(r.observation, gone, None, 0.1, xyz))
    np.testing.assert_array_equal(out[car], xyz[car])  # the car is not in the reference: not moved
    np.testing.assert_allclose(out, xyz, atol=1e-12)
    static_only = copy_truth_static(s.truth)
    assert corr.correct(xyz, Scan(s.observation, static_only, None, 0.0, xyz), ref) is xyz
    with pytest.raises(ValueError, match="truth"):
        corr.prepare(s.observation, None, None)


def copy_truth_without_car(truth):
    import copy as _copy

    t = _copy.copy(truth)
    keep = truth.objects.track_id != 7
    o = truth.objects
    t.objects = ObjectStates(o.track_id[keep], o.cls[keep], o.size[keep], o.T_world_object[keep], o.velocity[keep],
                             o.angular_velocity[keep])
    return t


def copy_truth_static(truth):
    import copy as _copy

    t = _copy.copy(truth)
    t.radar_instance = np.full_like(truth.radar_instance, STATIC)
    return t


def test_point_errors_moving_speed_default_and_track_id_zero():
    """Dynamic means faster than 0.1 m/s (at either capture): a car creeping at 0.15 m/s counts, one
    at 0.05 m/s does not. Track id 0 is an object like any other."""
    import copy as _copy

    frames = world(3)
    c = accumulate_sequence(frames, "em-oracle", "none", scans=3)[2]
    parked = (c.point >= 85) & (c.point < 100)
    for speed, dynamic in ((0.15, True), (0.05, False)):
        fr = _copy.deepcopy(frames)
        for f in fr:
            f.truth.objects.velocity[0] = [speed, 0.0, 0.0]  # the metric reads the speed only
        err = point_errors(c, fr)
        assert err.dynamic[parked].all() == dynamic and err.dynamic[parked].any() == dynamic
    # a car that starts moving: still at the old capture, moving at the reference one
    fr = _copy.deepcopy(frames)
    fr[2].truth.objects.velocity[0] = [0.5, 0.0, 0.0]
    assert point_errors(c, fr).dynamic[parked & (c.age > 0)].all()
    zero = _copy.deepcopy(frames)
    for f in zero:
        f.truth.objects.track_id[f.truth.objects.track_id == 3] = 0
        f.truth.radar_instance[f.truth.radar_instance == 3] = 0
    a, b = point_errors(c, frames), point_errors(c, zero)
    np.testing.assert_array_equal(a.motion, b.motion)
    np.testing.assert_array_equal(a.scored, b.scored)
    assert b.scored[parked].all()


def test_accumulate_sequence_takes_any_iterable(frames):
    clouds = accumulate_sequence(iter(frames), "em-p", "none", scans=2)
    assert len(clouds) == len(frames) and clouds[-1].frames == [4, 3]


def test_dyn_gt_reference_without_labels_moves_nothing():
    frames = world(3)
    bare = Observation(0, 2, frames[2].observation.timestamp, frames[2].observation.radar, None, Labels.empty(),
                       RIG.calibration, frames[2].observation.poses, frames[2].observation.radar_timestamp)
    seq = [frames[0], frames[1], Frame(bare, frames[2].truth)]
    c = accumulate_sequence(seq, "em-p", "dyn-gt", scans=3)[2]
    ego_only = accumulate_sequence(seq, "em-p", "none", scans=3)[2]
    np.testing.assert_array_equal(c.xyz, ego_only.xyz)


def test_dyn_oracle_track_id_zero_in_row_zero():
    """Track id 0 in object row 0, every point on it: each point moves by the object's motion."""
    from accumulate.accumulator import Scan

    frames = world(2)
    for f in frames:
        t, o = f.truth, f.truth.objects
        order = [1, 0]  # the car first
        t.objects = ObjectStates(np.array([0, 3]), o.cls[order], o.size[order], o.T_world_object[order],
                                 o.velocity[order], o.angular_velocity[order])
        t.radar_instance = np.zeros_like(t.radar_instance)  # every point on the car
    s, r = frames
    xyz = s.observation.radar[:, :3].astype(np.float64)
    out = make_corrector("dyn-oracle").correct(xyz, Scan(s.observation, s.truth, None, 0.0, xyz),
                                               Scan(r.observation, r.truth, None, 0.1, xyz))
    np.testing.assert_allclose(out - xyz, np.tile(R_RADAR.T @ V_CAR * 0.1, (len(xyz), 1)), atol=1e-9)
