"""``radsim generate``: export -> load equals the simulator, same bytes for any worker count, chunking
and after an interrupted or killed run (finished frames are not rewritten), stacked radar built with
the VoD pose chain (in memory, equal to reading the files back), exact chain without noise, and
folders radsim did not write are refused."""
from __future__ import annotations

import dataclasses
import hashlib
import json
import os
import re
import shutil
import signal
import subprocess
import sys
import time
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
from radsim.simulator import Simulator

SMALL = dict(scenario="urban", sequences=2, frames=4, seed=3, gap=2, lidar=True, progress=False)
RADAR = dict(scenario="urban", sequences=2, frames=4, seed=3, gap=2, lidar=False, progress=False)  # faster


def tree_bytes(root: Path) -> dict[str, bytes]:
    return {str(p.relative_to(root)): p.read_bytes() for p in sorted(root.rglob("*")) if p.is_file()}


@pytest.fixture(scope="module")
def small(tmp_path_factory):
    out = tmp_path_factory.mktemp("gen") / "ds"
    meta = gen.generate(out, **SMALL)
    return out, meta


@pytest.fixture(scope="module")
def radar_only(tmp_path_factory):
    out = tmp_path_factory.mktemp("gen") / "radar"
    gen.generate(out, **RADAR)
    return out


def _sim(meta, s):
    return gen.sequence_spec(meta, s).make()


def file_stats(root: Path) -> dict[str, tuple[int, int]]:
    """(inode, mtime_ns) of every file: a file rewritten (even with the same bytes) changes them."""
    return {str(p.relative_to(root)): (p.stat().st_ino, p.stat().st_mtime_ns)
            for p in sorted(root.rglob("*")) if p.is_file()}


def checksums(root: Path) -> dict[str, str]:
    return {str(p.relative_to(root)): hashlib.sha256(p.read_bytes()).hexdigest()
            for p in sorted(root.rglob("*")) if p.is_file()}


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


def test_stacks_made_in_memory_equal_stacks_read_back_from_the_files(small):
    """The generator stacks in memory; reading the written scans, calib and pose files back and
    stacking those gives the same bytes (the files print the float64 matrices exactly)."""
    out, meta = small
    rad, pose = out / "radar" / "training", out / "lidar" / "training" / "pose"
    for s in meta["sequences"]:
        history = []
        for number in range(s["first_frame"], s["last_frame"] + 1):
            fid = gen.frame_id(number)
            T_cr, _ = vf.read_calib(rad / "calib" / f"{fid}.txt")
            history.append((number, vf.read_bin(rad / "velodyne" / f"{fid}.bin", vf.RADAR_WIDTH), T_cr,
                            vf.read_pose(pose / f"{fid}.json").T_odom_camera))
            for n in gen.STACKS:
                want = gen.stack_radar(history, n)
                assert gen.stacked_file(out, n, fid).read_bytes() == vf.bin_bytes(want), (fid, n)


class _Forgetful(dict):
    """A process memory of the last unit's scans that keeps nothing: every unit recomputes them."""

    def __setitem__(self, key, value):
        pass


def test_workers_give_identical_bytes(small, tmp_path):
    """Two worker processes, units of 3 frames, write the very same tree as one process."""
    out, _ = small
    other = tmp_path / "w2"
    gen.generate(other, **SMALL, workers=2, chunk=3)
    assert tree_bytes(other) == tree_bytes(out)


def test_chunks_give_identical_bytes(radar_only, tmp_path, monkeypatch):
    """Units of 1 or 3 frames (whose stacks need the scans of the unit before: recomputed
    radar-only, or kept from the unit this process wrote before) write the very same tree."""
    other = tmp_path / "c3"
    gen.generate(other, **RADAR, chunk=3)  # the second unit continues the first in this process
    assert tree_bytes(other) == tree_bytes(radar_only)
    recomputed = []
    monkeypatch.setattr(gen, "_LAST_SCANS", _Forgetful())
    real = Simulator.radar_and_poses
    monkeypatch.setattr(Simulator, "radar_and_poses", lambda sim, j: recomputed.append(j) or real(sim, j))
    other = tmp_path / "c1"
    gen.generate(other, **RADAR, chunk=1)
    assert tree_bytes(other) == tree_bytes(radar_only)
    assert sorted(recomputed) == sorted([i for j in range(4) for i in range(max(0, j - 4), j)] * 2)  # 2 sequences


