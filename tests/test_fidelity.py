"""``radsim fidelity``: the report on the real example frames and on a generated tree, the exactness
of the histogram distances, the error for a tree without radar scans, and the calibration guard."""
from __future__ import annotations

import csv
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest
from scipy import stats

from radsim import Simulator
from radsim.cli import main
from radsim.fidelity import (ATTRIBUTES, CSV_COLUMNS, ScanStatistics, compare, ks_distance, ks_resolution,
                             measure_real, measure_synthetic, quantile, scan_attributes, wasserstein_distance)

def _read_csv(path: Path) -> dict[str, dict]:
    with open(path, newline="") as f:
        rows = list(csv.DictReader(f))
    assert list(rows[0]) == CSV_COLUMNS
    return {r["attribute"]: r for r in rows}


def test_fidelity_command_on_the_real_example_frames(vod_example, tmp_path, capsys):
    out = tmp_path / "report"
    rc = main(["fidelity", "--real", str(vod_example), "--scenario", "urban", "--seeds", "1", "--frames", "3",
               "--out", str(out), "--no-progress"])
    assert rc == 0
    rows = _read_csv(out / "fidelity.csv")
    assert list(rows) == list(ATTRIBUTES)
    # the three example scans hold 322 + 352 + 242 points
    assert int(rows["range"]["real_points"]) == 916 and int(rows["points_per_scan"]["real_points"]) == 3
    assert float(rows["points_per_scan"]["real_median"]) == 322
    assert int(rows["points_per_scan"]["synthetic_points"]) == 3
    for r in rows.values():
        assert 0.0 <= float(r["ks"]) <= 1.0 and float(r["wasserstein"]) >= 0.0
    assert (out / "fidelity.png").stat().st_size > 10_000
    md = (out / "fidelity.md").read_text()
    assert "| range |" in md and "Static share" in md and "fidelity.png" in md


def test_histogram_distances_are_exact_to_their_stated_resolution(vod_example):
    """KS and Wasserstein from the fixed histograms against scipy on the raw values: KS within the
    largest single-bin share, Wasserstein within one bin width, quantiles within half a bin."""
    from radsim.datasets.vod_files import read_bin

    real_scans = [read_bin(p, 7) for p in sorted((vod_example / "radar" / "training" / "velodyne").glob("*.bin"))]
    sim = Simulator("urban", seed=0, lidar=False)
    syn_scans = [sim.frame(j).radar for j in (0, 50, 100)]
    real, syn = ScanStatistics(), ScanStatistics()
    for s in real_scans:
        real.add(s)
    for s in syn_scans:
        syn.add(s)
    raw = {side: {k: np.concatenate([scan_attributes(s)[k] for s in scans]) for k in scan_attributes(scans[0])}
           for side, scans in (("real", real_scans), ("syn", syn_scans))}
    for key, raw_r in raw["real"].items():
        b = ATTRIBUTES[key]
        h1, h2 = real.counts[key], syn.counts[key]
        ks_exact = stats.ks_2samp(raw_r, raw["syn"][key]).statistic
        assert abs(ks_distance(h1, h2) - ks_exact) <= ks_resolution(h1, h2) + 1e-12, key
        w_exact = stats.wasserstein_distance(raw_r, raw["syn"][key])
        assert abs(wasserstein_distance(h1, h2, b.width) - w_exact) <= b.width, key
        order = np.sort(raw_r)
        assert abs(quantile(h1, b, 0.5) - order[int(np.ceil(0.5 * len(order))) - 1]) <= b.width / 2 + 1e-9, key
    assert real.points == 916 and real.scans == 3
    assert real.static_share == pytest.approx(np.mean(np.abs(raw["real"]["v_r_compensated"]) < 0.3))


def test_fidelity_on_a_generated_tree(tmp_path):
    """A tree written by ``radsim generate`` is read scan for scan as the simulator made it."""
    from radsim.datasets.generate import generate

    tree = tmp_path / "tree"
    generate(tree, scenario="straight", sequences=1, frames=3, seed=0, lidar=False, progress=False)
    stats_tree = measure_real(tree, progress=False)
    direct = ScanStatistics()
    sim = Simulator("straight", seed=0, lidar=False)
    for j in range(3):
        direct.add(sim.frame(j).radar)
    assert stats_tree.scans == 3 and stats_tree.points == direct.points
    for key in ATTRIBUTES:
        np.testing.assert_array_equal(stats_tree.counts[key], direct.counts[key])
    assert all(r["ks"] == 0.0 for r in compare(stats_tree, direct))
    rc = main(["fidelity", "--real", str(tree), "--scenario", "straight", "--seeds", "1", "--frames", "2",
               "--out", str(tmp_path / "r"), "--no-progress"])
    assert rc == 0 and _read_csv(tmp_path / "r" / "fidelity.csv")["range"]["real_points"] == str(direct.points)


def test_real_without_radar_scans_is_one_line_and_exit_2(tmp_path, capsys):
    (tmp_path / "lidar" / "training" / "velodyne").mkdir(parents=True)
    rc = main(["fidelity", "--real", str(tmp_path), "--out", str(tmp_path / "r"), "--no-progress"])
    err = capsys.readouterr().err.strip().splitlines()
    assert rc == 2 and len(err) == 1
    assert str(tmp_path / "radar" / "training" / "velodyne") in err[0] and "no radar scans" in err[0]
    assert not (tmp_path / "r").exists()  # nothing written
    rc = main(["fidelity", "--real", str(tmp_path), "--scenario", "highway", "--out", str(tmp_path / "r")])
    assert rc == 2 and "--scenario: unknown preset 'highway'" in capsys.readouterr().err


def test_fidelity_is_data_side_only():
    code = "import sys, radsim.fidelity; assert not any(m.startswith('accumulate') for m in sys.modules)"
    subprocess.run([sys.executable, "-c", code], check=True)


def test_synthetic_frames_are_spread_over_the_drive():
    from radsim.fidelity import synthetic_frame_indices

    assert synthetic_frame_indices(201, 5) == [0, 50, 100, 150, 200]
    assert synthetic_frame_indices(4, 10) == [0, 1, 2, 3]
    st = measure_synthetic(("straight",), seeds=1, frames=2, progress=False)
    assert st.scans == 2


def test_calibrated_vod_preset_stays_close_to_the_real_scans(vod_example):
    """Regression guard of the calibration: KS <= 0.15 against the three real scans for range,
    azimuth, elevation and RCS (the benchmark's target is 0.10 with 10 scans per sequence; see
    benchmarks/results/fidelity_vod.md). Three scans per sequence (start, middle, end of each 20 s
    drive; 18 scans, ~4,800 points) suffice: the synthetic side's own sampling error is then
    ~1.36 / sqrt(4800) = 0.02, and 2, 3, 4, 5 and 10 scans per sequence give KS within 0.05 of
    each other (azimuth 0.090-0.138, the others <= 0.10); what the guard is for, a model that lost
    its antenna pattern, CFAR or calibrated RCS, moves an attribute's KS by 0.1-0.3."""
    real = measure_real(vod_example, progress=False)
    syn = measure_synthetic(("urban", "intersection"), seeds=3, frames=3, progress=False)
    rows = {r["attribute"]: r for r in compare(real, syn)}
    for key in ("range", "azimuth", "elevation", "rcs"):
        assert rows[key]["ks"] <= 0.15, (key, rows[key]["ks"])
    assert 242 / 1.5 <= rows["points_per_scan"]["synthetic_median"] <= 352 * 1.5
