"""radsim.testing: exact-answer scenes, the accuracy functions and assertions, the pytest plugin
(run through pytest's own ``pytester``), the hypothesis strategies and the user's example (issue 18).

The numbers asserted follow from the scenes' closed forms: the ego's body twist is constant, so
the exact radar motion between two captures is ``inv(T_er) exp((t_prev - t_cur) xi) T_er`` and
the radar's velocity ``R_er^T (v e_x + w e_z x r_er)``; the oracle reproduces them to float64
rounding, a Doppler fit on the ideal radar to the float32 rounding of the radar columns
(:func:`radsim.testing.scenes.float32_doppler_bound`).
"""
from __future__ import annotations

import csv
import shlex
import subprocess
import sys
import tomllib
from importlib import metadata
from pathlib import Path

import numpy as np
import pytest
from hypothesis import HealthCheck, given, settings

from accumulate import EgoEstimate, PairwiseEstimator, make_estimator
from accumulate.evaluation.accumulation import score_accumulation
from accumulate.evaluation.ego import score_ego
from radsim.config import ConfigError
from radsim.frame import STATIC
from radsim.geometry import inv_T, relative_pose_error
from radsim.scenario.twist import ConstantTwist
from radsim.testing import (FrameCache, accumulation_errors, assert_accumulation_accuracy, assert_ego_accuracy,
                            ego_errors, load_frames, scenes, strategies)
from radsim.testing.plugin import parse_seeds
from radsim.testing.scenes import TARGET_TRACK_ID, Scene, float32_doppler_bound

pytest_plugins = ["pytester"]

ROOT = Path(__file__).resolve().parents[1]
EXACT = 1e-12  # float64 rounding of poses a few metres from the origin composed a few times: ~1e-15


def _plugin_args() -> list[str]:
    """Load the plugin by hand where this checkout's entry point is not installed (a stale install)."""
    installed = any(ep.value == "radsim.testing.plugin" for ep in metadata.entry_points(group="pytest11"))
    return [] if installed else ["-p", "radsim.testing.plugin"]


class BiasedEgo(PairwiseEstimator):
    """0.85 m straight ahead per scan, no rotation: 5 cm too far and 1.15 deg of yaw short on ``reflectors``."""

    name = "em-biased"

    def estimate(self, prev, cur, prev_state, cur_state):
        T = np.eye(4)
        T[0, 3] = -0.85
        return EgoEstimate(T)


@pytest.fixture(scope="module")
def frames_of():
    """The frames of each scene, simulated once for this module."""
    return FrameCache()


# ------------------------------------------------------------------------ the constant-twist motion
def test_constant_twist_is_exact():
    """Pose, velocity and angular velocity agree with each other (central differences, error
    O(h^2) ~ 1e-10 for h = 1e-5 s at these rates) and the relative motion is exp(dt xi)."""
    m = ConstantTwist(velocity=[6.0, 0.5, 0.1], angular_velocity=[0.05, -0.1, 0.4])
    t = np.array([-0.3, 0.0, 0.7, 2.5])
    s, h = m.state(t), 1e-5
    lo, hi = m.state(t - h).T_world_body, m.state(t + h).T_world_body
    np.testing.assert_allclose((hi[:, :3, 3] - lo[:, :3, 3]) / (2 * h), s.velocity, atol=1e-8)
    dR = (hi[:, :3, :3] - lo[:, :3, :3]) / (2 * h)
    W = dR @ np.swapaxes(s.T_world_body[:, :3, :3], 1, 2)  # skew(omega_world)
    np.testing.assert_allclose(np.stack([W[:, 2, 1], W[:, 0, 2], W[:, 1, 0]], 1), s.angular_velocity, atol=1e-8)
    np.testing.assert_allclose(s.speed, np.linalg.norm([6.0, 0.5, 0.1]))
    rel = inv_T(s.T_world_body[1]) @ s.T_world_body[2]
    np.testing.assert_allclose(rel, m.relative_motion(0.0, 0.7), atol=EXACT)
    # one time at once equals the vectorised rows
    np.testing.assert_array_equal(m.state(0.7).T_world_body[0], s.T_world_body[2])
    with pytest.raises(ValueError, match="start must be a rigid"):
        ConstantTwist(start=np.diag([1.0, 1.0, 2.0, 1.0]))


