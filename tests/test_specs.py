"""Spec files: presets as specs, every entry point that takes one, validation, mountings, meshes, radsim.json.

What each test pins, and why its numbers follow:

* a preset written out by ``radsim spec show`` and read back gives the preset's frames byte for
  byte (the same builder, the same draws in the same order);
* a changed field of view or mounting changes what the truth says it should: rays are cast only
  inside the radar's field of view, so every noise-free point lies inside it (to floating-point
  rounding); the radar's pose is ``T_world_ego @ T_ego_radar(mounting)`` exactly as composed;
* every invalid key or value is one problem naming its key path;
* an imported mesh is hit by rays: the noise-free points of its track lie on its surface;
* ``radsim generate --from DIR/radsim.json`` writes the same bytes; the env takes a spec.
"""
from __future__ import annotations

import hashlib
import json
import math
import tomllib
from dataclasses import fields, is_dataclass
from pathlib import Path

import numpy as np
import pytest

from radsim import Simulator
from radsim.cli import main as cli_main
from radsim.config import ConfigError
from radsim.geometry import inv_T
from radsim.scenario import PRESETS, ScenarioSpec, make_scenario
from radsim.simulator import SimulatorSpec
from radsim.scenario import values as V
from radsim.sensors.rig import Mounting, SensorRig
from radsim.specs import Spec, SpecError, dumps
from radsim.specs.spec import problems

ROOT = Path(__file__).resolve().parents[1]
EXAMPLES = ROOT / "examples" / "scenarios"


def _feed(h, obj):
    if isinstance(obj, np.ndarray):
        h.update(str((obj.dtype.str, obj.shape)).encode())
        h.update(np.ascontiguousarray(obj).tobytes())
    elif is_dataclass(obj):
        for f in fields(obj):
            h.update(f.name.encode())
            _feed(h, getattr(obj, f.name))
    elif isinstance(obj, (list, tuple)):
        for v in obj:
            _feed(h, v)
    else:
        h.update(repr(obj).encode())


def digest(frames) -> str:
    h = hashlib.sha256()
    for f in frames:
        _feed(h, f)
    return h.hexdigest()


def frames_of(sim, n=2):
    return [sim.frame(j) for j in range(n)]


# --- presets are spec files ---------------------------------------------------------------------
@pytest.mark.parametrize("name", list(PRESETS))
def test_spec_show_round_trips_through_check_and_from_spec_to_the_preset_frames(name, tmp_path, capsys):
    path = tmp_path / f"{name}.toml"
    assert cli_main(["spec", "show", name]) == 0
    path.write_text(capsys.readouterr().out)
    assert cli_main(["spec", "check", str(path)]) == 0
    assert capsys.readouterr().out.strip().startswith(f"{path}: ok (scenario {name}, 20 s, ")
    want = digest(frames_of(Simulator(name, seed=1, frames=3, lidar=False)))
    assert digest(frames_of(Simulator.from_spec(path, seed=1, frames=3, lidar=False))) == want


def test_the_resolved_spec_gives_the_same_frames_and_resolves_to_itself(tmp_path):
    sim = Simulator("intersection", seed=2, frames=3, lidar=False, radar={"az_fov_deg": 40},
                    rig={"radar": {"yaw_deg": 10}})
    resolved = sim.to_spec()
    assert Spec.load(resolved).to_dict() == resolved
    again = Simulator.from_spec(resolved, seed=2, frames=3)
    assert digest(frames_of(again)) == digest(frames_of(sim))
    # through TOML (the writer) and through JSON (radsim.json) alike
    (tmp_path / "r.toml").write_text(dumps(resolved))
    (tmp_path / "r.json").write_text(json.dumps(resolved))
    for p in ("r.toml", "r.json"):
        assert digest(frames_of(Simulator(str(tmp_path / p), seed=2, frames=3))) == digest(frames_of(sim))


