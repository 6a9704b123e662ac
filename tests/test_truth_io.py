"""The exact-truth sidecar ``ground_truth/NNNNN.npz``: the documented layout, exact round trips,
bytes that depend on the truth only, and errors that name the file."""
from __future__ import annotations

import dataclasses
import io
import zipfile

import numpy as np
import pytest

from radsim.datasets.truth_io import TRUTH_VERSION, load_truth, save_truth, truth_to_arrays
from radsim.datasets.vod_files import VodFormatError
from radsim.frame import FALSE_ALARM, STATIC, ObjectStates, Truth
from radsim.geometry import T_from_xyz_rpy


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
        T_world_ego=T_from_xyz_rpy([1, 2, 0], [0, 0, 0.3]), lidar_point_time=rng.uniform(1.25, 1.35, m))


def assert_truth_equal(a: Truth, b: Truth):
    """Field by field against the Truth itself (not through the writer's own conversion), NaNs
    equal, dtypes kept; the scalar times come back as Python floats."""
    for f in dataclasses.fields(Truth):
        if f.name == "objects":
            continue
        x, y = getattr(a, f.name), getattr(b, f.name)
        np.testing.assert_array_equal(y, x, err_msg=f.name)
        assert np.asarray(y).dtype == np.asarray(x).dtype, f.name
    for f in dataclasses.fields(ObjectStates):
        x, y = getattr(a.objects, f.name), getattr(b.objects, f.name)
        np.testing.assert_array_equal(y, x, err_msg=f.name)
        # class names come back as fixed-width unicode whatever they went in as (empty: float64)
        assert np.asarray(y).dtype.kind == ("U" if f.name == "cls" else np.asarray(x).dtype.kind), f.name
    assert isinstance(b.radar_capture_time, float) and isinstance(b.lidar_time, float)


def _members(path) -> list[zipfile.ZipInfo]:
    with zipfile.ZipFile(path) as zf:
        return zf.infolist()


def _rewrite(path, arrays: dict):
    np.savez(path, **arrays)


def test_truth_round_trip_and_deterministic_bytes(tmp_path):
    t = make_truth(np.random.default_rng(0))
    save_truth(tmp_path / "a.npz", t)
    save_truth(tmp_path / "b.npz", t)
    assert (tmp_path / "a.npz").read_bytes() == (tmp_path / "b.npz").read_bytes()
    back = load_truth(str(tmp_path / "a.npz"))  # a str path as well as a Path
    assert_truth_equal(t, back)
    assert back.objects.cls.dtype.kind == "U"
    with np.load(tmp_path / "a.npz", allow_pickle=False) as z:  # plain npz, no pickles anywhere
        assert "objects_T_world_object" in z.files and all(z[k].dtype != object for k in z.files)
    # empty scans and no objects
    e = make_truth(np.random.default_rng(1), n=0, m=0, k=0)
    save_truth(tmp_path / "e.npz", e)
    assert_truth_equal(e, load_truth(tmp_path / "e.npz"))


def test_layout_is_the_documented_one(tmp_path):
    """Members ``<field>.npy``: ``truth_version`` (the layout version, 1), the Truth fields in their
    order, then ``objects_<field>``; each deflated, dated 1980-01-01 00:00 (the earliest a zip can
    hold: the bytes carry no clock), readable by everyone (0644)."""
    save_truth(tmp_path / "t.npz", make_truth(np.random.default_rng(0)))
    infos = _members(tmp_path / "t.npz")
    want = (["truth_version"] + [f.name for f in dataclasses.fields(Truth) if f.name != "objects"]
            + ["objects_" + f.name for f in dataclasses.fields(ObjectStates)])
    assert [i.filename for i in infos] == [n + ".npy" for n in want]
    for i in infos:
        assert i.date_time == (1980, 1, 1, 0, 0, 0), i.filename
        assert i.compress_type == zipfile.ZIP_DEFLATED, i.filename
        assert (i.external_attr >> 16) & 0o777 == 0o644, i.filename
    with np.load(tmp_path / "t.npz", allow_pickle=False) as z:
        assert z["truth_version"].dtype == np.int64 and z["truth_version"].ndim == 0
        assert int(z["truth_version"]) == TRUTH_VERSION == 1
        assert z["radar_capture_time"].dtype == np.float64 and z["radar_capture_time"].ndim == 0
        assert z["objects_cls"].dtype.kind == "U"


