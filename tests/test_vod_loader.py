"""VodDataset on the real example frames, on generated trees (splits, stacks, clips, broken
trees and radsim.json), and the truth sidecar attached to frames (its format: test_truth_io.py)."""
from __future__ import annotations

import json
import re
import shutil

import numpy as np
import pytest

from radsim.datasets import vod_files as vf
from radsim.datasets.truth_io import save_truth
from radsim.datasets.vod import VodDataset
from radsim.datasets.vod_files import VodFormatError
from radsim.sensors.rig import VOD_T_CAMERA_LIDAR, VOD_T_CAMERA_RADAR
from test_truth_io import assert_truth_equal, make_truth

REAL_IDS = ["00549", "01047", "01201"]


@pytest.fixture
def vod_copy(vod_example, tmp_path):
    """A writable copy of the real example tree without the (large) lidar scans."""
    dst = tmp_path / "vod"
    shutil.copytree(vod_example, dst, ignore=shutil.ignore_patterns("*.md"))
    shutil.rmtree(dst / "lidar" / "training" / "velodyne")
    for p in dst.rglob("*"):
        p.chmod(0o755 if p.is_dir() else 0o644)
    return dst


def test_real_tree(vod_example):
    ds = VodDataset(vod_example)
    assert len(ds) == 3 and ds.frame_ids == REAL_IDS
    # frame numbers jump: three clips of one frame each, index 0, timestamp 0
    clips = ds.sequences()
    assert [c.indices for c in clips] == [[0], [1], [2]]
    counts = {"00549": 322, "01047": 352, "01201": 242}
    for i, frame in enumerate(ds):
        obs = frame.observation
        assert obs.frame_id == REAL_IDS[i] and obs.sequence == i and obs.index == 0 and obs.timestamp == 0.0
        assert obs.radar.shape == (counts[obs.frame_id], 7) and obs.radar.dtype == np.float32
        assert obs.lidar.shape[1] == 4 and len(obs.lidar) > 160_000
        np.testing.assert_array_equal(obs.calib.T_camera_radar, VOD_T_CAMERA_RADAR)
        np.testing.assert_array_equal(obs.calib.T_camera_lidar, VOD_T_CAMERA_LIDAR)
        assert ds.has_labels(i) and len(obs.labels) > 10
        assert frame.truth is None
        # labelled objects lie in the camera view ahead of the radar, within VoD's 50 m
        assert np.all(obs.labels.center[:, 0] > 0) and np.all(np.linalg.norm(obs.labels.center, axis=1) < 55)
    with pytest.raises(IndexError):
        ds[3]
    assert ds[-1].observation.frame_id == "01201"


def test_real_labels_match_file_conversion(vod_example):
    ds = VodDataset(vod_example, lidar=False)
    f = ds[0]
    kitti = vf.read_labels(vod_example / "lidar/training/label_2/00549.txt")
    L = vf.kitti_to_labels(kitti, VOD_T_CAMERA_RADAR, VOD_T_CAMERA_LIDAR)
    np.testing.assert_array_equal(f.labels.center, L.center)
    np.testing.assert_array_equal(f.labels.cls, kitti.cls)
    assert f.lidar is None


def test_clip_split_by_frame_gap_and_pose_jump(vod_copy):
    """Renumber the three real frames consecutively: poses (different drives) still split them;
    with an enormous jump threshold they form one clip with 0.1 s frames."""
    for sub in ("lidar/training/calib", "lidar/training/label_2", "lidar/training/pose",
                "radar/training/calib", "radar/training/velodyne"):
        folder = vod_copy / sub
        for n, fid in enumerate(REAL_IDS):
            src = next(folder.glob(f"{fid}.*"))
            src.rename(folder / f"{n:05d}{src.suffix}")
    ds = VodDataset(vod_copy, lidar=False)
    assert ds.frame_ids == ["00000", "00001", "00002"]
    assert [c.indices for c in ds.sequences()] == [[0], [1], [2]]
    one = VodDataset(vod_copy, lidar=False, pose_jump=1e9)
    assert [c.indices for c in one.sequences()] == [[0, 1, 2]]
    assert [(f.sequence, f.index, f.timestamp) for f in one] == [(0, 0, 0.0), (0, 1, 0.1), (0, 2, 0.2)]


