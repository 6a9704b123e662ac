"""Per-file VoD readers/writers: real files, sign conventions, exact round trips, malformed input."""
from __future__ import annotations

import json
import os

import numpy as np
import pytest

from radsim.datasets import vod_files as vf
from radsim.datasets.vod_files import VodFormatError
from radsim.frame import VOD_CLASSES, Labels, Poses
from radsim.geometry import T_from_xyz_rpy, apply_T
from radsim.sensors.rig import VOD_P2, VOD_T_CAMERA_LIDAR, VOD_T_CAMERA_RADAR

FRAMES = {"00549": 322, "01047": 352, "01201": 242}  # radar points per real frame


def _paths(root, fid):
    lid, rad = root / "lidar" / "training", root / "radar" / "training"
    return {"radar": rad / "velodyne" / f"{fid}.bin", "lidar": lid / "velodyne" / f"{fid}.bin",
            "radar_calib": rad / "calib" / f"{fid}.txt", "lidar_calib": lid / "calib" / f"{fid}.txt",
            "pose": lid / "pose" / f"{fid}.json", "label": lid / "label_2" / f"{fid}.txt"}


# ------------------------------------------------------------------------------------ real files
@pytest.mark.parametrize("fid", FRAMES)
def test_real_point_clouds(vod_example, fid):
    p = _paths(vod_example, fid)
    radar = vf.read_bin(p["radar"], 7)
    assert radar.dtype == np.float32 and radar.shape == (FRAMES[fid], 7)
    assert np.all(radar[:, 6] == 0)  # single-scan files hold time 0
    rng = np.linalg.norm(radar[:, :3], axis=1)
    assert 1.0 < rng.min() and rng.max() < 110.0  # vod-format.md: 1.6-100 m
    assert np.all(np.abs(np.degrees(np.arctan2(radar[:, 1], radar[:, 0]))) <= 90.5)
    lidar = vf.read_bin(p["lidar"], 4)
    assert lidar.shape[1] == 4 and 160_000 < len(lidar) < 200_000
    assert p["lidar"].stat().st_size == 16 * len(lidar)


@pytest.mark.parametrize("fid", FRAMES)
def test_real_calib(vod_example, fid):
    p = _paths(vod_example, fid)
    T_cl, P2 = vf.read_calib(p["lidar_calib"])
    T_cr, P2r = vf.read_calib(p["radar_calib"])
    # the rig constants are these very printed numbers, so equality is exact
    np.testing.assert_array_equal(T_cl, VOD_T_CAMERA_LIDAR)
    np.testing.assert_array_equal(T_cr, VOD_T_CAMERA_RADAR)
    np.testing.assert_array_equal(P2, VOD_P2)
    np.testing.assert_array_equal(P2r, VOD_P2)


@pytest.mark.parametrize("fid", FRAMES)
def test_real_pose(vod_example, fid):
    poses = vf.read_pose(_paths(vod_example, fid)["pose"])
    for T in (poses.T_odom_camera, poses.T_map_camera, poses.T_utm_camera):
        R = T[:3, :3]
        np.testing.assert_allclose(R @ R.T, np.eye(3), atol=1e-9)
        assert np.linalg.det(R) == pytest.approx(1.0, abs=1e-9)
    # camera y (down) points down in odom: the z row of the camera's y axis is ~ -1
    assert poses.T_odom_camera[2, 1] < -0.95
    assert abs(poses.T_utm_camera[0, 3] - 5.9e5) < 1e4  # Delft, UTM zone 31U easting


@pytest.mark.parametrize("fid", FRAMES)
def test_real_labels(vod_example, fid):
    p = _paths(vod_example, fid)
    k = vf.read_labels(p["label"])
    n_lines = len(p["label"].read_text().splitlines())
    assert len(k) == n_lines > 10
    assert set(k.cls) <= set(VOD_CLASSES)
    assert np.all(k.score == 1) and np.all(k.dims > 0)
    assert set(np.unique(k.occluded)) <= {0, 1, 2}
    assert np.all(k.location[:, 2] > 0)  # in front of the camera
    # rotation = -(lidar yaw) - pi/2 with lidar yaw in (-pi, pi]
    assert np.all((k.rotation_y >= -1.5 * np.pi - 1e-9) & (k.rotation_y < 0.5 * np.pi + 1e-9))
    # KITTI alpha = rotation - atan2(x, z), wrapped: holds to the printed precision
    alpha = vf._wrap(k.rotation_y - np.arctan2(k.location[:, 0], k.location[:, 2]))
    np.testing.assert_allclose(vf._wrap(alpha - k.alpha), 0, atol=1e-9)
    # the 2D boxes are VoD's projection of the KITTI-read 3D box, clipped to 1936 x 1216;
    # the files print ~8 significant digits, hence 1e-3 px
    T_cl, P2 = vf.read_calib(p["lidar_calib"])
    box = vf.project_boxes(vf.kitti_box_corners(k), P2)
    np.testing.assert_allclose(box, k.bbox, atol=1e-3)