def test_units_cover_the_frames_in_chunks(tmp_path):
    spec = dict(scenario="urban", sequences=2, frames=10, seed=0, lidar=False, gap=1, split=[1, 0, 0], options={})
    meta = {"generator": spec, "spec": {"scenario": {"preset": "urban"}},
            "sequences": [{"sequence": s, "first_frame": 11 * s, "frames": 10} for s in (0, 1)]}
    one = gen.plan_units(tmp_path, meta, [None, None], slots=1)
    assert [(u.sequence, u.start, u.stop) for u in one] == [(0, 0, 10), (1, 0, 10)]  # whole sequences
    four = gen.plan_units(tmp_path, meta, [None, None], slots=2, chunk=4)
    assert [(u.sequence, u.start, u.stop) for u in four] == [(0, 0, 3), (0, 3, 7), (0, 7, 10),
                                                             (1, 0, 3), (1, 3, 7), (1, 7, 10)]
    assert len({u.key for u in four}) == 2 and all(Path(u.out).is_absolute() for u in four)


class _Interrupt:
    """Raise KeyboardInterrupt (as Ctrl-C) when the ``after``-th frame is about to be staged."""

    def __init__(self, after: int):
        self.after, self.calls, self.real = after, 0, gen._stage_frame

    def __call__(self, *args):
        self.calls += 1
        if self.calls > self.after:
            raise KeyboardInterrupt
        self.real(*args)


def test_resume_after_interruption_gives_identical_bytes_and_keeps_finished_frames(radar_only, tmp_path,
                                                                                      monkeypatch):
    out = radar_only
    part = tmp_path / "ds"
    # units of 2 frames, each made durable when done; Ctrl-C in the third unit
    monkeypatch.setattr(gen, "_stage_frame", _Interrupt(after=5))
    with pytest.raises(KeyboardInterrupt):
        gen.generate(part, chunk=2, **RADAR)
    monkeypatch.undo()
    assert not list(part.rglob(".*.tmp"))  # the interrupted unit removed its temporary files
    done = sorted(p.stem for p in (part / "radar_5frames/training/velodyne").iterdir())
    assert done == ["00000", "00001", "00002", "00003"]  # two whole units; the third left nothing
    # what a kill would leave besides: a temporary file and a frame with only some of its files
    (part / "radar/training/velodyne/.00007.bin.abc123.tmp").write_bytes(b"half")
    (part / "ground_truth/00002.npz").unlink()
    before = file_stats(part)
    gen.generate(part, chunk=2, **RADAR)
    assert tree_bytes(part) == tree_bytes(out)
    after = file_stats(part)
    finished = [k for k in before if any(f"{n:05d}" in k for n in (0, 1, 3))]
    assert len(finished) == 3 * 8 and all(after[k] == before[k] for k in finished)  # not rewritten
    assert all(after[k] == before[k] for k in before if "ImageSets" in k or k == "radsim.json")
    again = file_stats(part)
    gen.generate(part, **RADAR)  # nothing left to do: nothing touched
    assert file_stats(part) == again


def test_cli_ctrl_c_says_a_rerun_resumes_and_leaves_no_partial_file(radar_only, tmp_path, monkeypatch, capsys):
    out = radar_only
    part = tmp_path / "ds"
    monkeypatch.setattr(gen, "_stage_frame", _Interrupt(after=3))
    args = ["generate", "--out", str(part), "--scenario", "urban", "--sequences", "2", "--frames", "4",
            "--seed", "3", "--gap", "2", "--chunk", "2", "--no-lidar", "--no-progress"]
    assert cli_main(args) == 130
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and err[0].startswith("radsim generate: interrupted") and "again to resume" in err[0]
    assert not list(part.rglob(".*.tmp"))
    ref = tree_bytes(out)
    assert all(ref[k] == v for k, v in tree_bytes(part).items())  # every file there is whole
    monkeypatch.undo()
    assert cli_main(args) == 0
    assert tree_bytes(part) == ref


_KILLED_RUN = """
import sys
from radsim.datasets.generate import generate
generate(sys.argv[1], scenario="urban", sequences=1, frames=40, seed=5, lidar=False, chunk=4, progress=False)
"""


