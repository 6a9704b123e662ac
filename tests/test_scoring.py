"""The scoring runners and metrics (accumulate/evaluation: ego.py, chamfer.py, accumulation.py) on
hand-made frames whose exact answers are known (fast; no simulator)."""
from __future__ import annotations

import copy

import numpy as np
import pytest

from accumulate.evaluation.accumulation import COLUMNS, score_accumulation
from accumulate.evaluation.chamfer import LidarChamfer, static_lidar_points, symmetric_chamfer
from accumulate.evaluation.ego import (BASELINE, FRAME_COLUMNS, SUMMARY_COLUMNS, data_allows, run_method, score_ego,
                                       select_estimators)
from radsim.frame import STATIC, Frame, Labels
from radsim.geometry import apply_T, inv_T, make_T
from test_accumulate_units import V_CAR, world
from test_ego_unit import W, drive, exact


@pytest.fixture(scope="module")
def lidar_drive():
    return drive(4, lidar=True, radar_offsets=np.zeros(4))


# ----------------------------------------------------------------------------- score_ego
def test_score_ego_rows_against_the_exact_motion(lidar_drive):
    frames = lidar_drive
    calls = []
    summary, per_frame, est = score_ego(frames, ["em-oracle", "em-p"], progress=lambda *a: calls.append(a))
    assert [r["method"] for r in summary] == ["em-oracle", "em-p", BASELINE]  # the baseline always last
    assert set(summary[0]) == set(SUMMARY_COLUMNS) and set(per_frame[0]) == set(FRAME_COLUMNS)
    assert calls[-1][:2] == (12, 12) and len(calls) == 3 * (4 + 1)
    gt = exact(frames)
    move = np.linalg.norm(gt[1][:3, 3])  # the constant motion per frame (0.8 m)
    for row in summary:
        assert row["frames"] == 4 and row["estimated"] == 3
    for row in summary[:2]:  # exact poses, captures at the ticks: both exact
        assert row["rpe_trans_median_m"] < 1e-9 and row["rpe_trans_mean_m"] < 1e-9 and row["rpe_rot_median_deg"] < 1e-6
    base = summary[2]
    assert base["rpe_trans_median_m"] == pytest.approx(move, rel=1e-9)
    assert base["rpe_rot_median_deg"] == pytest.approx(np.rad2deg(W * 0.1), rel=1e-6)
    assert base["ms_per_frame"] == 0.0 and summary[0]["ms_per_frame"] > 0
    rows = [r for r in per_frame if r["method"] == "em-oracle"]
    assert rows[0]["reason"] == "first frame" and rows[0]["tx_m"] == "" and rows[1]["reason"] == ""
    T = gt[2]
    assert rows[2]["tx_m"] == pytest.approx(-T[0, 3]) and rows[2]["ty_m"] == pytest.approx(-T[1, 3])
    assert rows[2]["tz_m"] == pytest.approx(-T[2, 3])
    assert rows[2]["yaw_deg"] == pytest.approx(-np.rad2deg(np.arctan2(T[1, 0], T[0, 0])))
    assert rows[2]["rpe_trans_m"] < 1e-9 and rows[2]["rpe_rot_deg"] < 1e-6
    # sCD: the exact motion beats no motion on every pair, and the summary is the mean of the rows
    scd = {m: [r["scd_m"] for r in per_frame if r["method"] == m and r["scd_m"] != ""] for m in ("em-oracle", BASELINE)}
    assert len(scd["em-oracle"]) == 3 and all(a < b for a, b in zip(scd["em-oracle"], scd[BASELINE]))
    assert summary[0]["scd_mean_m"] == pytest.approx(np.mean(scd["em-oracle"]))
    assert [e.ok for e in est["em-p"]] == [False, True, True, True]
    # without chamfer: no sCD anywhere
    summary, per_frame, _ = score_ego(frames, ["em-p"], chamfer=False)
    assert np.isnan(summary[0]["scd_mean_m"]) and all(r["scd_m"] == "" for r in per_frame)