@pytest.mark.parametrize("fid", FRAMES)
def test_real_doppler_sign_and_compensation(vod_example, fid):
    """v_r < 0 for static targets ahead; v_r - v_r_comp = -u . v_sensor with one sensor velocity."""
    radar = vf.read_bin(_paths(vod_example, fid)["radar"], 7).astype(np.float64)
    u = radar[:, :3] / np.linalg.norm(radar[:, :3], axis=1, keepdims=True)
    d = radar[:, 4] - radar[:, 5]
    v_sensor, *_ = np.linalg.lstsq(-u, d, rcond=None)
    rms = np.sqrt(np.mean((-u @ v_sensor - d) ** 2))
    assert rms < 0.015, rms  # vod-format.md: ~0.01 m/s; float32 storage alone is ~1e-6
    assert v_sensor[0] > 1.0  # driving forward
    ahead = (radar[:, 0] > 0) & (np.abs(np.arctan2(radar[:, 1], radar[:, 0])) < np.radians(30))
    static = np.abs(radar[:, 5]) < 0.3
    assert (ahead & static).sum() > 100
    assert np.all(radar[ahead & static, 4] < 0)


@pytest.mark.parametrize("fid", FRAMES)
def test_real_labels_to_radar_frame(vod_example, fid):
    """The radar-frame box agrees with the devkit's own reading (corners built in the lidar frame)."""
    p = _paths(vod_example, fid)
    k = vf.read_labels(p["label"])
    T_cl, _ = vf.read_calib(p["lidar_calib"])
    T_cr, _ = vf.read_calib(p["radar_calib"])
    L = vf.kitti_to_labels(k, T_cr, T_cl)
    np.testing.assert_array_equal(L.size, k.dims[:, ::-1])
    # devkit (vod/visualization/helpers.py): bottom centre to lidar, yaw -(rot + pi/2) about lidar z
    bottom_l = apply_T(np.linalg.inv(T_cl), k.location)
    yaw_l = -(k.rotation_y + np.pi / 2)
    front_l = bottom_l + np.column_stack([np.cos(yaw_l), np.sin(yaw_l), np.zeros(len(k))]) * k.dims[:, 2:3] / 2
    top_l = bottom_l + np.outer(k.dims[:, 0], [0, 0, 1])
    T_rl = np.linalg.inv(T_cr) @ T_cl
    bottom_r, front_r, top_r = (apply_T(T_rl, x) for x in (bottom_l, front_l, top_l))
    np.testing.assert_allclose(L.center, (bottom_r + top_r) / 2, atol=1e-9)
    fwd = front_r - bottom_r
    np.testing.assert_allclose(vf._wrap(np.arctan2(fwd[:, 1], fwd[:, 0]) - L.yaw), 0, atol=1e-9)
    # radar and lidar yaw differ by VoD's ~0.35 deg mounting yaw, not zero
    dyaw = vf._wrap(L.yaw - yaw_l)
    assert 0.1 < np.degrees(np.abs(dyaw)).mean() < 1.0


# ------------------------------------------------------------------------ byte-exact rewrite
@pytest.mark.parametrize("fid", FRAMES)
def test_real_files_rewrite_byte_for_byte(vod_example, fid, tmp_path):
    p = _paths(vod_example, fid)
    out = tmp_path / "x"
    vf.write_bin(out, vf.read_bin(p["radar"], 7))
    assert out.read_bytes() == p["radar"].read_bytes()
    for key, flavour in (("radar_calib", "radar"), ("lidar_calib", "lidar")):
        vf.write_calib(out, *vf.read_calib(p[key]), flavour=flavour)
        assert out.read_bytes() == p[key].read_bytes(), key
    vf.write_pose(out, vf.read_pose(p["pose"]))
    assert out.read_bytes() == p["pose"].read_bytes()
    vf.write_labels(out, vf.read_labels(p["label"]))
    assert out.read_bytes() == p["label"].read_bytes()


# ------------------------------------------------------------------------------- round trips
def test_bin_round_trip(tmp_path):
    rng = np.random.default_rng(0)
    for cols in (7, 4):
        a = rng.normal(size=(50, cols)).astype(np.float32)
        if cols == 7:
            a[:, 6] = -rng.integers(0, 5, 50)
        vf.write_bin(tmp_path / "a.bin", a)
        b = vf.read_bin(tmp_path / "a.bin", cols)
        np.testing.assert_array_equal(a, b)
        assert (tmp_path / "a.bin").read_bytes() == a.astype("<f4").tobytes()
    vf.write_bin(tmp_path / "e.bin", np.zeros((0, 7), np.float32))
    assert vf.read_bin(tmp_path / "e.bin", 7).shape == (0, 7)


def _random_T(rng, tilt=0.1):
    return T_from_xyz_rpy(rng.normal(size=3), rng.uniform(-tilt, tilt, 3) + [0, 0, rng.uniform(-np.pi, np.pi)])


