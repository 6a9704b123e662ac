"""``radsim generate``: export -> load equals the simulator, same bytes for any worker count and
after an interrupted run, stacked radar built with the VoD pose chain, exact chain without noise."""
from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pytest

from radsim.cli import main as cli_main
from radsim.datasets import generate as gen
from radsim.datasets import vod_files as vf
from radsim.datasets.vod import VodDataset
from radsim.datasets.vod_files import VodFormatError
from radsim.frame import VOD_CLASSES
from radsim.geometry import inv_T

SMALL = dict(scenario="urban", sequences=2, frames=4, seed=3, gap=2, lidar=True, progress=False)


def tree_bytes(root: Path) -> dict[str, bytes]:
    return {str(p.relative_to(root)): p.read_bytes() for p in sorted(root.rglob("*")) if p.is_file()}


@pytest.fixture(scope="module")
def small(tmp_path_factory):
    out = tmp_path_factory.mktemp("gen") / "ds"
    meta = gen.generate(out, **SMALL)
    return out, meta


def _sim(meta, s):
    spec = dict(meta["generator"])
    return gen._simulator(spec, s)


def test_layout_and_metadata(small):
    out, meta = small
    assert [(s["first_frame"], s["last_frame"], s["split"]) for s in meta["sequences"]] == [(0, 3, "train"), (6, 9, "test")]
    ids = [f"{n:05d}" for n in (0, 1, 2, 3, 6, 7, 8, 9)]
    for sub, suffix in (("lidar/training/velodyne", ".bin"), ("lidar/training/calib", ".txt"),
                        ("lidar/training/label_2", ".txt"), ("lidar/training/pose", ".json"),
                        ("radar/training/velodyne", ".bin"), ("radar/training/calib", ".txt"),
                        ("radar_3frames/training/velodyne", ".bin"), ("radar_5frames/training/velodyne", ".bin"),
                        ("ground_truth", ".npz")):
        assert sorted(p.name for p in (out / sub).iterdir()) == [i + suffix for i in ids], sub
    for tree in ("lidar", "radar", "radar_3frames", "radar_5frames"):
        assert (out / tree / "ImageSets/train.txt").read_text() == "00000\n00001\n00002\n00003\n"
        assert (out / tree / "ImageSets/val.txt").read_text() == ""
        assert (out / tree / "ImageSets/test.txt").read_text() == "00006\n00007\n00008\n00009\n"
    on_disk = json.loads((out / "radsim.json").read_text())
    assert on_disk == meta and on_disk["generator"]["seed"] == 3
    assert on_disk["sequences"][1]["config"]["sequence"] == 1 and on_disk["sequences"][0]["config"]["seed"] == 3
    # the devkit's line-position parsers: line 3 P2, line 6 Tr; 16 label fields; 3 pose lines
    calib = (out / "radar/training/calib/00001.txt").read_text().split("\n")
    assert calib[2].startswith("P2: ") and calib[5].startswith("Tr_velo_to_cam: ") and len(calib[5].split(" ")) == 13
    labels = (out / "lidar/training/label_2/00001.txt").read_text()
    assert labels and all(len(ln.split(" ")) == 16 for ln in labels.splitlines())
    assert len((out / "lidar/training/pose/00001.json").read_text().split("\n")) == 3
    assert not list(out.rglob(".*.tmp"))


