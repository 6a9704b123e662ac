"""``radsim sweep``: the grid's cells scored with the score-ego / score-accumulation functions,
the same table on the local engine and on Ray, resumable per cell, bad configurations refused."""
from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pytest

from accumulate import sweep as sw
from accumulate.sweep import score_accumulation, score_methods  # wherever the current layout keeps them
from radsim.cli import main as cli_main
from radsim.simulator import Simulator

CONFIG = """
scenarios = ["urban"]
seeds = [0, 1]
frames = 12
estimators = ["em-p", "em-oracle"]
correctors = ["none", "dyn-oracle"]
scans = [3]
pivot = ["rpe_trans_median_m", "dynamic_err_median_m"]
"""


def _write(tmp_path: Path, text: str) -> Path:
    path = tmp_path / "sweep.toml"
    path.write_text(text)
    return path


def _value(rows, **where):
    hits = [r["value"] for r in rows if all(r[k] == v for k, v in where.items())]
    assert len(hits) == 1, where
    return hits[0]


@pytest.fixture(scope="module")
def local(tmp_path_factory):
    """The two-cell sweep on the local engine, through the command line."""
    tmp = tmp_path_factory.mktemp("sweep")
    out = tmp / "local"
    assert cli_main(["sweep", "--config", str(_write(tmp, CONFIG)), "--out", str(out), "--no-progress"]) == 0
    return out


def test_cells_are_scored_with_the_score_functions(local):
    rows = json.loads((local / "cells" / f"{sw.load_grid(local.parent / 'sweep.toml').cells()[1].id}.json")
                      .read_text())["rows"]
    sim = Simulator("urban", seed=1, frames=12, lidar=False)
    frames = [sim.frame(j) for j in range(12)]
    summary, _, estimates = score_methods(frames, ["em-p", "em-oracle"], chamfer=False)
    ego = {r["method"]: r for r in summary}
    assert _value(rows, table="ego", estimator="em-p", metric="rpe_trans_median_m") == ego["em-p"]["rpe_trans_median_m"]
    acc = score_accumulation([frames], egos=["em-p", "em-oracle"], dyns=["none", "dyn-oracle"], scans=[3])
    want = {(r["ego"], r["dyn"]): r for r in acc}
    for (e, d), r in want.items():
        assert _value(rows, table="accumulation", estimator=e, corrector=d, scans=3,
                      metric="dynamic_err_median_m") == r["dynamic_err_median_m"]
    # the oracle rows are exact: the exact motion and the exact object motion (float64 round-off)
    assert _value(rows, table="ego", estimator="em-oracle", metric="rpe_trans_median_m") < 1e-9
    assert _value(rows, table="accumulation", estimator="em-oracle", corrector="dyn-oracle", scans=3,
                  metric="dynamic_err_median_m") < 1e-9
    assert not any("ms_per_frame" in r["metric"] for r in rows)  # machine-dependent: left out


def test_outputs_record_the_grid_and_versions(local):
    meta = json.loads((local / "sweep.json").read_text())
    assert meta["grid"]["seeds"] == [0, 1] and meta["engine"] == "local"
    assert set(meta["versions"]) == {"radsim", "numpy", "python"}
    header = (local / "results.csv").read_text().splitlines()[0]
    assert header == "cell,scenario,seed,table,estimator,corrector,scans,metric,value"
    md = (local / "results.md").read_text()
    assert "## rpe_trans_median_m" in md and "| em-oracle | dyn-oracle | 3 | 0.0000 |" in md


def test_ray_gives_the_same_table(ray_local, local, tmp_path):
    out = tmp_path / "ray"
    sw.sweep(sw.load_grid(local.parent / "sweep.toml"), out, engine="ray", progress=False)
    assert (out / "results.csv").read_bytes() == (local / "results.csv").read_bytes()
    assert (out / "results.md").read_bytes() == (local / "results.md").read_bytes()
    assert "ray" in json.loads((out / "sweep.json").read_text())["versions"]