# ------------------------------------------------------------------------------ generated trees
# The loader's behaviour on a well-formed or broken tree needs no real data: a small tree written by
# `radsim generate` (two sequences of six frames, numbers 00000-00005 and 00009-00014, the first
# in ImageSets train, the second in test) runs in any clone.
GEN_IDS = [f"{n:05d}" for n in (*range(0, 6), *range(9, 15))]


@pytest.fixture(scope="session")
def _generated(tmp_path_factory):
    from radsim.datasets.generate import generate

    root = tmp_path_factory.mktemp("generated") / "tree"
    generate(root, scenario="straight", sequences=2, frames=6, gap=3, lidar=False, progress=False)
    return root


@pytest.fixture
def tree(_generated, tmp_path):
    """A writable copy of the generated tree."""
    dst = tmp_path / "tree"
    shutil.copytree(_generated, dst)
    return dst


def test_unlabelled_frame_and_splits(tree):
    (tree / "lidar/training/label_2/00001.txt").unlink()
    ds = VodDataset(tree, lidar=False)
    assert ds.frame_ids == GEN_IDS
    assert [ds.has_labels(i) for i in range(3)] == [True, False, True]
    assert len(ds[1].labels) == 0
    # the generator's split files (lidar/ImageSets, as VoD): by sequence
    assert VodDataset(tree, lidar=False, split="train").frame_ids == GEN_IDS[:6]
    assert VodDataset(tree, lidar=False, split="test").frame_ids == GEN_IDS[6:]
    assert VodDataset(tree, lidar=False, split="val").frame_ids == []  # round(0.15 * 2) = 0 sequences
    # a hand-written list: any order, duplicates read once, frames in number order
    (tree / "lidar/ImageSets/val.txt").write_text("00010\n00001\n\n00010\n")
    val = VodDataset(tree, lidar=False, split="val")
    assert val.frame_ids == ["00001", "00010"]
    assert [(f.sequence, f.timestamp) for f in val] == [(0, 0.1), (1, 0.1)]  # from radsim.json


@pytest.mark.parametrize("content, problem", [
    ("00001\nabc\n", "val.txt: not a 5-digit frame id: 'abc'"),
    ("00001\n00099\n00098\n", "val.txt: 2 listed frames have no radar file, e.g. 00099"),
    (None, "val.txt: missing file"),
])
def test_split_file_errors_name_the_file(tree, content, problem):
    path = tree / "lidar/ImageSets/val.txt"
    if content is None:
        path.unlink()
    else:
        path.write_text(content)
    with pytest.raises(VodFormatError, match=re.escape(problem)):
        VodDataset(tree, lidar=False, split="val")
    with pytest.raises(ValueError, match="split must be None or one of"):
        VodDataset(tree, split="dev")


def test_stacked_radar_folder(tree):
    """radar_5frames is read from its own folder, with the radar calib of radar/ (it has none)."""
    assert not (tree / "radar_5frames/training/calib").exists()
    ds, single = VodDataset(tree, radar="radar_5frames", lidar=False), VodDataset(tree, lidar=False)
    assert ds.frame_ids == single.frame_ids
    for i in range(len(ds)):
        fid = ds.frame_ids[i]
        np.testing.assert_array_equal(ds[i].radar, vf.read_bin(tree / f"radar_5frames/training/velodyne/{fid}.bin", 7))
        np.testing.assert_array_equal(ds[i].calib.T_camera_radar, single[i].calib.T_camera_radar)
    # 00005 holds the scans of 00001..00005, newest first; 00009 starts a sequence: its own scan only
    five = ds[5].radar
    assert len(five) == sum(len(single[i].radar) for i in range(1, 6))
    assert np.unique(five[:, 6]).tolist() == [-4.0, -3.0, -2.0, -1.0, 0.0] and np.all(np.diff(five[:, 6]) <= 0)
    # the newest scan moved into its own frame: identity up to float64 rounding, then float32 (2 ulp at 100 m)
    np.testing.assert_allclose(five[:len(single[5].radar)], single[5].radar, rtol=0, atol=2e-5)
    np.testing.assert_allclose(ds[6].radar, single[6].radar, rtol=0, atol=2e-5)