def test_export_then_load_equals_simulator(small):
    out, meta = small
    ds = VodDataset(out)
    assert [c.indices for c in ds.sequences()] == [[0, 1, 2, 3], [4, 5, 6, 7]]
    for s in (0, 1):
        sim = _sim(meta, s)
        for j in range(len(sim)):
            want, got = sim.frame(j), ds[4 * s + j]
            a, b = want.observation, got.observation
            assert (b.sequence, b.index, b.frame_id) == (s, j, f"{6 * s + j:05d}")
            assert b.timestamp == a.timestamp and b.radar_timestamp == a.radar_timestamp
            np.testing.assert_array_equal(b.radar, a.radar)  # float32 on both sides: bit-exact
            np.testing.assert_array_equal(b.lidar, a.lidar)
            for name in ("T_camera_radar", "T_camera_lidar", "P2"):
                np.testing.assert_array_equal(getattr(b.calib, name), getattr(a.calib, name))
            for name in ("T_odom_camera", "T_map_camera", "T_utm_camera"):
                np.testing.assert_array_equal(getattr(b.poses, name), getattr(a.poses, name))
            assert len(a.labels) > 0
            np.testing.assert_array_equal(b.labels.cls, a.labels.cls)
            np.testing.assert_array_equal(b.labels.track_id, a.labels.track_id)
            # through the camera frame and back: float64 rounding only
            np.testing.assert_allclose(b.labels.center, a.labels.center, atol=1e-9)
            np.testing.assert_allclose(b.labels.size, a.labels.size, atol=1e-12)
            np.testing.assert_allclose(vf._wrap(b.labels.yaw - a.labels.yaw), 0, atol=1e-9)
            for name in ("radar_capture_time", "T_world_radar", "radar_velocity", "radar_angular_velocity",
                         "radar_instance", "radar_true_xyz", "radar_body_xyz", "lidar_time", "T_world_lidar",
                         "lidar_instance", "T_world_ego"):
                np.testing.assert_array_equal(getattr(got.truth, name), getattr(want.truth, name), err_msg=name)
            for name in ("track_id", "cls", "size", "T_world_object", "velocity", "angular_velocity"):
                np.testing.assert_array_equal(getattr(got.truth.objects, name), getattr(want.truth.objects, name))


def test_stacked_radar_uses_the_pose_chain_within_a_sequence(small):
    out, _ = small
    single = VodDataset(out, lidar=False)
    five = VodDataset(out, radar="radar_5frames", lidar=False)
    three = VodDataset(out, radar="radar_3frames", lidar=False)
    for i in range(len(single)):
        seq_index = single[i].index
        stack = five[i].radar
        times = np.unique(stack[:, 6])
        # never across the sequence boundary: fewer scans at a sequence start
        assert list(times) == list(range(-min(seq_index, 4), 1))
        assert len(three[i].radar) == sum(len(single[i - k].radar) for k in range(min(seq_index, 2) + 1))
        for k in range(min(seq_index, 4) + 1):
            old, new = single[i - k], single[i]
            T = (np.linalg.inv(new.calib.T_camera_radar) @ np.linalg.inv(new.poses.T_odom_camera)
                 @ old.poses.T_odom_camera @ old.calib.T_camera_radar)
            part = stack[stack[:, 6] == -k]
            want = old.radar[:, :3].astype(np.float64) @ T[:3, :3].T + T[:3, 3]
            # one float32 rounding of the stored coordinates (relative 6e-8)
            np.testing.assert_allclose(part[:, :3], want, rtol=2e-7, atol=1e-6)
            np.testing.assert_array_equal(part[:, 3:6], old.radar[:, 3:6])
        assert np.all(np.diff(stack[:, 6]) <= 0)  # newest scan first


def test_workers_give_identical_bytes(small, tmp_path):
    out, _ = small
    other = tmp_path / "ds"
    gen.generate(other, workers=2, **SMALL)
    assert tree_bytes(other) == tree_bytes(out)


def test_resume_after_interruption_gives_identical_bytes(small, tmp_path, monkeypatch):
    out, _ = small
    part = tmp_path / "ds"
    real_write, calls = gen.write_frame, []

    def interrupted(*args):
        if len(calls) == 5:
            raise KeyboardInterrupt  # as Ctrl-C after five frames
        calls.append(args)
        real_write(*args)

    monkeypatch.setattr(gen, "write_frame", interrupted)
    with pytest.raises(KeyboardInterrupt):
        gen.generate(part, **SMALL)
    monkeypatch.setattr(gen, "write_frame", real_write)
    assert not (part / "radar_3frames/training/velodyne").exists()
    # what a kill would leave: a temporary file and a frame with only some of its files
    (part / "radar/training/velodyne/.00001.bin.abc123.tmp").write_bytes(b"half")
    (part / "ground_truth/00002.npz").unlink()
    gen.generate(part, **SMALL)
    assert tree_bytes(part) == tree_bytes(out)


