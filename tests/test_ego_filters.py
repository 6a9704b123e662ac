"""The smoothing estimators against their own specifications, step by step: em-kf (module docstring
of accumulate/ego/kalman.py) and em-mG's windows (accumulate/ego/average.py),
on the hand-made constant-twist drive of test_ego_unit (fast; no simulator)."""
from __future__ import annotations

import copy

import numpy as np
import pytest
from filterpy.common import Q_discrete_white_noise

from accumulate.ego import make_estimator
from accumulate.ego.base import motion_from_twist
from accumulate.ego.kalman import GATE_CHI2
from test_ego_unit import V, W, drive, errors


def _empty(obs):
    o = copy.copy(obs)
    o.radar = obs.radar[:0]
    return o


def test_exact_on_a_noise_free_constant_twist():
    """Noise-free Doppler and exact odometry of a constant twist: the state is (V, 0, W) and the
    motion the exact one (float32 columns: ~1e-6 m/s, 1e-7 m over 0.1 s)."""
    frames = drive(4, radar_offsets=np.zeros(4))
    est = make_estimator("em-kf").estimate_sequence([f.observation for f in frames])
    assert est[0].reason == "first frame" and est[0].T_cur_prev is None
    np.testing.assert_allclose(est[0].velocity, frames[0].truth.radar_velocity, atol=1e-5)
    for e in est[1:]:
        np.testing.assert_allclose(e.info["state"], [V, 0.0, W], atol=1e-5)
        assert e.info["vrr_used"] and e.info["odom_used"] and e.info["dt_source"] == "radar capture"
        np.testing.assert_allclose(e.velocity, frames[1].truth.radar_velocity, atol=1e-5)
    err = errors(est, frames)
    assert err[:, 0].max() < 1e-5 and err[:, 1].max() < 1e-4


def test_prediction_and_update_follow_the_model():
    """Frame 2 has no Doppler and no odometry: the posterior is the prediction, ``x = F x``,
    ``P = F P F^T + Q`` (constant acceleration, white jerk; yaw rate a random walk). Frame 3's
    Doppler update adds ``H^T R^-1 H`` to the information (R from the fit, through J, plus the floor)."""
    frames = drive(4, vr_sigma=0.05, radar_offsets=np.zeros(4))
    obs = [f.observation for f in frames]
    obs[2] = _empty(obs[2])
    kf = make_estimator("em-kf", use_odometry=False, jerk_sigma=1.5, yaw_accel_sigma=0.7)
    est = kf.estimate_sequence(obs)
    x1, P1 = est[1].info["state"], est[1].info["P"]
    dt = 0.1
    F = np.array([[1.0, dt, 0.0], [0.0, 1.0, 0.0], [0.0, 0.0, 1.0]])
    Q = np.zeros((3, 3))
    Q[:2, :2] = Q_discrete_white_noise(2, dt=dt, var=1.5 ** 2)
    Q[2, 2] = 0.7 ** 2 * dt
    assert not est[2].info["vrr_used"] and est[2].info["vrr_reason"]
    np.testing.assert_allclose(est[2].info["state"], F @ x1, rtol=1e-12)
    P2 = F @ P1 @ F.T + Q
    np.testing.assert_allclose(est[2].info["P"], P2, rtol=1e-10)
    # the motion integrates the mean of the two states' radar twists (trapezoid) over dt
    v0, w0 = kf.radar_twist(x1)
    v1, w1 = kf.radar_twist(F @ x1)
    np.testing.assert_allclose(est[2].T_cur_prev, motion_from_twist(0.5 * (v0 + v1), 0.5 * (w0 + w1), dt), atol=1e-12)
    # frame 3: predicted, then the Doppler measurement (z = J v_fit, R = J C J^T + floor)
    fresh = make_estimator("em-kf", use_odometry=False)
    (z, R), _ = fresh.vrr_measurement(obs[3])
    H = np.array([[1.0, 0.0, 0.0], [0.0, 0.0, 1.0]])
    P3_pred = F @ P2 @ F.T + Q
    info = np.linalg.inv(P3_pred) + H.T @ np.linalg.inv(R) @ H
    np.testing.assert_allclose(np.linalg.inv(est[3].info["P"]), info, rtol=1e-8)
    assert est[3].info["vrr_used"]
    # R is the fit's covariance through J plus the floor (0.02 m/s, 0.005 rad/s)
    fit, _ = fresh.vrr.prepare(obs[3])
    np.testing.assert_allclose(R, fresh.J @ fit.cov @ fresh.J.T + np.diag([0.02 ** 2, 0.005 ** 2]), rtol=1e-12)
    np.testing.assert_allclose(z, fresh.J @ fit.velocity, rtol=1e-12)
    np.testing.assert_allclose(z, [V, W], atol=0.05)  # J maps the radar velocity to (v, w)