def test_a_spec_travels_to_workers_as_a_simulator_spec():
    """The engines ship a SimulatorSpec; a spec file resolves into one (its ScenarioSpec, its configs)."""
    import pickle

    spec = Spec.load({"scenario": {"preset": "straight", "actors": {"count": 2}}, "radar": {"az_fov_deg": 35.0}})
    ss = SimulatorSpec(spec.scenario, seed=4, frames=2, **spec.simulator_options())
    back = pickle.loads(pickle.dumps(ss))
    assert back == ss and isinstance(back.scenario, ScenarioSpec)
    assert digest(frames_of(back.make())) == digest(frames_of(spec.simulator(seed=4, frames=2)))


def test_preset_options_reach_the_spec():
    sc = make_scenario("urban", 0, pedestrians=10)
    n_ped = sum(a.cls == "Pedestrian" for a in sc.actors)
    assert n_ped + sc.left_out.get("actors.pedestrians", 0) == 10
    # straight's value speed_kmh: the ego's constant speed, exactly speed_kmh / 3.6
    fast = make_scenario("straight", 0, speed_kmh=30)
    assert fast.ego.state(5.0).speed[0] == 30 * (1 / 3.6)
    cars = make_scenario("urban", 0, actors=12, cars=[3, 2])
    assert sum(a.cls == "Car" for a in cars.actors) + sum(v for k, v in cars.left_out.items() if "cars" in k) == 5
    with pytest.raises(ConfigError, match=r"^cars: this scenario has 2 cars groups \(\(own\), oncoming\)"):
        make_scenario("urban", 0, cars=3)
    with pytest.raises(ConfigError, match=r"^pedestrain: unknown option; the options are duration, actors"):
        Simulator("urban", pedestrain=3)
    # a preset option changes only its own draws: the street (drawn before the actors) stays
    base, more = make_scenario("urban", 3), make_scenario("urban", 3, pedestrians=2)
    np.testing.assert_array_equal(base.static_vertices, more.static_vertices)


def test_a_spec_from_scratch_takes_the_defaults():
    sim = Simulator.from_spec({"scenario": {"duration": 5.0}}, frames=2, lidar=False)
    assert sim.scenario.name == "custom" and len(sim.scenario.actors) == 0
    assert sim.scenario.ego.state(1.0).speed[0] == pytest.approx(30 / 3.6, rel=1e-12)  # 30 km/h by default
    assert len(sim.frame(1).radar) > 0


# --- sensors from the spec -----------------------------------------------------------------------
def test_a_narrower_field_of_view_keeps_every_point_inside_it():
    def angles(sim, frames=(0, 8)):
        az, el = [], []
        for j in frames:
            t = sim.frame(j).truth
            xyz = t.radar_true_xyz[t.radar_instance >= -1]  # objects and environment (ghosts: mirror images)
            az.append(np.degrees(np.arctan2(xyz[:, 1], xyz[:, 0])))
            el.append(np.degrees(np.arcsin(xyz[:, 2] / np.linalg.norm(xyz, axis=1))))
        return np.concatenate(az), np.concatenate(el)

    wide, _ = angles(Simulator("straight", seed=0, frames=9, lidar=False))
    narrow, _ = angles(Simulator.from_spec({"scenario": {"preset": "straight"}, "radar": {"az_fov_deg": 20.0}},
                                           frames=9, lidar=False))
    assert np.abs(wide).max() > 30  # the default +-60 deg sees well beyond 20 deg
    # rays are cast inside +-20 deg only, a return lies on its ray, and a detection's noise-free
    # position is the power-weighted centre of its cell's returns: inside the (convex) wedge
    # |azimuth| <= 20 deg, exact but for rounding
    assert np.abs(narrow).max() <= 20.0 + 1e-9 and len(narrow) > 100
    # the band |elevation| <= 5 deg is not convex (a centre of two returns at +5 deg and opposite
    # azimuths lies above it): with the ideal radar every return is a detection, on its ray
    az, el = angles(Simulator.from_spec({"scenario": {"preset": "straight"},
                                         "radar": {"preset": "ideal", "el_fov_deg": 5.0, "az_fov_deg": 30.0}},
                                        frames=9, lidar=False), frames=(4,))
    assert np.abs(el).max() <= 5.0 + 1e-9 and np.abs(az).max() <= 30.0 + 1e-9 and np.abs(el).max() > 4.0