def test_clips_from_frame_gaps_and_pose_jumps_without_radsim_json(tree):
    """Without radsim.json (real VoD) a clip ends where the frame number jumps or the camera
    jumps by more than pose_jump (5 m; 10 Hz frames of a car move < 3 m)."""
    (tree / "radsim.json").unlink()
    ds = VodDataset(tree, lidar=False)
    assert [c.indices for c in ds.sequences()] == [list(range(6)), list(range(6, 12))]  # 00005 -> 00009
    assert [(f.sequence, f.index, f.timestamp) for f in (ds[0], ds[5], ds[6])] == [(0, 0, 0.0), (0, 5, 0.5),
                                                                                   (1, 0, 0.0)]
    for n in (3, 4, 5):  # move the camera of frames 00003-00005 100 m: a pose jump after 00002
        path = tree / f"lidar/training/pose/{n:05d}.json"
        p = vf.read_pose(path)
        T = p.T_odom_camera.copy()
        T[0, 3] += 100.0
        vf.write_pose(path, type(p)(T, p.T_map_camera, p.T_utm_camera))
    assert [c.indices for c in VodDataset(tree, lidar=False).sequences()] == [[0, 1, 2], [3, 4, 5], list(range(6, 12))]
    one = VodDataset(tree, lidar=False, pose_jump=1e9)
    assert [c.indices for c in one.sequences()] == [list(range(6)), list(range(6, 12))]
    # one missing frame number (00011 of 00009..00014) is a jump of 2: a new clip
    for folder, suffix in (("radar/training/velodyne", ".bin"), ("radar/training/calib", ".txt"),
                           ("lidar/training/calib", ".txt"), ("lidar/training/pose", ".json")):
        (tree / folder / f"00011{suffix}").unlink()
    assert [c.indices for c in one.sequences()] == [list(range(6)), list(range(6, 12))]  # built once, kept
    assert [c.indices for c in VodDataset(tree, lidar=False, pose_jump=1e9).sequences()] == \
        [list(range(6)), [6, 7], [8, 9, 10]]


def test_missing_files_are_named(tree):
    with pytest.raises(VodFormatError, match="velodyne: missing folder .pass lidar=False"):
        VodDataset(tree, lidar=True)  # written with lidar=False
    (tree / "lidar/training/pose/00010.json").unlink()
    with pytest.raises(VodFormatError, match=r"pose: missing files for 1 frames, e.g. 00010.json"):
        VodDataset(tree, lidar=False)
    (tree / "radar/training/calib/00003.txt").unlink()
    with pytest.raises(VodFormatError, match=r"radar/training/calib: missing files for 1 frames, e.g. 00003.txt"):
        VodDataset(tree, lidar=False)
    with pytest.raises(VodFormatError, match="no NNNNN.bin radar files"):
        VodDataset(tree / "lidar", lidar=False)
    with pytest.raises(ValueError, match="radar must be 'radar' or 'radar_<N>frames'"):
        VodDataset(tree, radar="radar_five")
    with pytest.raises(VodFormatError, match="radar_8frames"):  # a well-formed name whose folder is absent
        VodDataset(tree, radar="radar_8frames", lidar=False)


def test_malformed_file_surfaces_with_its_name(tree):
    path = tree / "radar/training/velodyne/00014.bin"
    path.write_bytes(path.read_bytes()[:-3])
    (tree / "lidar/training/pose/00002.json").write_text("{")
    ds = VodDataset(tree, lidar=False)
    ds[0]
    with pytest.raises(VodFormatError, match=r"00014.bin: truncated or wrong width"):
        ds[11]
    with pytest.raises(VodFormatError, match=r"00002.json: expected 3 non-empty JSON lines"):
        ds[2]


