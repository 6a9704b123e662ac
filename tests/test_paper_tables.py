"""Smoke test of benchmarks/paper_tables.py on a minimal configuration (radar only, a few seconds)."""
from __future__ import annotations

import csv
import importlib.util
from pathlib import Path

import numpy as np
import pytest

SCRIPT = Path(__file__).resolve().parents[1] / "benchmarks" / "paper_tables.py"

TINY = {"scenarios": ["urban"], "seeds": [0], "frames": 8, "lidar": False,
        "ego_methods": ["em-p", "em-vrr", "em-oracle"], "horizons": [1, 3, 5]}


@pytest.fixture(scope="module")
def run(tmp_path_factory):
    spec = importlib.util.spec_from_file_location("paper_tables", SCRIPT)
    mod = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(mod)
    out = tmp_path_factory.mktemp("paper_tables")
    return mod, mod.main(config=TINY, out=out), out


def test_table_structure(run):
    mod, res, out = run
    t1, t2, t3 = res["table1"], res["table2"], res["table3"]
    assert [r["method"] for r in t1] == ["no-correction", "em-p", "em-vrr", "em-oracle", mod.EXPOSED]
    assert {(r["ego"], r["dyn"], r["scans"]) for r in t2} == (
        {("em-p", d, n) for d in ("none", "dyn-gt") for n in (1, 3, 5)}
        | {("em-oracle", "dyn-oracle", n) for n in (1, 3, 5)})
    assert [(r["ego"], r["dyn"]) for r in t3] == [(e, d) for e in mod.CONFIG["table3_ego"] for d in mod.CONFIG["table3_dyn"]]
    assert all(r["scans"] == 5 for r in t3)
    for name, columns in (("paper_table1.csv", mod.T1_COLUMNS), ("paper_table2.csv", mod.ACC_COLUMNS),
                          ("paper_table3.csv", mod.ACC_COLUMNS)):
        with open(out / name) as fh:
            rows = list(csv.DictReader(fh))
        assert tuple(rows[0]) == columns
    md = (out / "paper_tables.md").read_text()
    for heading in ("## Table 1", "## Table 2", "## Table 3", "## What the tables show", "mAP"):
        assert heading in md


def test_oracle_rows_are_exact(run):
    _, res, _ = run
    oracle = next(r for r in res["table1"] if r["method"] == "em-oracle")
    assert oracle["rpe_trans_median_m"] <= 1e-6 and oracle["rpe_rot_median_deg"] <= 1e-4
    assert oracle["static_err_median_m"] <= 1e-6
    bounds = [r for r in res["table2"] + res["table3"] if (r["ego"], r["dyn"]) == ("em-oracle", "dyn-oracle")]
    past = [r for r in bounds if r["scans"] > 1]
    assert past and all(r["static_err_p90_m"] <= 1e-6 and r["dynamic_err_p90_m"] <= 1e-6 for r in past)
    assert all(r["dynamic_points"] > 0 for r in past)  # the tiny scene does have moving objects
    # without dynamic correction moving points smear; the bound does not
    none5 = next(r for r in res["table3"] if (r["ego"], r["dyn"]) == ("em-oracle", "none"))
    assert none5["dynamic_err_median_m"] > 0.1 and none5["tail_fraction"] > past[-1]["tail_fraction"]
    assert np.isnan(next(r for r in bounds if r["scans"] == 1)["static_err_median_m"])
