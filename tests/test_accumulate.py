"""Accumulator, dynamic correctors and accumulation metrics against exact truth (issue 6)."""
from __future__ import annotations

import numpy as np
import pytest

from accumulate import make_corrector
from accumulate.accumulator import Accumulator, accumulate_sequence, ego_motions
from accumulate.dynamic import RadialVelocityCorrector
from accumulate.evaluation.point_errors import PointErrors, point_errors, summarize
from radsim.boxes import assign_to_boxes
from radsim.frame import Labels
from radsim.geometry import inv_T, make_T
from radsim.sensors.rig import SensorRig
from radsim.simulator import Simulator


def _frames(scenario="straight", n=8, seed=0, sequence=0, level=False, **kw):
    opts = dict(lidar=False, radar="ideal", odometry="none") | kw
    if level:  # radar axes parallel to the ego frame: label boxes (yaw only) then are exact poses
        rig = SensorRig()
        opts["rig"] = SensorRig(T_camera_radar=rig.T_camera_lidar @ make_T(t=[2.5, 0.06, -1.15]))
    sim = Simulator(scenario, seed=seed, sequence=sequence, frames=n, **opts)
    return [sim.frame(i) for i in range(n)]


@pytest.fixture(scope="module")
def urban():
    return _frames("urban", 8)


@pytest.fixture(scope="module")
def straight_level():
    return _frames("straight", 8, level=True, timing={"radar_rate_hz": 10.0})


def _errors(frames, ego, dyn, scans=5, **opt):
    clouds = accumulate_sequence(frames, ego=ego, dyn=dyn, scans=scans, **opt)
    return clouds, PointErrors.concatenate([point_errors(c, frames) for c in clouds])


# ----------------------------------------------------------------------------- exact bounds
def test_oracle_ego_and_oracle_dyn_are_exact(urban):
    _, err = _errors(urban, "em-oracle", "dyn-oracle")
    assert err.dynamic.sum() > 100 and (err.scored & ~err.dynamic).sum() > 1000
    assert np.nanmax(err.motion[err.scored]) <= 1e-6
    s = summarize(err)
    assert s["tail_fraction"] == 0.0  # ideal radar: points on the surface stay in their box


def test_no_correction_error_is_the_object_displacement(urban):
    clouds, err = _errors(urban, "em-oracle", "none")
    assert np.nanmax(err.motion[err.scored & ~err.dynamic]) <= 1e-6
    # expected: the measured point carried by its object's world motion between the two captures
    checked = 0
    for c in clouds[4:]:
        ref = urban[c.frames[0]].truth
        e = point_errors(c, urban)
        for k in c.frames[1:]:
            sel = (c.frame == k) & e.dynamic
            tr = urban[k].truth
            inst = tr.radar_instance[c.point[sel]]
            rows_i, rows_r = tr.objects.index_of(inst), ref.objects.index_of(inst)
            x = urban[k].radar[c.point[sel], :3].astype(float) @ tr.T_world_radar[:3, :3].T + tr.T_world_radar[:3, 3]
            M = ref.objects.T_world_object[rows_r] @ inv_T(tr.objects.T_world_object[rows_i])
            moved = np.einsum("nij,nj->ni", M[:, :3, :3], x) + M[:, :3, 3]
            np.testing.assert_allclose(e.motion[sel], np.linalg.norm(moved - x, axis=1), atol=1e-6)
            checked += sel.sum()
    assert checked > 100
    assert np.nanmedian(err.motion[err.dynamic & (err.age >= 1)]) > 0.3


def test_dyn_gt_exact_labels_rigid_object(straight_level):
    """Exact labels, radar captured at the label (lidar) time, level radar: dyn-gt is exact for the
    points inside their object's box (labelled in both frames)."""
    clouds, err = _errors(straight_level, "em-oracle", "dyn-gt")
    inbox = _in_box_both(clouds, straight_level)
    assert (inbox & err.dynamic).sum() > 50
    assert np.max(err.motion[inbox & err.dynamic]) <= 1e-6
    assert np.max(err.motion[inbox & err.scored]) <= 1e-6  # parked cars too, whatever the ego estimate


def _in_box_both(clouds, frames, margin=0.2):
    out = []
    for c in clouds:
        ref_ids = set(frames[c.frames[0]].labels.track_id.tolist())
        m = np.zeros(len(c), bool)
        for k in c.frames[1:]:
            sel = np.flatnonzero(c.frame == k)
            obs, tr = frames[k].observation, frames[k].truth
            a = assign_to_boxes(obs.radar[c.point[sel], :3], obs.labels, margin)
            tid = np.where(a >= 0, obs.labels.track_id[np.maximum(a, 0)], -9)
            m[sel] = (a >= 0) & (tid == tr.radar_instance[c.point[sel]]) & np.isin(tid, list(ref_ids))
        out.append(m)
    return np.concatenate(out)