def test_a_killed_run_shows_no_partial_file_and_resumes(tmp_path):
    """SIGKILL in the middle of a run (no Python clean-up at all): every file under its final name
    is whole, and a rerun finishes the same bytes as an uninterrupted run."""
    ref = tmp_path / "ref"
    gen.generate(ref, scenario="urban", sequences=1, frames=40, seed=5, lidar=False, chunk=4, progress=False)
    part = tmp_path / "part"
    proc = subprocess.Popen([sys.executable, "-c", _KILLED_RUN, str(part)])
    stacks = part / "radar_5frames/training/velodyne"
    deadline = time.monotonic() + 60
    while time.monotonic() < deadline and proc.poll() is None:
        if stacks.is_dir() and len(list(stacks.iterdir())) >= 8:
            break
        time.sleep(0.01)
    proc.send_signal(signal.SIGKILL)
    proc.wait()
    written = [p for p in part.rglob("*") if p.is_file() and not p.name.endswith(".tmp")]
    assert 0 < len([p for p in written if p.parent == stacks]) < 40, "the kill was meant to land mid-run"
    want = tree_bytes(ref)
    for p in written:
        assert p.read_bytes() == want[str(p.relative_to(part))], p
    gen.generate(part, scenario="urban", sequences=1, frames=40, seed=5, lidar=False, chunk=4, progress=False)
    assert tree_bytes(part) == want