# --------------------------------------------------------------------- exact-answer scenes, closed form
def _vrr_bounds(frames, scene, j):
    """What the float32 rounding allows em-vrr at frame j (first order; the second-order terms are
    ~(dt B)^2 ~ 1e-14). Velocity: B = the larger bound of the two scans it averages. Yaw rate
    from the lever arm: |dw| <= B / |x_s|. T = inv(exp(dt [w, v])): translation <= dt B (1 + 2 |v|
    dt / |x_s|) (|V(theta)| <= 1, the rotation error times the lever of the translation, twice);
    rotation <= dt B / |x_s|."""
    B = max(float32_doppler_bound(frames[j - 1]), float32_doppler_bound(frames[j]))
    dt = scene.capture_times[j] - scene.capture_times[j - 1]
    x_s = abs(scene.T_ego_radar[0, 3])
    v = np.linalg.norm(scene.expected_radar_velocity(j))
    return dt * B * (1 + 2 * v * dt / x_s) + EXACT, dt * B / x_s + EXACT


@pytest.mark.parametrize("name", Scene.presets())
def test_scene_closed_form(name, frames_of):
    """The truth, em-oracle and em-p (exact odometry at the capture instants) give the closed-form
    motion to float64 rounding; em-vrr on the ideal radar to the float32 bound."""
    scene = Scene.preset(name)
    frames = frames_of(scene)
    assert len(frames) == scene.frames
    for j, f in enumerate(frames):
        assert f.truth.radar_capture_time == scene.capture_times[j]
        np.testing.assert_allclose(f.truth.T_world_radar, scene.expected_T_world_radar(j), atol=EXACT)
        np.testing.assert_allclose(f.truth.radar_velocity, scene.expected_radar_velocity(j), atol=EXACT)
        np.testing.assert_allclose(f.truth.radar_angular_velocity, scene.expected_radar_angular_velocity(j), atol=EXACT)
        static = f.truth.radar_instance == STATIC
        np.testing.assert_allclose(  # the ideal radar's v_r: the closed form, rounded to float32 (2^-24 relative)
            f.radar[static, 4], scene.expected_v_r(f.truth.radar_true_xyz[static], j), rtol=0, atol=2e-6)
    for method in ("em-oracle", "em-p"):
        errs = ego_errors(method, frames)
        assert errs.scored[1:].all() and not errs.scored[0]
        for j in range(1, len(frames)):
            t, r = relative_pose_error(errs.T_est[j], scene.expected_T_cur_prev(j))
            assert t < EXACT and r < EXACT, (method, j, t, r)
    vrr = make_estimator("em-vrr", T_ego_radar=scene.T_ego_radar)  # the mounting is a calibration constant
    errs = ego_errors(vrr, frames)
    for j in range(1, len(frames)):
        assert np.linalg.norm(errs.estimates[j].velocity - scene.expected_radar_velocity(j)) <= \
            float32_doppler_bound(frames[j])
        t, r = relative_pose_error(errs.T_est[j], scene.expected_T_cur_prev(j))
        t_bound, r_bound = _vrr_bounds(frames, scene, j)
        assert t <= t_bound and r <= r_bound, (j, t, t_bound, r, r_bound)


def test_float32_doppler_bound_is_tight_enough(frames_of):
    """The bound is what separates float32 data from the model: ~1e-6 m/s at 8 m/s, far below any
    real error (a 1e-4 relative velocity error, 8e-4 m/s, would be caught)."""
    frames = frames_of(scenes.reflectors())
    bound = max(float32_doppler_bound(f) for f in frames)
    assert 1e-8 < bound < 5e-6


