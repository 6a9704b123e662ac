"""VodDataset on the real example frames, the truth sidecar, and malformed trees."""
from __future__ import annotations

import json
import shutil
import zipfile

import numpy as np
import pytest

from radsim.datasets import vod_files as vf
from radsim.datasets.truth_io import load_truth, save_truth, truth_to_arrays
from radsim.datasets.vod import VodDataset
from radsim.datasets.vod_files import VodFormatError
from radsim.frame import FALSE_ALARM, STATIC, ObjectStates, Truth
from radsim.geometry import T_from_xyz_rpy
from radsim.sensors.rig import VOD_T_CAMERA_LIDAR, VOD_T_CAMERA_RADAR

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


def test_unlabelled_frame_and_split(vod_copy):
    (vod_copy / "lidar/training/label_2/01047.txt").unlink()
    (vod_copy / "lidar/ImageSets").mkdir()
    (vod_copy / "lidar/ImageSets/test.txt").write_text("01047\n")
    ds = VodDataset(vod_copy, lidar=False)
    assert [ds.has_labels(i) for i in range(3)] == [True, False, True]
    assert len(ds[1].labels) == 0
    test = VodDataset(vod_copy, lidar=False, split="test")
    assert test.frame_ids == ["01047"]


def test_stacked_radar_folder(vod_copy):
    """radar_5frames is read from its own folder with the radar calib of radar/."""
    folder = vod_copy / "radar_5frames/training/velodyne"
    folder.mkdir(parents=True)
    for fid in REAL_IDS:
        a = vf.read_bin(vod_copy / f"radar/training/velodyne/{fid}.bin", 7)
        b = a.copy()
        b[:, 6] = -1
        vf.write_bin(folder / f"{fid}.bin", np.vstack([a, b]))
    ds = VodDataset(vod_copy, radar="radar_5frames", lidar=False)
    r = ds[0].radar
    assert len(r) == 2 * 322 and set(np.unique(r[:, 6])) == {-1.0, 0.0}


def test_missing_files_are_named(vod_copy):
    with pytest.raises(VodFormatError, match="velodyne: missing folder .pass lidar=False"):
        VodDataset(vod_copy, lidar=True)
    (vod_copy / "lidar/training/pose/01047.json").unlink()
    with pytest.raises(VodFormatError, match=r"pose: missing files for 1 frames, e.g. 01047.json"):
        VodDataset(vod_copy, lidar=False)
    with pytest.raises(VodFormatError, match="no NNNNN.bin radar files"):
        VodDataset(vod_copy / "lidar", lidar=False)
    with pytest.raises(ValueError, match="radar must be 'radar' or 'radar_<N>frames'"):
        VodDataset(vod_copy, radar="radar_five")
    with pytest.raises(VodFormatError, match="radar_8frames"):  # a well-formed name whose folder is absent
        VodDataset(vod_copy, radar="radar_8frames", lidar=False)


def test_malformed_file_surfaces_with_its_name(vod_copy):
    path = vod_copy / "radar/training/velodyne/01201.bin"
    path.write_bytes(path.read_bytes()[:-3])
    ds = VodDataset(vod_copy, lidar=False)
    ds[0]
    with pytest.raises(VodFormatError, match=r"01201.bin: truncated or wrong width"):
        ds[2]


# ------------------------------------------------------------------------------ truth sidecar
def make_truth(rng, n=20, m=30, k=3) -> Truth:
    inst = rng.integers(-3, k, n)
    true_xyz = rng.normal(size=(n, 3))
    true_xyz[inst == FALSE_ALARM] = np.nan
    return Truth(
        radar_capture_time=1.2345, T_world_radar=T_from_xyz_rpy(rng.normal(size=3), rng.normal(size=3)),
        radar_velocity=rng.normal(size=3), radar_angular_velocity=rng.normal(size=3),
        radar_instance=inst.astype(np.int64), radar_true_xyz=true_xyz,
        radar_body_xyz=np.where((inst >= 0)[:, None] | (inst == STATIC)[:, None], rng.normal(size=(n, 3)), np.nan),
        lidar_time=1.3, T_world_lidar=T_from_xyz_rpy(rng.normal(size=3), rng.normal(size=3)),
        lidar_instance=rng.integers(-1, k, m).astype(np.int64),
        objects=ObjectStates(track_id=np.arange(k, dtype=np.int64), cls=np.array(["Car", "Pedestrian", "Cyclist"][:k]),
                             size=rng.uniform(1, 4, (k, 3)),
                             T_world_object=T_from_xyz_rpy(rng.normal(size=(k, 3)), np.zeros((k, 3))),
                             velocity=rng.normal(size=(k, 3)), angular_velocity=rng.normal(size=(k, 3))),
        T_world_ego=T_from_xyz_rpy([1, 2, 0], [0, 0, 0.3]))