def test_initialisation_and_sequence_restart():
    frames = drive(4, radar_offsets=np.zeros(4))
    obs = [f.observation for f in frames]
    # nothing to initialise from in frames 0 and 1: first frame, then "not initialised"
    est = make_estimator("em-kf", use_odometry=False).estimate_sequence([_empty(obs[0]), _empty(obs[1]), obs[2], obs[3]])
    assert est[0].reason == "first frame" and est[0].velocity is None
    assert est[1].reason == "not initialised" and est[1].T_cur_prev is None
    # initialised mid-sequence from frame 2's fit: that state over the interval (constant twist)
    kf = make_estimator("em-kf", use_odometry=False)
    e = kf.estimate_sequence([_empty(obs[0]), _empty(obs[1]), obs[2]])[2]
    x = e.info["state"]
    np.testing.assert_allclose(x[[0, 2]], kf.J @ kf.vrr.prepare(obs[2])[0].velocity, rtol=1e-12)
    assert x[1] == 0.0
    np.testing.assert_allclose(e.T_cur_prev, motion_from_twist(*kf.radar_twist(x), 0.1), atol=1e-12)
    np.testing.assert_allclose(e.info["P"], np.diag([kf.vrr_measurement(obs[2])[0][1][0, 0], 1.0,
                                                     kf.vrr_measurement(obs[2])[0][1][1, 1]]), rtol=1e-12)
    # a new sequence starts afresh
    o = copy.copy(obs[3])
    o.sequence = 1
    est = make_estimator("em-kf").estimate_sequence([obs[0], obs[1], o])
    assert est[2].reason == "first frame" and est[2].T_cur_prev is None


def test_gate_rejects_an_inconsistent_odometry():
    """A localisation glitch (the pose jumps a whole step ahead: 16 m/s instead of 8) gives an
    odometry innovation of ~8 m/s against a predicted sigma of ~0.1 m/s, far beyond the 99.9 %
    gate: rejected, and the Doppler-only state stays (V, 0, W)."""
    assert GATE_CHI2 == pytest.approx(13.8155, abs=1e-4)  # chi-square 99.9 % quantile, 2 dof
    frames = drive(4, radar_offsets=np.zeros(4))
    obs = [f.observation for f in frames]
    bad = copy.deepcopy(obs[3])
    bad.poses.T_odom_camera[:3, 3] += obs[3].poses.T_odom_camera[:3, 3] - obs[2].poses.T_odom_camera[:3, 3]
    est = make_estimator("em-kf").estimate_sequence([obs[0], obs[1], obs[2], bad])
    assert est[3].info["vrr_used"] and not est[3].info["odom_used"]
    np.testing.assert_allclose(est[3].info["state"], [V, 0.0, W], atol=1e-5)


def test_odometry_measurement_is_the_pose_chain_over_the_tick():
    frames = drive(2, radar_offsets=np.zeros(2))
    kf = make_estimator("em-kf")
    z, R = kf.odom_measurement(frames[0].observation, frames[1].observation)
    np.testing.assert_allclose(z, [V, W], atol=1e-9)  # the rear axle's speed and yaw rate
    np.testing.assert_allclose(R, np.diag([0.1 ** 2, 0.02 ** 2]), rtol=1e-12)
    same = copy.copy(frames[1].observation)
    same.timestamp = frames[0].observation.timestamp
    assert kf.odom_measurement(frames[0].observation, same) is None  # no tick interval