def test_target_scene_closed_form(frames_of):
    """The target moves at its constant velocity: truth, the closed-form velocity and carried points agree."""
    scene = scenes.target()
    frames = frames_of(scene)
    for j, f in enumerate(frames):
        row = int(f.truth.objects.index_of(np.array([TARGET_TRACK_ID]))[0])
        R = f.truth.T_world_radar[:3, :3]
        np.testing.assert_allclose(R.T @ f.truth.objects.velocity[row], scene.expected_object_velocity(j), atol=EXACT)
        np.testing.assert_allclose(f.truth.objects.T_world_object[row, :3, 3],
                                   scene.target_position(scene.capture_times[j])[0], atol=1e-10)
        assert (f.truth.radar_instance == TARGET_TRACK_ID).sum() > 20  # the ideal radar sees the car in every frame
    i, j = 2, 7
    on = frames[i].truth.radar_instance == TARGET_TRACK_ID
    p = frames[i].truth.radar_true_xyz[on]
    body = frames[i].truth.radar_body_xyz[on]  # the same points in the car's frame
    row_j = int(frames[j].truth.objects.index_of(np.array([TARGET_TRACK_ID]))[0])
    truth_j = (inv_T(frames[j].truth.T_world_radar) @ frames[j].truth.objects.T_world_object[row_j])
    np.testing.assert_allclose(scene.expected_target_point(p, i, j), body @ truth_j[:3, :3].T + truth_j[:3, 3],
                               atol=1e-9)
    np.testing.assert_allclose(scene.expected_motion(i, j), inv_T(frames[j].truth.T_world_radar)
                               @ frames[i].truth.T_world_radar, atol=EXACT)


def test_scene_validation():
    """Bad fields and impossible drives are refused in one line naming the field."""
    with pytest.raises(ConfigError, match=r"^speed: must be in \[0, 30\] m/s, got 40"):
        Scene(speed=40)
    with pytest.raises(ConfigError, match="^layout: must be one of reflectors, wall, target"):
        Scene(layout="forest")
    with pytest.raises(ConfigError, match="^yaw_rate: the ego would come within .* of the wall"):
        scenes.wall(yaw_rate=0.8, speed=12.0)
    with pytest.raises(ConfigError, match="^radar_yaw_deg: the radar sees only 0 wall samples"):
        scenes.wall(radar_yaw_deg=-80.0)
    with pytest.raises(ConfigError, match="^target_velocity: the target would come within 0.3 m of the ego"):
        scenes.target(target_velocity=(-2.0, -3.0), frames=20)  # into the ego's lane
    with pytest.raises(ConfigError, match="^preset: unknown Scene preset 'x'"):
        Scene.preset("x")
    s = scenes.mounted(radar="vod", seed=3)
    assert Scene.from_dict(s.to_dict()) == s and hash(Scene.from_dict(s.to_dict())) == hash(s)
    np.testing.assert_allclose(s.T_ego_radar[:3, 3], (3.6, -0.8, 0.5), atol=1e-12)
    assert np.degrees(np.arctan2(s.T_ego_radar[1, 0], s.T_ego_radar[0, 0])) == pytest.approx(-35.0, abs=1e-9)


# ------------------------------------------------------------------ errors and assertions (in process)
def test_ego_errors_are_score_egos(frames_of):
    """The same numbers as score-ego (it is the same function), with summaries on top."""
    frames = frames_of(scenes.reflectors(radar="vod"))
    errs = ego_errors("em-vrr", frames)
    summary, per_frame, _ = score_ego(frames, ["em-vrr"], chamfer=False)
    assert errs.median.translation == summary[0]["rpe_trans_median_m"]
    assert errs.median.rotation == summary[0]["rpe_rot_median_deg"]
    rows = [r for r in per_frame if r["method"] == "em-vrr"]
    np.testing.assert_array_equal(errs.translation[1:], [r["rpe_trans_m"] for r in rows[1:]])
    assert errs.max.translation == np.nanmax(errs.translation) and errs.reason[0] == "first frame"
    assert errs.spec.kind == "scene" and "vod radar" in errs.spec.describe()


