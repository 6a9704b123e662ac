"""Ego-motion estimators on hand-built observations with known motion (no simulator needed).

The drive: the vehicle follows a constant twist (speed ``V``, yaw rate ``W``) with the VoD rig,
so every estimator's exact answer is known in closed form. Static points give ``v_r = -d . v_s``;
a share of them get extra radial velocity (movers).
"""
from __future__ import annotations

import numpy as np
import pytest
from scipy.spatial.transform import RigidTransform

from accumulate.ego import ESTIMATORS, EgoEstimate, fit_radar_velocity, make_estimator
from accumulate.ego.average import MovingAverageEgo
from accumulate.ego.base import motion_from_twist
from accumulate.ego.doppler import yaw_rate_from_lever_arm
from accumulate.ego.objects import kabsch
from radsim.frame import Frame, Labels, Observation, ObjectStates, Poses, Truth
from radsim.geometry import apply_T, inv_T, make_T, relative_pose_error, unit
from radsim.sensors.rig import SensorRig

RIG = SensorRig()
V, W = 8.0, 0.2  # m/s, rad/s


def T_world_ego(t: float, v: float = V, w: float = W) -> np.ndarray:
    return RigidTransform.from_exp_coords(np.array([0, 0, w, v, 0, 0]) * t).as_matrix()


def radar_velocity(v: float = V, w: float = W) -> np.ndarray:
    R, r = RIG.T_ego_radar[:3, :3], RIG.T_ego_radar[:3, 3]
    return R.T @ (np.array([v, 0, 0]) + np.cross([0, 0, w], r))


def world_scene(rng) -> np.ndarray:
    """Static structure: ground, two facades, poles and boxes (surface samples, world frame)."""
    parts = [np.c_[rng.uniform(-30, 90, 40000), rng.uniform(-12, 12, 40000), np.zeros(40000)]]
    for y in (-12.0, 12.0):
        parts.append(np.c_[rng.uniform(-30, 90, 15000), np.full(15000, y), rng.uniform(0, 8, 15000)])
    for x, y in zip(rng.uniform(-20, 85, 40), rng.uniform(-10, 10, 40)):
        a = rng.uniform(0, 2 * np.pi, 300)
        parts.append(np.c_[x + 0.2 * np.cos(a), y + 0.2 * np.sin(a), rng.uniform(0, 4, 300)])
    return np.concatenate(parts)


def scan(world: np.ndarray, T_world_sensor: np.ndarray, n: int, rng, fov=np.deg2rad(60), max_range=80.0):
    """``n`` random points of the world seen by a sensor (sensor frame), range/FoV limited."""
    p = apply_T(inv_T(T_world_sensor), world)
    r = np.linalg.norm(p, axis=1)
    ok = (r > 2) & (r < max_range) & (np.abs(np.arctan2(p[:, 1], p[:, 0])) < fov)
    p = p[ok]
    return p[rng.choice(len(p), size=min(n, len(p)), replace=False)]


