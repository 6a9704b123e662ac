"""The Gymnasium environment: API conformance, seeding, the reward against exact truth, rendering."""
from __future__ import annotations

import subprocess
import sys
import os
import warnings
from functools import partial
from pathlib import Path

import gymnasium
import numpy as np
import pytest
from gymnasium.utils.env_checker import check_env

import radsim  # noqa: F401  (registers the ids)
from radsim.env import RadarEgoMotionEnv, to_observation
from radsim.frame import Labels, Truth
from radsim.geometry import T_from_vec6, inv_T, vec6_from_T
from radsim.render import bev_image

IDS = ("radsim/Urban-v0", "radsim/Straight-v0", "radsim/Intersection-v0")
ROOT = Path(__file__).resolve().parents[1]
# Gymnasium's advice on unbounded / non-normalised Boxes: the radar columns, poses and the action
# in metres and radians are unbounded or physical on purpose (docs/env.md).
SPACE_ADVICE = ("infinity", "symmetric and normalized")


def _check(env):
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always")
        check_env(env.unwrapped)
    other = [str(w.message) for w in caught if not any(s in str(w.message) for s in SPACE_ADVICE)]
    assert not other, other


@pytest.mark.parametrize("env_id", IDS)
def test_check_env_each_id(env_id):
    env = gymnasium.make(env_id, frames=4)
    assert isinstance(env.unwrapped, RadarEgoMotionEnv)
    _check(env)
    env.close()


def test_check_env_sequence_mode():
    env = gymnasium.make("radsim/Straight-v0", frames=3, observation_mode="sequence")
    assert isinstance(env.observation_space["radar"], gymnasium.spaces.Sequence)
    _check(env)
    obs, _ = env.reset(seed=0)
    assert obs["radar"].shape == (int(obs["num_points"]), 7) and obs["radar"].dtype == np.float32


def test_check_env_with_lidar():
    env = gymnasium.make("radsim/Straight-v0", frames=2, lidar=True)
    obs, _ = env.reset(seed=0)
    u = env.unwrapped
    assert obs["lidar"].shape == (u.max_lidar_points, 4)
    assert 0 < obs["num_lidar_points"] <= u.max_lidar_points
    assert np.all(obs["lidar"][obs["num_lidar_points"]:] == 0)
    np.testing.assert_array_equal(obs["lidar"][:obs["num_lidar_points"]], u.frame.lidar)
    assert obs in env.observation_space


def test_observation_contents_match_the_simulator():
    env = gymnasium.make("radsim/Urban-v0", frames=3)
    obs, info = env.reset(seed=5)
    sim = radsim.Simulator("urban", seed=info["simulator_seed"], frames=3, lidar=False)
    f0 = sim.frame(0)
    n = int(obs["num_points"])
    assert obs["radar"].shape == (env.unwrapped.max_points, 7) and n == len(f0.radar) > 0
    np.testing.assert_array_equal(obs["radar"][:n], f0.radar)
    assert np.all(obs["radar"][n:] == 0)
    np.testing.assert_array_equal(obs["T_odom_camera"], f0.poses.T_odom_camera)
    np.testing.assert_array_equal(obs["T_camera_radar"], f0.calib.T_camera_radar)
    assert obs["timestamp"] == f0.timestamp == 0.0
    assert isinstance(info["truth"], Truth) and isinstance(info["labels"], Labels)
    np.testing.assert_array_equal(info["truth"].T_world_radar, f0.truth.T_world_radar)
    np.testing.assert_array_equal(info["labels"].track_id, f0.labels.track_id)
    obs1, *_ = env.step(np.zeros(6))
    assert obs1["timestamp"] == pytest.approx(0.1)


def test_keyword_arguments_reach_the_simulator():
    env = gymnasium.make("radsim/Straight-v0", frames=3, speed_kmh=30.0, radar="ideal", odometry="none")
    sim = env.unwrapped.simulator
    assert sim.config["scenario_options"]["speed_kmh"] == 30.0 and len(sim) == 3
    assert env.unwrapped.simulator.config["radar"] != gymnasium.make("radsim/Straight-v0", frames=3).unwrapped.simulator.config["radar"]
    with pytest.raises(TypeError, match="reset"):
        gymnasium.make("radsim/Straight-v0", seed=3)
    with pytest.raises(ValueError):
        gymnasium.make("radsim/Straight-v0", frames=3, observation_mode="dense")