def test_calib_and_pose_round_trip(tmp_path):
    rng = np.random.default_rng(1)
    T = _random_T(rng)
    P2 = VOD_P2 + rng.normal(size=(3, 4)) * 1e-3
    vf.write_calib(tmp_path / "c.txt", T, P2)
    T2, P22 = vf.read_calib(tmp_path / "c.txt")
    np.testing.assert_array_equal(T2, T)
    np.testing.assert_array_equal(P22, P2)
    lines = (tmp_path / "c.txt").read_text().split("\n")
    assert len(lines) == 8 and lines[-1] == "" and lines[2].startswith("P2: ")
    assert lines[5].startswith("Tr_velo_to_cam: ") and "  " not in lines[5]
    poses = Poses(_random_T(rng), _random_T(rng), _random_T(rng) + np.diag([0, 0, 0, 0.0]))
    poses.T_utm_camera[:3, 3] += [593872.75, 5762520.9, 0.0]
    vf.write_pose(tmp_path / "p.json", poses)
    back = vf.read_pose(tmp_path / "p.json")
    for a, b in zip((poses.T_odom_camera, poses.T_map_camera, poses.T_utm_camera),
                    (back.T_odom_camera, back.T_map_camera, back.T_utm_camera)):
        np.testing.assert_array_equal(a, b)
    text = (tmp_path / "p.json").read_text()
    assert not text.endswith("\n") and len(text.split("\n")) == 3
    assert [list(json.loads(ln)) for ln in text.split("\n")] == [["odomToCamera"], ["mapToCamera"], ["UTMToCamera"]]


def _random_labels(rng, k):
    return Labels(cls=rng.choice(["Car", "Pedestrian", "Cyclist"], k), track_id=rng.integers(0, 100, k),
                  center=np.column_stack([rng.uniform(3, 40, k), rng.uniform(-10, 10, k), rng.uniform(-1, 1, k)]),
                  size=rng.uniform(0.5, 5, (k, 3)), yaw=rng.uniform(-np.pi, np.pi, k),
                  occluded=rng.integers(0, 3, k))


@pytest.mark.parametrize("tilted", [False, True])
def test_labels_round_trip(tmp_path, tilted):
    """Labels -> KITTI fields -> file -> KITTI fields -> Labels is exact to float64 rounding,
    also for a rig whose radar and lidar are tilted 6 deg against each other."""
    rng = np.random.default_rng(2)
    L = _random_labels(rng, 40)
    T_cr, T_cl = VOD_T_CAMERA_RADAR, VOD_T_CAMERA_LIDAR
    if tilted:
        T_cr = T_cl @ T_from_xyz_rpy([3.0, 0.1, -1.0], [0.1, -0.05, 0.3])
    k = vf.labels_to_kitti(L, T_cr, VOD_P2, T_camera_lidar=T_cl)
    vf.write_labels(tmp_path / "l.txt", k)
    k2 = vf.read_labels(tmp_path / "l.txt")
    for f in ("alpha", "bbox", "dims", "location", "rotation_y", "score", "track_id", "occluded"):
        np.testing.assert_array_equal(getattr(k2, f), getattr(k, f), err_msg=f)
    np.testing.assert_array_equal(k2.cls, k.cls)
    L2 = vf.kitti_to_labels(k2, T_cr, T_cl)
    np.testing.assert_array_equal(L2.cls, L.cls)
    np.testing.assert_array_equal(L2.track_id, L.track_id)
    np.testing.assert_array_equal(L2.occluded, L.occluded)
    np.testing.assert_allclose(L2.center, L.center, atol=1e-12)
    np.testing.assert_allclose(L2.size, L.size, atol=1e-15)
    np.testing.assert_allclose(vf._wrap(L2.yaw - L.yaw), 0, atol=1e-12)
    # the camera-frame heading differs from the radar one by the rig's rotation, not by zero
    if tilted:
        assert np.abs(vf._wrap(-(k.rotation_y + np.pi / 2) - L.yaw)).min() > 0.2


def test_empty_labels(tmp_path):
    k = vf.labels_to_kitti(Labels.empty(), VOD_T_CAMERA_RADAR, VOD_P2)
    assert len(k) == 0
    vf.write_labels(tmp_path / "l.txt", k)
    assert (tmp_path / "l.txt").read_bytes() == b""
    assert len(vf.read_labels(tmp_path / "l.txt")) == 0
    assert len(vf.kitti_to_labels(vf.KittiLabels.empty(), VOD_T_CAMERA_RADAR)) == 0


def _camera_box(location, dims_hwl=(1.5, 1.8, 4.0), ry=0.0):
    k = vf.KittiLabels.empty()
    k.location, k.dims, k.rotation_y = np.array([location], float), np.array([dims_hwl], float), np.array([ry])
    return vf.kitti_box_corners(k)


def test_2d_box_projection_and_clipping():
    # fully visible: the box is the min/max of the projected corners
    c = _camera_box([1.0, 1.5, 15.0])
    uvw = c[0] @ VOD_P2[:, :3].T
    uv = uvw[:, :2] / uvw[:, 2:]
    np.testing.assert_allclose(vf.project_boxes(c, VOD_P2)[0], [*uv.min(0), *uv.max(0)], atol=1e-9)
    # straddling the camera plane (car alongside): visible part reaches the left border
    box = vf.project_boxes(_camera_box([-1.5, 1.5, 0.5], ry=np.pi / 2), VOD_P2)[0]
    assert box[0] == 0.0 and box[2] > 0 and box[3] - box[1] > 40
    # entirely behind the camera, or in front but beside the image: zero box (ignored by the 40 px rule)
    assert np.all(vf.project_boxes(_camera_box([0.0, 1.5, -10.0]), VOD_P2) == 0)
    assert np.all(vf.project_boxes(_camera_box([30.0, 1.5, 5.0]), VOD_P2) == 0)
    # clipped to the last pixel as VoD (1935, 1215)
    box = vf.project_boxes(_camera_box([3.0, 1.5, 4.0]), VOD_P2)[0]
    assert box[2] == 1935.0 and box[3] == 1215.0


