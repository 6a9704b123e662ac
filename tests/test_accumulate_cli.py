"""score-accumulation, accumulate (export) and the two examples, each on tiny inputs."""
from __future__ import annotations

import csv
import runpy
import sys
from pathlib import Path

import numpy as np
import pytest

from accumulate import CORRECTORS
from radsim.cli import main

ROOT = Path(__file__).resolve().parents[1]
REQUIRED = {"ego", "dyn", "scans", "static_err_median_m", "dynamic_err_median_m", "tail_fraction", "ms_per_frame"}


def test_score_accumulation_cli(tmp_path, capsys):
    rc = main(["score-accumulation", "--scenario", "straight", "--frames", "6", "--seed", "0", "--ego", "em-p",
               "em-oracle", "--dyn", "all", "--scans", "1", "3", "--out", str(tmp_path)])
    assert rc == 0
    rows = list(csv.DictReader(open(tmp_path / "accumulation_results.csv")))
    assert REQUIRED <= set(rows[0])
    assert len(rows) == 2 * len(CORRECTORS) * 2
    best = next(r for r in rows if r["ego"] == "em-oracle" and r["dyn"] == "dyn-oracle" and r["scans"] == "3")
    assert float(best["static_err_median_m"]) < 1e-6 and float(best["dynamic_err_median_m"]) < 1e-6
    assert "| em-oracle | dyn-oracle | 3 |" in capsys.readouterr().out
    assert (tmp_path / "accumulation_results.md").read_text().startswith("# Accumulation scores")
    assert main(["score-accumulation", "--scenario", "straight", "--frames", "3", "--dyn", "dyn-magic",
                 "--out", str(tmp_path)]) == 2


def test_accumulate_cli_on_real_vod(vod_example, tmp_path):
    from radsim.datasets.vod import VodDataset

    out = tmp_path / "acc"
    assert main(["accumulate", "--data", str(vod_example), "--ego", "em-p", "--dyn", "dyn-gt", "--scans", "5",
                 "--out", str(out)]) == 0
    src, ds = VodDataset(vod_example), VodDataset(out, radar="radar_5frames")
    assert ds.frame_ids == src.frame_ids  # three non-consecutive frames: three clips of one scan each
    for i in range(len(ds)):
        np.testing.assert_array_equal(ds[i].radar, src[i].radar)
    assert main(["accumulate", "--data", str(vod_example), "--out", str(vod_example)]) == 2


def test_accumulate_cli_on_generated_tree(tmp_path):
    from radsim.datasets.generate import generate
    from radsim.datasets.vod import VodDataset

    generate(tmp_path / "data", scenario="straight", sequences=2, frames=5, lidar=False, progress=False)
    out = tmp_path / "acc"
    assert main(["accumulate", "--data", str(tmp_path / "data"), "--ego", "em-p", "--dyn", "none", "--scans", "3",
                 "--out", str(out)]) == 0
    mine, theirs = VodDataset(out, radar="radar_3frames", lidar=False), VodDataset(tmp_path / "data", radar="radar_3frames", lidar=False)
    assert len(mine) == 10
    for i in range(len(mine)):  # em-p + none is VoD's own pose-chain stacking (generate's radar_3frames)
        a, b = mine[i].radar, theirs[i].radar
        assert a.shape == b.shape
        np.testing.assert_allclose(a, b, atol=1e-4)
        prov = np.load(out / "radar_3frames" / "training" / "provenance" / f"{mine.frame_ids[i]}.npz")
        assert len(prov["point"]) == len(a)


@pytest.mark.parametrize("script,args", [
    ("score_dataset.py", ["--frames", "4", "--sequences", "1", "--scans", "3"]),
    ("accumulate_vod.py", []),
    ("score_plugin.py", ["--frames", "6"]),
])
def test_examples_run(script, args, tmp_path, monkeypatch, capsys, request):
    if script == "accumulate_vod.py":  # the real frames, wherever conftest finds them (or skipped)
        args = args + ["--data", str(request.getfixturevalue("vod_example"))]
    monkeypatch.setattr(sys, "argv", [script, "--out", str(tmp_path / "o")] + args)
    with pytest.raises(SystemExit) as e:
        runpy.run_path(str(ROOT / "examples" / script), run_name="__main__")
    assert e.value.code == 0
    out = tmp_path / "o"
    if script == "score_dataset.py":  # a scored table, one row per (ego, dyn, scans), with the oracle exact
        rows = list(csv.DictReader(open(out / "scores" / "accumulation_results.csv")))
        oracle = [r for r in rows if r["ego"] == "em-oracle" and r["dyn"] == "dyn-oracle"]
        assert oracle and float(oracle[0]["static_err_median_m"]) < 1e-6
    elif script == "score_plugin.py":  # the plug-in's methods scored by name beside the built-in ones
        from accumulate import CORRECTORS, ESTIMATORS

        for name in [m for m in sys.modules if m.startswith("radsim_cv")]:  # first leave no plug-in behind
            del sys.modules[name]
        ESTIMATORS.unregister("em-cv"), CORRECTORS.unregister("dyn-shift")
        sys.path.remove(str(ROOT / "examples" / "plugin"))
        ego = [r["method"] for r in csv.DictReader(open(out / "ego_results.csv"))]
        assert ego == ["em-cv", "em-cv?speed=8", "em-p", "em-vrr", "em-oracle", "no-correction"]
        rows = list(csv.DictReader(open(out / "accumulation_results.csv")))
        assert {r["dyn"] for r in rows} == {"none", "dyn-gt", "dyn-shift"}
    else:  # an accumulated tree with one cloud per source frame
        clouds = sorted((out / "radar_5frames" / "training" / "velodyne").glob("*.bin"))
        assert len(clouds) == 3 and "wrote" in capsys.readouterr().out