def test_accumulation_errors_are_score_accumulations(frames_of):
    frames = frames_of(scenes.target())
    acc = accumulation_errors("em-vrr", "dyn-gt", frames, scans=3)
    row = score_accumulation([list(frames)], ["em-vrr"], ["dyn-gt"], scans=3)[0]
    for key, value in acc.summary.items():
        assert value == row[key], key
    assert acc.static.median == row["static_err_median_m"] and acc.tail_fraction == row["tail_fraction"]
    assert len(acc.points) == len(frames) and acc.points[4].motion.shape == (len(acc.clouds[4]),)
    assert acc.dynamic.points == row["dynamic_points"] > 0


def test_oracle_accumulation_is_exact(frames_of):
    """em-oracle + dyn-oracle carry every past point exactly (motion error ~1e-13, as the oracle rows)."""
    acc = assert_accumulation_accuracy("em-oracle", "dyn-oracle", frames_of(scenes.target()), scans=5,
                                       static_m=1e-11, dynamic_m=1e-11, tail_fraction=0.0, stat="max")
    for used, true in zip(acc.T_used, acc.T_true):
        np.testing.assert_allclose(used, true, atol=EXACT)


def test_biased_estimator_fails_with_the_documented_message(frames_of):
    scene = scenes.reflectors()
    with pytest.raises(AssertionError) as e:
        assert_ego_accuracy(BiasedEgo(), frames_of(scene), trans_m=0.01, rot_deg=0.1)
    msg = str(e.value)
    true = scene.expected_T_cur_prev(1)  # -0.79976 m along x, -1.1459 deg of yaw at 8 m/s, 0.2 rad/s
    assert msg.startswith(f"em-biased on {scene.describe()}: median translation error 0.07669")
    assert "> 0.01 m; median rotation error 1.14592 deg > 0.1 deg" in msg
    assert "9 of 9 scored frames over the bounds (trans_m=0.01, rot_deg=0.1): frames 1-9; the worst 5:" in msg
    assert "estimated T_cur_prev: tx, ty, tz m" in msg and "exact T_cur_prev: tx, ty, tz m" in msg
    yaw = np.degrees(np.arctan2(true[1, 0], true[0, 0]))
    assert f"{true[0, 3]:+.5f}" in msg and "-0.85000" in msg and f"{yaw:+.4f}" in msg
    assert "reproduce: python -c \"import radsim.testing; print(radsim.testing.ego_errors(" in msg
    assert "radsim.testing.scenes.Scene.preset('reflectors'))" in msg and "stands for your instance" in msg


def _line(msg: str, start: str) -> str:
    return next(line for line in msg.splitlines() if line.startswith(start))


def test_reproduce_lines_give_the_same_numbers(tmp_path, capsys, monkeypatch):
    """The radsim score-ego line and the Python line of a failure give the failing numbers again."""
    from radsim.cli import main

    with pytest.raises(AssertionError) as e:
        assert_ego_accuracy("em-vrr", "straight", frames=4, trans_m=1e-3, stat="max")
    msg = str(e.value)
    assert msg.startswith("em-vrr on preset 'straight' (seed 0, 4 frames, vod radar): max translation error")
    cli = shlex.split(_line(msg, "reproduce: ").removeprefix("reproduce: "))
    assert cli[:2] == ["radsim", "score-ego"] and cli[cli.index("--methods") + 1] == "em-vrr"
    cli[cli.index("--out") + 1] = str(tmp_path)
    assert main(cli[1:]) == 0
    rows = [r for r in csv.DictReader(open(tmp_path / "ego_frames.csv")) if r["method"] == "em-vrr"]
    errs = ego_errors("em-vrr", "straight", frames=4)
    np.testing.assert_allclose([float(r["rpe_trans_m"]) for r in rows[1:]], errs.translation[1:], rtol=1e-6)
    code = shlex.split(_line(msg, "   or: python -c").removeprefix("   or: "))[2]
    capsys.readouterr()
    exec(code, {})
    assert f"max: {errs.max.translation:.4g} m" in capsys.readouterr().out