def test_reset_seed_reproducible_and_seeds_differ():
    a = gymnasium.make("radsim/Urban-v0", frames=3)
    b = gymnasium.make("radsim/Urban-v0", frames=3)
    oa, ia = a.reset(seed=11)
    ob, ib = b.reset(seed=11)
    for k in oa:
        np.testing.assert_array_equal(oa[k], ob[k])
    assert ia["simulator_seed"] == ib["simulator_seed"]
    act = np.array([0.5, 0.0, 0.0, 0.0, 0.0, 0.01])
    for _ in range(2):
        sa, sb = a.step(act), b.step(act)
        for k in sa[0]:
            np.testing.assert_array_equal(sa[0][k], sb[0][k])
        assert sa[1:4] == sb[1:4]
    oc, ic = b.reset(seed=12)
    assert ic["simulator_seed"] != ia["simulator_seed"]
    assert not np.array_equal(oc["radar"], oa["radar"])
    # reseeding the same env reproduces; the returned arrays are fresh each time
    od, _ = a.reset(seed=11)
    np.testing.assert_array_equal(od["radar"], oa["radar"])
    assert not np.shares_memory(od["radar"], oa["radar"])
    # replaying a simulator seed
    oe, ie = a.reset(options={"simulator_seed": ia["simulator_seed"]})
    np.testing.assert_array_equal(oe["radar"], oa["radar"])


def test_reward_is_minus_the_relative_pose_error_of_the_exact_motion():
    w = 3.0
    env = gymnasium.make("radsim/Straight-v0", frames=4, rotation_weight=w)
    ref = gymnasium.make("radsim/Straight-v0", frames=4)
    _, info0 = env.reset(seed=7)
    ref.reset(seed=7)
    # the reference twin runs ahead: the exact motion into frame k from its truth
    twr = [info0["truth"].T_world_radar]
    for _ in range(3):
        twr.append(ref.step(np.zeros(6))[4]["truth"].T_world_radar)
    exact = [None] + [inv_T(twr[k]) @ twr[k - 1] for k in range(1, 4)]
    # independent of the env: the simulator's own truth, and the sign convention (driving forward,
    # the previous frame's points come nearer: T_cur_prev translates along -x)
    sim = radsim.Simulator("straight", seed=info0["simulator_seed"], frames=4, lidar=False)
    T_10 = inv_T(sim.frame(1).truth.T_world_radar) @ sim.frame(0).truth.T_world_radar
    np.testing.assert_allclose(exact[1], T_10, atol=1e-12)
    assert exact[1][0, 3] < -0.2

    # first step: nothing to move from, action ignored
    _, r, term, trunc, info = env.step(np.array([5.0, 0, 0, 0, 0, 1.0]))
    assert r == 0.0 and not info["scored"] and info["T_cur_prev"] is None and not term and not trunc
    # perfect estimate of frame 1's motion
    _, r, _, _, info = env.step(vec6_from_T(exact[1]).astype(np.float32))
    assert info["scored"] and r <= 0 and r == pytest.approx(0.0, abs=2e-6)  # float32 action
    np.testing.assert_allclose(info["T_cur_prev"], exact[1], atol=1e-12)
    # a known error: 0.2 m and 0.05 rad
    E = T_from_vec6([0.0, 0.12, -0.16, 0.0, 0.03, 0.04])
    _, r, _, _, info = env.step(vec6_from_T(exact[2] @ E))
    assert info["trans_error_m"] == pytest.approx(0.2, abs=1e-9)
    assert info["rot_error_rad"] == pytest.approx(0.05, abs=1e-8)
    assert r == pytest.approx(-(0.2 + w * 0.05), abs=1e-7)
    # the last frame's estimate is scored on the terminating step
    # (relative_pose_error takes an arccos of the trace: ~1e-8 rad resolution near zero)
    obs, r, term, trunc, info = env.step(vec6_from_T(exact[3]))
    assert term and not trunc and r == pytest.approx(0.0, abs=1e-6)
    assert info["frame_index"] == 3 and obs["timestamp"] == pytest.approx(0.3)