def test_resume_refuses_a_different_dataset(small, tmp_path):
    out = tmp_path / "ds"
    gen.generate(out, scenario="urban", sequences=1, frames=2, seed=0, lidar=False, progress=False)
    with pytest.raises(VodFormatError, match=r"radsim.json: cannot resume: .* differs in generator, sequences"):
        gen.generate(out, scenario="urban", sequences=1, frames=2, seed=1, lidar=False, progress=False)


def test_cli_zero_odometry_pose_chain_is_exact(tmp_path):
    """With exact odometry the VoD chain T_rj_ri from the pose files is the true radar motion
    between the pose times (delivery ticks = lidar times here): inv(T_w_r(j)) T_w_r(i)."""
    out = tmp_path / "ds"
    rc = cli_main(["generate", "--scenario", "urban", "--frames", "4", "--seed", "1", "--out", str(out),
                   "--no-lidar", "--odometry", "none", "--no-progress"])
    assert rc == 0
    ds = VodDataset(out, lidar=False)
    frames = list(ds)
    assert json.loads((out / "radsim.json").read_text())["generator"]["options"] == {"odometry": "none"}
    for i in range(1, len(frames)):
        for k in range(i):
            fi, fj = frames[k], frames[i]
            chain = (np.linalg.inv(fj.calib.T_camera_radar) @ np.linalg.inv(fj.poses.T_odom_camera)
                     @ fi.poses.T_odom_camera @ fi.calib.T_camera_radar)
            T_lr = inv_T(fj.calib.T_camera_lidar) @ fj.calib.T_camera_radar
            Twr_i, Twr_j = fi.truth.T_world_lidar @ T_lr, fj.truth.T_world_lidar @ T_lr
            truth = inv_T(Twr_j) @ Twr_i
            np.testing.assert_allclose(chain, truth, atol=1e-9)
            assert np.linalg.norm(truth[:3, 3]) > 0.3 * (i - k)  # the car moves (> 3 m/s)


def test_cli_rejects_bad_arguments(tmp_path, capsys):
    assert cli_main(["generate", "--out", str(tmp_path / "x"), "--frames", "0", "--no-progress"]) == 2
    assert "frames must be an integer >= 1" in capsys.readouterr().err
    assert cli_main(["generate", "--out", str(tmp_path / "x"), "--option", "bad", "--no-progress"]) == 2


def test_split_sequences():
    assert gen.split_sequences(1) == ["train"]
    assert gen.split_sequences(2) == ["train", "test"]
    assert gen.split_sequences(4) == ["train", "train", "val", "test"]
    assert gen.split_sequences(20).count("train") == 12


def test_devkit_parsers_read_the_written_files(small):
    """The exact expressions of the VoD devkit (FrameTransformMatrix, FrameLabels) on our files."""
    out, _ = small
    ds = VodDataset(out, lidar=False)
    f = ds[2]
    fid = f.observation.frame_id
    for sensor, T in (("radar", f.calib.T_camera_radar), ("lidar", f.calib.T_camera_lidar)):
        with open(out / sensor / "training/calib" / f"{fid}.txt") as fh:
            lines = fh.readlines()
        intrinsic = np.array(lines[2].strip().split(" ")[1:], dtype=np.float32).reshape(3, 4)
        extrinsic = np.array(lines[5].strip().split(" ")[1:], dtype=np.float32).reshape(3, 4)
        np.testing.assert_array_equal(intrinsic, f.calib.P2.astype(np.float32))
        np.testing.assert_array_equal(extrinsic, T[:3].astype(np.float32))
    jsons = [json.loads(line) for line in open(out / "lidar/training/pose" / f"{fid}.json")]
    np.testing.assert_array_equal(np.array(jsons[0]["odomToCamera"]).reshape(4, 4), f.poses.T_odom_camera)
    np.testing.assert_array_equal(np.array(jsons[2]["UTMToCamera"]).reshape(4, 4), f.poses.T_utm_camera)
    with open(out / "lidar/training/label_2" / f"{fid}.txt") as fh:
        raw = fh.readlines()
    assert len(raw) == len(f.labels)
    for line in raw:
        label, _, _, _, _, _, _, _, h, w, l, x, y, z, rot, score = line.split()
        assert label in VOD_CLASSES and float(score) == 1.0
        assert min(float(h), float(w), float(l)) > 0 and np.isfinite([float(v) for v in (x, y, z, rot)]).all()