def test_accumulation_failure_message(frames_of, capsys):
    with pytest.raises(AssertionError) as e:
        assert_accumulation_accuracy("em-oracle", "none", frames_of(scenes.target()), scans=3, dynamic_m=0.05)
    msg = str(e.value)
    # exact ego-motion, no correction: a point of the car k scans old lags by 12 m/s * k * 0.1 s (it
    # translates without turning): 1.2 m one scan back, 2.4 m two scans back
    assert msg.startswith("em-oracle + none, 3 scans, on scene 'target'")
    assert "median dynamic motion error 1.2 m > 0.05 m" in msg
    assert "frames 1-9; the worst 5:" in msg and "used T_ref_scan: tx, ty, tz m" in msg
    assert "track 0, moving, motion error 2.4 m, outside its box" in msg
    assert ("accumulation_errors('em-oracle', 'none', radsim.testing.scenes.Scene.preset('target'), scans=3).report())"
            in msg)
    code = shlex.split(_line(msg, "reproduce: python -c").removeprefix("reproduce: "))[2]
    capsys.readouterr()
    exec(code, {})  # the same numbers again
    assert "dynamic: median 1.2 m, p90 2.4 m, max 2.4 m" in capsys.readouterr().out


def test_bad_input_is_one_clear_line():
    with pytest.raises(ValueError, match="^source: unknown preset 'rural'; give one of straight, urban"):
        ego_errors("em-p", "rural")
    with pytest.raises(ValueError, match="^source: item 0 is not a radsim Frame with truth"):
        ego_errors("em-p", [1, 2])
    with pytest.raises(ValueError, match="^assert_ego_accuracy: give trans_m, rot_deg or both"):
        assert_ego_accuracy("em-p", "straight")
    with pytest.raises(ValueError, match="^stat must be one of median, p90, max"):
        assert_ego_accuracy("em-p", "straight", trans_m=1.0, stat="mean")
    with pytest.raises(ValueError, match="^unknown ego-motion estimator 'em-nope'"):
        ego_errors("em-nope", scenes.reflectors())
    with pytest.raises(pytest.UsageError, match=r"^--radsim-seeds: 'x' is not a seed"):
        parse_seeds("0,x")
    assert parse_seeds("3,0-2,2") == [3, 0, 1, 2]


def test_frame_cache_simulates_each_spec_once(monkeypatch):
    import radsim.simulator

    built = []
    init = radsim.simulator.Simulator.__init__
    def counting(self, *args, **kwargs):
        built.append(1)
        init(self, *args, **kwargs)

    monkeypatch.setattr(radsim.simulator.Simulator, "__init__", counting)
    cache = FrameCache()
    a = cache(scenes.rotation(frames=3))
    b = cache(Scene.preset("rotation", frames=3))  # equal by value: the same spec
    c = cache(scenes.rotation(), frames=3)  # options replace the scene's fields: the same spec again
    d = cache(scenes.rotation(frames=3, seed=1))
    assert (cache.simulations, cache.hits, len(built)) == (2, 2, 2)
    assert a[0] is b[0] is c[0] and d[0] is not a[0] and a is not b  # shared frames, fresh lists
    assert scenes.rotation(frames=3) in cache
    assert load_frames(a) is a  # a list of frames passes through