def test_a_corner_mounting_moves_the_radar_and_its_calibration():
    mount = {"x": 3.7, "y": -0.8, "z": 0.5, "yaw_deg": -45.0}
    sim = Simulator.from_spec({"scenario": {"preset": "urban"}, "rig": {"radar": mount}}, frames=4, lidar=False)
    vod = SensorRig()
    T_ego_radar = Mounting(**{**vod.mounting("radar").to_dict(), **mount}).T("radar")  # roll, pitch: VoD's
    for j in (0, 3):
        f = sim.frame(j)
        # composition of exact transforms: equal to rounding (~1e-15 m on a few metres)
        np.testing.assert_allclose(f.truth.T_world_radar, f.truth.T_world_ego @ T_ego_radar, atol=1e-12)
        np.testing.assert_allclose(f.calib.T_camera_radar, inv_T(vod.T_ego_camera) @ T_ego_radar, atol=1e-12)
        np.testing.assert_array_equal(f.calib.T_camera_lidar, vod.T_camera_lidar)  # the lidar did not move
    # the yaw of -45 deg: the radar's x axis points 45 deg to the right of the ego's
    x_axis = T_ego_radar[:3, 0]
    assert math.degrees(math.atan2(x_axis[1], x_axis[0])) == pytest.approx(-45.0, abs=1e-9)
    # the same through the Simulator keyword (a dict form) as through the spec
    other = Simulator("urban", rig={"radar": mount}, frames=4, lidar=False)
    assert digest(frames_of(other)) == digest(frames_of(sim))


def test_every_simulator_option_takes_its_dict_form():
    sim = Simulator("straight", frames=2, radar={"preset": "vod", "az_fov_deg": 30},
                    lidar={"enabled": False, "max_range_m": 80.0}, timing={"radar_jitter_s": 0.001},
                    odometry={"preset": "none"}, labels={"max_distance_m": 40.0}, radar_rays={"az_step_deg": 1.0})
    assert sim.radar_model.config.az_fov_deg == 30 and not sim.lidar_enabled
    assert sim.lidar.config.max_range_m == 80.0 and sim.timing.radar_jitter_s == 0.001
    assert sim.odometry.config.white_trans_m == 0.0 and sim.label_config.max_distance_m == 40.0
    with pytest.raises(ConfigError, match=r"^timing\.radar_jiter_s: unknown key; allowed: radar_rate_hz"):
        Simulator("straight", timing={"radar_jiter_s": 0.001})