def test_dyn_gt_label_time_offset_residual_and_retiming():
    """VoD timing: labels at the lidar tick, radar up to 25 ms off. Without capture stamps the
    residual is the object's motion over the offset difference, |v| |off_ref - off_i| (constant
    velocity); with stamps exposed, dyn-gt rescales the box motion and is exact again."""
    frames = _frames("straight", 8, level=True)
    clouds, err = _errors(frames, "em-oracle", "dyn-gt")
    inbox = _in_box_both(clouds, frames) & err.dynamic
    pred = []
    for c in clouds:
        ref = frames[c.frames[0]]
        off_r = ref.truth.radar_capture_time - ref.observation.timestamp
        for k in c.frames:
            sel = c.frame == k
            tr = frames[k].truth
            v = np.linalg.norm(tr.objects.velocity[tr.objects.index_of(tr.radar_instance[c.point[sel]])], axis=1)
            pred.append(v * abs(off_r - (tr.radar_capture_time - frames[k].observation.timestamp)))
    pred = np.concatenate(pred)
    assert inbox.sum() > 50 and np.max(pred[inbox]) > 0.05
    np.testing.assert_allclose(err.motion[inbox], pred[inbox], atol=2e-3)

    stamped = _frames("straight", 8, level=True, timing={"expose_radar_timestamp": True})
    clouds, err = _errors(stamped, "em-oracle", "dyn-gt")
    inbox = _in_box_both(clouds, stamped) & err.dynamic
    assert np.max(err.motion[inbox]) <= 1e-6  # exact up to float64 rounding (~1e-13 seen), as the oracle tests


# ----------------------------------------------------------------------------- horizons
@pytest.mark.parametrize("n", [1, 3, 5, 8, 10])
def test_horizon_at_sequence_start_and_clip_boundary(n):
    a = _frames("straight", 6, radar="vod", sequence=0)
    b = _frames("straight", 4, radar="vod", sequence=1)
    frames = a + b
    clouds = accumulate_sequence(frames, ego="em-oracle", dyn="none", scans=n)
    for f, c in zip(frames, clouds):
        j = f.index
        assert c.sequence == f.sequence
        assert c.frames == list(range(j, max(-1, j - n), -1))  # never across the boundary
        assert sorted(set(c.points[:, 6].tolist())) == list(range(-len(c.frames) + 1, 1))
        assert (c.dropped is None) == (len(c.frames) == n)
        assert c.points.dtype == np.float32 and c.points.shape[1] == 7
        new = c.age == 0
        np.testing.assert_array_equal(c.points[new], f.radar)  # newest scan untouched, time 0
        np.testing.assert_array_equal(c.point[new], np.arange(len(f.radar)))


def test_missing_ego_estimate_drops_older_scans(urban):
    motions = ego_motions(urban, "em-oracle")
    motions[4] = None
    acc = Accumulator(5, "none")
    clouds = [acc.push(f, T) for f, T in zip(urban, motions)]
    assert clouds[3].frames == [3, 2, 1, 0]
    assert clouds[4].frames == [4] and "no ego-motion" in clouds[4].dropped
    assert clouds[6].frames == [6, 5, 4]
    err = point_errors(clouds[7], urban)
    assert np.nanmax(err.motion[err.scored & ~err.dynamic]) <= 1e-6  # composition restarted cleanly


def test_streaming_with_own_estimator_matches_batch(urban):
    acc = Accumulator(3, "dyn-vrr", ego="em-p")
    stream = [acc.push(f.observation) for f in urban]
    batch = accumulate_sequence([f.observation for f in urban], ego="em-p", dyn="dyn-vrr", scans=3)
    for s, b in zip(stream, batch):
        np.testing.assert_array_equal(s.points, b.points)


# ----------------------------------------------------------------------------- correctors, constructed
def _labels(centers, sizes, yaws, ids):
    k = len(ids)
    return Labels(np.array(["Car"] * k), np.array(ids, np.int64), np.array(centers, float).reshape(k, 3),
                  np.array(sizes, float).reshape(k, 3), np.array(yaws, float))