# --------------------------------------------------------------------------------- the strategies
@settings(max_examples=8, deadline=None, suppress_health_check=[HealthCheck.function_scoped_fixture])
@given(strategies.scenes())
def test_strategies_draw_valid_scenes(scene):
    """Every drawn scene builds, simulates, shows the radar its reflectors (points off the ground,
    the car) in every frame, and em-vrr recovers its constant twist within the float32 bound."""
    frames = scene.simulate()
    assert len(frames) == scene.frames
    for f in frames:
        static = f.truth.radar_instance == STATIC
        assert (f.truth.radar_body_xyz[static, 2] > 0.2).sum() >= 8  # poles or wall (world z), not ground
        if scene.layout == "target":
            assert (f.truth.radar_instance == TARGET_TRACK_ID).any()
    errs = ego_errors(make_estimator("em-vrr", T_ego_radar=scene.T_ego_radar), frames)
    for j in range(1, len(frames)):
        t, r = relative_pose_error(errs.T_est[j], scene.expected_T_cur_prev(j))
        t_bound, r_bound = _vrr_bounds(frames, scene, j)
        assert t <= t_bound and r <= r_bound, (j, t, t_bound, r, r_bound)


def test_strategies_without_hypothesis_is_one_line():
    code = "import sys; sys.modules['hypothesis'] = None; import radsim.testing.strategies"
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, timeout=120)
    assert out.returncode != 0
    assert out.stderr.strip().splitlines()[-1] == ("ImportError: radsim.testing.strategies needs hypothesis: "
                                                   "pip install hypothesis (or pip install 'radsim[test]')")


# ------------------------------------------------------------------------------------- the plugin
def test_entry_point_is_declared():
    project = tomllib.loads((ROOT / "pyproject.toml").read_text())["project"]
    assert project["entry-points"]["pytest11"] == {"radsim": "radsim.testing.plugin"}


INNER_CONFTEST = """
import radsim.simulator

BUILT = []  # Simulator constructions in this session
_init = radsim.simulator.Simulator.__init__


def _counting(self, *args, **kwargs):
    BUILT.append(1)
    _init(self, *args, **kwargs)


radsim.simulator.Simulator.__init__ = _counting
"""

INNER_TESTS = """
import numpy as np
import pytest
from accumulate import EgoEstimate, PairwiseEstimator
from radsim.testing import assert_ego_accuracy, scenes

import conftest


class BiasedEgo(PairwiseEstimator):
    name = "em-biased"

    def estimate(self, prev, cur, prev_state, cur_state):
        T = np.eye(4)
        T[0, 3] = -0.85
        return EgoEstimate(T)


def test_oracle_is_exact(radsim_frames):
    assert_ego_accuracy("em-oracle", radsim_frames(scenes.reflectors()), trans_m=1e-12, rot_deg=1e-10, stat="max")


def test_biased_fails(radsim_frames):
    assert_ego_accuracy(BiasedEgo(), radsim_frames(scenes.reflectors()), trans_m=0.01, rot_deg=0.1)


def test_seeds(radsim_seed, radsim_frames):
    frames = radsim_frames(scenes.reflectors(radar="vod", seed=radsim_seed))
    assert frames.spec.value.seed == radsim_seed


@pytest.mark.radsim(presets=["straight"], seeds=[7])
def test_marker(radsim_preset, radsim_seed):
    assert radsim_preset == "straight" and radsim_seed in (0, 1)  # --radsim-seeds overrides the marker's


@pytest.mark.parametrize("radsim_seed", [5])
def test_own_parametrize(radsim_seed):
    assert radsim_seed == 5  # a test's own parametrization of the name wins


@pytest.mark.radsim(scenes=["wall", scenes.target(radar="vod")])
def test_scenes(radsim_scene):
    assert radsim_scene.layout in ("wall", "target")


def test_zz_each_scene_simulated_once(radsim_frames):
    # reflectors (ideal) once for two tests, reflectors (vod) for seeds 0 and 1
    assert (radsim_frames.simulations, radsim_frames.hits, len(conftest.BUILT)) == (3, 1, 3)
"""