def drive(n_frames=4, seed=0, lidar=False, radar_offsets=None, vr_sigma=0.0, moving_share=0.2,
          n_radar=300, v=V, w=W):
    """Frames (observation + truth) of the constant-twist drive; radar captured at t_k + offset_k."""
    rng = np.random.default_rng(seed)
    world = world_scene(rng)
    objects_world = np.c_[rng.uniform(5, 60, 8), rng.uniform(-8, 8, 8), np.full(8, 0.5)]
    offsets = np.zeros(n_frames) if radar_offsets is None else np.asarray(radar_offsets, float)
    frames = []
    for k in range(n_frames):
        t, c = 0.1 * k, 0.1 * k + offsets[k]
        T_wr = T_world_ego(c, v, w) @ RIG.T_ego_radar
        xyz = scan(world, T_wr, n_radar, rng)
        v_s = radar_velocity(v, w)
        v_r = -unit(xyz) @ v_s + rng.normal(0, vr_sigma, len(xyz)) if vr_sigma else -unit(xyz) @ v_s
        moving = rng.random(len(xyz)) < moving_share
        v_r[moving] += rng.choice([-1, 1], moving.sum()) * rng.uniform(1, 10, moving.sum())
        radar = np.zeros((len(xyz), 7), np.float32)
        radar[:, :3], radar[:, 4], radar[:, 5] = xyz, v_r, v_r + unit(xyz) @ v_s
        T_wl = T_world_ego(t, v, w) @ RIG.T_ego_lidar
        cloud = None
        if lidar:
            pts = scan(world, T_wl, 30000, rng, fov=np.pi, max_range=60)
            cloud = np.c_[pts, np.zeros(len(pts))].astype(np.float32)
        centers = apply_T(inv_T(T_wr), objects_world)
        labels = Labels(np.array(["bicycle_rack"] * 8), np.arange(8), centers, np.ones((8, 3)), np.zeros(8))
        T_oc = T_world_ego(t, v, w) @ RIG.T_ego_camera
        obs = Observation(0, k, t, radar, cloud, labels, RIG.calibration, Poses(T_oc, T_oc, T_oc),
                          radar_timestamp=c if radar_offsets is not None else None)
        truth = Truth(c, T_wr, v_s, RIG.T_ego_radar[:3, :3].T @ [0, 0, w], np.where(moving, 0, -1), xyz,
                      xyz, t, T_wl, np.zeros(0, np.int64),
                      ObjectStates(np.zeros(0, np.int64), np.zeros(0, str), np.zeros((0, 3)),
                                   np.zeros((0, 4, 4)), np.zeros((0, 3)), np.zeros((0, 3))))
        frames.append(Frame(obs, truth))
    return frames


def exact(frames):
    return [None] + [inv_T(b.truth.T_world_radar) @ a.truth.T_world_radar for a, b in zip(frames, frames[1:])]


def assert_exact(err):
    """Float64 round-off: 1e-9 m; rotation 1e-5 deg, the resolution of acos near 1 (sqrt(2 eps) rad)."""
    assert err[:, 0].max() < 1e-9 and err[:, 1].max() < 1e-5, err


def errors(estimates, frames):
    gt = exact(frames)
    out = []
    for e, g in zip(estimates[1:], gt[1:]):
        assert e.ok, e.reason
        t, r = relative_pose_error(e.T_cur_prev, g)
        out.append((t, np.rad2deg(r)))
    return np.array(out)


# ---------------------------------------------------------------------------------------------
def test_registry_names_and_first_frame():
    assert {"em-p", "em-g-lidar", "em-g-radar", "em-mg-lidar", "em-vrr", "em-so", "em-kf", "em-oracle"} <= set(ESTIMATORS)
    with pytest.raises(ValueError):
        make_estimator("em-nope")
    frames = drive(2)
    for name in ("em-p", "em-vrr", "em-so", "em-kf", "em-g-radar"):
        first = make_estimator(name).estimate_sequence([f.observation for f in frames])[0]
        assert first.T_cur_prev is None and first.reason == "first frame"


def test_oracle_is_exact_and_needs_truth():
    frames = drive(3)
    est = make_estimator("em-oracle").estimate_sequence(frames)
    assert est[0].reason == "first frame"
    np.testing.assert_allclose(est[2].T_cur_prev, exact(frames)[2])
    with pytest.raises(ValueError, match="truth"):
        make_estimator("em-oracle").update(frames[0].observation)


def test_methods_never_see_truth():
    """A Frame handed to a method is reduced to its observation (truth replaced by garbage changes nothing)."""
    frames = drive(3)
    poisoned = [Frame(f.observation, None) for f in frames]
    a = make_estimator("em-vrr").estimate_sequence(frames)
    b = make_estimator("em-vrr").estimate_sequence(poisoned)
    np.testing.assert_array_equal(a[2].T_cur_prev, b[2].T_cur_prev)


def test_em_p_pose_chain_exact_and_retimed():
    # synchronous radar: the pose chain is the exact radar motion (float64 round-off only)
    frames = drive(3)
    err = errors(make_estimator("em-p").estimate_sequence([f.observation for f in frames]), frames)
    assert_exact(err)
    # radar captured off the ticks (VoD: up to +-40 ms): exposed stamps let em-p retime exactly
    frames = drive(4, radar_offsets=[0.0, -0.023, 0.031, 0.012])
    obs = [f.observation for f in frames]
    assert_exact(errors(make_estimator("em-p").estimate_sequence(obs), frames))
    raw = errors(make_estimator("em-p", retime=False).estimate_sequence(obs), frames)
    assert raw[:, 0].max() > 0.3  # 54 ms of timing error at 8 m/s: 0.43 m