# ----------------------------------------------------------------------------- em-mG's windows
class _Listed:
    """A stand-in base estimator replaying a list of estimates (the frame index is the item)."""

    name = "em-listed"

    def __init__(self, estimates):
        self.estimates = estimates
        self.k = 0

    def reset(self):
        self.k = 0

    def update(self, obs):
        self.k += 1
        return self.estimates[self.k - 1]

    def estimate_sequence(self, observations):
        return list(self.estimates[:len(observations)])


class _Obs:
    def __init__(self, sequence, index, t=None, stamp=None):
        self.sequence, self.index = sequence, index
        self.timestamp = 0.1 * index if t is None else t
        self.radar_timestamp = stamp


def _motions(n):
    from accumulate.ego import EgoEstimate
    from radsim.geometry import make_T

    return [EgoEstimate(None, "first frame")] + [EgoEstimate(make_T(t=[float(k), 0.0, 0.0])) for k in range(1, n)]


def test_moving_average_windows_and_sequences():
    """Window of 4: centred takes k-1 ... k+2, causal k-3 ... k; a window never crosses a sequence
    and never holds a missing estimate; a frame without its own estimate stays without one."""
    from accumulate.ego import EgoEstimate
    from accumulate.ego.average import MovingAverageEgo

    est = _motions(8)
    est[5] = EgoEstimate(None, "lost")
    obs = [_Obs(0, k) for k in range(8)]
    centred = MovingAverageEgo(base=_Listed(est), window=4).estimate_sequence(obs)
    causal = MovingAverageEgo(base=_Listed(est), window=4, centred=False).estimate_sequence(obs)
    x = lambda e: None if e.T_cur_prev is None else e.T_cur_prev[0, 3]  # noqa: E731
    assert [x(e) for e in centred] == [None, 2.0, 2.5, 3.0, pytest.approx(13 / 3), None, 6.5, 6.5]
    assert [centred[k].info["n_averaged"] for k in (1, 2, 3, 4, 6, 7)] == [3, 4, 3, 3, 2, 2]
    assert centred[5].reason == "lost" and centred[0].reason == "first frame"
    assert [x(e) for e in causal] == [None, 1.0, 1.5, 2.0, 2.5, None, pytest.approx(13 / 3), pytest.approx(17 / 3)]
    assert causal[4].info["base"][0, 3] == 4.0
    # streaming (causal) equals the batch result
    m = MovingAverageEgo(base=_Listed(est), window=4, centred=False)
    assert [x(m.update(o)) for o in obs] == [x(e) for e in causal]
    with pytest.raises(ValueError):
        MovingAverageEgo(base=_Listed(est), window=4).update(obs[0])  # centred needs the future
    # two sequences: windows stop at the boundary
    obs2 = [_Obs(0, k) for k in range(4)] + [_Obs(1, k) for k in range(4)]
    est2 = _motions(4) + _motions(4)
    out = MovingAverageEgo(base=_Listed(est2), window=4).estimate_sequence(obs2)
    assert [x(e) for e in out] == [None, 2.0, 2.0, 2.5, None, 2.0, 2.0, 2.5]
    with pytest.raises(ValueError, match="window"):
        MovingAverageEgo(base=_Listed(est), window=0)
    m = MovingAverageEgo(base=_Listed(est), window=1)
    assert [x(e) for e in m.estimate_sequence(obs)] == [x(e) for e in est]


def test_moving_average_retimes_to_the_capture_interval():
    """With capture stamps the averaged tick-interval motion is rescaled to this frame's radar
    interval (0.077 / 0.1 of a pure translation here: exact)."""
    from accumulate.ego.average import MovingAverageEgo
    from accumulate.ego import EgoEstimate
    from radsim.geometry import make_T

    est = [EgoEstimate(None, "first frame")] + [EgoEstimate(make_T(t=[1.0, 0.0, 0.0])) for _ in range(3)]
    stamps = [0.0, 0.077, 0.2, 0.3]
    obs = [_Obs(0, k, stamp=s) for k, s in enumerate(stamps)]
    out = MovingAverageEgo(base=_Listed(est), window=2).estimate_sequence(obs)
    np.testing.assert_allclose([e.T_cur_prev[0, 3] for e in out[1:]], [0.77, 1.23, 1.0], atol=1e-12)
    assert out[1].info["retime_factor"] == pytest.approx(0.77)
    plain = MovingAverageEgo(base=_Listed(est), window=2, retime=False).estimate_sequence(obs)
    np.testing.assert_allclose([e.T_cur_prev[0, 3] for e in plain[1:]], [1.0, 1.0, 1.0], atol=1e-12)