def test_enlarged_box_assignment():
    yaw = np.deg2rad(30)
    L = _labels([[10, 0, 0]], [[4, 2, 1.5]], [yaw], [7])
    ax, ay = np.array([np.cos(yaw), np.sin(yaw), 0]), np.array([-np.sin(yaw), np.cos(yaw), 0])
    c = np.array([10.0, 0, 0])
    pts = np.array([c, c + 2.15 * ax, c + 2.25 * ax, c + 1.15 * ay, c - 1.25 * ay, c + [0, 0, 0.94], c + [0, 0, 0.96],
                    c + 2.15 * ax + 1.15 * ay])
    np.testing.assert_array_equal(assign_to_boxes(pts, L, 0.2), [0, 0, -1, 0, -1, 0, -1, 0])
    np.testing.assert_array_equal(assign_to_boxes(pts, L, 0.0), [0, -1, -1, -1, -1, -1, -1, -1])
    np.testing.assert_array_equal(assign_to_boxes(pts, L, 0.3), [0, 0, 0, 0, 0, 0, 0, 0])
    # overlapping enlarged boxes: the point goes to the box it is deeper inside
    L2 = _labels([[0, 0, 0], [2.3, 0, 0]], [[2, 1, 1], [2, 1, 1]], [0, 0], [1, 2])
    np.testing.assert_array_equal(assign_to_boxes(np.array([[1.1, 0, 0], [1.2, 0, 0], [5, 5, 5]]), L2, 0.2),
                                  [0, 1, -1])
    assert len(assign_to_boxes(np.zeros((0, 3)), L2)) == 0
    np.testing.assert_array_equal(assign_to_boxes(np.ones((2, 3)), Labels.empty()), [-1, -1])


def test_dyn_vrr_shifts_moving_points_along_line_of_sight():
    from accumulate.accumulator import Scan

    c = RadialVelocityCorrector(threshold=0.5)

    class O:  # a minimal observation
        radar = np.array([[10, 0, 0, 0, -5, -4.0, 0], [0, 20, 0, 0, 1, 0.2, 0]], np.float32)

    R = make_T(np.array([[0, -1, 0], [1, 0, 0], [0, 0, 1.0]]), [1, 2, 3])
    scan = Scan(O, None, c.prepare(O, None, None), 0.0, O.radar[:, :3].astype(float), R)
    ref = Scan(O, None, None, 0.25, O.radar[:, :3].astype(float))
    xyz = O.radar[:, :3] @ R[:3, :3].T + R[:3, 3]
    out = c.correct(xyz, scan, ref)
    np.testing.assert_allclose(out[0], xyz[0] + R[:3, :3] @ [-4.0 * 0.25, 0, 0])  # moving: 1 m toward the radar
    np.testing.assert_allclose(out[1], xyz[1])  # |v_rc| = 0.2 <= 0.5: static


def test_dyn_vkf_recovers_full_velocity(urban):
    """Doppler-only velocity tracking on an ideal radar: within 0.5 m/s of the truth for tracks
    seen with >= 20 points after 4 scans, and better accumulation than the paper's dyn-vrr."""
    corr = make_corrector("dyn-vkf")
    motions = ego_motions(urban, "em-oracle")
    good = 0
    for j, (f, T) in enumerate(zip(urban, motions)):
        dt = None if j == 0 else f.truth.radar_capture_time - urban[j - 1].truth.radar_capture_time
        st = corr.prepare(f.observation, T, dt)
        if j < 4:
            continue
        R = f.truth.T_world_radar[:3, :3]
        for tid, v in zip(st["ids"], st["vel"]):
            if (st["track_of_point"] == tid).sum() >= 20:
                vt = R.T @ f.truth.objects.velocity[f.truth.objects.index_of(np.array([tid]))[0]]
                assert np.linalg.norm(v[:2] - vt[:2]) < 0.5, (j, tid, v, vt)
                good += 1
    assert good >= 4
    stamped = _frames("urban", 8, timing={"expose_radar_timestamp": True})
    e_kf = summarize(_errors(stamped, "em-oracle", "dyn-vkf")[1])
    e_vrr = summarize(_errors(stamped, "em-oracle", "dyn-vrr")[1])
    assert e_kf["dynamic_err_median_m"] < 0.5 * e_vrr["dynamic_err_median_m"]


