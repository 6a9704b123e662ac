"""Bring your own method: the registry, entry points, `module:Class[?options]` everywhere, capabilities (issue 12).

The methods used here are written against the contract and give numbers that follow from the
scene: on ``straight`` the radar translates at a constant velocity ``v`` without rotating, so a
constant-velocity estimator with speed ``s`` along x is off by exactly ``|v - s e_x| dt`` per
frame (``dt`` the capture interval), and moving cars translate without turning, so shifting
their points with the box centre is exact.
"""
from __future__ import annotations

import csv
import importlib
import subprocess
import sys
import textwrap
import tomllib
from contextlib import contextmanager
from pathlib import Path

import numpy as np
import pytest

import accumulate
from accumulate import (CORRECTORS, ESTIMATORS, Accumulator, Corrector, EgoEstimate, PairwiseEstimator,
                        accumulate_sequence, make_corrector, make_estimator, register_estimator, score_accumulation,
                        score_ego, select_estimators)
from accumulate.evaluation.point_errors import PointErrors, point_errors
from accumulate.registry import parse_spec
from accumulate.timing import scan_interval
from radsim.cli import main
from radsim.geometry import make_T
from radsim.sensors.rig import SensorRig
from radsim.simulator import Simulator

ROOT = Path(__file__).resolve().parents[1]
HERE = __name__  # the module name pytest imported this file under: "module:Class" specs use it


# ----------------------------------------------------------------------------- methods of a "user"
class SpeedEgo(PairwiseEstimator):
    """Straight ahead at ``speed`` m/s; no ``name``, so tables show its ``module:Class``."""

    def __init__(self, speed: float = 5.0):
        self.speed = float(speed)
        super().__init__()

    def estimate(self, prev, cur, prev_state, cur_state):
        T = np.eye(4)
        T[0, 3] = -self.speed * scan_interval(prev, cur)[0]
        return EgoEstimate(T)


class LidarHungryEgo(SpeedEgo):
    name = "em-lidar-hungry"
    needs_lidar = True


class PeekingEgo(SpeedEgo):
    name = "em-peek"
    reads_truth = True


class OfflineEgo(SpeedEgo):
    name = "em-offline"
    causal = False


class ShiftAll(Corrector):
    """Moves every past point by ``offset`` (m, x): a corrector whose effect is known exactly."""

    name = "dyn-offset"

    def __init__(self, offset: float = 0.0):
        self.offset = float(offset)

    def correct(self, xyz, scan, ref):
        return xyz + [self.offset, 0.0, 0.0]


@pytest.fixture(scope="module")
def straight():
    """Radar only, ideal radar, exact odometry, capture stamps exposed: a constant radar velocity."""
    sim = Simulator("straight", seed=0, frames=6, lidar=False, radar="ideal", odometry="none",
                    timing={"expose_radar_timestamp": True})
    return [sim.frame(i) for i in range(len(sim))]


@pytest.fixture(scope="module")
def straight_level():
    """Level radar captured at the label time: label boxes are the objects' exact poses."""
    rig = SensorRig()
    sim = Simulator("straight", seed=0, frames=6, lidar=False, radar="ideal", odometry="none",
                    rig=SensorRig(T_camera_radar=rig.T_camera_lidar @ make_T(t=[2.5, 0.06, -1.15])),
                    timing={"radar_rate_hz": 10.0})
    return [sim.frame(i) for i in range(len(sim))]


def expected_cv_error(frames, speed):
    """|v - speed e_x| dt per frame pair: the constant-velocity estimator's exact translation error."""
    v = frames[0].truth.radar_velocity
    assert all(np.allclose(f.truth.radar_velocity, v, atol=1e-12) for f in frames)  # constant, as the docstring says
    dt = np.diff([f.truth.radar_capture_time for f in frames])
    return np.linalg.norm(v - [speed, 0.0, 0.0]) * dt