# ------------------------------------------------------------------------------ atomic write
def test_atomic_write_replaces_and_leaves_no_temp(tmp_path, monkeypatch):
    path = tmp_path / "sub" / "f.txt"
    vf.atomic_write(path, "old")
    vf.atomic_write(path, b"new")
    assert path.read_bytes() == b"new"

    def boom(src, dst):
        raise OSError("disk full")

    monkeypatch.setattr(os, "replace", boom)
    with pytest.raises(OSError):
        vf.atomic_write(path, "partial")
    assert path.read_bytes() == b"new"
    assert sorted(p.name for p in path.parent.iterdir()) == ["f.txt"]


# ------------------------------------------------------------------------- malformed corpus
_CALIB = (
    "P0: 1495.468642 0.0 961.272442 0.0 0.0 1495.468642 624.89592 0.0 0.0 0.0 1.0 0.0\n"
    "P1: 1495.468642 0.0 961.272442 0.0 0.0 1495.468642 624.89592 0.0 0.0 0.0 1.0 0.0\n"
    "P2: 1495.468642 0.0 961.272442 0.0 0.0 1495.468642 624.89592 0.0 0.0 0.0 1.0 0.0\n"
    "P3: 1495.468642 0.0 961.272442 0.0 0.0 1495.468642 624.89592 0.0 0.0 0.0 1.0 0.0\n"
    "R0_rect: 1.0 0.0 0.0 0.0 1.0 0.0 0.0 0.0 1.0\n"
    "Tr_velo_to_cam: 0.0 -1.0 0.0 0.1 0.0 0.0 -1.0 0.2 1.0 0.0 0.0 0.3\n"
    "Tr_imu_to_velo: \n"
)
_POSE = "\n".join(json.dumps({k: np.eye(4).ravel().tolist()}) for k in vf.POSE_KEYS)
_LABEL = "Car 3 0 -1.5 100.0 200.0 300.0 400.0 1.5 1.8 4.0 1.0 1.5 15.0 -1.5 1\n"
_radar_ok = np.zeros((3, 7), "<f4").tobytes()


def _nan_radar():
    a = np.zeros((3, 7), "<f4")
    a[1, 4] = np.nan
    return a.tobytes()


def _lidar_as_radar():
    a = np.ones((7, 4), "<f4")  # 112 bytes = 4 radar rows; reflectance lands in the time column
    a[:, 3] = 0.37
    return a.tobytes()


MALFORMED = [
    # (name, reader, content (None = missing file), expected words in the message)
    ("missing.bin", lambda p: vf.read_bin(p, 7), None, "missing file"),
    ("trunc.bin", lambda p: vf.read_bin(p, 7), _radar_ok[:-5], "truncated or wrong width"),
    ("width.bin", lambda p: vf.read_bin(p, 4), np.zeros((3, 7), "<f4").tobytes(), "not a whole number"),
    ("asradar.bin", lambda p: vf.read_bin(p, 7), _lidar_as_radar(), "time column"),
    ("nan.bin", lambda p: vf.read_bin(p, 7), _nan_radar(), "NaN or inf"),
    ("missing.txt", vf.read_calib, None, "missing file"),
    ("short.txt", vf.read_calib, "\n".join(_CALIB.split("\n")[:6]), "6 lines, expected the 7"),
    ("extra.txt", vf.read_calib, _CALIB + "\n", "8 lines"),
    ("order.txt", vf.read_calib, _CALIB.replace("P2:", "P9:"), "line 3: expected 'P2:'"),
    ("count.txt", vf.read_calib, _CALIB.replace(" 0.3\n", "\n"), "11 numbers, expected 12"),
    ("spaces.txt", vf.read_calib, _CALIB.replace("0.0 -1.0", "0.0  -1.0"), "single spaces"),
    ("nancal.txt", vf.read_calib, _CALIB.replace("0.1 0.0", "nan 0.0"), "NaN or inf"),
    ("word.txt", vf.read_calib, _CALIB.replace("0.1 0.0", "abc 0.0"), "not a number"),
    ("notrigid.txt", vf.read_calib, _CALIB.replace("0.0 -1.0 0.0 0.1", "0.0 -2.0 0.0 0.1"), "not a rotation"),
    ("missing.json", vf.read_pose, None, "missing file"),
    ("two.json", vf.read_pose, "\n".join(_POSE.split("\n")[:2]), "expected 3 non-empty JSON lines"),
    ("blank.json", vf.read_pose, _POSE.replace("\n", "\n\n", 1), "empty lines break the devkit"),
    ("notjson.json", vf.read_pose, _POSE.replace("}", "", 1), "line 1: not JSON"),
    ("key.json", vf.read_pose, _POSE.replace("mapToCamera", "mapToCam"), "line 2: expected a JSON object"),
    ("len.json", vf.read_pose, _POSE.replace(", 1.0]}", "]}", 1), "list of 16 numbers"),
    ("nanpose.json", vf.read_pose, _POSE.replace("0.0", "NaN", 1), "NaN or inf"),
    ("row.json", vf.read_pose, _POSE.replace("0.0, 0.0, 0.0, 1.0]", "0.0, 0.0, 1.0, 1.0]", 1), "last row"),
    ("missing_l.txt", vf.read_labels, None, "missing file"),
    ("fields.txt", vf.read_labels, _LABEL.replace(" -1.5 1\n", " -1.5\n"), "15 fields, expected 16"),
    ("blank_l.txt", vf.read_labels, _LABEL + "\n" + _LABEL, "line 2: blank line"),
    ("double.txt", vf.read_labels, _LABEL.replace("Car 3", "Car  3"), "single spaces"),
    ("tid.txt", vf.read_labels, _LABEL.replace("Car 3", "Car x3"), "track id 'x3' is not an integer"),
    ("num.txt", vf.read_labels, _LABEL.replace("1.8", "1.8.8"), "not a number"),
    ("naninf.txt", vf.read_labels, _LABEL.replace("15.0", "inf"), "NaN or inf"),
    ("size.txt", vf.read_labels, _LABEL.replace("1.5 1.8", "-1.5 1.8"), "must be positive"),
    ("binary.txt", vf.read_labels, b"\xff\xfe\x00", "not UTF-8"),
]