def test_score_ego_without_truth_and_the_baseline_per_sequence(lidar_drive):
    frames = [Frame(f.observation) for f in lidar_drive]
    summary, per_frame, _ = score_ego(frames, ["em-p"])
    assert np.isnan(summary[0]["rpe_trans_median_m"]) and np.isfinite(summary[0]["scd_mean_m"])
    assert all(r["rpe_trans_m"] == "" for r in per_frame)
    obs = copy.deepcopy(lidar_drive)
    for f in obs[2:]:
        f.observation.sequence = 1
    ests, ms = run_method(BASELINE, obs)
    assert [e.reason for e in ests] == ["first frame", None, "first frame", None] and ms == 0.0
    np.testing.assert_array_equal(ests[1].T_cur_prev, np.eye(4))
    summary, _, _ = score_ego(obs, ["em-oracle"])
    assert summary[0]["estimated"] == 2  # one pair per sequence: no motion across the boundary
    ests, ms = run_method("em-oracle", lidar_drive)  # a truth reader gets the Frames
    assert ests[1].ok and ms > 0


def test_select_estimators_and_data_allows(lidar_drive):
    no_lidar = copy.deepcopy(lidar_drive)
    for f in no_lidar:
        f.observation.lidar = None
    assert data_allows(lidar_drive) == {"lidar": True, "truth": True}
    assert data_allows(no_lidar) == {"lidar": False, "truth": True}
    assert data_allows([f.observation for f in lidar_drive]) == {"lidar": True, "truth": False}
    chosen, notes = select_estimators(no_lidar, "all")
    names = [m if isinstance(m, str) else m.name for m in chosen]
    assert names[-1] == BASELINE and "em-g-lidar" not in names and "em-vrr" in names and notes
    chosen, _ = select_estimators(no_lidar, ["em-p"])
    assert [m.name for m in chosen] == ["em-p"]
    chosen, _ = select_estimators(no_lidar, ["em-p", "all"])
    assert (chosen[-1] if isinstance(chosen[-1], str) else chosen[-1].name) == BASELINE
    chosen, _ = select_estimators(no_lidar, None)
    assert BASELINE in [m if isinstance(m, str) else m.name for m in chosen]


# ----------------------------------------------------------------------------- sCD
def test_symmetric_chamfer_by_hand():
    a = np.array([[0.0, 0, 0], [1.0, 0, 0]])
    b = np.array([[0.0, 0.5, 0]])
    # a -> b: 0.5 and sqrt(1.25); b -> a: 0.5
    assert symmetric_chamfer(a, b) == pytest.approx(0.5 * (0.5 * (0.5 + np.sqrt(1.25)) + 0.5))
    assert symmetric_chamfer(a, a) == 0.0
    assert np.isnan(symmetric_chamfer(a, np.zeros((0, 3))))
    assert np.isnan(symmetric_chamfer(np.zeros((0, 3)), a))


def test_static_lidar_points_and_the_scd_of_a_known_shift(lidar_drive):
    obs = copy.deepcopy(lidar_drive[0].observation)
    pts = np.array([[2.0, 0, 0], [10.0, 0, 1.0], [49.0, 0, 1.0], [51.0, 0, 1.0], [20.0, 0, -1.7], [30.0, 0, 1.0]])
    obs.lidar = np.c_[pts, np.zeros(6)].astype(np.float32)
    box_at = apply_T(inv_T(obs.calib.T_lidar_radar), pts[5:6])[0]  # a label box around the last point
    obs.labels = Labels(np.array(["Car"]), np.array([1]), box_at[None], np.array([[1.0, 1.0, 1.0]]), np.zeros(1))
    kept = static_lidar_points(obs, ground_clearance=None)
    np.testing.assert_allclose(kept, pts[[1, 2, 4]], atol=1e-6)  # range [3, 50], the boxed point out
    truth = copy.copy(lidar_drive[0].truth)
    truth.lidar_instance = np.array([STATIC, 7, STATIC, STATIC, STATIC, STATIC])
    np.testing.assert_allclose(static_lidar_points(obs, truth, ground_clearance=None), pts[[2, 4, 5]], atol=1e-6)
    assert static_lidar_points(obs, ground_clearance=0.3).shape[0] < 3  # the ground point (-1.7) goes
    none = copy.copy(obs)
    none.lidar = None
    assert static_lidar_points(none).shape == (0, 3)
    # sCD of a lidar cloud moved by a known motion: 0 for the exact motion, the shift for identity
    rng = np.random.default_rng(0)
    cloud = np.c_[rng.uniform(5, 40, 3000), rng.choice([-8.0, 8.0], 3000), rng.uniform(0, 4, 3000)]
    T_radar = make_T(t=[-0.05, 0.0, 0.0])  # 5 cm: well under the point spacing
    T_lr = obs.calib.T_lidar_radar
    T_lidar = T_lr @ T_radar @ inv_T(T_lr)
    frames = []
    for k, T in enumerate((np.eye(4), T_lidar)):
        o = copy.copy(obs)
        o.labels, o.lidar = Labels.empty(), np.c_[apply_T(T, cloud), np.zeros(len(cloud))].astype(np.float32)
        frames.append(o)
    cd = LidarChamfer(frames, ground_clearance=None, query_points=1000)
    assert len(cd.queries[0]) == 1000 and len(cd.points[0]) == 3000
    assert cd.scd(1, T_radar) < 1e-5
    assert 0.03 < cd.scd(1, np.eye(4)) <= 0.05 + 1e-6  # nearest neighbours at most the shift away
    assert np.isnan(cd.scd(1, None)) and np.isnan(cd.scd(0, np.eye(4)))
    assert cd.tree(1) is cd.tree(1)