@contextmanager
def installed(tmp_path, dist: str, version: str, entry_points: dict, modules: dict | None = None, path=None):
    """A fake installed distribution: ``dist-version.dist-info`` with METADATA and entry_points.txt
    on a temporary sys.path entry (plus module files), read by the registries at the next lookup."""
    site = Path(path or tmp_path / f"site-{dist}")
    info = site / f"{dist.replace('-', '_')}-{version}.dist-info"
    info.mkdir(parents=True, exist_ok=True)
    (info / "METADATA").write_text(f"Metadata-Version: 2.1\nName: {dist}\nVersion: {version}\n")
    (info / "entry_points.txt").write_text("".join(
        f"[{group}]\n" + "".join(f"{name} = {target}\n" for name, target in eps.items()) + "\n"
        for group, eps in entry_points.items()))
    for name, text in (modules or {}).items():
        (site / f"{name}.py").write_text(textwrap.dedent(text))
    sys.path.insert(0, str(site))
    importlib.invalidate_caches()
    ESTIMATORS.refresh(), CORRECTORS.refresh()
    try:
        yield site
    finally:
        sys.path.remove(str(site))
        for name in modules or {}:
            sys.modules.pop(name, None)
        importlib.invalidate_caches()
        ESTIMATORS.refresh(), CORRECTORS.refresh()


FAKE_MODULE = """
    import numpy as np
    from accumulate import Corrector, EgoEstimate, PairwiseEstimator

    class FakeEgo(PairwiseEstimator):
        def __init__(self, speed=3.0):
            self.speed = speed
            super().__init__()

        def estimate(self, prev, cur, prev_state, cur_state):
            T = np.eye(4)
            T[0, 3] = -self.speed * 0.1
            return EgoEstimate(T)

    class FakeCorrector(Corrector):
        def correct(self, xyz, scan, ref):
            return xyz
"""


# ----------------------------------------------------------------------------- module:Class specs
def test_module_class_spec_scores_in_python_with_options(straight):
    spec = f"{HERE}:SpeedEgo?speed=4.1"
    est = make_estimator(spec)
    assert isinstance(est, SpeedEgo) and est.speed == 4.1 and est.name == spec  # no name attribute: the spec
    summary, per_frame, estimates = score_ego(straight, [spec, "em-p"])
    assert [r["method"] for r in summary] == [spec, "em-p", "no-correction"]
    rpe = [r["rpe_trans_m"] for r in per_frame if r["method"] == spec][1:]
    np.testing.assert_allclose(rpe, expected_cv_error(straight, 4.1), rtol=1e-9)  # exact up to rounding


def test_module_class_spec_scores_from_the_cli(straight, tmp_path, capsys):
    spec = f"{HERE}:SpeedEgo?speed=4.1"
    assert main(["score-ego", "--scenario", "straight", "--frames", "4", "--radar", "ideal", "--no-scd",
                 "--methods", "em-p", spec, "--out", str(tmp_path / "ego")]) == 0
    rows = list(csv.DictReader(open(tmp_path / "ego" / "ego_results.csv")))
    assert [r["method"] for r in rows] == ["em-p", spec, "no-correction"]
    assert f"| {spec} |" in capsys.readouterr().out
    assert main(["score-accumulation", "--scenario", "straight", "--frames", "4", "--radar", "ideal",
                 "--ego", spec, "--dyn", "none", f"{HERE}:ShiftAll?offset=0.5", "--scans", "2",
                 "--out", str(tmp_path / "acc")]) == 0
    rows = list(csv.DictReader(open(tmp_path / "acc" / "accumulation_results.csv")))
    assert {(r["ego"], r["dyn"]) for r in rows} == {(spec, "none"), (spec, "dyn-offset?offset=0.5")}  # name + options


def test_spec_values_are_json_else_strings():
    assert parse_spec("m?a=1&b=0.5&c=true&d=[1,2]&e=huber&f=null") == (
        "m", {"a": 1, "b": 0.5, "c": True, "d": [1, 2], "e": "huber", "f": None})
    with pytest.raises(ValueError, match="given twice"):
        parse_spec("m?a=1&a=2")
    est = make_estimator("em-dicp?kernel=huber&lam=0.25")  # registered names take options too
    assert (est.kernel, est.lam, est.name) == ("huber", 0.25, "em-dicp?kernel=huber&lam=0.25")
    with pytest.raises(ValueError, match="unknown ego-motion estimator 'em-nope'; choose from em-p"):
        make_estimator("em-nope")
    with pytest.raises(ValueError, match="cannot import 'no_such_module:X'"):
        make_estimator("no_such_module:X")
    with pytest.raises(ValueError, match="em-p.*unexpected keyword"):
        make_estimator("em-p?bogus=1")