@pytest.mark.parametrize("name,reader,content,problem", MALFORMED, ids=[m[0] for m in MALFORMED])
def test_malformed_files_raise_clear_errors(tmp_path, name, reader, content, problem):
    path = tmp_path / name
    if content is not None:
        path.write_bytes(content if isinstance(content, bytes) else content.encode())
    with pytest.raises(VodFormatError) as err:
        reader(path)
    msg = str(err.value)
    assert name in msg and problem in msg, msg
    assert isinstance(err.value, ValueError) and err.value.path == path


def test_well_formed_corpus_base_reads(tmp_path):
    """The corpus above is built from these valid files; they must read (so each failure is the edit)."""
    (tmp_path / "c.txt").write_text(_CALIB)
    (tmp_path / "p.json").write_text(_POSE)
    (tmp_path / "l.txt").write_text(_LABEL)
    (tmp_path / "r.bin").write_bytes(_radar_ok)
    vf.read_calib(tmp_path / "c.txt")
    vf.read_pose(tmp_path / "p.json")
    assert len(vf.read_labels(tmp_path / "l.txt")) == 1
    assert vf.read_bin(tmp_path / "r.bin", 7).shape == (3, 7)


def test_writers_refuse_bad_values(tmp_path):
    with pytest.raises(ValueError, match="NaN"):
        vf.write_bin(tmp_path / "a.bin", np.full((2, 7), np.nan))
    with pytest.raises(ValueError, match="2-D"):
        vf.write_bin(tmp_path / "a.bin", np.zeros(7))
    k = vf.labels_to_kitti(_random_labels(np.random.default_rng(0), 2), VOD_T_CAMERA_RADAR, VOD_P2)
    k.cls = np.array(["Car", "big truck"])
    with pytest.raises(ValueError, match="one word"):
        vf.write_labels(tmp_path / "l.txt", k)
    assert not (tmp_path / "a.bin").exists() and not (tmp_path / "l.txt").exists()


def test_format_errors_survive_pickling():
    """Errors raised in worker processes and Ray tasks reach the command line as themselves."""
    import pickle

    from radsim.datasets.vod_files import VodFormatError

    err = pickle.loads(pickle.dumps(VodFormatError("radar/training/velodyne/00001.bin", "truncated")))
    assert isinstance(err, VodFormatError) and str(err) == "radar/training/velodyne/00001.bin: truncated"


# ------------------------------------------------------------------ details the formats pin down
def test_error_names_file_and_problem(tmp_path):
    with pytest.raises(VodFormatError) as err:
        vf.read_calib(tmp_path / "none.txt")
    assert err.value.path == tmp_path / "none.txt" and err.value.problem == "missing file"
    assert str(err.value) == f"{tmp_path / 'none.txt'}: missing file"
    with pytest.raises(VodFormatError, match="is a folder, expected a file"):
        vf.read_labels(tmp_path)


def test_written_files_are_readable_by_everyone(tmp_path):
    # datasets are shared: 0644 whatever the umask-free temporary file was created with
    vf.write_labels(tmp_path / "l.txt", vf.KittiLabels.empty())
    vf.write_bin(tmp_path / "r.bin", np.zeros((2, vf.RADAR_WIDTH), np.float32))
    for p in (tmp_path / "l.txt", tmp_path / "r.bin"):
        assert p.stat().st_mode & 0o777 == 0o644


def test_lidar_rows_are_four_floats(tmp_path):
    a = np.arange(12, dtype=np.float32).reshape(3, 4)
    (tmp_path / "l.bin").write_bytes(a.astype("<f4").tobytes())
    np.testing.assert_array_equal(vf.read_bin(tmp_path / "l.bin", vf.LIDAR_WIDTH), a)
    assert (vf.RADAR_WIDTH, vf.LIDAR_WIDTH) == (7, 4)
    # time column: scan indices 0, -1, -2 ... are whole numbers <= 0; 0.5 or +1 are not
    for bad in (0.5, 1.0):
        r = np.zeros((2, 7), "<f4")
        r[1, 6] = bad
        (tmp_path / "r.bin").write_bytes(r.tobytes())
        with pytest.raises(VodFormatError, match="time column"):
            vf.read_bin(tmp_path / "r.bin", 7)
    r[1, 6] = -2.0
    (tmp_path / "r.bin").write_bytes(r.tobytes())
    assert vf.read_bin(tmp_path / "r.bin", 7)[1, 6] == -2.0