def test_bytes_depend_on_the_values_only(tmp_path):
    # Fortran-ordered or strided arrays and object-dtype class names hold the same truth: same bytes
    t = make_truth(np.random.default_rng(2))
    u = dataclasses.replace(t, T_world_radar=np.asfortranarray(t.T_world_radar),
                            radar_true_xyz=np.asfortranarray(t.radar_true_xyz),
                            radar_velocity=np.stack([t.radar_velocity] * 2, 1)[:, 0],
                            objects=dataclasses.replace(t.objects, cls=t.objects.cls.astype(object)))
    assert not u.T_world_radar.flags.c_contiguous and not u.radar_velocity.flags.c_contiguous
    save_truth(tmp_path / "c.npz", t)
    save_truth(tmp_path / "f.npz", u)
    assert (tmp_path / "c.npz").read_bytes() == (tmp_path / "f.npz").read_bytes()
    with np.load(tmp_path / "f.npz", allow_pickle=False) as z:
        buf = io.BytesIO(zipfile.ZipFile(tmp_path / "f.npz").read("T_world_radar.npy"))
        major, _ = np.lib.format.read_magic(buf)
        read_header = np.lib.format.read_array_header_1_0 if major == 1 else np.lib.format.read_array_header_2_0
        _, fortran, _ = read_header(buf)
        assert not fortran  # stored in C order
        np.testing.assert_array_equal(z["T_world_radar"], t.T_world_radar)


def test_fields_with_defaults_may_be_absent(tmp_path):
    # T_world_ego and lidar_point_time have defaults: a sidecar without them still loads
    arrays = truth_to_arrays(make_truth(np.random.default_rng(0)))
    del arrays["T_world_ego"], arrays["lidar_point_time"]
    _rewrite(tmp_path / "old.npz", arrays)
    back = load_truth(tmp_path / "old.npz")
    np.testing.assert_array_equal(back.T_world_ego, np.eye(4))
    assert back.lidar_point_time.shape == (0,)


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


@pytest.mark.parametrize("change, problem", [
    (lambda a: a.update(truth_version=np.array(2)), "v2.npz: truth_version 2, this radsim reads 1"),
    (lambda a: a.pop("truth_version"), "v2.npz: truth_version -1, this radsim reads 1"),
    (lambda a: a.update(radar_body_xyz=a["radar_body_xyz"][:, :2]), "radar_body_xyz has shape"),
    (lambda a: a.update(objects_size=a["objects_size"][:-1]), "objects_size has 2 rows, objects_track_id has 3"),
    (lambda a: a.update(objects_velocity=a["objects_velocity"][:-1]), "objects_velocity has 2 rows"),
])
def test_inconsistent_sidecars_are_refused(tmp_path, change, problem):
    arrays = truth_to_arrays(make_truth(np.random.default_rng(0)))
    change(arrays)
    _rewrite(tmp_path / "v2.npz", arrays)
    with pytest.raises(VodFormatError, match=problem):
        load_truth(tmp_path / "v2.npz")


def test_object_arrays_are_refused_on_writing(tmp_path):
    t = make_truth(np.random.default_rng(0))
    bad = dataclasses.replace(t, radar_velocity=np.array([1.0, None, 2.0], dtype=object))
    with pytest.raises(TypeError, match="radar_velocity.*object array"):
        save_truth(tmp_path / "x.npz", bad)
    assert not (tmp_path / "x.npz").exists()