# ------------------------------------------------------------------------------ truth sidecar
def test_truth_attached_and_meta_sequences(tree):
    """A tree with radsim.json and ground_truth/: clips, sequence numbers and timestamps come from
    the JSON, each frame's truth from its own sidecar."""
    meta = json.loads((tree / "radsim.json").read_text())
    ds = VodDataset(tree, lidar=False)
    assert [(c.sequence, c.indices) for c in ds.sequences()] == [(0, list(range(6))), (1, list(range(6, 12)))]
    meta["sequences"][1]["sequence"] = 8
    meta["sequences"][1]["timestamps"] = [0.5 + 0.1 * j for j in range(6)]
    (tree / "radsim.json").write_text(json.dumps(meta))
    t = make_truth(np.random.default_rng(3), n=len(ds[0].radar))
    save_truth(tree / "ground_truth/00000.npz", t)
    (tree / "ground_truth/00001.npz").unlink()
    ds = VodDataset(tree, lidar=False)
    assert [(c.sequence, c.indices) for c in ds.sequences()] == [(0, list(range(6))), (8, list(range(6, 12)))]
    f0, f7 = ds[0], ds[7]
    assert (f0.sequence, f0.index, f0.timestamp) == (0, 0, 0.0)
    assert (f7.sequence, f7.index) == (8, 1) and f7.timestamp == pytest.approx(0.6)
    assert_truth_equal(t, f0.truth)
    assert ds[1].truth is None and ds[2].truth is not None
    # a frame's labels alone (their calib read when not given) are the frame's
    for i in (0, 7):
        want = ds[i].labels
        for got in (ds.labels(i), ds.labels(i, ds.calibration(i))):
            np.testing.assert_array_equal(got.center, want.center)
            np.testing.assert_array_equal(got.yaw, want.yaw)


def _drop_sequence_1(meta):
    meta["sequences"].pop()


@pytest.mark.parametrize("change, problem", [
    ("{", "radsim.json: not JSON"),
    ("[]", "radsim.json: expected an object with a 'sequences' list"),
    (lambda m: m["sequences"][0].pop("timestamps"), "needs sequence, first_frame, last_frame, timestamps"),
    (lambda m: m["sequences"][0]["timestamps"].pop(), "sequence 0: 5 timestamps for frames 0..5"),
    (lambda m: m["sequences"][1]["radar_timestamps"].pop(), "sequence 1: 5 radar_timestamps for 6 frames"),
    (_drop_sequence_1, "radsim.json: frame 00009 lies in no sequence"),
])
def test_radsim_json_errors_name_the_problem(tree, change, problem):
    path = tree / "radsim.json"
    if isinstance(change, str):
        path.write_text(change)
    else:
        meta = json.loads(path.read_text())
        change(meta)
        path.write_text(json.dumps(meta))
    with pytest.raises(VodFormatError, match=re.escape(problem)):
        VodDataset(tree, lidar=False)[0]


# ------------------------------------------------------------------------------ sizes, truth, stamps
def test_check_sizes_names_the_first_truncated_cloud(tree):
    """A radar scan is whole 7 x float32 rows (28 bytes), a lidar scan 4 x float32 (16 bytes):
    check_sizes names the first file that is not, with its size, before any frame is read."""
    ds = VodDataset(tree, lidar=False)
    ds.check_sizes()  # a generated tree is whole
    path = tree / "radar/training/velodyne/00003.bin"
    size = path.stat().st_size
    assert size % 28 == 0 and size > 0
    path.write_bytes(path.read_bytes()[:-4])  # one float short: 4 bytes
    later = tree / "radar/training/velodyne/00010.bin"
    later.write_bytes(later.read_bytes()[:-1])
    with pytest.raises(VodFormatError, match=re.escape(
            f"00003.bin: truncated or wrong width: {size - 4} bytes is not a whole number of 7-column "
            "float32 rows (28 bytes each)")):
        ds.check_sizes()
    # lidar scans are checked too, with their own width, when the dataset reads them
    path.write_bytes(path.read_bytes() + bytes(4))
    later.write_bytes(later.read_bytes() + bytes(1))
    lidar = tree / "lidar/training/velodyne"
    lidar.mkdir()
    for fid in GEN_IDS:
        (lidar / f"{fid}.bin").write_bytes(np.zeros((3, 4), "<f4").tobytes())  # 48 bytes: 3 rows
    VodDataset(tree, lidar=True).check_sizes()
    (lidar / "00012.bin").write_bytes(bytes(28))  # a radar-width row is not a whole lidar row
    with pytest.raises(VodFormatError, match=r"00012.bin: truncated or wrong width: 28 bytes .* 4-column"):
        VodDataset(tree, lidar=True).check_sizes()
    VodDataset(tree, lidar=False).check_sizes()  # the lidar is not read: not checked