# --- every invalid key or value is one problem naming its key path -----------------------------
BAD = [
    ({"scenario": {"duration": -3}}, "scenario.duration", "must be > 0, got -3"),
    ({"scenario": {"duration": "long"}}, "scenario.duration", "unknown name 'long'"),
    ({"scenario": {"preset": "motorway"}}, "scenario.preset", "unknown preset 'motorway'"),
    ({"scenario": {"preset": "urban", "actors": {"pedestrians": {"count": -3}}}}, "scenario.actors.pedestrians.count",
     "must be >= 0, got -3"),
    ({"scenario": {"actors": {"pedestrians": {"behaviour": "dancing"}}}}, "scenario.actors.pedestrians.behaviour",
     "must be one of walking, crossing, waiting"),
    ({"scenario": {"actors": {"cars": {"count": 2, "colour": "red"}}}}, "scenario.actors.cars.colour",
     "unknown key; allowed: behaviour, count"),
    ({"scenario": {"actors": {"cars": {"speed_kmh": 30, "speed_mps": 8}}}}, "scenario.actors.cars.speed_mps",
     "give one of speed_kmh or speed_mps"),
    ({"scenario": {"actors": {"cyclists": {"direction": 2}}}}, "scenario.actors.cyclists.direction",
     "must be -1 or 1, got 2"),
    ({"scenario": {"actors": {"cars": {"road": "highway"}}}}, "scenario.actors.cars.road", "no road 'highway'"),
    ({"scenario": {"actors": {"cars": {"count": 2.5}}}}, "scenario.actors.cars.count", "must be a whole number"),
    ({"scenario": {"actors": {"cars": {"start_m": "ego_start + uniform(1, 2"}}}}, "scenario.actors.cars.start_m",
     "not an expression"),
    ({"scenario": {"actors": {"cars": {"start_m": "__import__('os')"}}}}, "scenario.actors.cars.start_m",
     "__import__() is not a function here"),
    ({"scenario": {"actors": {"cars": {"start_m": "ego_start.real"}}}}, "scenario.actors.cars.start_m",
     "Attribute is not allowed"),
    ({"scenario": {"roads": {"main": {"segments": []}}}}, "scenario.roads.main.segments", "at least one segment"),
    ({"scenario": {"roads": {"main": {"segments": [{"turn_deg": 10}]}}}}, "scenario.roads.main.segments[0].length_m",
     "missing (length_m)"),
    ({"scenario": {"roads": {"main": {"segments": [{"length_m": -5}]}}}}, "scenario.roads.main.segments[0].length_m",
     "must be > 0, got -5"),
    ({"scenario": {"roads": {"main": {"parked": 1.5}}}}, "scenario.roads.main.parked", "must be in [0, 1], got 1.5"),
    ({"scenario": {"roads": {"main": {"canal": "middle"}}}}, "scenario.roads.main.canal", "unknown name 'middle'"),
    ({"scenario": {"roads": {"main": {"gaps": [1, 2]}}}}, "scenario.roads.main.gaps", "list of [from, to] station"),
    ({"scenario": {"roads": {}}}, "scenario.roads", "needs at least one road"),
    ({"scenario": {"ego": {"lane": 0.5}}}, "scenario.ego.lane", "must be a whole number, got 0.5"),
    ({"scenario": {"ego": {"speeed_kmh": 3}}}, "scenario.ego.speeed_kmh", "unknown key; allowed: road, route"),
    ({"scenario": {"streetscape": {"pole_spacing": 9}}}, "scenario.streetscape.pole_spacing",
     "did you mean pole_spacing_m?"),
    ({"scenario": {"ego": {"speeed_kmh": 3}}}, "scenario.ego.speeed_kmh", "did you mean speed_kmh?"),
    ({"scenario": {"ego": {"changes": [{"start_s": 1, "speed_kmh": 5}]}}}, "scenario.ego.changes[0].duration_s",
     "missing (duration_s)"),
    ({"scenario": {"values": {"2fast": 3}}}, "scenario.values.2fast", "a value's name must be a Python identifier"),
    ({"scenario": {"street": {"lane_width": 0}}}, "scenario.street.lane_width", "must be > 0 (m), got 0"),
    ({"scenario": {"streetscape": {"setback_m": [3, 1]}}}, "scenario.streetscape.setback_m", "must be (low, high)"),
    ({"scenario": {"meshes": {"m": {"file": "nope.obj"}}}}, "scenario.meshes.m.file", "no such file"),
    ({"scenario": {"objects": {"o": {"kind": "statue"}}}}, "scenario.objects.o.kind", "must be one of pole, tree"),
    ({"rig": {"radar": {"yaw": 45}}}, "rig.radar.yaw", "allowed: x, y, z, roll_deg, pitch_deg, yaw_deg; did you mean "
     "yaw_deg?"),
    ({"rig": {"radar": {"yaw_deg": "left"}}}, "rig.radar.yaw_deg", "must be a finite number, got 'left'"),
    ({"rig": {"sonar": {"x": 1}}}, "rig.sonar", "unknown key; allowed: radar, lidar, camera (mountings), preset"),
    ({"radar": {"az_fov_deg": -30}}, "radar.az_fov_deg", "must be > 0, got -30"),
    ({"radar": {"az_fov_degs": 30}}, "radar.az_fov_degs", "; did you mean az_fov_deg?"),  # a misspelling
    ({"radar": {"preset": "fancy"}}, "radar.preset", "unknown preset 'fancy'; choose from vod, ideal"),
    ({"radar": {"materials": {"wood": {"diffuse_db": 0}}}}, "radar.materials.wood", "unknown material 'wood'"),
    ({"radar": {"max_reports": "lots"}}, "radar.max_reports", ""),
    ({"radar": "fancy"}, "radar", "unknown preset 'fancy'"),
    ({"lidar": {"enabled": "yes"}}, "lidar.enabled", "must be true or false, got 'yes'"),
    ({"lidar": {"max_range_m": 0.5}}, "lidar.max_range_m", "must be > min_range_m"),
    ({"timing": {"radar_rate_hz": 0}}, "timing.radar_rate_hz", "must be a positive finite rate in Hz, got 0"),
    ({"odometry": {"preset": "perfect"}}, "odometry.preset", "unknown preset 'perfect'; choose from default, none"),
    ({"labels": {"drop_probability": 2}}, "labels.drop_probability", "must be in [0, 1], got 2"),
    ({"radar_rays": {"az_step_deg": 9}}, "radar_rays.az_step_deg", "must be in (0, 5] deg"),
    ({"raycaster": "optix"}, "raycaster", "must be one of embree, pybullet, got 'optix'"),
    ({"sensors": {}}, "sensors", "unknown table; a spec has scenario, rig, radar"),
]