def assert_truth_equal(a: Truth, b: Truth):
    for name, arr in truth_to_arrays(a).items():
        np.testing.assert_array_equal(truth_to_arrays(b)[name], arr, err_msg=name)
    assert isinstance(b.radar_capture_time, float) and isinstance(b.lidar_time, float)


def test_truth_round_trip_and_deterministic_bytes(tmp_path):
    t = make_truth(np.random.default_rng(0))
    save_truth(tmp_path / "a.npz", t)
    save_truth(tmp_path / "b.npz", t)
    assert (tmp_path / "a.npz").read_bytes() == (tmp_path / "b.npz").read_bytes()
    back = load_truth(tmp_path / "a.npz")
    assert_truth_equal(t, back)
    assert back.objects.cls.dtype.kind == "U"
    with np.load(tmp_path / "a.npz", allow_pickle=False) as z:  # plain npz, no pickles anywhere
        assert "objects_T_world_object" in z.files and all(z[k].dtype != object for k in z.files)
    # empty scans and no objects
    e = make_truth(np.random.default_rng(1), n=0, m=0, k=0)
    save_truth(tmp_path / "e.npz", e)
    assert_truth_equal(e, load_truth(tmp_path / "e.npz"))


def test_truth_errors(tmp_path):
    with pytest.raises(VodFormatError, match="missing file"):
        load_truth(tmp_path / "none.npz")
    (tmp_path / "junk.npz").write_bytes(b"not a zip")
    with pytest.raises(VodFormatError, match="junk.npz: not a readable .npz"):
        load_truth(tmp_path / "junk.npz")
    np.savez(tmp_path / "part.npz", radar_capture_time=np.array(1.0))
    with pytest.raises(VodFormatError, match=r"part.npz: missing keys T_world_radar, .*objects_track_id"):
        load_truth(tmp_path / "part.npz")
    # a pickled object array is refused by np.load itself and reported with the file name
    arrays = truth_to_arrays(make_truth(np.random.default_rng(0)))
    arrays["objects_cls"] = np.array(["Car", "Pedestrian", "Cyclist"], dtype=object)
    np.savez(tmp_path / "pickle.npz", **arrays)
    with pytest.raises(VodFormatError, match="pickle.npz: not a readable .npz"):
        load_truth(tmp_path / "pickle.npz")
    arrays = truth_to_arrays(make_truth(np.random.default_rng(0)))
    arrays["radar_true_xyz"] = arrays["radar_true_xyz"][:-1]
    np.savez(tmp_path / "len.npz", **arrays)
    with pytest.raises(VodFormatError, match="len.npz: radar_true_xyz has shape"):
        load_truth(tmp_path / "len.npz")
    assert zipfile.is_zipfile(tmp_path / "len.npz")


def test_truth_attached_and_meta_sequences(vod_copy):
    """A tree with radsim.json and ground_truth/: clips and timestamps come from the JSON."""
    t = make_truth(np.random.default_rng(3), n=322)
    save_truth(vod_copy / "ground_truth/00549.npz", t)
    meta = {"sequences": [{"sequence": 7, "first_frame": 549, "last_frame": 549, "timestamps": [0.5]},
                          {"sequence": 8, "first_frame": 1047, "last_frame": 1201,
                           "timestamps": [0.1 * j for j in range(1201 - 1047 + 1)]}]}
    (vod_copy / "radsim.json").write_text(json.dumps(meta))
    ds = VodDataset(vod_copy, lidar=False)
    assert [(c.sequence, c.indices) for c in ds.sequences()] == [(7, [0]), (8, [1, 2])]
    f0, f2 = ds[0], ds[2]
    assert (f0.sequence, f0.index, f0.timestamp) == (7, 0, 0.5)
    assert (f2.sequence, f2.index) == (8, 1) and f2.timestamp == pytest.approx(0.1 * (1201 - 1047))
    assert_truth_equal(t, f0.truth)
    assert ds[1].truth is None
    meta["sequences"].pop()
    (vod_copy / "radsim.json").write_text(json.dumps(meta))
    with pytest.raises(VodFormatError, match="radsim.json: frame 01047 lies in no sequence"):
        VodDataset(vod_copy, lidar=False)[0]