def test_episode_ends_terminated_after_the_last_frame_and_truncates_with_a_limit():
    env = gymnasium.make("radsim/Straight-v0", frames=3)
    env.reset(seed=0)
    ends = [env.step(np.zeros(6))[2:4] for _ in range(3)]
    assert ends == [(False, False), (False, False), (True, False)]
    with pytest.raises(gymnasium.error.ResetNeeded):
        env.step(np.zeros(6))
    env.reset(seed=1)  # a new episode after the end
    env.step(np.zeros(6))
    lim = gymnasium.make("radsim/Straight-v0", frames=5, max_episode_steps=2)
    lim.reset(seed=0)
    assert lim.step(np.zeros(6))[2:4] == (False, False)
    assert lim.step(np.zeros(6))[2:4] == (False, True)
    with pytest.raises(ValueError):
        env.step(np.full(6, np.nan))


def test_sync_vector_env_padded():
    venv = gymnasium.make_vec("radsim/Straight-v0", num_envs=2, vectorization_mode="sync", frames=2)
    obs, info = venv.reset(seed=[1, 2])
    assert obs["radar"].shape == (2, 800, 7) and obs["num_points"].shape == (2,)
    assert not np.array_equal(obs["radar"][0], obs["radar"][1])
    for _ in range(3):  # crosses the episode end: autoreset
        obs, rew, term, trunc, info = venv.step(np.zeros((2, 6), np.float32))
        assert rew.shape == (2,) and obs in venv.observation_space
    venv.close()


def test_async_vector_env_sequence_mode():
    venv = gymnasium.vector.AsyncVectorEnv(
        [partial(gymnasium.make, "radsim:radsim/Straight-v0", frames=2, observation_mode="sequence")] * 2,
        shared_memory=False, context="spawn")  # "radsim:" imports radsim (the ids) in each worker
    try:
        obs, info = venv.reset(seed=[3, 4])
        assert isinstance(obs["radar"], tuple) and len(obs["radar"]) == 2
        assert obs["radar"][0].shape == (int(obs["num_points"][0]), 7)
        obs, rew, term, trunc, info = venv.step(np.zeros((2, 6), np.float32))
        obs, rew, term, trunc, info = venv.step(np.zeros((2, 6), np.float32))
        assert term.all() and np.all(rew <= 0)
    finally:
        venv.close()


def test_render_rgb_array_size():
    env = gymnasium.make("radsim/Urban-v0", frames=2, render_mode="rgb_array", render_size=(96, 128))
    env.reset(seed=0)
    img = env.render()
    assert img.shape == (96, 128, 3) and img.dtype == np.uint8
    assert len(np.unique(img.reshape(-1, 3), axis=0)) > 3  # points, boxes and the ego are drawn


def test_bev_image_places_and_colours_points():
    img = bev_image(np.array([[10.5, -0.5, 0.0], [10.5, 4.5, 0.0]]), np.array([-10.0, 10.0]),
                    lidar_xyz=np.array([[0.5, -5.5, 0.0]]), boxes=np.array([[20.0, 0, 0, 4, 2, 1.5, 0.0]]),
                    ego=False, extent=(0.0, 40.0, -20.0, 20.0), size=(40, 40), point_radius=0)
    assert img.shape == (40, 40, 3) and img.dtype == np.uint8
    # x forward is up (row floor(40 - x)), y left is left (column floor(20 - y)); 1 m per pixel
    assert tuple(img[29, 20]) == (40, 110, 255)  # approaching: blue
    assert tuple(img[29, 15]) == (255, 50, 40)  # receding: red
    assert tuple(img[39, 25]) == (110, 110, 110)  # lidar grey
    assert tuple(img[18, 20]) == (150, 150, 60)  # the box's front edge at x = 22 (no class: olive)
    assert tuple(img[5, 5]) == (18, 18, 24)  # background
    assert bev_image(size=(8, 9)).shape == (8, 9, 3)


