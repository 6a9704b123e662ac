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


def _one_clip_of_the_real_frames(src: Path, dst: Path) -> list[np.ndarray]:
    """The three real frames renumbered 00100-00102 (one clip), with odometry poses composed from
    frame 00549's by a known step (1.2 m forward along the camera's z, 2 deg of yaw about its y):
    real scans, real calibration and labels, and a pose chain whose answer is known.
    Returns the ``T_odom_camera`` written for each frame."""
    import json
    import shutil

    from radsim.geometry import make_T
    from scipy.spatial.transform import Rotation

    real = ["00549", "01047", "01201"]
    T0 = np.array(json.loads((src / "lidar/training/pose/00549.json").read_text().splitlines()[0])["odomToCamera"]).reshape(4, 4)
    step = make_T(Rotation.from_euler("y", 2.0, degrees=True).as_matrix(), [0.0, 0.0, 1.2])
    poses = []
    for k, fid in enumerate(real):
        new = f"{100 + k:05d}"
        for sub, ext in [("radar/training/calib", "txt"), ("radar/training/velodyne", "bin"),
                         ("lidar/training/calib", "txt"), ("lidar/training/label_2", "txt")]:
            (dst / sub).mkdir(parents=True, exist_ok=True)
            shutil.copyfile(src / sub / f"{fid}.{ext}", dst / sub / f"{new}.{ext}")
        (dst / "lidar/training/velodyne").mkdir(parents=True, exist_ok=True)
        (dst / "lidar/training/velodyne" / f"{new}.bin").symlink_to(src / "lidar/training/velodyne" / f"{fid}.bin")
        lines = (src / "lidar/training/pose" / f"{fid}.json").read_text().splitlines()
        T = T0 @ np.linalg.matrix_power(step, k)
        lines[0] = json.dumps({"odomToCamera": T.reshape(-1).tolist()})
        (dst / "lidar/training/pose").mkdir(parents=True, exist_ok=True)
        (dst / "lidar/training/pose" / f"{new}.json").write_text("\n".join(lines) + "\n")
        poses.append(T)
    return poses


def test_accumulate_cli_accumulates_real_scans_along_the_pose_chain(vod_example, tmp_path):
    """A real multi-scan accumulation: em-p + none moves each past scan into the newest radar frame
    by the odometry chain, ``inv(T_odom_radar(j)) T_odom_radar(k)`` with ``T_odom_radar = T_odom_camera
    T_camera_radar`` (each frame's own calibration). Checked point by point through the provenance
    files, to the float32 output (coordinates < 100 m: half an ulp is < 4e-6 m); the other columns
    are the source's, and the time column is minus the scan's age in frames (VoD's radar_5frames)."""
    from radsim.datasets.vod import VodDataset
    from radsim.geometry import apply_T, inv_T

    data = tmp_path / "data"
    _one_clip_of_the_real_frames(vod_example, data)
    src = VodDataset(data)
    assert [c.indices for c in src.sequences()] == [[0, 1, 2]]  # one clip of three
    out = tmp_path / "acc"
    assert main(["accumulate", "--data", str(data), "--ego", "em-p", "--dyn", "none", "--scans", "5",
                 "--out", str(out)]) == 0
    ds = VodDataset(out, radar="radar_5frames")
    W = [src[k].observation.poses.T_odom_camera @ src[k].observation.calib.T_camera_radar for k in range(3)]
    ids = {int(f): k for k, f in enumerate(src.frame_ids)}
    for j in range(3):
        acc = ds[j].radar
        prov = np.load(out / "radar_5frames" / "training" / "provenance" / f"{ds.frame_ids[j]}.npz")
        k = np.array([ids[int(f)] for f in prov["frame_id"]])
        assert sorted(set(k.tolist())) == list(range(j + 1))  # every scan up to this one
        assert len(acc) == sum(len(src[i].radar) for i in range(j + 1))
        for i in range(j + 1):
            sel = k == i
            rows = src[i].radar[prov["point"][sel]]
            assert sorted(prov["point"][sel].tolist()) == list(range(len(src[i].radar)))  # each point once
            expect = apply_T(inv_T(W[j]) @ W[i], rows[:, :3].astype(np.float64))
            np.testing.assert_allclose(acc[sel, :3], expect, atol=1e-5)
            np.testing.assert_array_equal(acc[sel, 3:6], rows[:, 3:6])
            np.testing.assert_array_equal(acc[sel, 6], -(j - i))
            if i < j:  # 1.2 m and 2 deg per frame: the older scans really moved
                assert np.median(np.linalg.norm(acc[sel, :3] - rows[:, :3], axis=1)) > 1.0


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