def test_lidar_calib_flavour(tmp_path):
    # lidar/training/calib: Tr_velo_to_cam as the shortest decimal padded to 18 places, the last
    # line "Tr_imu_to_velo:" without a final newline; P0..P3 = P2, R0_rect the identity
    T = VOD_T_CAMERA_LIDAR
    vf.write_calib(tmp_path / "c.txt", T, [list(r) for r in VOD_P2], flavour="lidar")  # array-likes too
    text = (tmp_path / "c.txt").read_text()
    lines = text.split("\n")
    assert len(lines) == 7 and lines[-1] == "Tr_imu_to_velo:"
    tr = lines[5].split(" ")[1:]
    assert len(tr) == 12 and all(len(x.split(".")[1]) == 18 for x in tr)
    assert [float(x) for x in tr] == T[:3].ravel().tolist()  # VoD's own values fit in 18 places
    assert lines[4] == "R0_rect: 1.0 0.0 0.0 0.0 1.0 0.0 0.0 0.0 1.0"
    assert lines[0][4:] == lines[1][4:] == lines[2][4:] == lines[3][4:]
    T2, P2 = vf.read_calib(tmp_path / "c.txt")
    np.testing.assert_array_equal(T2, T)
    np.testing.assert_array_equal(P2, VOD_P2)
    vf.write_calib(tmp_path / "r.txt", T, VOD_P2)  # radar flavour: repr, final "Tr_imu_to_velo: \n"
    assert (tmp_path / "r.txt").read_text().endswith("\nTr_imu_to_velo: \n")


@pytest.mark.parametrize("T, P2, match", [
    (np.eye(3), VOD_P2, r"need T_camera_sensor \(4, 4\) and P2 \(3, 4\)"),
    (np.eye(4), VOD_P2[:2], r"need T_camera_sensor"),
    (np.full((4, 4), np.nan), VOD_P2, "NaN or inf calibration"),
    (np.eye(4), np.full((3, 4), np.inf), "NaN or inf calibration"),
])
def test_write_calib_refuses(tmp_path, T, P2, match):
    with pytest.raises(ValueError, match=match):
        vf.write_calib(tmp_path / "c.txt", T, P2)
    with pytest.raises(ValueError, match="flavour"):
        vf.write_calib(tmp_path / "c.txt", np.eye(4), VOD_P2, flavour="camera")
    assert not (tmp_path / "c.txt").exists()


def test_pose_final_newline_rules(tmp_path):
    (tmp_path / "p.json").write_text(_POSE + "\n")  # one final newline: the devkit reads it
    vf.read_pose(tmp_path / "p.json")
    (tmp_path / "p.json").write_text(_POSE + "\n\n")
    with pytest.raises(VodFormatError, match="expected 3 non-empty JSON lines"):
        vf.read_pose(tmp_path / "p.json")
    with pytest.raises(ValueError, match="odomToCamera must be a finite"):
        vf.write_pose(tmp_path / "q.json", Poses(np.full((4, 4), np.nan), np.eye(4), np.eye(4)))
    with pytest.raises(ValueError, match="UTMToCamera must be a finite"):
        vf.write_pose(tmp_path / "q.json", Poses(np.eye(4), np.eye(4), np.eye(3)))


def test_calib_may_end_without_newline_and_tr_imu_may_hold_numbers(tmp_path):
    (tmp_path / "c.txt").write_text(_CALIB.rstrip("\n").rstrip(" "))
    T, _ = vf.read_calib(tmp_path / "c.txt")
    assert T[0, 3] == 0.1 and np.array_equal(T[3], [0, 0, 0, 1])
    (tmp_path / "c.txt").write_text(_CALIB.replace("Tr_imu_to_velo: \n", "Tr_imu_to_velo: " + " ".join(["0.0"] * 12)))
    vf.read_calib(tmp_path / "c.txt")
    (tmp_path / "c.txt").write_text(_CALIB.replace("Tr_imu_to_velo: \n", "Tr_imu_to_velo: 0.0 0.0"))
    with pytest.raises(VodFormatError, match="2 numbers, expected 0 or 12"):
        vf.read_calib(tmp_path / "c.txt")
    # a reflection (det -1) is no rotation even though R R^T = I
    (tmp_path / "c.txt").write_text(_CALIB.replace("1.0 0.0 0.0 0.3", "-1.0 0.0 0.0 0.3"))
    with pytest.raises(VodFormatError, match="not a rotation"):
        vf.read_calib(tmp_path / "c.txt")