# ----------------------------------------------------------------------------- instances
def test_instances_are_accepted_everywhere(straight):
    est, corr = SpeedEgo(speed=4.1), ShiftAll(offset=0.5)
    summary, _, _ = score_ego(straight, [est])
    assert summary[0]["method"] == f"{HERE}:SpeedEgo"  # a class without a name: its module:Class
    rows = score_accumulation([straight], egos=[est], dyns=[corr, "none"], scans=2)
    assert [(r["ego"], r["dyn"]) for r in rows] == [(est.name, "dyn-offset"), (est.name, "none")]
    a = accumulate_sequence(straight, ego=est, dyn=corr, scans=2)
    b = accumulate_sequence(straight, ego=est, dyn="none", scans=2)
    past = a[-1].age == 1  # the corrector moved exactly the past scan's points, by exactly 0.5 m
    np.testing.assert_allclose(a[-1].xyz[past] - b[-1].xyz[past], [[0.5, 0, 0]] * past.sum(), atol=1e-12)
    np.testing.assert_array_equal(a[-1].xyz[~past], b[-1].xyz[~past])
    acc = Accumulator(2, dyn=corr, ego=est)  # streaming with its own estimator
    clouds = [acc.push(f) for f in straight]
    np.testing.assert_allclose(clouds[-1].xyz, a[-1].xyz, atol=1e-12)
    with pytest.raises(ValueError, match="options"):
        make_corrector(corr, offset=1.0)


# ----------------------------------------------------------------------------- registration
def test_register_estimator_with_defaults_and_lazy_strings(straight, tmp_path, monkeypatch):
    register_estimator("em-test-speed", SpeedEgo, speed=4.1)
    try:
        est = make_estimator("em-test-speed")
        assert est.speed == 4.1 and est.name == "em-test-speed"
        assert make_estimator("em-test-speed", speed=2.0).speed == 2.0  # keywords override defaults
        summary, _, _ = score_ego(straight, ["em-test-speed"])
        assert summary[0]["method"] == "em-test-speed"
        assert select_estimators(straight, "all")[0][-2].name == "em-test-speed"  # in "all", before the baseline
    finally:
        ESTIMATORS.unregister("em-test-speed")
    (tmp_path / "lazy_methods_mod.py").write_text(f"from {HERE} import SpeedEgo as Later\n")
    monkeypatch.syspath_prepend(str(tmp_path))
    register_estimator("em-test-lazy", "lazy_methods_mod:Later", speed=1.0)
    try:
        assert "lazy_methods_mod" not in sys.modules  # a string is imported when first built
        assert make_estimator("em-test-lazy").speed == 1.0 and "lazy_methods_mod" in sys.modules
    finally:
        ESTIMATORS.unregister("em-test-lazy")
        sys.modules.pop("lazy_methods_mod", None)


def test_duplicate_names_are_errors_naming_both_sources(tmp_path):
    with pytest.raises(ValueError, match=rf'"em-vrr" registered twice: by {HERE}:SpeedEgo and by '
                                         r"accumulate.ego.doppler:DopplerEgo"):
        register_estimator("em-vrr", SpeedEgo)
    eps = {"radsim.estimators": {"em-p": "fakeplug_dup:FakeEgo"}}
    with installed(tmp_path, "fakeplug-dup", "0.1", eps, {"fakeplug_dup": FAKE_MODULE}):
        with pytest.raises(ValueError) as e:
            make_estimator("em-vrr")  # any lookup reads the entry points, and reports the clash
        assert str(e.value) == ('"em-p" registered twice: by fakeplug_dup:FakeEgo (entry point of fakeplug-dup 0.1) '
                                "and by accumulate.ego.pose:PoseEgo")
    assert make_estimator("em-p").name == "em-p"  # uninstalled: all well again


# ----------------------------------------------------------------------------- entry points
def test_entry_points_of_an_installed_distribution(straight, tmp_path, capsys):
    eps = {"radsim.estimators": {"em-fake": "fakeplug_methods:FakeEgo"},
           "radsim.correctors": {"dyn-fake": "fakeplug_methods:FakeCorrector"}}
    with installed(tmp_path, "fakeplug", "0.1", eps, {"fakeplug_methods": FAKE_MODULE}):
        assert "em-fake" in ESTIMATORS and "dyn-fake" in CORRECTORS
        assert ESTIMATORS.source("em-fake") == "fakeplug_methods:FakeEgo (entry point of fakeplug 0.1)"
        summary, _, _ = score_ego(straight, ["em-fake?speed=4.1"])
        dt = np.diff([f.truth.radar_capture_time for f in straight])[:, None]  # the fake assumes 0.1 s instead
        expected = np.linalg.norm(straight[0].truth.radar_velocity * dt - [0.41, 0, 0], axis=1)
        assert summary[0]["method"] == "em-fake?speed=4.1"
        assert summary[0]["rpe_trans_mean_m"] == pytest.approx(expected.mean(), rel=1e-9)
        rows = score_accumulation([straight], egos=["em-fake"], dyns="all", scans=2)
        assert {r["dyn"] for r in rows} == {"none", "dyn-gt", "dyn-vrr", "dyn-vkf", "dyn-oracle", "dyn-pcac", "dyn-fake"}
        assert main(["score-accumulation", "--scenario", "straight", "--frames", "3", "--radar", "ideal",
                     "--ego", "em-fake", "--dyn", "dyn-fake", "--scans", "2", "--out", str(tmp_path / "o")]) == 0
        assert "| em-fake | dyn-fake | 2 |" in capsys.readouterr().out
    assert "em-fake" not in ESTIMATORS  # gone with the distribution