def test_dyn_vkf_converges_on_a_moving_car():
    """The oncoming car of ``straight`` (7.45 m/s, constant velocity; level radar, ideal radar, capture
    stamps): the Doppler of a rigid translation is exactly ``u . v``, so only the filter's start is
    wrong. The first scans' fit mixes in the ground returns inside the enlarged box (``v_rc = 0``,
    no prediction to gate them yet) and the car is seen almost head-on, so what is left is a lateral
    error. Each update shrinks it by at least ``c = (1/q) / (1/q + 1/sigma_lateral^2)``: along the
    car's lateral axis the prior carries at most ``1/q`` of information (``q = (accel_sigma dt)^2``,
    dt the capture interval, 75 or 150 ms) and the no-side-slip pseudo-measurement ``1/0.3^2``, the
    car's own lateral Doppler adding more: c = 0.64 after 75 ms, 0.31 after 150 ms. From scan 2 on
    (measured 0.13 m/s) that gives < 1e-3 m/s by scan 11 (measured 2e-5); the float32 ``v_rc``
    (~5e-7 m/s) is far below."""
    frames = _frames("straight", 12, level=True, timing={"expose_radar_timestamp": True})
    corr = make_corrector("dyn-vkf")
    motions = ego_motions(frames, "em-oracle")
    errs, shrink = [], []
    for j, (f, T) in enumerate(zip(frames, motions)):
        dt = None if j == 0 else f.truth.radar_capture_time - frames[j - 1].truth.radar_capture_time
        st = corr.prepare(f.observation, T, dt)
        moving = np.flatnonzero(np.linalg.norm(f.truth.objects.velocity, axis=1) > 1.0)
        seen = [k for k in moving if (st["track_of_point"] == f.truth.objects.track_id[k]).sum() >= 5]
        assert len(seen) == 1  # the one oncoming car, seen in every scan (the other movers are out of view)
        tid = int(f.truth.objects.track_id[seen[0]])
        vt = f.truth.T_world_radar[:3, :3].T @ f.truth.objects.velocity[seen[0]]
        assert abs(vt[2]) < 1e-9  # level radar, flat road: the horizontal state is the whole velocity
        errs.append(np.linalg.norm(st["vel"][list(st["ids"]).index(tid), :2] - vt[:2]))
        if dt is not None:
            info_prior = 1.0 / (corr.accel_sigma * dt) ** 2
            shrink.append(info_prior / (info_prior + 1.0 / corr.sigma_lateral ** 2))
    errs, shrink = np.array(errs), np.array([np.nan] + shrink)
    assert errs[2] < 0.5
    assert np.all(errs[3:] <= shrink[3:] * errs[2:-1] + 1e-6), (errs, shrink)
    assert errs[-1] <= errs[2] * np.prod(shrink[3:]) + 1e-6 and errs[-1] < 1e-3, errs


def test_oracle_corrector_needs_truth(urban):
    with pytest.raises(ValueError, match="truth"):
        Accumulator(3, "dyn-oracle").push(urban[0].observation, None)
    with pytest.raises(ValueError, match="unknown dynamic corrector"):
        make_corrector("dyn-magic")
    with pytest.raises(ValueError):
        Accumulator(0)


def test_se3_exp_log_scale_are_vectorised_and_consistent():
    """radsim.geometry's twists: se3_exp agrees with scipy's exponential to rounding (1e-12 over
    rotations up to ~1.5 rad and translations of metres), is element-wise the same for one twist or a
    stack, and scale_motion is exp(f log T), so scaling by 2 is the motion applied twice."""
    from scipy.spatial.transform import RigidTransform

    from radsim.geometry import scale_motion, se3_exp, se3_log

    rng = np.random.default_rng(0)
    xi = np.vstack([rng.normal(size=(5, 6)) * [0.3, 0.3, 0.3, 3, 3, 3], np.zeros(6), [0, 0, 1e-9, 1, 2, 3]])
    T = RigidTransform.from_exp_coords(xi).as_matrix()
    np.testing.assert_allclose(se3_exp(xi), T, atol=1e-12)
    for k in range(len(xi)):  # a stack gives each twist's own bits (em-dicp relies on one-twist calls)
        np.testing.assert_array_equal(se3_exp(xi)[k], se3_exp(xi[k]))
    np.testing.assert_allclose(se3_log(T), xi, atol=1e-12)
    for f in (0.77, 1.54):
        ref = RigidTransform.from_exp_coords(xi * f).as_matrix()
        np.testing.assert_allclose(scale_motion(T, f), ref, atol=1e-12)
        np.testing.assert_array_equal(scale_motion(T, f)[2], scale_motion(T[2], f))
    np.testing.assert_allclose(scale_motion(T, 2.0), T @ T, atol=1e-12)
    assert scale_motion(np.zeros((0, 4, 4)), 0.5).shape == (0, 4, 4)