def test_vrr_fit_recovers_velocity_with_movers():
    """Noise-free static points: RANSAC + LSQ is exact; with 0.05 m/s noise within 4 sigma."""
    frames = drive(1, moving_share=0.3)
    r = frames[0].observation.radar
    fit = fit_radar_velocity(r[:, :3], r[:, 4])
    np.testing.assert_allclose(fit.velocity, frames[0].truth.radar_velocity, atol=1e-5)  # float32 columns
    assert np.array_equal(fit.inliers, frames[0].truth.radar_instance == -1)
    frames = drive(1, vr_sigma=0.05, seed=3)
    r = frames[0].observation.radar
    fit = fit_radar_velocity(r[:, :3], r[:, 4])
    err = fit.velocity - frames[0].truth.radar_velocity
    assert np.all(np.abs(err) < 4 * np.sqrt(np.diag(fit.cov)) + 1e-4)
    assert abs(fit.sigma - 0.05) < 0.01


def test_vrr_full_3d_with_lever_arm_yaw_is_exact():
    """Constant twist + exposed capture times: the twist exponential is the exact motion."""
    frames = drive(4, radar_offsets=[0.0, -0.023, 0.031, 0.012])
    err = errors(make_estimator("em-vrr").estimate_sequence([f.observation for f in frames]), frames)
    # float32 radar columns: ~1e-6 m/s velocity error -> well under 1e-4 m per interval
    assert err[:, 0].max() < 1e-4 and err[:, 1].max() < 1e-3
    vy = yaw_rate_from_lever_arm(radar_velocity(), RIG.T_ego_radar)
    assert vy == pytest.approx((V, W), abs=1e-9)
    # no yaw: the rotation of W * dt is missed
    err = errors(make_estimator("em-vrr", yaw_rate=False).estimate_sequence([f.observation for f in frames]), frames)
    assert err[:, 1].max() > 0.5


def test_vrr_angle_variant_is_the_paper_model():
    """The paper's one-unknown model on a straight drive, checked against its closed form.

    Static targets give ``v_r = -d . v_s``; the model fits ``v_r = -v d_x``, so least squares on the
    static detections gives ``v = v_sx + (v_sy sum d_x d_y + v_sz sum d_x d_z) / sum d_x^2`` and no
    lateral or vertical motion at all: the translation error along boresight is ``(v - v_sx) dt``
    (the trapezoid averages the two scans' ``v``) and across it exactly ``(v_sy, v_sz) dt``, the
    mounting yaw and pitch of the rig (a few mm here).
    """
    frames = drive(3, w=0.0)
    est = make_estimator("em-vrr-angle").estimate_sequence([f.observation for f in frames])
    assert est[2].ok
    vs = frames[2].truth.radar_velocity  # constant: straight drive, constant speed
    v_hat = []
    for f, e in zip(frames[1:], est[1:]):
        static = e.info["static_mask"]
        assert np.array_equal(static, f.truth.radar_instance == -1)  # noise-free: RANSAC finds the statics
        d = unit(f.observation.radar[static, :3].astype(np.float64))
        v_hat.append(vs[0] + (vs[1] * (d[:, 0] @ d[:, 1]) + vs[2] * (d[:, 0] @ d[:, 2])) / (d[:, 0] @ d[:, 0]))
    dt = 0.1
    T, g = est[2].T_cur_prev, exact(frames)[2]
    # float32 columns: v_r to ~5e-7 m/s, so the closed form holds to ~1e-7 m over 0.1 s
    assert T[0, 3] - g[0, 3] == pytest.approx(-(np.mean(v_hat) - vs[0]) * dt, abs=1e-7)
    assert T[1, 3] == 0.0 and T[2, 3] == 0.0  # the model has no lateral or vertical motion
    np.testing.assert_allclose(T[1:3, 3] - g[1:3, 3], vs[1:] * dt, atol=1e-9)
    assert np.abs(vs[1:]).max() * dt > 1e-3  # ... which the rig's mounting angles make visible