def test_label_fields_land_where_the_format_says(tmp_path):
    # class track_id occluded alpha left top right bottom h w l x y z rotation score
    line = "Cyclist 7 2 -0.25 10.5 20.25 30.0 40.75 1.7 0.6 1.8 -1.0 1.5 12.0 0.3 0.875\n"
    (tmp_path / "l.txt").write_text(line + line.replace("Cyclist 7", "Car 8"))
    k = vf.read_labels(tmp_path / "l.txt")
    assert k.cls.tolist() == ["Cyclist", "Car"] and k.track_id.tolist() == [7, 8] and k.occluded.tolist() == [2, 2]
    assert k.alpha[0] == -0.25 and k.bbox[0].tolist() == [10.5, 20.25, 30.0, 40.75]
    assert k.dims[0].tolist() == [1.7, 0.6, 1.8] and k.location[0].tolist() == [-1.0, 1.5, 12.0]
    assert k.rotation_y[0] == 0.3 and k.score[0] == 0.875
    vf.write_labels(tmp_path / "m.txt", k)
    assert (tmp_path / "m.txt").read_text() == (tmp_path / "l.txt").read_text()
    (tmp_path / "n.txt").write_text(line.replace(" 2 -0.25", " x -0.25"))
    with pytest.raises(VodFormatError, match="occluded 'x' is not an integer"):
        vf.read_labels(tmp_path / "n.txt")
    e = vf.KittiLabels.empty()
    assert (e.bbox.shape, e.dims.shape, e.location.shape, e.alpha.shape, e.score.shape) == \
        ((0, 4), (0, 3), (0, 3), (0,), (0,))


def test_box_corners_are_the_kitti_box():
    # bottom ring 0-3 at the location's y, top ring 4-7 one height up (camera y points down), each
    # ring an l x w rectangle in cyclic order, vertical edges i -> i + 4, length along (cos ry, 0, -sin ry)
    rng = np.random.default_rng(6)
    k = vf.KittiLabels.empty()
    n = 10
    k.location = np.column_stack([rng.uniform(-5, 5, n), rng.uniform(1, 2, n), rng.uniform(5, 30, n)])
    k.dims = np.column_stack([rng.uniform(1, 2, n), rng.uniform(0.5, 2, n), rng.uniform(2.5, 5, n)])
    k.rotation_y = rng.uniform(-3, 3, n)
    c = vf.kitti_box_corners(k)
    assert c.shape == (n, 8, 3)
    h, w, l = k.dims.T
    np.testing.assert_allclose(c[:, :4, 1], np.repeat(k.location[:, 1:2], 4, 1), atol=1e-12)
    np.testing.assert_allclose(c[:, 4:, 1], np.repeat((k.location[:, 1] - h)[:, None], 4, 1), atol=1e-12)
    np.testing.assert_allclose(c[:, 4:, [0, 2]], c[:, :4, [0, 2]], atol=1e-12)
    np.testing.assert_allclose(c.mean(1)[:, [0, 2]], k.location[:, [0, 2]], atol=1e-12)
    side = np.linalg.norm(np.roll(c[:, :4], -1, 1) - c[:, :4], axis=2)
    np.testing.assert_allclose(side, np.column_stack([w, l, w, l]), atol=1e-12)  # 0-1 across, 1-2 along
    along = c[:, 0] - c[:, 3]  # corner 0 is ahead of corner 3 by the length
    heading = np.column_stack([np.cos(k.rotation_y), np.zeros(n), -np.sin(k.rotation_y)])
    np.testing.assert_allclose(along, heading * l[:, None], atol=1e-12)


def _projected_box_by_sampling(corners, P2, W=1936, H=1216):
    """The 2D box of the part of a 3D box in front of z = 1 mm: the box's edges sampled densely,
    the points in front projected, min / max clipped to the image (an independent reference)."""
    edges = [(0, 1), (1, 2), (2, 3), (3, 0), (4, 5), (5, 6), (6, 7), (7, 4), (0, 4), (1, 5), (2, 6), (3, 7)]
    t = np.linspace(0, 1, 20001)[:, None]
    pts = np.concatenate([corners[a] + t * (corners[b] - corners[a]) for a, b in edges])
    pts = pts[pts[:, 2] >= vf.NEAR_PLANE]
    if len(pts) == 0:
        return np.zeros(4)
    uvw = pts @ P2[:, :3].T + P2[:, 3]
    u, v = uvw[:, 0] / uvw[:, 2], uvw[:, 1] / uvw[:, 2]
    if u.max() <= 0 or u.min() >= W - 1 or v.max() <= 0 or v.min() >= H - 1:
        return np.zeros(4)
    return np.clip([u.min(), v.min(), u.max(), v.max()], 0, [W - 1, H - 1, W - 1, H - 1])


def test_projection_against_sampled_edges():
    # boxes around the camera: in front, beside, straddling the camera plane, behind, above
    rng = np.random.default_rng(8)
    k = vf.KittiLabels.empty()
    n = 60
    k.location = np.column_stack([rng.uniform(-12, 12, n), rng.uniform(-1, 3, n), rng.uniform(-6, 25, n)])
    k.dims = np.column_stack([rng.uniform(1, 2, n), rng.uniform(0.5, 2, n), rng.uniform(2, 5, n)])
    k.rotation_y = rng.uniform(-3, 3, n)
    corners = vf.kitti_box_corners(k)
    got = vf.project_boxes(corners, VOD_P2)
    ref = np.array([_projected_box_by_sampling(c, VOD_P2) for c in corners])
    straddling = (corners[..., 2].min(1) < 0) & (corners[..., 2].max(1) > 0)
    assert straddling.sum() >= 5 and (ref == 0).all(1).sum() >= 5 and ((ref > 0).all(1)).sum() >= 10
    # sampling reaches every extreme point to ~1e-4 of an edge (a fraction of a pixel here);
    # where a cut point projects off the image both are clipped to the border exactly
    np.testing.assert_allclose(got, ref, atol=0.5)


