"""The exact-truth sidecar of simulated datasets: ``DIR/ground_truth/NNNNN.npz``.

One ``.npz`` (a zip of ``.npy`` arrays, readable with ``np.load(path, allow_pickle=False)``) per
frame, holding every field of :class:`radsim.frame.Truth` under the same name, with the
:class:`radsim.frame.ObjectStates` flattened as ``objects_<field>`` (``objects_track_id``,
``objects_cls``, ``objects_size``, ``objects_T_world_object``, ``objects_velocity``,
``objects_angular_velocity``). Scalars are 0-d float64 arrays, class names fixed-width unicode
(``<U``), never object arrays, so loading can never unpickle (run) anything. ``truth_version``
is the layout version.

The zip is written by hand with a fixed member date and order, so the same truth always gives the
same bytes (``np.savez`` stamps the current time into the zip). Its layout is exactly what Python's
``zipfile`` writes for deflated members opened with ``force_zip64=True`` on a seekable stream
(a zip64 extra field in each local header, none in the central directory): built directly with
``struct`` and one ``zlib`` call per member, about twice as fast, which matters at one sidecar per
generated frame (tests/test_generate.py compares the two byte for byte). For the same reason each
member's ``.npy`` header is made once per dtype and shape, and small members that repeat from
frame to frame (a sequence's object ids, classes and sizes, empty arrays) are deflated once.
"""
from __future__ import annotations

import dataclasses
import io
import struct
import zipfile
import zlib
from pathlib import Path

import numpy as np

from ..frame import ObjectStates, Truth
from .vod_files import VodFormatError, atomic_write

TRUTH_VERSION = 1
_OBJ = "objects_"
_ZIP_DATE = (1980, 1, 1, 0, 0, 0)  # the earliest date a zip can hold; fixed for identical bytes


def _fields(cls) -> list[dataclasses.Field]:
    return list(dataclasses.fields(cls))


def truth_to_arrays(truth: Truth) -> dict[str, np.ndarray]:
    """The sidecar's arrays, in a fixed order (Truth fields, then ``objects_*``)."""
    out: dict[str, np.ndarray] = {"truth_version": np.array(TRUTH_VERSION, np.int64)}
    for f in _fields(Truth):
        if f.name == "objects":
            continue
        out[f.name] = _as_array(getattr(truth, f.name), f.name)
    for f in _fields(ObjectStates):
        value = getattr(truth.objects, f.name)
        out[_OBJ + f.name] = (np.asarray(value).astype(str) if f.name == "cls"
                              else _as_array(value, _OBJ + f.name))
    return out


def _as_array(value, name: str) -> np.ndarray:
    a = np.asarray(value)
    if a.dtype == object:
        raise TypeError(f"truth field {name!r} is an object array; the sidecar stores plain arrays only")
    return a if a.flags.c_contiguous else a.copy(order="C")  # (ascontiguousarray makes 0-d 1-d)


def save_truth(path, truth: Truth) -> None:
    """Write the sidecar atomically (:func:`truth_bytes`)."""
    atomic_write(path, truth_bytes(truth))


# the zip records (APPNOTE 4.3.7, 4.3.12, 4.3.16, 4.5.3) as zipfile packs them
_LOCAL = struct.Struct("<4s2B4HL2L2H")
_CENTRAL = struct.Struct("<4s4B4HL2L5H2L")
_END = struct.Struct("<4s4H2LH")
_ZIP64_EXTRA = struct.Struct("<HHQQ")
_ZIP64_VERSION, _UNIX, _DEFLATED_METHOD = 45, 3, 8
_DOSDATE = (_ZIP_DATE[0] - 1980) << 9 | _ZIP_DATE[1] << 5 | _ZIP_DATE[2]
_DOSTIME = _ZIP_DATE[3] << 11 | _ZIP_DATE[4] << 5 | _ZIP_DATE[5] // 2
_MODE = 0o644 << 16  # external attributes: -rw-r--r--


_NPY_HEADERS: dict = {}  # (dtype, shape) -> the .npy header write_array writes for them
_DEFLATED: dict = {}  # raw member bytes -> (crc32, raw deflate): members that repeat from frame to frame
_MEMO_MAX_BYTES = 16384  # only small members are remembered (object tables, scalars, empty arrays)
_MEMO_MAX_ENTRIES = 256


def _npy(arr: np.ndarray) -> bytes:
    """The bytes ``np.lib.format.write_array`` writes for ``arr`` (C-contiguous, no objects): its
    version 1.0 header (made once per dtype and shape by numpy itself) and the array's bytes."""
    key = (arr.dtype, arr.shape)
    header = _NPY_HEADERS.get(key)
    if header is None:
        buf = io.BytesIO()
        try:
            np.lib.format.write_array_header_1_0(buf, np.lib.format.header_data_from_array_1_0(arr))
        except ValueError:  # a header too long for version 1.0: write_array would pick another version
            buf = io.BytesIO()
            np.lib.format.write_array(buf, arr, allow_pickle=False)
            return buf.getvalue()
        if len(_NPY_HEADERS) > 4096:
            _NPY_HEADERS.clear()
        header = _NPY_HEADERS[key] = buf.getvalue()
    return header + arr.tobytes()