def test_resume_computes_only_missing_or_changed_cells(local, tmp_path, monkeypatch):
    out = tmp_path / "resumed"
    grid = sw.load_grid(local.parent / "sweep.toml")
    sw.sweep(grid, out, progress=False)
    ran = []
    real = sw.run_cell
    monkeypatch.setattr(sw, "run_cell", lambda cell: ran.append(cell.seed) or real(cell))
    stamps = {p.name: p.stat().st_mtime_ns for p in (out / "cells").iterdir()}
    sw.sweep(grid, out, progress=False)
    assert ran == [] and {p.name: p.stat().st_mtime_ns for p in (out / "cells").iterdir()} == stamps
    cell1 = out / "cells" / f"{grid.cells()[1].id}.json"
    data = json.loads(cell1.read_text())
    data["cell"]["frames"] = 99  # a cell file written for other parameters is not reused
    cell1.write_text(json.dumps(data))
    grown = sw.Grid.from_dict({**grid.to_dict(), "seeds": [0, 1, 2]})
    sw.sweep(grown, out, progress=False)
    assert sorted(ran) == [1, 2]
    assert (out / "results.csv").read_text().startswith((local / "results.csv").read_text())


def test_a_parameter_axis_changes_what_it_should(tmp_path):
    """Exposing the radar's capture stamps removes em-p's 13.33/10 Hz timing error (README: 0.19 m vs
    0.02 m per frame on VoD timing); it cannot change the exact oracle (both < 1e-9)."""
    config = CONFIG.replace("seeds = [0, 1]", "seeds = [0]") + '[parameters]\n"timing.expose_radar_timestamp" = [false, true]\n'
    rows = sw.sweep(sw.load_grid(_write(tmp_path, config)), tmp_path / "out", progress=False)
    vod, exposed = (_value(rows, table="ego", estimator="em-p", metric="rpe_trans_median_m",
                           **{"timing.expose_radar_timestamp": flag}) for flag in (False, True))
    assert exposed < vod / 3  # the delivery-tick error is several times the odometry noise
    assert all(_value(rows, table="ego", estimator="em-oracle", metric="rpe_trans_median_m",
                      **{"timing.expose_radar_timestamp": f}) < 1e-9 for f in (False, True))


@pytest.mark.parametrize("text, message", [
    ("seeds = [0]", "scenarios: missing"),
    ('scenarios = ["highway"]\nseeds = [0]', "scenarios: unknown 'highway'; choose from"),
    ('scenarios = ["urban"]\nseeds = [0]\nestimators = ["em-nope"]', "estimators: unknown ego-motion estimator 'em-nope'"),
    ('scenarios = ["urban"]\nseeds = [0]\ncorrectors = ["dyn-nope"]', "correctors: unknown dynamic corrector 'dyn-nope'"),
    ('scenarios = ["urban"]\nseeds = [0]\nframes = 1', "frames: must be an integer >= 2"),
    ('scenarios = ["urban"]\nseeds = [0]\n[parameters]\n"radar.nope" = [1]', "radar.nope: unknown key"),
    ('scenarios = ["urban"]\nseeds = [0]\nseed = 3', "seed: unknown key"),
    ('scenarios = ["urban"\n', "not valid TOML"),
])
def test_bad_configs_are_one_line_naming_the_key(tmp_path, capsys, text, message):
    assert cli_main(["sweep", "--config", str(_write(tmp_path, text)), "--out", str(tmp_path / "o"),
                     "--no-progress"]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and err[0].startswith("radsim sweep: ") and message in err[0], err
    assert not (tmp_path / "o").exists()


def test_refuses_a_foreign_out_folder(tmp_path, capsys):
    foreign = tmp_path / "mine"
    foreign.mkdir()
    (foreign / "notes.txt").write_text("keep me")
    assert cli_main(["sweep", "--config", str(_write(tmp_path, CONFIG)), "--out", str(foreign), "--no-progress"]) == 2
    assert "has no sweep.json" in capsys.readouterr().err
    assert [p.name for p in foreign.iterdir()] == ["notes.txt"]