def test_bin_writer_casts_and_orders_rows(tmp_path):
    # float64 or Fortran-ordered input is written as little-endian float32, row-major
    a = np.asfortranarray(np.random.default_rng(9).normal(size=(5, 4)))
    vf.write_bin(str(tmp_path / "l.bin"), a)  # a str path as well
    assert (tmp_path / "l.bin").read_bytes() == np.ascontiguousarray(a, dtype="<f4").tobytes()
    np.testing.assert_array_equal(vf.read_bin(str(tmp_path / "l.bin"), 4), a.astype(np.float32))


def test_label_sizes_must_be_positive_and_finite(tmp_path):
    (tmp_path / "z.txt").write_text(_LABEL.replace("1.5 1.8 4.0", "0.0 1.8 4.0"))
    with pytest.raises(VodFormatError, match="must be positive"):
        vf.read_labels(tmp_path / "z.txt")
    good = tmp_path / "g.txt"
    good.write_text(_LABEL)
    k = vf.read_labels(good)
    k.location[0, 2] = np.nan
    with pytest.raises(ValueError, match="NaN or inf label values"):
        vf.write_labels(tmp_path / "n.txt", k)
    assert not (tmp_path / "n.txt").exists()


def test_labels_round_trip_for_an_upside_down_radar():
    # a radar mounted upside down (rolled 180 deg against the lidar): seen from the radar the
    # plane's orientation flips, so the lidar heading built from the radar yaw must be turned around
    # (the sign rule of _lidar_yaw); the round trip must still be exact
    rng = np.random.default_rng(10)
    L = _random_labels(rng, 30)
    T_cl = VOD_T_CAMERA_LIDAR
    for rpy in ([np.pi, 0.0, 0.0], [np.pi, 0.05, 2.0], [0.0, 0.0, np.pi]):
        T_cr = T_cl @ T_from_xyz_rpy([-1.0, 0.0, 0.5], rpy)
        k = vf.labels_to_kitti(L, T_cr, VOD_P2, T_camera_lidar=T_cl)
        L2 = vf.kitti_to_labels(k, T_cr, T_cl)
        np.testing.assert_allclose(vf._wrap(L2.yaw - L.yaw), 0, atol=1e-12)
        np.testing.assert_allclose(L2.center, L.center, atol=1e-12)


def test_labels_to_kitti_fields():
    # alpha = rotation - atan2(x, z) wrapped (KITTI's observation angle), score 1 and occlusion 0
    # unless given, the class names and track ids carried over
    L = _random_labels(np.random.default_rng(11), 12)
    L = Labels(L.cls, L.track_id, L.center, L.size, L.yaw, None)
    k = vf.labels_to_kitti(L, VOD_T_CAMERA_RADAR, VOD_P2)
    np.testing.assert_allclose(k.alpha, vf._wrap(k.rotation_y - np.arctan2(k.location[:, 0], k.location[:, 2])),
                               atol=1e-15)
    assert np.all((k.alpha >= -np.pi) & (k.alpha < np.pi))
    assert k.occluded.tolist() == [0] * 12 and k.score.tolist() == [1.0] * 12
    assert k.cls.tolist() == L.cls.tolist() and k.track_id.tolist() == L.track_id.tolist()
    k = vf.labels_to_kitti(L, VOD_T_CAMERA_RADAR, VOD_P2, score=np.linspace(0.1, 0.9, 12))
    np.testing.assert_array_equal(k.score, np.linspace(0.1, 0.9, 12))
    e = vf.KittiLabels.empty()
    assert all(len(getattr(e, f)) == 0 for f in ("cls", "track_id", "occluded", "alpha", "rotation_y", "score"))
    assert e.cls.dtype.kind == "U" and e.track_id.dtype == np.int64 and e.occluded.dtype == np.int64


def test_projection_of_a_thin_box_through_the_camera_plane():
    # A 10 cm wide, 4 m long box on the optical axis from 3.5 m behind to 0.5 m in front of the
    # camera: its front corners project within 150 px of the centre column, but the part between
    # 0.5 m and the cut plane (1 mm) reaches the left and right borders.
    k = vf.KittiLabels.empty()
    k.location, k.dims, k.rotation_y = np.array([[0.0, 1.0, -1.5]]), np.array([[1.5, 0.1, 4.0]]), np.array([np.pi / 2])
    corners = vf.kitti_box_corners(k)
    assert corners[0, :, 2].min() == pytest.approx(-3.5) and corners[0, :, 2].max() == pytest.approx(0.5)
    box = vf.project_boxes(corners, VOD_P2)[0]
    np.testing.assert_allclose(box, _projected_box_by_sampling(corners[0], VOD_P2), atol=0.5)
    assert box[0] == 0.0 and box[2] == 1935.0
    # the same box turned about its vertical axis by 30 deg: still through the plane, still exact
    k.rotation_y = np.array([np.pi / 2 + 0.5])
    corners = vf.kitti_box_corners(k)
    np.testing.assert_allclose(vf.project_boxes(corners, VOD_P2)[0], _projected_box_by_sampling(corners[0], VOD_P2),
                               atol=0.5)