def test_refuses_a_folder_radsim_did_not_write(radar_only, tmp_path, capsys):
    """A VoD tree without radsim.json (as real VoD: here a generated one with it removed, so the
    test needs no real data) is never written into; nor is the working folder (--out ''); each with
    one line naming the option and the folder."""
    fake = tmp_path / "fakevod"
    shutil.copytree(radar_only, fake)
    (fake / "radsim.json").unlink()
    before = checksums(fake)
    assert cli_main(["generate", "--out", str(fake), "--frames", "5", "--no-lidar", "--no-progress"]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and err[0].startswith(f"radsim generate: --out {fake}: folder is not empty and has no radsim.json")
    assert checksums(fake) == before
    assert cli_main(["generate", "--out", "", "--frames", "5", "--no-progress"]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and err[0].startswith("radsim generate: --out '': an empty path")
    afile = tmp_path / "afile"
    afile.write_text("x")
    assert cli_main(["generate", "--out", str(afile), "--frames", "5", "--no-progress"]) == 2
    assert capsys.readouterr().err.strip() == f"radsim generate: --out {afile}: is a file, not a folder"
    empty = tmp_path / "empty"
    empty.mkdir()
    gen.generate(empty, scenario="straight", frames=2, lidar=False, progress=False)  # an empty folder is fine
    assert (empty / "radsim.json").is_file()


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
    assert "--frames must be >= 1, got 0" in capsys.readouterr().err
    assert cli_main(["generate", "--out", str(tmp_path / "x"), "--option", "bad", "--no-progress"]) == 2
    assert "--option expects KEY=JSON, got 'bad'" in capsys.readouterr().err
    assert cli_main(["generate", "--frames", "3"]) == 2  # --out is required: never a default folder
    assert "the following arguments are required: --out" in capsys.readouterr().err
    assert cli_main(["generate", "--out", str(tmp_path / "x"), "--address", "auto", "--no-progress"]) == 2
    assert "--address only applies to --engine ray" in capsys.readouterr().err
    assert cli_main(["generate", "--out", str(tmp_path / "x"), "--option", "1x=2", "--no-progress"]) == 2
    assert "--option expects KEY=JSON, got '1x=2'" in capsys.readouterr().err
    assert not (tmp_path / "x").exists()
    # --option values are JSON, or a bare word when they are not; --split takes three fractions
    assert gen._parse_options(["timing={\"radar_jitter_s\": 0.002}", "raycaster=embree", "lidar_noise=0.5"]) == \
        {"timing": {"radar_jitter_s": 0.002}, "raycaster": "embree", "lidar_noise": 0.5}
    out = tmp_path / "y"
    assert cli_main(["generate", "--out", str(out), "--scenario", "straight", "--sequences", "2", "--frames", "1",
                     "--gap", "1", "--seed", "4", "--split", "0,1,1", "--no-lidar", "--no-progress"]) == 0
    meta = json.loads((out / "radsim.json").read_text())
    assert meta["generator"] == {"scenario": "straight", "sequences": 2, "frames": 1, "seed": 4, "lidar": False,
                                 "gap": 1, "split": [0.0, 1.0, 1.0], "options": {}, "spec_file": None}
    assert [s["split"] for s in meta["sequences"]] == ["train", "val"]
    assert capsys.readouterr().out.strip().splitlines()[-1] == f"wrote 2 frames in 2 sequences to {out}"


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


def test_truth_sidecar_bytes_equal_zipfiles(small):
    """The sidecar is packed by hand for speed: the same bytes as Python's zipfile writes, and
    np.load reads it back exactly (radar-only and lidar frames, an empty object list)."""
    from radsim.datasets import truth_io

    out, meta = small
    sim = _sim(meta, 0)
    truths = [sim.frame(j).truth for j in (0, 3)]
    truths.append(dataclasses.replace(truths[0], objects=truth_io.ObjectStates(
        **{f.name: getattr(truths[0].objects, f.name)[:0] for f in dataclasses.fields(truth_io.ObjectStates)})))
    for truth in truths:
        raw = truth_io.truth_bytes(truth)
        assert raw == truth_io.truth_bytes_zipfile(truth)
        path = out.parent / "t.npz"
        path.write_bytes(raw)
        back = truth_io.load_truth(path)
        np.testing.assert_array_equal(back.radar_true_xyz, truth.radar_true_xyz)
        np.testing.assert_array_equal(back.lidar_point_time, truth.lidar_point_time)
        assert len(back.objects.track_id) == len(truth.objects.track_id)


# ------------------------------------------------------------------------------ arguments and planning
@pytest.mark.parametrize("kwargs, problem", [
    (dict(sequences=0), "sequences must be an integer >= 1, got 0"),
    (dict(sequences=1.5), "sequences must be an integer >= 1, got 1.5"),
    (dict(frames=0), "frames must be an integer >= 1, got 0"),
    (dict(workers=0), "workers must be an integer >= 1, got 0"),
    (dict(gap=0), "gap must be an integer >= 1, got 0"),
    (dict(seed=-1), "seed must be an integer >= 0, got -1"),
    (dict(chunk=0), "chunk must be an integer >= 1 (frames per work unit), got 0"),
    (dict(chunk=2.5), "chunk must be an integer >= 1 (frames per work unit), got 2.5"),
    (dict(split=(0.5, -0.1, 0.6)), "split fractions must be three non-negative numbers"),
    (dict(split=(0, 0, 0)), "split fractions must be three non-negative numbers"),
    (dict(split=(1, 1)), "split fractions must be three non-negative numbers"),
    (dict(odometry=object()), "simulator options must be JSON-able to be recorded in radsim.json"),
])
def test_bad_arguments_are_refused_before_anything_is_written(tmp_path, kwargs, problem):
    out = tmp_path / "ds"
    args = dict(scenario="straight", frames=2, lidar=False, progress=False)
    args.update(kwargs)
    with pytest.raises(ValueError, match=re.escape(problem)):
        gen.generate(out, **args)
    assert not out.exists()
    # the smallest allowed values are fine (seed 0, one sequence, one frame, gap 1, chunk 1)
    if "chunk" in kwargs:
        gen.generate(out, scenario="straight", frames=1, seed=0, gap=1, chunk=1, lidar=False, progress=False)
        assert (out / "radar/training/velodyne/00000.bin").is_file()


def test_split_rounds_half_up_and_keeps_one_train_sequence():
    """round(f n) half up for val and test (0.15 x 10 = 1.5 -> 2; 0.25 x 10 = 2.5 -> 3), train the
    rest; with too few sequences val or test give way (test first, unless val is larger) so that one
    train sequence remains."""
    assert gen.split_sequences(10) == ["train"] * 5 + ["val"] * 2 + ["test"] * 3
    assert gen.split_sequences(3, (1, 1, 1)) == ["train", "val", "test"]
    assert gen.split_sequences(2, (0, 1, 1)) == ["train", "val"]  # val 1, test 1: test gives way on a tie
    assert gen.split_sequences(1, (0, 1, 3)) == ["train"]
    assert gen.split_sequences(2, (0, 3, 1)) == ["train", "val"]  # val (2) is larger: it gives way
    assert gen.split_sequences(4, (2, 1, 1)) == ["train", "train", "val", "test"]  # scale-free fractions


def test_default_units_balance_the_slots(tmp_path):
    """No chunk given: one unit per sequence on one slot; on more slots units of
    max(50, ceil(total / (6 slots))) frames (so about 6 per slot, none under 50)."""
    def meta(frames):
        spec = dict(scenario="urban", sequences=2, frames=frames, seed=0, lidar=False, gap=1, split=[1, 0, 0],
                    options={})
        return {"generator": spec, "spec": {"scenario": {"preset": "urban"}},
                "sequences": [{"sequence": s, "first_frame": (frames + 1) * s, "frames": frames} for s in (0, 1)]}

    sizes = lambda m, **kw: [u.stop - u.start for u in gen.plan_units(tmp_path, m, [None, None], **kw)]  # noqa: E731
    assert sizes(meta(300), slots=1) == [300, 300]
    # 2 slots: ceil(1800 / 12) = 150 frames a unit
    assert sizes(meta(900), slots=2) == [150] * 12
    # ceil(600 / 12) = 50; 8 slots: ceil(600 / 48) = 13 -> at least 50 frames a unit
    assert sizes(meta(300), slots=2) == sizes(meta(300), slots=8) == [50] * 12
    # nearly equal chunks: 300 frames in units of about 70 -> 5 units of 60
    assert sizes(meta(300), slots=1, chunk=70) == [60] * 10


def test_runs_never_share_cached_simulators(tmp_path, monkeypatch):
    """Each generate call names its simulators with its own run token, so a long-lived worker (a
    Ray cluster's) builds the scenes of a second, identical run again rather than serving them from
    the first run's cache; within a run, the first pass and the units use the same names."""
    from radsim import parallel

    keys = []
    real = parallel.cached_simulator
    monkeypatch.setattr(parallel, "cached_simulator", lambda spec, key: keys.append(key) or real(spec, key))
    runs = []
    for name in ("a", "b"):
        keys.clear()
        gen.generate(tmp_path / name, scenario="straight", frames=3, seed=0, lidar=False, progress=False)
        runs.append(set(keys))
    assert all(len(k) == 1 for k in runs)  # one sequence: one name for the first pass and the unit
    assert runs[0] != runs[1]
    assert tree_bytes(tmp_path / "a") == tree_bytes(tmp_path / "b")


def test_resume_errors_and_unit_callbacks(tmp_path):
    """A radsim.json that is not JSON, or not an object, cannot be resumed (named); every unit that
    was written is reported to on_unit with the frames it wrote, a unit already complete with 0.
    The folder's missing parents are made."""
    out = tmp_path / "new" / "deeper" / "ds"
    seen = []
    meta = gen.generate(out, scenario="straight", frames=3, seed=0, chunk=2, lidar=False, progress=False,
                        on_unit=lambda result, where: seen.append((result.start, result.stop, result.written)))
    assert sorted(seen) == [(0, 2, 2), (2, 3, 1)]  # 3 frames in 2 units: bounds round(k 3 / 2) = 0, 2, 3
    assert isinstance(meta, dict) and meta["generator"]["frames"] == 3
    seen.clear()
    (out / "radar_5frames/training/velodyne/00001.bin").unlink()  # the first unit is incomplete
    gen.generate(out, scenario="straight", frames=3, seed=0, chunk=2, lidar=False, progress=False,
                 on_unit=lambda result, where: seen.append((result.start, result.stop, result.written)))
    assert seen == [(0, 2, 1)]  # only the incomplete unit runs, and writes only its missing frame
    good = (out / "radsim.json").read_text()
    for text, problem in (("{", "cannot resume: existing radsim.json is not JSON"),
                          ("[1]", "holds a different dataset (radsim.json differs in everything)")):
        (out / "radsim.json").write_text(text)
        with pytest.raises(VodFormatError, match=re.escape(problem)):
            gen.generate(out, scenario="straight", frames=3, seed=0, chunk=2, lidar=False, progress=False)
    (out / "radsim.json").write_text(good)
    # a leftover temporary file of a killed run is removed when the run resumes, and only it
    stale = out / "lidar/training/pose/.00001.json.x1y2.tmp"
    stale.write_text("half")
    keep = out / "lidar/training/pose/.notes"
    keep.write_text("mine")
    assert gen._remove_stale_temp_files(out) == 1 and not stale.exists() and keep.exists()