def test_the_example_plugin_package_scores(straight, straight_level, tmp_path):
    """examples/plugin, 'installed' as its pyproject.toml declares: its folder on sys.path and a
    dist-info with the entry points read from that pyproject."""
    project = tomllib.loads((ROOT / "examples" / "plugin" / "pyproject.toml").read_text())["project"]
    eps = {group: dict(table) for group, table in project["entry-points"].items()}
    assert set(eps) == {"radsim.estimators", "radsim.correctors"}
    site = tmp_path / "site"
    with installed(tmp_path, project["name"], project["version"], eps, path=site):
        sys.path.insert(0, str(ROOT / "examples" / "plugin"))
        try:
            summary, _, _ = score_ego(straight, ["em-cv?speed=4.1", "em-p"])
            cv = summary[0]
            assert cv["method"] == "em-cv?speed=4.1" and cv["estimated"] == len(straight) - 1
            assert cv["rpe_trans_mean_m"] == pytest.approx(np.mean(expected_cv_error(straight, 4.1)), rel=1e-9)
            clouds = accumulate_sequence(straight_level, ego="em-oracle", dyn="dyn-shift", scans=5)
            err = PointErrors.concatenate([point_errors(c, straight_level) for c in clouds])
            moving = err.dynamic & (err.age >= 1)  # every moving car here is labelled in both frames
            assert moving.sum() > 50
            assert np.max(err.motion[moving]) <= 1e-6  # cars on a straight road only translate
            rows = score_accumulation([straight], egos=["em-cv", "em-p"], dyns=["none", "dyn-shift"], scans=3)
            assert {(r["ego"], r["dyn"]) for r in rows} == {(e, d) for e in ("em-cv", "em-p") for d in ("none", "dyn-shift")}
        finally:
            sys.path.remove(str(ROOT / "examples" / "plugin"))
            for name in [m for m in sys.modules if m.startswith("radsim_cv")]:
                del sys.modules[name]


# ----------------------------------------------------------------------------- capabilities
def test_lidar_methods_left_out_of_all_on_radar_only_data(straight, tmp_path, capsys):
    chosen, notes = select_estimators(straight, "all")
    names = [getattr(m, "name", m) for m in chosen]
    assert "em-g-lidar" not in names and "em-mg-lidar" not in names and names[-1] == "no-correction"
    assert notes == ["left out em-g-lidar, em-mg-lidar: they need lidar and the frames have none"]
    register_estimator("em-lidar-hungry", LidarHungryEgo)
    try:
        assert "em-lidar-hungry" in select_estimators(straight, "all")[1][0]  # a plug-in's capability counts too
        with pytest.raises(ValueError, match="em-lidar-hungry needs lidar and these frames have none"):
            score_ego(straight, ["em-lidar-hungry"])
    finally:
        ESTIMATORS.unregister("em-lidar-hungry")
    assert main(["score-accumulation", "--scenario", "straight", "--frames", "3", "--radar", "ideal", "--ego", "all",
                 "--dyn", "none", "--scans", "2", "--out", str(tmp_path)]) == 0
    err = capsys.readouterr().err
    assert "radsim score-accumulation: left out em-g-lidar, em-mg-lidar: they need lidar and the frames have none" in err
    assert main(["score-accumulation", "--scenario", "straight", "--frames", "3", "--ego", "em-g-lidar",
                 "--dyn", "none", "--out", str(tmp_path)]) == 2
    assert capsys.readouterr().err.strip().splitlines() == [  # refused before simulating, naming the option
        "radsim score-accumulation: em-g-lidar needs lidar and these frames have none (add --lidar to simulate it)"]