@pytest.mark.parametrize("case", ["empty", "two points", "all moving", "nan"])
def test_vrr_degenerate_inputs_give_reasons(case):
    frames = drive(2)
    obs = frames[1].observation
    r = obs.radar
    if case == "empty":
        r = r[:0]
    elif case == "two points":
        r = r[:2]
    elif case == "all moving":
        r = r.copy()
        r[:, 4] += np.random.default_rng(0).uniform(-15, 15, len(r)).astype(np.float32)
    else:
        r = r.copy()
        r[:, :] = np.nan
    obs.radar = r
    est = make_estimator("em-vrr").estimate_sequence([frames[0].observation, obs])[1]
    assert est.T_cur_prev is None and est.reason and est.velocity is None
    # em-kf has no measurement for this scan: its output is the filter's prediction from frame 0's
    # Doppler fit, i.e. the constant twist of the state it had, and it says why the scan was unused
    kf_est = make_estimator("em-kf", use_odometry=False)
    first, kf = kf_est.estimate_sequence([frames[0].observation, obs])
    assert kf.info["vrr_used"] is False and kf.info["vrr_reason"] == est.reason
    x0 = kf_est.kf.x  # predicted with a = 0 from the first fit: the same speed and yaw rate
    np.testing.assert_allclose(kf.T_cur_prev, motion_from_twist(*kf_est.radar_twist(x0), 0.1), atol=1e-12)
    # frame 0's fit is noise-free and the drive a constant twist: the prediction is the exact motion
    # to the float32 columns (~1e-6 m/s over 0.1 s) and the single-track model
    t, r = relative_pose_error(kf.T_cur_prev, exact(frames)[1])
    assert t < 1e-5 and np.rad2deg(r) < 1e-4, (t, np.rad2deg(r))


def test_em_so_kabsch_and_degenerate():
    frames = drive(3)
    obs = [f.observation for f in frames]
    err = errors(make_estimator("em-so").estimate_sequence(obs), frames)
    assert_exact(err)
    # moving objects among the static classes are gated out by the em-p prediction
    obs[2].labels.center[:2] += [1.5, 0.0, 0.0]
    err = errors(make_estimator("em-so").estimate_sequence(obs), frames)
    assert_exact(err)
    # fewer than three
    obs[2].labels = obs[2].labels.subset(np.arange(8) < 4)  # two of which moved
    est = make_estimator("em-so").estimate_sequence(obs)[2]
    assert est.T_cur_prev is None and "fewer than three" in est.reason
    rng = np.random.default_rng(1)
    a = rng.normal(size=(5, 3))
    T = motion_from_twist([1, 2, 3], [0.1, -0.2, 0.3], 0.5)
    np.testing.assert_allclose(kabsch(a, apply_T(T, a)), T, atol=1e-12)


class _Constant:
    """A stand-in base estimator emitting one fixed motion (constant-velocity input)."""

    name = "const"

    def __init__(self, T):
        self.T = T
        self.k = 0

    def reset(self):
        self.k = 0

    def update(self, obs):
        self.k += 1
        return EgoEstimate(None, "first frame") if self.k == 1 else EgoEstimate(self.T.copy())

    def estimate_sequence(self, observations):
        self.reset()
        return [self.update(o) for o in observations]


@pytest.mark.parametrize("centred", [True, False])
def test_em_mg_equals_input_on_constant_motion(centred):
    T = motion_from_twist([4.0, 0.1, 0.0], [0.0, 0.0, 0.3], 0.1)
    mg = MovingAverageEgo(base=_Constant(T), window=6, centred=centred)
    out = mg.estimate_sequence(list(range(12)))
    assert out[0].reason == "first frame"
    for e in out[1:]:
        np.testing.assert_allclose(e.T_cur_prev, T, atol=1e-12)
    # and the average of an oscillation is its mean
    Ts = [make_T(t=[x, 0, 0]) for x in (0.2, 0.7, 0.2, 0.7, 0.2, 0.7)]
    from accumulate.ego.average import average_motions
    assert average_motions(Ts)[0, 3] == pytest.approx(0.45)