def test_plugin_through_pytester(pytester):
    """The plugin in a user's suite: a correct estimator passes, a biased one fails with the
    documented message, --radsim-seeds and the marker parametrise, each scene is simulated once."""
    pytester.makeconftest(INNER_CONFTEST)
    pytester.makepyfile(test_user=INNER_TESTS)
    result = pytester.runpytest_subprocess("-v", "--radsim-seeds", "0,1", "-p", "no:cacheprovider", *_plugin_args())
    result.assert_outcomes(passed=9, failed=1)
    result.stdout.fnmatch_lines([
        "*test_user.py::test_oracle_is_exact PASSED*",
        "*test_user.py::test_biased_fails FAILED*",
        "*test_user.py::test_seeds?seed0? PASSED*",
        "*test_user.py::test_seeds?seed1? PASSED*",
        "*test_user.py::test_marker?seed0-straight? PASSED*",
        "*test_user.py::test_own_parametrize?5? PASSED*",
        "*test_user.py::test_scenes?wall? PASSED*",
        "*test_user.py::test_scenes?target-radar=vod? PASSED*",
        "*test_user.py::test_zz_each_scene_simulated_once PASSED*",
        "E * AssertionError: em-biased on scene 'reflectors' (speed 8 m/s, yaw rate 0.2 rad/s, ideal radar, 10 frames): "
        "median translation error 0.0766909 m > 0.01 m; median rotation error 1.14592 deg > 0.1 deg",
        "E * 9 of 9 scored frames over the bounds (trans_m=0.01, rot_deg=0.1): frames 1-9; the worst 5:",
        "E * frame  trans err m  rot err deg | *estimated T_cur_prev: tx, ty, tz m   yaw deg | *exact T_cur_prev*",
        "E * 1     0.076691     1.145916 | *-0.85000    +0.00000    +0.00000   +0.0000 | *-0.79976    -0.05747 *-1.1459",
        "E * reproduce: python -c \"import radsim.testing; print(radsim.testing.ego_errors(test_user.BiasedEgo(...), "
        "radsim.testing.scenes.Scene.preset('reflectors')).report())\"",
    ])


def test_plugin_costs_nothing_unused(pytester):
    """A suite that uses none of it: the plugin is loaded (its option exists) yet neither the
    method side nor torch, gymnasium, scipy or Embree is imported; importing radsim.testing and
    its scenes (in a fresh interpreter: this one) adds scipy (geometry) but no method side."""
    pytester.makepyfile(test_plain="""
        import sys

        HEAVY = {"accumulate", "torch", "gymnasium", "embreex"}

        def test_plain(request):
            assert request.config.getoption("radsim_seeds") is None  # the plugin's option: it is loaded
            assert "radsim.testing.plugin" in sys.modules
            assert not (HEAVY | {"scipy"}) & set(sys.modules)

        def test_scenes_import_light():
            import radsim.testing, radsim.testing.scenes, radsim.testing.sources
            assert not HEAVY & set(sys.modules)
    """)
    result = pytester.runpytest_subprocess("-p", "no:cacheprovider", *_plugin_args())
    result.assert_outcomes(passed=2)


def test_the_users_example_runs_with_plain_pytest(pytester):
    """examples/test_my_estimator.py, copied into a fresh folder, passes with plain pytest."""
    pytester.makepyfile(test_my_estimator=(ROOT / "examples" / "test_my_estimator.py").read_text())
    result = pytester.runpytest_subprocess("-q", "-p", "no:cacheprovider", "--radsim-presets", "straight",
                                           *_plugin_args())
    result.assert_outcomes(passed=11)  # 6 exact scenes, the velocity, vod, one preset, accumulation, property


def test_the_documented_failure_message(frames_of):
    """docs/testing.md shows what a biased estimator gets: the lines this code prints."""
    doc = (ROOT / "docs" / "testing.md").read_text()
    with pytest.raises(AssertionError) as e:
        assert_ego_accuracy(BiasedEgo(), frames_of(scenes.reflectors()), trans_m=0.01, rot_deg=0.1)
    lines = str(e.value).splitlines()
    for line in lines[:9]:  # the bounds, the frames, the table; the reproduce lines name this module
        assert line in doc, line
    assert lines[9].replace(__name__, "test_my_estimator") in doc