def test_to_observation_feeds_an_accumulate_estimator():
    """em-vrr from ``to_observation`` scored by the env: its error is exactly its timing error.

    The ideal radar on ``straight`` gives the exact radar velocity (1e-9 m/s) at a constant speed,
    but the observation exposes no capture stamps, so em-vrr integrates it over the nominal 0.1 s
    while the two captures are one radar period (75 ms at the default 40/3 Hz) apart: the motion is
    right in direction, wrong in length by ``|v| |0.1 - dt|`` (4.17 m/s x 25 ms = 0.104 m).
    Asserted to 1e-6 m, the float32 radar columns."""
    from accumulate.ego import make_estimator

    env = gymnasium.make("radsim/Straight-v0", frames=3, radar="ideal")
    obs, info0 = env.reset(seed=0)
    est = make_estimator("em-vrr")
    assert est.update(to_observation(obs, env.unwrapped.calibration, index=0)).T_cur_prev is None
    obs, _, _, _, info1 = env.step(np.zeros(6))
    e = est.update(to_observation(obs, env.unwrapped.calibration, index=1))
    assert e.info["dt"] == 0.1 and e.info["dt_source"] != "radar capture"
    _, r, _, _, info = env.step(vec6_from_T(e.T_cur_prev))
    t0, t1 = info0["truth"], info1["truth"]
    dt = t1.radar_capture_time - t0.radar_capture_time
    assert 0.07 < dt < 0.08  # one radar period, not the 0.1 s delivery interval
    speed = np.linalg.norm(t1.radar_velocity)
    assert np.linalg.norm(t0.radar_velocity) == pytest.approx(speed, abs=1e-9)  # constant speed
    assert info["trans_error_m"] == pytest.approx(speed * (0.1 - dt), abs=1e-6)
    assert info["rot_error_rad"] < 1e-6 and r < 0


def test_example_runs():
    out = subprocess.run([sys.executable, str(ROOT / "examples" / "stream_env.py"), "--steps", "3",
                          "--frames", "3"], capture_output=True, text=True, timeout=120, cwd=ROOT,
                         env={**os.environ, "PYTHONPATH": os.pathsep.join([str(ROOT), os.environ.get("PYTHONPATH", "")])})
    assert out.returncode == 0, out.stderr
    assert "mean reward" in out.stdout


def _python(code: str) -> subprocess.CompletedProcess:
    """``python -c code`` in a fresh interpreter (nothing imported yet), this checkout first on the path."""
    path = os.pathsep.join([str(ROOT), os.environ.get("PYTHONPATH", "")])
    return subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, timeout=120, cwd=ROOT,
                          env={**os.environ, "PYTHONPATH": path})


@pytest.mark.parametrize("code", [
    # reading frames does not import gymnasium
    "import radsim.frame, sys; assert 'gymnasium' not in sys.modules",
    "import radsim, sys; assert 'gymnasium' not in sys.modules",
    # the ids exist whichever of the two is imported first, also through a submodule import
    "import gymnasium, radsim; assert gymnasium.make('radsim/Urban-v0', frames=2).unwrapped.scenario == 'urban'",
    "import radsim, gymnasium; assert gymnasium.make('radsim/Urban-v0', frames=2).unwrapped.scenario == 'urban'",
    "import radsim.frame; from gymnasium import spaces; import gymnasium; "
    "assert gymnasium.spec('radsim/Intersection-v0').kwargs == {'scenario': 'intersection'}",
    # gymnasium's own module:id form imports radsim for the caller
    "import gymnasium; assert gymnasium.make('radsim:radsim/Straight-v0', frames=2).unwrapped.scenario == 'straight'",
])
def test_registration_in_either_import_order_and_frames_without_gymnasium(code):
    out = _python(code)
    assert out.returncode == 0, out.stderr


def test_registration_hook_leaves_sys_meta_path_once_used():
    out = _python("import sys, radsim; hooks = lambda: [f for f in sys.meta_path if type(f).__module__ == 'radsim'];"
                  "assert len(hooks()) == 1; import gymnasium; assert hooks() == [];"
                  "assert 'radsim/Urban-v0' in gymnasium.registry")
    assert out.returncode == 0, out.stderr