def test_em_g_radar_and_lidar_on_structured_scene():
    frames = drive(3, lidar=True, w=0.1)
    obs = [f.observation for f in frames]
    err = errors(make_estimator("em-g-lidar").estimate_sequence(obs), frames)
    # 30k fresh random surface samples per sweep, 0.25 m voxels: ~1 cm / 0.05 deg
    assert err[:, 0].max() < 0.03 and err[:, 1].max() < 0.15
    # too few points: none with a reason (never the identity small_gicp reports)
    obs[2].lidar = obs[2].lidar[:5]
    est = make_estimator("em-g-lidar").estimate_sequence(obs)[2]
    assert est.T_cur_prev is None and est.reason


def test_em_g_radar_exact_on_the_same_surface_points():
    """em-g-radar where each scan sees the same static points (a fixed point set in the world): the
    GICP cost is zero at the true motion, so what is left is the solver's convergence
    (small_gicp stops at 1e-3 rad / 1e-3 m per step, far from where it starts: the errors below are
    ~1e-6). On fresh random samples per scan the error is the sampling instead, cm at 300 points."""
    frames = drive(3, w=0.1, moving_share=0.0, n_radar=1000)
    world = apply_T(frames[0].truth.T_world_radar, frames[0].observation.radar[:, :3].astype(np.float64))
    for f in frames:
        xyz = apply_T(inv_T(f.truth.T_world_radar), world)
        radar = np.zeros((len(xyz), 7), np.float32)
        radar[:, :3], radar[:, 4] = xyz, -unit(xyz) @ f.truth.radar_velocity
        f.observation.radar = radar
    err = errors(make_estimator("em-g-radar").estimate_sequence([f.observation for f in frames]), frames)
    assert err[:, 0].max() < 1e-4 and err[:, 1].max() < 1e-3, err


def test_em_mg_lidar_within_its_window_of_em_g_lidar():
    """On a constant twist every pair has the same true motion, so the window's mean translation
    is no farther from it than the worst translation in the window (the norm is convex), and
    Markley's mean rotation lies in the smallest geodesic ball holding the window's rotations."""
    frames = drive(7, lidar=True, w=0.1)
    obs = [f.observation for f in frames]
    g = errors(make_estimator("em-g-lidar").estimate_sequence(obs), frames)
    mg = errors(make_estimator("em-mg-lidar").estimate_sequence(obs), frames)
    for k in range(len(mg)):  # pair k (frames k, k+1); centred window of 6: pairs k-2 ... k+3
        w = g[max(k - 2, 0):k + 4]
        assert mg[k, 0] <= w[:, 0].max() + 1e-9 and mg[k, 1] <= w[:, 1].max() + 1e-7, (k, mg[k], w)
    # and the average does average: somewhere it beats the worst pair of its window by a margin
    assert any(mg[k, 0] < 0.8 * g[max(k - 2, 0):k + 4, 0].max() for k in range(len(mg)))


def test_em_kf_tracks_constant_twist():
    """The filter's error against its own noise model: each translation error is the speed error
    times the interval, whose standard deviation the filter reports (``sqrt(P_vv) dt``, ~1.7 mm
    here from 0.05 m/s Doppler noise on ~240 static points, the floor and exact odometry at
    0.1 m/s). If the filter is consistent, a median beyond twice that has probability ~1e-5 (6 of
    11 errors beyond 2 sigma). Fusing odometry and the past, it beats em-vrr alone."""
    frames = drive(12, vr_sigma=0.05, radar_offsets=np.zeros(12))
    est = make_estimator("em-kf").estimate_sequence([f.observation for f in frames])
    err = errors(est, frames)
    dt = 0.1
    sigma_t = dt * np.sqrt(np.median([e.info["P"][0, 0] for e in est[1:]]))
    sigma_r = np.rad2deg(dt * np.sqrt(np.median([e.info["P"][2, 2] for e in est[1:]])))
    assert 1e-3 < sigma_t < 3e-3  # the noise model's ~2 mm
    assert np.median(err[:, 0]) < 2 * sigma_t and np.median(err[:, 1]) < 2 * sigma_r, (err, sigma_t, sigma_r)
    vrr = errors(make_estimator("em-vrr").estimate_sequence([f.observation for f in frames]), frames)
    assert np.median(err[:, 0]) < np.median(vrr[:, 0])