@pytest.mark.parametrize("data,key,fragment", BAD, ids=[b[1] + ":" + b[2][:20] for b in BAD])
def test_every_invalid_key_or_value_is_one_problem_naming_its_key(data, key, fragment):
    with pytest.raises(SpecError) as caught:
        Spec.load(data)
    found = caught.value.problems
    assert len(found) == 1, [str(p) for p in found]
    assert found[0].key == key and fragment in found[0].problem, str(found[0])
    assert str(caught.value) == f"<dict>: {found[0]}"  # one line: the source, the key path, the problem


def test_problems_that_depend_on_the_draws_name_their_key_too():
    # a count drawn negative: found by the build of seed 0 that `spec check` runs
    found = problems({"scenario": {"actors": {"pedestrians": {"count": "integer(-5, -2)"}}}})
    assert [(p.key, p.problem[:14]) for p in found] == [("scenario.actors.pedestrians.count", "must be >= 0, ")]


def test_spec_check_prints_every_problem_one_line_each(tmp_path, capsys):
    bad = tmp_path / "bad.toml"
    bad.write_text('[scenario]\nduration = -1\n[scenario.ego]\nlane = 0.5\n[radar]\naz_fov_deg = -3\n'
                   '[lidar]\nenabled = "yes"\n[labels]\ndrop_probability = 7\n')
    assert cli_main(["spec", "check", str(bad)]) == 2
    out = capsys.readouterr().out.strip().splitlines()
    assert out[-1] == "5 problems in 1 file"
    assert [ln.split(": ")[1] for ln in out[:-1]] == ["scenario.duration", "scenario.ego.lane", "radar.az_fov_deg",
                                                      "lidar.enabled", "labels.drop_probability"]
    assert all(ln.startswith(f"{bad}: ") for ln in out[:-1])
    # through a command that takes --spec: one stderr line, the first problem and how many more
    assert cli_main(["generate", "--spec", str(bad), "--out", str(tmp_path / "g")]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and err[0] == (f"radsim generate: {bad}: scenario.duration: must be > 0, got -1 (and 4 more "
                                        f"problems: radsim spec check {bad} lists every one)")
    assert not (tmp_path / "g").exists()
    broken = tmp_path / "broken.toml"
    broken.write_text("[scenario\n")
    assert cli_main(["spec", "check", str(broken)]) == 2
    assert "not valid TOML" in capsys.readouterr().out
    assert cli_main(["spec", "show", "motorway"]) == 2
    assert capsys.readouterr().err.strip() == ("radsim spec: spec show motorway: neither a preset (straight, urban, "
                                              "intersection, campus, old_town) nor a spec file (.toml, .json)")


SPEC_CLI_CASES = [
    ("score-ego --spec {tmp}/nope.toml --out {tmp}/s", "radsim score-ego: --spec {tmp}/nope.toml: no such file"),
    ("score-accumulation --spec {bad} --out {tmp}/s", "radsim score-accumulation: {bad}: radar.az_fov_deg: must be > 0"),
    ("score-ego --spec {bad} --scenario urban --out {tmp}/s", "radsim score-ego: --scenario: not allowed with argument --spec"),
    ("demo --spec {bad} --out {tmp}/d", "radsim demo: {bad}: radar.az_fov_deg: must be > 0, got -3"),
    ("demo --spec {tmp}/nope.json --out {tmp}/d", "radsim demo: --spec {tmp}/nope.json: no such file"),
    ("fidelity --real {tmp} --spec {bad} --out {tmp}/f", "radsim fidelity: {bad}: radar.az_fov_deg: must be > 0"),
    ("spec check {tmp}/nope.toml", "radsim spec: spec file {tmp}/nope.toml: no such file"),
    ("spec show urban straight", "radsim spec: spec show takes one preset or file"),
    ("spec check {bad} --resolved", "radsim spec: --resolved applies to spec show only"),
    ("generate --out {tmp}/g --spec {bad}", "radsim generate: {bad}: radar.az_fov_deg: must be > 0, got -3"),
]


@pytest.mark.parametrize("argv,line", SPEC_CLI_CASES, ids=[c[0].split(" --out")[0] for c in SPEC_CLI_CASES])
def test_a_bad_spec_on_any_command_is_one_line_and_writes_nothing(argv, line, tmp_path, capsys):
    bad = tmp_path / "bad.toml"
    bad.write_text("[radar]\naz_fov_deg = -3.0\n")
    before = sorted(tmp_path.rglob("*"))
    assert cli_main(argv.format(tmp=tmp_path, bad=bad).split()) == 2
    out, err = capsys.readouterr()
    lines = err.strip().splitlines()
    assert len(lines) == 1 and lines[0].startswith(line.format(tmp=tmp_path, bad=bad)), err
    assert "Traceback" not in err and sorted(tmp_path.rglob("*")) == before


# --- meshes --------------------------------------------------------------------------------------
def test_an_imported_mesh_is_hit_by_rays_on_its_surface(tmp_path):
    import trimesh

    trimesh.creation.box(extents=(2.0, 2.0, 2.0)).export(tmp_path / "cube.glb")
    spec = {"scenario": {"duration": 3.0, "ego": {"speed_kmh": 0.0},
                         "meshes": {"cube": {"file": str(tmp_path / "cube.glb"), "class": "vehicle_other",
                                             "material": "metal", "road": "street", "at_m": 75.0,
                                             "offset_m": -1.5}}},
            "radar": "ideal"}
    sim = Simulator.from_spec(spec, frames=2, lidar=False)
    sc = sim.scenario
    row = int(np.flatnonzero(sc.objects.kind == "mesh")[0])
    track, T = int(sc.objects.track_id[row]), sc.objects.T_world_object[row]
    np.testing.assert_allclose(sc.objects.size[row], [2.0, 2.0, 2.0])  # the label box: the mesh's bounds
    f = sim.frame(1)
    mine = f.truth.radar_instance == track
    assert mine.sum() > 20  # 15 m ahead of the radar, 2 x 2 m: tens of rays of 0.5 x 1 deg
    world = f.truth.radar_true_xyz[mine] @ f.truth.T_world_radar[:3, :3].T + f.truth.T_world_radar[:3, 3]
    local = (world - T[:3, 3]) @ T[:3, :3]  # in the cube's frame: origin at its bottom centre
    local[:, 2] -= 1.0
    # on the surface: the largest |coordinate| is the half size 1 m (rounding of the cast: ~1e-6 m)
    np.testing.assert_allclose(np.abs(local).max(axis=1), 1.0, atol=1e-5)
    # it faces the radar: the hit points are on the face towards it (-x in the cube's frame)
    assert np.allclose(local[:, 0], -1.0, atol=1e-5)
    resolved = Spec.load(spec).to_dict()["scenario"]["meshes"]["cube"]
    assert resolved["sha256"] == hashlib.sha256((tmp_path / "cube.glb").read_bytes()).hexdigest()
    recorded = {"scenario": {**spec["scenario"], "meshes": {"cube": resolved}}}
    (tmp_path / "cube.glb").write_bytes(b"changed")  # a resolved spec refuses a mesh file that changed since
    with pytest.raises(SpecError, match=r"scenario\.meshes\.cube\.sha256: .* has changed"):
        Spec.load(recorded)


# --- datasets, the env, the commands ---------------------------------------------------------------
def test_generate_records_the_spec_and_from_regenerates_the_same_bytes(tmp_path, capsys):
    spec = tmp_path / "drive.toml"
    spec.write_text('[scenario]\npreset = "straight"\n[scenario.values]\nspeed_kmh = 25.0\n'
                    '[radar]\naz_fov_deg = 45.0\n[lidar]\nenabled = false\n')
    a, b = tmp_path / "a", tmp_path / "b"
    assert cli_main(["generate", "--spec", str(spec), "--frames", "3", "--sequences", "2", "--out", str(a), "-q"]) == 0
    meta = json.loads((a / "radsim.json").read_text())
    assert meta["spec"]["radar"]["az_fov_deg"] == 45.0 and meta["spec"]["scenario"]["values"] == {"speed_kmh": 25.0}
    assert meta["generator"]["spec_file"] == str(spec.resolve()) and meta["generator"]["lidar"] is False
    assert Spec.load(meta["spec"]).to_dict() == meta["spec"]  # fully resolved: resolving it changes nothing
    assert cli_main(["generate", "--from", str(a / "radsim.json"), "--out", str(b), "-q"]) == 0
    files = sorted(p.relative_to(a) for p in a.rglob("*") if p.is_file())
    assert files == sorted(p.relative_to(b) for p in b.rglob("*") if p.is_file())
    assert all((a / p).read_bytes() == (b / p).read_bytes() for p in files)
    capsys.readouterr()


def test_the_env_takes_a_spec(tmp_path):
    import gymnasium

    import radsim  # noqa: F401  (registers the ids)

    spec = tmp_path / "env.toml"
    spec.write_text('[radar]\naz_fov_deg = 25.0\n')  # no [scenario]: the id's preset
    env = gymnasium.make("radsim/Straight-v0", spec=str(spec), frames=3)
    obs, _ = env.reset(seed=0)
    sim = env.unwrapped.simulator
    assert sim.scenario.name == "straight" and sim.radar_model.config.az_fov_deg == 25.0
    xyz = obs["radar"][:int(obs["num_points"]), :3]
    assert len(xyz) > 0 and "lidar" not in obs
    env.close()
    env = gymnasium.make("radsim/Urban-v0", spec={"scenario": {"preset": "old_town"}}, frames=2)
    env.reset(seed=1)
    assert env.unwrapped.simulator.scenario.name == "old_town"
    with pytest.raises(SpecError, match=r"radar\.az_fov_deg: must be > 0"):
        gymnasium.make("radsim/Urban-v0", spec={"radar": {"az_fov_deg": -1}})


def test_score_ego_takes_a_spec(tmp_path, capsys):
    spec = tmp_path / "s.toml"
    spec.write_text('[scenario]\npreset = "straight"\nduration = 2.0\n[odometry]\npreset = "none"\n')
    out = tmp_path / "scores"
    assert cli_main(["score-ego", "--spec", str(spec), "--frames", "4", "--no-lidar", "--methods", "em-p",
                     "--out", str(out), "-q"]) == 0
    assert f"spec {spec}" in (out / "ego_results.md").read_text()
    capsys.readouterr()


# --- the document, the writer, the expressions, the examples ---------------------------------------
def test_docs_list_every_key():
    from radsim.specs.keys import all_keys, markdown

    text = (ROOT / "docs" / "specs.md").read_text()
    begin, end = "<!-- keys: made by python -m radsim.specs.keys -->\n", "<!-- /keys -->"
    assert begin in text and end in text, "docs/specs.md lost its key tables' markers"
    section = text.split(begin, 1)[1].split(end, 1)[0]
    assert section == markdown(), "docs/specs.md is out of date: python -m radsim.specs.keys prints its tables"
    assert len(all_keys()) > 250 and all(f"`{k}`" in section for k in all_keys())


def test_the_toml_writer_round_trips():
    data = {"a": 1, "b": -math.inf, "c": [1.0, 2.5e-07], "d": None, "e": {"f": "x \"y\"", "g": [[1, 2], [3, 4]]},
            "h": [{"i": 1, "j": {"k": True}}], "l": {}}
    back = tomllib.loads(dumps(data))
    assert back == {**data, "d": "none"}
    for name in PRESETS:
        resolved = Spec.load({"scenario": {"preset": name}}).to_dict()
        assert Spec.load(tomllib.loads(dumps(resolved))).to_dict() == resolved


def test_expressions_draw_in_python_order_and_refuse_anything_else():
    rng, ref = np.random.default_rng(5), np.random.default_rng(5)
    ctx = V.Context(rng, {"n": 4})
    got = V.evaluate("choice(-1, 1) * uniform(pi / 6, pi / 2) + n // 3", ctx, "k")
    assert got == ref.choice([-1, 1]) * ref.uniform(np.pi / 6, np.pi / 2) + 4 // 3  # the same draws, the same bits
    assert V.evaluate([10, 30], ctx, "k", integer=True) == ref.integers(10, 31)  # an integer range is inclusive
    assert V.evaluate("1 if chance(0.6) else -1", ctx, "k") == (1 if ref.random() < 0.6 else -1)
    assert V.evaluate("0 and uniform(0, 1)", ctx, "k") == 0 and rng.random() == ref.random()  # short circuit
    for bad in ("[x for x in y]", "lambda: 1", "open('f')", "(1).real", "x[0]", "a := 1"):
        with pytest.raises(ConfigError, match=r"^k: "):
            V.evaluate(bad, ctx, "k")
    with pytest.raises(ConfigError, match=r"^k: .*draws a random number where none may be drawn"):
        V.evaluate("uniform(0, 1)", V.Context(None), "k")


@pytest.mark.parametrize("path", sorted(EXAMPLES.rglob("*.toml")), ids=lambda p: p.name)
def test_the_example_specs_check_and_simulate(path):
    sim = Spec.load(path).simulator(frames=2, lidar=False)  # every static problem raises here, the draws' next
    assert len(sim.frame(1).radar) > 0


def test_the_mesh_example_writes_its_mesh(tmp_path):
    import subprocess
    import sys

    script = EXAMPLES / "imported_mesh" / "make_mesh.py"
    subprocess.run([sys.executable, str(script), str(tmp_path / "kiosk.obj")], check=True, capture_output=True)
    assert (tmp_path / "kiosk.obj").read_bytes() == (script.parent / "kiosk.obj").read_bytes()


def test_the_corner_radar_example_looks_to_the_right():
    sim = Simulator(str(EXAMPLES / "corner_radar.toml"), frames=1)
    assert not sim.lidar_enabled and sim.radar_model.config.az_fov_deg == 75.0
    yaw = math.degrees(math.atan2(sim.rig.T_ego_radar[1, 0], sim.rig.T_ego_radar[0, 0]))
    assert yaw == pytest.approx(-45.0, abs=1e-9)


def test_mountings_read_back_from_the_rig_give_its_transforms():
    """rpy_from_R inverts T_from_xyz_rpy's rotation, so a rig's mountings (what spec show prints and
    mounted() starts from) rebuild each sensor's T_ego_sensor to round-off, the camera's tilt included."""
    from radsim.geometry import T_from_xyz_rpy, rpy_from_R
    from radsim.sensors.rig import SensorRig

    rng = np.random.default_rng(3)
    rpy = rng.uniform([-np.pi, -1.5, -np.pi], [np.pi, 1.5, np.pi], (200, 3))
    np.testing.assert_allclose(rpy_from_R(T_from_xyz_rpy(np.zeros(3), rpy)[..., :3, :3]), rpy, atol=1e-12)
    rig = SensorRig()
    for sensor in ("radar", "lidar", "camera"):
        np.testing.assert_allclose(rig.mounting(sensor).T(sensor), rig.T_ego(sensor), atol=1e-12)