def test_truth_flags_radar_stamps_and_repr(tree):
    """has_truth follows the sidecar files; each frame's radar stamp and delivery time are those
    radsim.json records for its sequence; negative indices count from the end."""
    meta = json.loads((tree / "radsim.json").read_text())
    for s in meta["sequences"]:  # a radar stamp 23 ms before each delivery (distinct numbers per frame)
        s["radar_timestamps"] = [t - 0.023 for t in s["timestamps"]]
    (tree / "radsim.json").write_text(json.dumps(meta))
    (tree / "ground_truth/00004.npz").unlink()
    ds = VodDataset(tree, lidar=False)
    assert [ds.has_truth(i) for i in range(len(ds))] == [i != 4 for i in range(12)]
    assert ds[4].truth is None and ds[5].truth is not None
    stamps = [t for s in meta["sequences"] for t in s["radar_timestamps"]]
    times = [t for s in meta["sequences"] for t in s["timestamps"]]
    assert [ds[i].observation.radar_timestamp for i in range(12)] == stamps
    assert [ds[i].observation.timestamp for i in range(12)] == times
    clips = ds.sequences()
    assert [c.radar_timestamps for c in clips] == [s["radar_timestamps"] for s in meta["sequences"]]
    assert [len(c) for c in clips] == [6, 6] and list(clips[1]) == list(range(6, 12))
    assert ds[-12].observation.frame_id == "00000" and ds[-1].observation.frame_id == "00014"
    with pytest.raises(IndexError, match="frame index -13 out of range for 12 frames"):
        ds[-13]
    with pytest.raises(IndexError, match="frame index 12 out of range for 12 frames"):
        ds[12]
    assert repr(ds) == f"VodDataset({str(tree)!r}, radar='radar', lidar=False, split=None: 12 frames)"
    assert repr(VodDataset(tree, radar="radar_3frames", lidar=False, split="test")) == \
        f"VodDataset({str(tree)!r}, radar='radar_3frames', lidar=False, split='test': 6 frames)"


def test_calibrations_must_share_one_camera(tree):
    """The radar and lidar calib files of a frame hold the same camera P2 (one camera): a radar calib
    with another P2 is named. Real VoD prints P2 rounded identically in both, so exact equality up
    to 1e-9 is the test."""
    path = tree / "radar/training/calib/00002.txt"
    T, P2 = vf.read_calib(path)
    ds = VodDataset(tree, lidar=False)
    np.testing.assert_array_equal(ds.calibration(2).P2, P2)
    vf.write_calib(path, T, P2 + np.diag([1e-6, 0.0, 0.0, 0.0])[:3])
    with pytest.raises(VodFormatError, match=r"00002.txt: P2 differs from the lidar calib's P2"):
        ds[2]
    vf.write_calib(path, T, P2 + np.diag([1e-10, 0.0, 0.0, 0.0])[:3])  # within the rounding allowance
    ds[2]


def test_a_root_that_is_no_vod_tree_is_named(tmp_path):
    """No such folder, a file, and a folder without radar scans (the message lists up to six of the
    names it holds, hidden ones left out, so a user sees what was found instead)."""
    with pytest.raises(VodFormatError, match="no such folder"):
        VodDataset(tmp_path / "absent")
    (tmp_path / "afile").write_text("x")
    with pytest.raises(VodFormatError, match="afile: not a folder"):
        VodDataset(tmp_path / "afile")
    root = tmp_path / "other"
    root.mkdir()
    with pytest.raises(VodFormatError, match=r"is not a VoD tree \(it holds nothing\)"):
        VodDataset(root)
    for name in (".git", "a", "b", "c", "d", "e", "f", "g"):
        (root / name).mkdir()
    with pytest.raises(VodFormatError, match=r"is not a VoD tree \(it holds a, b, c, d, e, f\)$"):
        VodDataset(root)