def test_moving_average_names_and_capabilities():
    from accumulate.ego.average import MovingAverageEgo, average_motions
    from radsim.geometry import make_T
    from scipy.spatial.transform import Rotation

    m = make_estimator("em-mg-lidar")
    assert m.name == "em-mg-lidar" and m.needs_lidar and not m.causal and not m.reads_truth
    assert m.base.retime is False  # averaged over tick intervals, retimed after
    assert MovingAverageEgo(base="em-vrr", centred=False).name == "em-mg-vrr"
    assert MovingAverageEgo(base="em-vrr", centred=False).causal
    truthful = _Listed([])
    truthful.reads_truth = True
    assert MovingAverageEgo(base=truthful).reads_truth and not MovingAverageEgo(base=_Listed([])).reads_truth
    # Markley mean of two rotations about one axis: the half-way rotation
    Ts = [make_T(Rotation.from_euler("z", a).as_matrix(), [a, 2 * a, 0]) for a in (0.1, 0.3)]
    M = average_motions(Ts)
    np.testing.assert_allclose(M[:3, :3], Rotation.from_euler("z", 0.2).as_matrix(), atol=1e-12)
    np.testing.assert_allclose(M[:3, 3], [0.2, 0.4, 0.0], atol=1e-12)


class _Recording(_Listed):
    """A base that records what it is handed (Frames or Observations)."""

    def __init__(self, estimates, reads_truth=False):
        super().__init__(estimates)
        self.reads_truth, self.seen = reads_truth, []

    def update(self, obs):
        self.seen.append(type(obs).__name__)
        return super().update(obs)

    def estimate_sequence(self, observations):
        self.seen += [type(o).__name__ for o in observations]
        return super().estimate_sequence(observations)


class _Frame:
    def __init__(self, obs):
        self.observation, self.truth = obs, None


def test_moving_average_streaming_hands_the_base_what_it_reads():
    """A truth-reading base gets the Frames, any other the observations, streaming or in batch;
    the streamed window restarts at every first frame (a new sequence) and after reset(), and
    the retiming reads the observations' stamps through Frames too."""
    from accumulate.ego.average import MovingAverageEgo

    est = _motions(4) + _motions(4)
    obs = [_Obs(0, k, stamp=0.1 * k) for k in range(4)] + [_Obs(1, k, stamp=0.1 * k) for k in range(4)]
    frames = [_Frame(o) for o in obs]
    for truth in (False, True):
        base = _Recording(est, reads_truth=truth)
        m = MovingAverageEgo(base=base, window=3, centred=False)
        out = [m.update(f) for f in frames]
        assert set(base.seen) == {"_Frame" if truth else "_Obs"}
        x = [None if e.T_cur_prev is None else round(e.T_cur_prev[0, 3], 12) for e in out]
        assert x == [None, 1.0, 1.5, 2.0, None, 1.0, 1.5, 2.0]  # no window across the sequences
        assert all(e.info["retime_factor"] == pytest.approx(1.0) for e in out if e.ok)
        m.reset()
        assert [None if e.T_cur_prev is None else round(e.T_cur_prev[0, 3], 12)
                for e in (m.update(f) for f in frames)] == x  # reset restarts the base too
        base = _Recording(est, reads_truth=truth)
        MovingAverageEgo(base=base, window=3).estimate_sequence(frames)
        assert set(base.seen) == {"_Frame" if truth else "_Obs"}
    assert not MovingAverageEgo(base=_Listed([])).needs_lidar