def _deflate(raw: bytes) -> tuple[int, bytes]:
    """``(crc32, raw deflate)`` of a member, as zipfile's compressor makes them. Small members that
    repeat (a sequence's object ids, classes, sizes; empty arrays) are deflated once: the same
    input gives the same output, so remembering it changes no byte."""
    if len(raw) <= _MEMO_MAX_BYTES:
        hit = _DEFLATED.get(raw)
        if hit is not None:
            return hit
    out = zlib.crc32(raw), zlib.compress(raw, zlib.Z_DEFAULT_COMPRESSION, -15)  # as zipfile's compressor
    if len(raw) <= _MEMO_MAX_BYTES:
        if len(_DEFLATED) >= _MEMO_MAX_ENTRIES:
            _DEFLATED.clear()
        _DEFLATED[raw] = out
    return out


def truth_bytes(truth: Truth) -> bytes:
    """The sidecar's bytes: a deflated zip of ``.npy`` members; same truth, same bytes."""
    parts, central, offset = [], [], 0
    for name, arr in truth_to_arrays(truth).items():
        raw = _npy(arr)
        crc, data = _deflate(raw)
        fname = (name + ".npy").encode("ascii")
        local = _LOCAL.pack(b"PK\x03\x04", _ZIP64_VERSION, 0, 0, _DEFLATED_METHOD, _DOSTIME, _DOSDATE, crc,
                            0xFFFFFFFF, 0xFFFFFFFF, len(fname), _ZIP64_EXTRA.size)
        parts += [local, fname, _ZIP64_EXTRA.pack(1, 16, len(raw), len(data)), data]
        central += [_CENTRAL.pack(b"PK\x01\x02", _ZIP64_VERSION, _UNIX, _ZIP64_VERSION, 0, 0, _DEFLATED_METHOD,
                                  _DOSTIME, _DOSDATE, crc, len(data), len(raw), len(fname), 0, 0, 0, 0,
                                  _MODE, offset), fname]
        offset += len(local) + len(fname) + _ZIP64_EXTRA.size + len(data)
    size = sum(map(len, central))
    if offset + size > 0xFFFFFFFF:  # never for a frame's truth (kilobytes): refuse rather than write zip64 records
        raise ValueError("truth sidecar over 4 GiB")
    end = _END.pack(b"PK\x05\x06", 0, 0, len(central) // 2, len(central) // 2, size, offset, 0)
    return b"".join(parts + central + [end])


def truth_bytes_zipfile(truth: Truth) -> bytes:
    """The same bytes through Python's ``zipfile`` (the reference :func:`truth_bytes` is tested against)."""
    buf = io.BytesIO()
    with zipfile.ZipFile(buf, "w") as zf:
        for name, arr in truth_to_arrays(truth).items():
            info = zipfile.ZipInfo(name + ".npy", date_time=_ZIP_DATE)
            info.compress_type = zipfile.ZIP_DEFLATED
            info.external_attr = _MODE
            with zf.open(info, "w", force_zip64=True) as f:
                np.lib.format.write_array(f, arr, allow_pickle=False)
    return buf.getvalue()


def _required(cls) -> list[str]:
    return [f.name for f in _fields(cls)
            if f.default is dataclasses.MISSING and f.default_factory is dataclasses.MISSING]


def load_truth(path) -> Truth:
    """Read a sidecar written by :func:`save_truth` (``allow_pickle=False``: nothing is executed).

    Raises :class:`~radsim.datasets.vod_files.VodFormatError` naming the file for a missing file,
    a file that is not an ``.npz``, missing keys, or per-point arrays of inconsistent length.
    """
    path = Path(path)
    if not path.is_file():
        raise VodFormatError(path, "missing file")
    try:
        with np.load(path, allow_pickle=False) as npz:
            arrays = {k: npz[k] for k in npz.files}
    except (zipfile.BadZipFile, ValueError, OSError, EOFError) as e:
        raise VodFormatError(path, f"not a readable .npz truth sidecar ({e})") from None
    want = [n for n in _required(Truth) if n != "objects"] + [_OBJ + n for n in _required(ObjectStates)]
    missing = [k for k in want if k not in arrays]
    if missing:
        raise VodFormatError(path, f"missing keys {', '.join(missing)} (is this a radsim truth sidecar?)")
    version = int(arrays.get("truth_version", -1))
    if version != TRUTH_VERSION:
        raise VodFormatError(path, f"truth_version {version}, this radsim reads {TRUTH_VERSION}")

    def value(name: str, field_type: str):
        a = arrays[name]
        return float(a) if a.ndim == 0 and field_type in ("float", float) else a

    objects = ObjectStates(**{f.name: (arrays[_OBJ + f.name].astype(str) if f.name == "cls"
                                       else arrays[_OBJ + f.name])
                              for f in _fields(ObjectStates) if _OBJ + f.name in arrays})
    kwargs = {f.name: value(f.name, f.type) for f in _fields(Truth)
              if f.name != "objects" and f.name in arrays}
    truth = Truth(objects=objects, **kwargs)
    _check_lengths(path, truth)
    return truth


def _check_lengths(path, truth: Truth) -> None:
    n = len(truth.radar_instance)
    for name in ("radar_true_xyz", "radar_body_xyz"):
        if getattr(truth, name).shape != (n, 3):
            raise VodFormatError(path, f"{name} has shape {getattr(truth, name).shape}, expected ({n}, 3) "
                                       "to match radar_instance")
    k = len(truth.objects.track_id)
    for f in _fields(ObjectStates):
        a = getattr(truth.objects, f.name)
        if len(a) != k:
            raise VodFormatError(path, f"{_OBJ}{f.name} has {len(a)} rows, objects_track_id has {k}")