# ----------------------------------------------------------------------------- score_accumulation
def test_score_accumulation_rows():
    frames = world(5)
    calls = []
    rows = score_accumulation([frames, []], egos=["em-oracle"], dyns=["none", "dyn-oracle"], scans=[1, 3],
                              progress=lambda *a: calls.append(a))
    assert [(r["ego"], r["dyn"], r["scans"]) for r in rows] == [("em-oracle", "none", 1), ("em-oracle", "none", 3),
                                                                ("em-oracle", "dyn-oracle", 1),
                                                                ("em-oracle", "dyn-oracle", 3)]
    assert all(set(r) == set(COLUMNS) for r in rows) and calls[-1][:2] == (4, 4)
    assert all(r["frames"] == 5 for r in rows)
    one, three = rows[0], rows[1]
    assert one["dynamic_points"] == 0 and np.isnan(one["dynamic_err_median_m"])  # one scan: nothing past
    # 3 scans, no correction: past car points of ages 1 and 2 over the frames that have them
    # (frame 1: age 1; frames 2-4: ages 1, 2), each off by |V_CAR| 0.1 s x age
    speed = np.linalg.norm(V_CAR)
    assert three["dynamic_points"] == 25 * (1 + 2 * 3)
    assert three["dynamic_err_mean_m"] == pytest.approx(speed * 0.1 * (1 + 3 * 3) / 7, abs=3e-5)
    assert three["static_err_median_m"] < 2e-5
    assert rows[3]["dynamic_err_median_m"] < 3e-5
    assert np.isfinite(three["ego_ms_per_frame"]) and three["ms_per_frame"] > 0
    # estimates given: not run again, their cost unknown
    from accumulate.ego import make_estimator
    est = {"em-oracle": [make_estimator("em-oracle").estimate_sequence(frames)]}
    again = score_accumulation([frames], egos=["em-oracle"], dyns=["none"], scans=3, estimates=est)
    assert again[0]["dynamic_err_mean_m"] == three["dynamic_err_mean_m"] and np.isnan(again[0]["ego_ms_per_frame"])
    with pytest.raises(ValueError, match="2 sequences"):
        score_accumulation([frames], egos=["em-oracle"], dyns=["none"], estimates={"em-oracle": est["em-oracle"] * 2})
    with pytest.raises(ValueError, match="4 estimates for the 5 frames"):
        score_accumulation([frames], egos=["em-oracle"], dyns=["none"],
                           estimates={"em-oracle": [est["em-oracle"][0][:4]]})
    with pytest.raises(ValueError, match="truth"):
        score_accumulation([[Frame(f.observation) for f in frames]], egos=["em-p"])
    with pytest.raises(ValueError, match="truth"):
        score_accumulation([[]])
    # "all" adds the no-correction baseline: its static error is the ego motion itself
    rows = score_accumulation([frames], egos="all", dyns=["none"], scans=2)
    base = next(r for r in rows if r["ego"] == BASELINE)
    assert base["static_err_median_m"] > 0.4  # 0.5 m per frame of radar motion, unmoved
    assert next(r for r in rows if r["ego"] == "em-p")["static_err_median_m"] < 2e-5