@pytest.fixture(scope="module")
def truthless_tree(tmp_path_factory):
    """A generated VoD-layout tree without its ``ground_truth/`` sidecars: to the loader it is real data
    (observations only), so these checks need no real VoD frames."""
    import shutil

    from radsim.datasets.generate import generate

    root = tmp_path_factory.mktemp("truthless") / "tree"
    generate(root, scenario="straight", sequences=1, frames=4, seed=0, lidar=True, progress=False)
    shutil.rmtree(root / "ground_truth")
    return root


def test_truth_readers_refused_on_real_data(truthless_tree, tmp_path, capsys):
    from radsim.datasets.vod import VodDataset

    vod_example = truthless_tree
    frames = [VodDataset(vod_example)[i] for i in range(3)]
    chosen, notes = select_estimators(frames, "all")
    assert "em-oracle" not in [getattr(m, "name", m) for m in chosen]
    assert "left out em-oracle: it reads the truth and the frames have none (real data)" in notes
    with pytest.raises(ValueError, match="em-peek reads the truth"):
        score_ego(frames, [PeekingEgo()])
    for argv in (["score-ego", "--data", str(vod_example), "--methods", "em-oracle", "--no-scd"],
                 ["accumulate", "--data", str(vod_example), "--ego", "em-oracle"]):
        assert main(argv + ["--out", str(tmp_path / argv[0])]) == 2
        err = capsys.readouterr().err.strip().splitlines()
        assert len(err) == 1 and "em-oracle reads the truth" in err[0] and "real data" in err[0], err


def test_non_causal_methods_do_not_stream(straight):
    with pytest.raises(ValueError, match=r"em-mg-p\?base=em-p is not causal"):
        make_estimator("accumulate.ego.average:MovingAverageEgo?base=em-p").update(straight[0])
    with pytest.raises(ValueError, match="em-offline is not causal"):
        Accumulator(3, ego=OfflineEgo())
    with pytest.raises(ValueError, match="em-mg-lidar is not causal"):
        Accumulator(3, ego="em-mg-lidar")

    class Hindsight(ShiftAll):
        causal = False

    with pytest.raises(ValueError, match="not causal"):
        Accumulator(3, dyn=Hindsight())
    # offline, the same non-causal estimator is fine: it sees the whole sequence at once
    clouds = accumulate_sequence(straight, ego=OfflineEgo(speed=4.1), dyn="none", scans=2)
    assert len(clouds) == len(straight) and clouds[-1].dropped is None


def test_truth_readers_get_frames(straight):
    """reads_truth decides what a method is handed: Frames for the oracle and plug-in truth readers."""
    seen = []

    class Spy(PeekingEgo):
        def prepare(self, item):
            seen.append(item.truth is not None)

    score_ego(straight, [Spy()])
    assert seen == [True] * len(straight)


def test_import_is_light_and_entry_points_lazy():
    code = textwrap.dedent("""
        import sys, importlib.metadata as md
        calls = []
        real = md.entry_points
        md.entry_points = lambda *a, **k: calls.append(k.get("group")) or real(*a, **k)
        import accumulate
        assert "torch" not in sys.modules, "import accumulate imported torch"
        assert calls == [], calls
        names = list(accumulate.ESTIMATORS)
        assert calls == ["radsim.estimators"] and "em-p" in names, calls
        print("ok")
    """)
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, cwd=ROOT)
    assert out.stdout.strip() == "ok", out.stderr


def test_public_api():
    for name in accumulate.__all__:
        assert hasattr(accumulate, name), name
    assert {"ESTIMATORS", "CORRECTORS", "register_estimator", "register_corrector", "EgoEstimator", "Corrector",
            "EgoEstimate", "Accumulator", "accumulate_sequence", "score_ego", "score_accumulation"} <= set(accumulate.__all__)


def test_accumulate_command_takes_module_class_methods(truthless_tree, tmp_path):
    import json

    vod_example = truthless_tree
    out = tmp_path / "acc"
    assert main(["accumulate", "--data", str(vod_example), "--ego", f"{HERE}:SpeedEgo?speed=4",
                 "--dyn", f"{HERE}:ShiftAll?offset=0.5", "--scans", "3", "--out", str(out)]) == 0
    manifest = json.loads((out / "radar_3frames" / "accumulation.json").read_text())
    assert (manifest["ego"], manifest["dyn"]) == (f"{HERE}:SpeedEgo?speed=4", "dyn-offset?offset=0.5")
    assert len(manifest["frames"]) == 4