def test_score_accumulation_default_horizon_is_the_papers_five_scans():
    rows = score_accumulation([world(6)], egos=["em-oracle"], dyns=["none"])
    assert [r["scans"] for r in rows] == [5]
    # 6 frames, 5 scans: past car points of ages 1..4 (frames 1-4 build up, frame 5 is full)
    assert rows[0]["dynamic_points"] == 25 * (1 + 2 + 3 + 4 + 4)


def test_score_accumulation_ego_cost_is_the_per_frame_mean(monkeypatch):
    """``ego_ms_per_frame``: the estimator's ms per frame, weighted by each sequence's frames;
    ``ms_per_frame``: the accumulation's wall clock per frame (both read here from fixed clocks)."""
    import accumulate.evaluation.accumulation as acc

    real = acc.run_method
    cost = iter([2.0, 5.0])
    monkeypatch.setattr(acc, "run_method", lambda m, s: (real(m, s)[0], next(cost)))
    second = world(4)
    for f in second:
        f.observation.sequence = 1
    clock = iter(np.arange(100) * 0.5)  # every reading of the clock 0.5 s after the last
    monkeypatch.setattr(acc.time, "perf_counter", lambda: float(next(clock)))
    rows = acc.score_accumulation([world(2), second], egos=["em-oracle"], dyns=["none"], scans=2)
    assert rows[0]["ego_ms_per_frame"] == pytest.approx((2.0 * 2 + 5.0 * 4) / 6)
    # the accumulation's own cost: 0.5 s per sequence on this clock, over the 6 frames
    assert rows[0]["ms_per_frame"] == pytest.approx(1e3 * 2 * 0.5 / 6)


def test_run_method_cost_and_selection_details(lidar_drive, monkeypatch):
    import accumulate.evaluation.ego as ev

    clock = iter(np.arange(100) * 0.5)  # each reading 0.5 s after the last
    monkeypatch.setattr(ev.time, "perf_counter", lambda: float(next(clock)))
    assert ev.run_method("em-p", lidar_drive)[1] == pytest.approx(1e3 * 0.5 / 4)  # ms per frame
    assert ev.run_method("em-p", lidar_drive[:1])[1] == pytest.approx(1e3 * 0.5)
    # a single name is not "all": no baseline added
    chosen, _ = select_estimators(lidar_drive, "em-p")
    assert [m.name for m in chosen] == ["em-p"]
    # data_allows reads a generator once
    obs_only = (f.observation for f in lidar_drive)
    assert data_allows(obs_only) == {"lidar": True, "truth": False}


def test_chamfer_defaults_and_tiny_clouds(lidar_drive):
    """Defaults: [3, 50] m, ground cut 0.3 m above the ground height. A one-point cloud is a cloud;
    an empty one (either frame) gives NaN."""
    obs = copy.deepcopy(lidar_drive[0].observation)
    rng = np.random.default_rng(3)
    ground = np.c_[rng.uniform(5, 15, (200, 2)), np.full(200, -1.6)]
    pts = np.r_[ground, [[4.0, 0.0, 1.0], [2.5, 0.0, 1.0], [10.0, 0.0, -1.6 + 0.45], [10.0, 1.0, -1.6 + 0.25]]]
    obs.lidar, obs.labels = np.c_[pts, np.zeros(len(pts))].astype(np.float32), Labels.empty()
    kept = static_lidar_points(obs)
    np.testing.assert_allclose(kept, pts[[200, 202]], atol=1e-6)  # 4 m kept, 2.5 m not; 0.45 m up kept, 0.25 not
    assert symmetric_chamfer(np.array([[0.0, 0.0, 0.0]]), np.array([[3.0, 4.0, 0.0]])) == pytest.approx(5.0)
    one, empty = copy.copy(obs), copy.copy(obs)
    one.lidar = np.array([[10.0, 0.0, 1.0, 0.0]], np.float32)
    empty.lidar = np.zeros((0, 4), np.float32)
    cd = LidarChamfer([one, one, empty, one], ground_clearance=None)
    assert cd.scd(1, np.eye(4)) == pytest.approx(0.0, abs=1e-9)
    assert np.isnan(cd.scd(2, np.eye(4))) and np.isnan(cd.scd(3, np.eye(4)))  # current / previous empty
