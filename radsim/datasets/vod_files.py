"""Readers and writers of the single files of the View-of-Delft (VoD) layout, each validating its input.

Formats (also in ``docs/datasets.md``, section File formats, with what rewrites byte for byte):

- ``velodyne/NNNNN.bin``: little-endian float32, row-major, radar N x 7
  ``[x, y, z, RCS, v_r, v_r_compensated, time]``, lidar N x 4 ``[x, y, z, reflectance]``.
- ``calib/NNNNN.txt``: 7 KITTI lines ``P0 P1 P2 P3 R0_rect Tr_velo_to_cam Tr_imu_to_velo``; the devkit
  reads them *by position* (line 3 = P2, line 6 = ``Tr_velo_to_cam`` = T_camera_sensor, 3 x 4
  row-major) and splits on single spaces.
- ``pose/NNNNN.json``: three JSON objects, one per line, ``odomToCamera``, ``mapToCamera``,
  ``UTMToCamera``, each 16 row-major floats of the camera pose (T_odom_camera ...); no trailing newline.
- ``label_2/NNNNN.txt``: 16 single-space separated fields per line,
  ``class track_id occluded alpha left top right bottom h w l x y z rotation score``, camera frame,
  ``x y z`` the box bottom centre; ``rotation`` is about the *lidar* -Z axis,
  lidar yaw = ``-(rotation + pi/2)`` (the devkit's ``get_transformed_3d_label_corners``).

Every reader raises :class:`VodFormatError` (a ``ValueError``) whose message names the file and
the problem. Every writer has an encoder beside it (``bin_bytes``, ``calib_text``, ``pose_text``,
``labels_text``) and goes through :func:`atomic_write`, so no partial file is ever visible; many
files at once (a generator's work unit) go through :class:`StagedFiles`, which makes them durable
with one sync instead of one per file. Numbers are written with Python's ``repr`` (shortest string
that round-trips), so write -> read is exact in float64.
"""
from __future__ import annotations

import ctypes
import json
import os
import sys
import tempfile
from dataclasses import dataclass
from decimal import Decimal
from pathlib import Path

import numpy as np

from ..frame import Labels, Poses
from ..geometry import apply_T, rotate

RADAR_WIDTH = 7
LIDAR_WIDTH = 4
CALIB_KEYS = ("P0", "P1", "P2", "P3", "R0_rect", "Tr_velo_to_cam", "Tr_imu_to_velo")
POSE_KEYS = ("odomToCamera", "mapToCamera", "UTMToCamera")
LABEL_FIELDS = 16
IMAGE_SIZE = (1936, 1216)  # VoD camera, width x height (px)
NEAR_PLANE = 1e-3  # m; box parts closer to the camera plane than this are cut off before projecting
_ORTHO_TOL = 1e-5  # VoD prints rotations to ~1e-7; anything worse is not a rigid transform


class VodFormatError(ValueError):
    """A VoD file is missing or malformed. The message names the file and the problem."""

    def __init__(self, path, problem: str):
        self.path = Path(path)
        self.problem = problem
        super().__init__(f"{self.path}: {problem}")

    def __reduce__(self):  # picklable (worker processes, Ray tasks): rebuilt from (path, problem)
        return type(self), (self.path, self.problem)


# --------------------------------------------------------------------------------------------
# atomic writes
# --------------------------------------------------------------------------------------------
def atomic_write(path, data: bytes | str) -> None:
    """Write ``data`` to ``path`` so that no partial file is ever visible.

    The bytes go to a temporary file in the same folder (same file system), are fsync'ed, and the
    temporary file is renamed over ``path`` with ``os.replace`` (atomic on POSIX and Windows).
    ``str`` is encoded as UTF-8 with no newline translation. Parent folders are created.
    """
    path = Path(path)
    if isinstance(data, str):
        data = data.encode("utf-8")
    path.parent.mkdir(parents=True, exist_ok=True)
    fd, tmp = tempfile.mkstemp(dir=path.parent, prefix=f".{path.name}.", suffix=".tmp")
    try:
        with os.fdopen(fd, "wb") as f:
            f.write(data)
            f.flush()
            os.fsync(f.fileno())
        os.chmod(tmp, 0o644)  # mkstemp creates 0600; datasets are meant to be shared
        os.replace(tmp, path)
    except BaseException:
        try:
            os.unlink(tmp)
        except FileNotFoundError:
            pass
        raise


TEMP_SUFFIX = ".tmp"  # temporary siblings are ".NAME.TOKEN.tmp": hidden, and removable by pattern


class StagedFiles:
    """Many files put in place together, durable with one sync instead of one per file.

    ``stage(path, data)`` writes ``data`` to a temporary sibling ``.NAME.TOKEN.tmp`` (same folder,
    so the same file system); nothing is visible under ``path`` yet. ``commit()`` then

    1. makes the staged bytes durable: one ``syncfs`` of their file system (Linux), else an
       ``fsync`` per staged file;
    2. renames each temporary file over its path (``os.replace``, atomic);
    3. makes the renames durable too: a second ``syncfs``, else an ``fsync`` per folder.

    The data is on disk before any name points at it, so neither a killed process nor a power
    loss can leave a partial file under a final name: a file is there whole or not at all (plus,
    at worst, stray temporary files, which the generator removes on its next run). ``discard()``
    removes whatever is staged. Staging the same path twice keeps the last bytes.
    """

    def __init__(self):
        self._token = os.urandom(6).hex()  # per batch: two attempts at the same file never collide
        self._staged: dict[str, str] = {}  # final path -> temporary path

    def __len__(self) -> int:
        return len(self._staged)

    def stage(self, path, data: bytes | str) -> None:
        path = os.fspath(path)
        if isinstance(data, str):
            data = data.encode("utf-8")
        folder, name = os.path.split(path)
        tmp = os.path.join(folder, f".{name}.{self._token}{TEMP_SUFFIX}")
        try:
            fd = os.open(tmp, os.O_WRONLY | os.O_CREAT | os.O_TRUNC, 0o644)
        except FileNotFoundError:
            os.makedirs(folder, exist_ok=True)
            fd = os.open(tmp, os.O_WRONLY | os.O_CREAT | os.O_TRUNC, 0o644)
        try:
            os.fchmod(fd, 0o644)  # as atomic_write: datasets are meant to be shared, whatever the umask
            view = memoryview(data)
            while view:
                view = view[os.write(fd, view):]
        finally:
            os.close(fd)
        self._staged[path] = tmp

    def commit(self) -> None:
        if not self._staged:
            return
        folders = sorted({os.path.dirname(p) for p in self._staged})
        if not _syncfs(folders[0]):
            for tmp in self._staged.values():
                fd = os.open(tmp, os.O_RDONLY)
                try:
                    os.fsync(fd)
                finally:
                    os.close(fd)
        for path, tmp in self._staged.items():
            os.replace(tmp, path)
        self._staged.clear()
        if not _syncfs(folders[0]):  # one journal commit for all the renames
            for folder in folders:
                _fsync_folder(folder)

    def discard(self) -> None:
        for tmp in self._staged.values():
            try:
                os.unlink(tmp)
            except FileNotFoundError:
                pass
        self._staged.clear()


def _libc_syncfs():
    if not sys.platform.startswith("linux"):
        return None
    try:
        return ctypes.CDLL(None, use_errno=True).syncfs
    except (OSError, AttributeError):
        return None


_SYNCFS = _libc_syncfs()


def _syncfs(folder) -> bool:
    """Flush every dirty page of ``folder``'s file system (one call); False where unsupported."""
    if _SYNCFS is None:
        return False
    fd = os.open(folder, os.O_RDONLY)
    try:
        return _SYNCFS(fd) == 0
    finally:
        os.close(fd)


def _fsync_folder(folder) -> None:
    if os.name != "posix":
        return  # folders cannot be opened for fsync on Windows; the renames are journaled there
    fd = os.open(folder, os.O_RDONLY)
    try:
        os.fsync(fd)
    finally:
        os.close(fd)


def read_text(path) -> str:
    """A text file's content (UTF-8), with VodFormatError for a missing or undecodable file."""
    path = Path(path)
    try:
        raw = path.read_bytes()
    except FileNotFoundError:
        raise VodFormatError(path, "missing file") from None
    except IsADirectoryError:
        raise VodFormatError(path, "is a folder, expected a file") from None
    try:
        return raw.decode("utf-8")
    except UnicodeDecodeError as e:
        raise VodFormatError(path, f"not UTF-8 text ({e.reason} at byte {e.start})") from None


def _fmt(x) -> str:
    """Shortest decimal that reads back to the same float64 (``repr``), as the real VoD files."""
    return repr(float(x))


def _fmt18(x) -> str:
    """The lidar calib style: the shortest decimal, zero-padded (or rounded) to 18 places."""
    return format(Decimal(repr(float(x))), ".18f")


def _parse_floats(path, tokens, what: str) -> np.ndarray:
    try:
        values = np.array([float(t) for t in tokens], dtype=np.float64)
    except ValueError as e:
        raise VodFormatError(path, f"{what}: not a number ({e})") from None
    if not np.all(np.isfinite(values)):
        raise VodFormatError(path, f"{what}: NaN or inf value")
    return values


def _check_rigid(path, T: np.ndarray, what: str) -> None:
    R = T[:3, :3]
    err = np.abs(R @ R.T - np.eye(3)).max()
    if err > _ORTHO_TOL or np.linalg.det(R) <= 0:
        raise VodFormatError(path, f"{what}: rotation part is not a rotation (|R R^T - I| = {err:.2g})")


# --------------------------------------------------------------------------------------------
# point clouds
# --------------------------------------------------------------------------------------------
def read_bin(path, columns: int) -> np.ndarray:
    """Read a VoD ``.bin`` point cloud: float32 ``(N, columns)`` (7 radar, 4 lidar).

    Checks that the size is a whole number of rows, that every value is finite, and for radar
    (7 columns) that the time column holds scan indices (whole numbers <= 0), which also catches
    most lidar files read as radar.
    """
    path = Path(path)
    try:
        raw = path.read_bytes()
    except FileNotFoundError:
        raise VodFormatError(path, "missing file") from None
    row = 4 * columns
    if len(raw) % row:
        raise VodFormatError(
            path, f"truncated or wrong width: {len(raw)} bytes is not a whole number of "
                  f"{columns}-column float32 rows ({row} bytes each)")
    points = np.frombuffer(raw, dtype="<f4").reshape(-1, columns).astype(np.float32)
    bad = ~np.isfinite(points)
    if bad.any():
        rows = np.flatnonzero(bad.any(axis=1))
        raise VodFormatError(path, f"NaN or inf values in {len(rows)} rows (first row {rows[0]})")
    if columns == RADAR_WIDTH and len(points):
        t = points[:, 6]
        if np.any(t > 0) or np.any(t != np.round(t)):
            raise VodFormatError(
                path, "time column (7th) must hold scan indices 0, -1, -2, ...: wrong width or "
                      f"not a radar file (values {t.min():g}..{t.max():g})")
    return points


def bin_bytes(array: np.ndarray, path="") -> bytes:
    """A point cloud as the bytes of a ``.bin``: little-endian float32, row-major (refuses NaN/inf
    and non-2D input; ``path`` only names the file in the error)."""
    a = np.asarray(array)
    if a.ndim != 2:
        raise ValueError(f"{path}: point array must be 2-D (N, C), got shape {a.shape}")
    a = np.ascontiguousarray(a, dtype="<f4")
    if not np.all(np.isfinite(a)):
        raise ValueError(f"{path}: refusing to write NaN or inf values")
    return a.tobytes()


def write_bin(path, array: np.ndarray) -> None:
    """Write a point cloud as little-endian float32, row-major (refuses NaN/inf and non-2D input)."""
    atomic_write(path, bin_bytes(array, path))


# --------------------------------------------------------------------------------------------
# calibration
# --------------------------------------------------------------------------------------------
def _split_calib_line(path, line: str, lineno: int, key: str, count: int | tuple[int, ...]) -> list[str]:
    head, sep, rest = line.partition(":")
    if not sep or head != key:
        raise VodFormatError(path, f"line {lineno}: expected '{key}:' (the devkit reads lines by "
                                   f"position), got {line[:30]!r}")
    body = rest.strip(" ")
    tokens = body.split(" ") if body else []
    if "" in tokens or "\t" in body:
        raise VodFormatError(path, f"line {lineno} ({key}): numbers must be separated by single spaces")
    counts = (count,) if isinstance(count, int) else count
    if len(tokens) not in counts:
        want = " or ".join(map(str, counts))
        raise VodFormatError(path, f"line {lineno} ({key}): {len(tokens)} numbers, expected {want}")
    return tokens


def read_calib(path) -> tuple[np.ndarray, np.ndarray]:
    """Read a VoD calib file: ``(T_camera_sensor (4, 4), P2 (3, 4))``, float64.

    The file must have exactly the 7 KITTI lines in order (a final newline is optional, as in the
    real files). ``T_camera_sensor`` is line 6 ``Tr_velo_to_cam`` (lidar -> camera in ``lidar/``,
    radar -> camera in ``radar/``), returned as printed (not re-orthonormalised).
    """
    text = read_text(path)
    lines = text.split("\n")
    if lines and lines[-1] == "":
        lines = lines[:-1]
    if len(lines) != len(CALIB_KEYS):
        raise VodFormatError(path, f"{len(lines)} lines, expected the 7 KITTI calib lines "
                                   f"{' '.join(CALIB_KEYS)}")
    values = {}
    for i, (line, key) in enumerate(zip(lines, CALIB_KEYS)):
        count = 9 if key == "R0_rect" else (0, 12) if key == "Tr_imu_to_velo" else 12
        tokens = _split_calib_line(path, line.rstrip("\r"), i + 1, key, count)
        values[key] = _parse_floats(path, tokens, f"line {i + 1} ({key})")
    P2 = values["P2"].reshape(3, 4)
    T = np.eye(4)
    T[:3] = values["Tr_velo_to_cam"].reshape(3, 4)
    _check_rigid(path, T, "line 6 (Tr_velo_to_cam)")
    return T, P2


def write_calib(path, T_camera_sensor: np.ndarray, P2: np.ndarray, flavour: str = "radar") -> None:
    """Write the 7-line KITTI calib file the devkit parses by line position (:func:`calib_text`)."""
    atomic_write(path, calib_text(T_camera_sensor, P2, flavour, path))


def calib_text(T_camera_sensor: np.ndarray, P2: np.ndarray, flavour: str = "radar", path="") -> str:
    """The 7-line KITTI calib file the devkit parses by line position.

    P0..P3 all hold ``P2`` and ``R0_rect`` is the identity, as in every real VoD file. The two
    real byte layouts are available: ``flavour="radar"`` (numbers as ``repr``, last line
    ``"Tr_imu_to_velo: "`` with a final newline, as ``radar/training/calib``) and
    ``flavour="lidar"`` (``Tr_velo_to_cam`` as the shortest decimal padded with zeros to 18
    places, last line ``"Tr_imu_to_velo:"`` with no final newline, as ``lidar/training/calib``).
    Only ``"radar"`` round-trips every float64 exactly (18 fixed places cut values whose shortest
    form needs more, e.g. 1.2345678901234567e-05), so the generator uses it for both folders.
    """
    T = np.asarray(T_camera_sensor, dtype=np.float64)
    P2 = np.asarray(P2, dtype=np.float64)
    if T.shape != (4, 4) or P2.shape != (3, 4):
        raise ValueError(f"{path}: need T_camera_sensor (4, 4) and P2 (3, 4), got {T.shape}, {P2.shape}")
    if not (np.all(np.isfinite(T)) and np.all(np.isfinite(P2))):
        raise ValueError(f"{path}: refusing to write NaN or inf calibration")
    if flavour not in ("radar", "lidar"):
        raise ValueError(f"flavour must be 'radar' or 'lidar', got {flavour!r}")
    p = " ".join(map(_fmt, P2.ravel()))
    fmt_tr = _fmt if flavour == "radar" else _fmt18
    lines = [f"P{i}: {p}" for i in range(4)]
    lines.append("R0_rect: " + " ".join(map(_fmt, np.eye(3).ravel())))
    lines.append("Tr_velo_to_cam: " + " ".join(map(fmt_tr, T[:3].ravel())))
    tail = "Tr_imu_to_velo: \n" if flavour == "radar" else "Tr_imu_to_velo:"
    return "\n".join(lines) + "\n" + tail


# --------------------------------------------------------------------------------------------
# poses
# --------------------------------------------------------------------------------------------
def read_pose(path) -> Poses:
    """Read a VoD pose file (three JSON lines) into :class:`radsim.frame.Poses` (float64).

    ``XToCamera`` is the camera pose in X (maps camera points into X), i.e. ``T_X_camera``.
    A single final newline is accepted (the devkit's line-by-line ``json.loads`` accepts it);
    empty lines are not (they break the devkit).
    """
    text = read_text(path)
    lines = text.split("\n")
    if len(lines) == 4 and lines[-1] == "":
        lines = lines[:-1]
    if len(lines) != 3 or any(not ln.strip() for ln in lines):
        raise VodFormatError(path, f"expected 3 non-empty JSON lines {', '.join(POSE_KEYS)}, got "
                                   f"{len(lines)} lines (empty lines break the devkit)")
    mats = []
    for i, (line, key) in enumerate(zip(lines, POSE_KEYS)):
        try:
            obj = json.loads(line)
        except json.JSONDecodeError as e:
            raise VodFormatError(path, f"line {i + 1}: not JSON ({e.msg})") from None
        if not isinstance(obj, dict) or list(obj) != [key]:
            got = list(obj) if isinstance(obj, dict) else type(obj).__name__
            raise VodFormatError(path, f"line {i + 1}: expected a JSON object with the one key "
                                       f"{key!r}, got {got}")
        v = obj[key]
        if not isinstance(v, list) or len(v) != 16 or not all(
                isinstance(x, (int, float)) and not isinstance(x, bool) for x in v):
            raise VodFormatError(path, f"line {i + 1} ({key}): expected a list of 16 numbers")
        T = _parse_floats(path, v, f"line {i + 1} ({key})").reshape(4, 4)
        if not np.array_equal(T[3], [0.0, 0.0, 0.0, 1.0]):
            raise VodFormatError(path, f"line {i + 1} ({key}): last row is {T[3].tolist()}, not [0, 0, 0, 1]")
        _check_rigid(path, T, f"line {i + 1} ({key})")
        mats.append(T)
    return Poses(*mats)


def write_pose(path, poses: Poses) -> None:
    """Write the three pose lines exactly as the real files (:func:`pose_text`)."""
    atomic_write(path, pose_text(poses, path))


def pose_text(poses: Poses, path="") -> str:
    """The three pose lines exactly as the real files: ``json.dumps`` per line, no final newline."""
    mats = (poses.T_odom_camera, poses.T_map_camera, poses.T_utm_camera)
    lines = []
    for key, T in zip(POSE_KEYS, mats):
        T = np.asarray(T, dtype=np.float64)
        if T.shape != (4, 4) or not np.all(np.isfinite(T)):
            raise ValueError(f"{path}: {key} must be a finite (4, 4) matrix")
        lines.append(json.dumps({key: [float(x) for x in T.ravel()]}))
    return "\n".join(lines)


# --------------------------------------------------------------------------------------------
# labels
# --------------------------------------------------------------------------------------------
@dataclass
class KittiLabels:
    """The 16 raw fields of a VoD ``label_2`` file, one row per object (camera frame).

    ``dims`` is (h, w, l); ``location`` the box *bottom* centre in camera coordinates (x right,
    y down, z forward); ``rotation_y`` the VoD rotation (about the lidar -Z axis, lidar yaw =
    ``-(rotation_y + pi/2)``); ``bbox`` (left, top, right, bottom) px.
    """

    cls: np.ndarray  # (K,) str
    track_id: np.ndarray  # (K,) int64
    occluded: np.ndarray  # (K,) int64
    alpha: np.ndarray  # (K,)
    bbox: np.ndarray  # (K, 4)
    dims: np.ndarray  # (K, 3) h, w, l
    location: np.ndarray  # (K, 3)
    rotation_y: np.ndarray  # (K,)
    score: np.ndarray  # (K,)

    def __len__(self) -> int:
        return len(self.cls)

    @classmethod
    def empty(cls) -> "KittiLabels":
        z = np.zeros(0)
        return cls(np.zeros(0, dtype="<U16"), np.zeros(0, np.int64), np.zeros(0, np.int64), z.copy(),
                   np.zeros((0, 4)), np.zeros((0, 3)), np.zeros((0, 3)), z.copy(), z.copy())


def _parse_int(path, tok: str, lineno: int, what: str) -> int:
    try:
        return int(tok)
    except ValueError:
        raise VodFormatError(path, f"line {lineno}: {what} {tok!r} is not an integer") from None


def read_labels(path) -> KittiLabels:
    """Read a ``label_2`` file. An empty file means no objects.

    Every line must have exactly 16 single-space separated fields (the devkit splits on
    whitespace and unpacks 16); blank lines, which break the devkit, are refused. A single
    final newline is expected (real files have one) but not required.
    """
    text = read_text(path)
    lines = text.split("\n")
    if lines[-1] == "":
        lines = lines[:-1]
    rows = []
    for i, line in enumerate(lines, start=1):
        line = line.rstrip("\r")
        if not line.strip():
            raise VodFormatError(path, f"line {i}: blank line (breaks the devkit)")
        tokens = line.split(" ")
        if "" in tokens or "\t" in line:
            raise VodFormatError(path, f"line {i}: fields must be separated by single spaces")
        if len(tokens) != LABEL_FIELDS:
            raise VodFormatError(path, f"line {i}: {len(tokens)} fields, expected {LABEL_FIELDS} "
                                       "(class track_id occluded alpha bbox(4) h w l x y z rotation score)")
        nums = _parse_floats(path, [tokens[3]] + tokens[4:], f"line {i}")
        if np.any(nums[5:8] <= 0):
            raise VodFormatError(path, f"line {i}: box size h w l must be positive, got {nums[5:8].tolist()}")
        rows.append((tokens[0], _parse_int(path, tokens[1], i, "track id"),
                     _parse_int(path, tokens[2], i, "occluded"), nums))
    if not rows:
        return KittiLabels.empty()
    nums = np.stack([r[3] for r in rows])
    return KittiLabels(
        cls=np.array([r[0] for r in rows]), track_id=np.array([r[1] for r in rows], np.int64),
        occluded=np.array([r[2] for r in rows], np.int64), alpha=nums[:, 0], bbox=nums[:, 1:5],
        dims=nums[:, 5:8], location=nums[:, 8:11], rotation_y=nums[:, 11], score=nums[:, 12])


def _fmt_score(s: float) -> str:
    # ground truth carries score "1" in VoD; keep whole scores as integers so real files round-trip
    return str(int(s)) if float(s).is_integer() else _fmt(s)


def write_labels(path, kitti: KittiLabels) -> None:
    """Write a ``label_2`` file (:func:`labels_text`)."""
    atomic_write(path, labels_text(kitti, path))


def labels_text(kitti: KittiLabels, path="") -> str:
    """A ``label_2`` file: one line per object, single spaces, a final newline, no blank lines;
    empty when there are no objects."""
    k = len(kitti)
    nums = np.column_stack([kitti.alpha, kitti.bbox, kitti.dims, kitti.location, kitti.rotation_y,
                            kitti.score]).astype(np.float64) if k else np.zeros((0, 13))
    if not np.all(np.isfinite(nums)):
        raise ValueError(f"{path}: refusing to write NaN or inf label values")
    if not len(kitti.track_id) == len(kitti.occluded) == k:
        raise ValueError(f"{path}: {k} classes, {len(kitti.track_id)} track ids, {len(kitti.occluded)} occluded flags")
    lines = []
    # Python floats (tolist) print as their float64 (repr), without a numpy scalar per number
    for name, tid, occ, row in zip(np.asarray(kitti.cls).tolist(), np.asarray(kitti.track_id).tolist(),
                                   np.asarray(kitti.occluded).tolist(), nums.tolist()):
        name = str(name)
        if not name or any(c.isspace() for c in name):
            raise ValueError(f"{path}: class name {name!r} must be one word")
        lines.append(f"{name} {int(tid)} {int(occ)} {' '.join(map(_fmt, row[:12]))} {_fmt_score(row[12])}\n")
    return "".join(lines)


# --------------------------------------------------------------------------------------------
# label conversions (camera-frame KITTI fields <-> radar-frame boxes)
# --------------------------------------------------------------------------------------------
def _default_T_camera_lidar() -> np.ndarray:
    from ..sensors.rig import VOD_T_CAMERA_LIDAR

    return VOD_T_CAMERA_LIDAR


def _wrap(a: np.ndarray) -> np.ndarray:
    """Angles into [-pi, pi)."""
    return (np.asarray(a) + np.pi) % (2 * np.pi) - np.pi


def kitti_to_labels(kitti: KittiLabels, T_camera_radar: np.ndarray,
                    T_camera_lidar: np.ndarray | None = None) -> Labels:
    """Convert VoD label fields to :class:`radsim.frame.Labels` in the radar frame.

    VoD boxes stand on the *lidar* z axis: the devkit moves the bottom centre into the lidar frame,
    builds the box there with yaw ``-(rotation + pi/2)`` about lidar z and height along lidar z.
    So the geometric centre is ``bottom + h/2 * z_lidar``, mapped into the radar frame, and the
    radar yaw is the direction of the box's heading vector expressed in the radar frame (its small
    out-of-plane part, from the ~0.5 deg tilt between the two sensors, is dropped).
    ``T_camera_lidar`` defaults to VoD's lidar calibration (the same in every VoD frame).
    """
    T_cl = _default_T_camera_lidar() if T_camera_lidar is None else np.asarray(T_camera_lidar, np.float64)
    T_rl = np.linalg.inv(T_camera_radar) @ T_cl
    k = len(kitti)
    h, w, l = (np.asarray(kitti.dims, np.float64).reshape(k, 3)[:, j] for j in range(3))
    bottom_l = apply_T(np.linalg.inv(T_cl), np.asarray(kitti.location, np.float64).reshape(k, 3))
    centre_l = bottom_l + np.outer(h / 2, [0.0, 0.0, 1.0])
    yaw_l = -(np.asarray(kitti.rotation_y, np.float64) + np.pi / 2)
    heading_r = rotate(T_rl, np.column_stack([np.cos(yaw_l), np.sin(yaw_l), np.zeros(k)]))
    return Labels(
        cls=np.asarray(kitti.cls).astype(str), track_id=np.asarray(kitti.track_id, np.int64).copy(),
        center=apply_T(T_rl, centre_l), size=np.column_stack([l, w, h]),
        yaw=np.arctan2(heading_r[:, 1], heading_r[:, 0]),
        occluded=np.asarray(kitti.occluded, np.int64).copy())


def _lidar_yaw(yaw_r: np.ndarray, R_rl: np.ndarray) -> np.ndarray:
    """The lidar yaw whose heading, mapped into the radar frame (``R_rl``) and projected onto its
    x-y plane, points along ``yaw_r``: the exact inverse of the projection in :func:`kitti_to_labels`.

    That heading lies in the plane spanned by radar z and ``d_r = (cos, sin, 0)``, i.e.
    ``(R_rl h) . n_r = 0`` with ``n_r = (-sin, cos, 0)``; so in the lidar frame ``h`` is the
    horizontal vector orthogonal to ``m = R_rl^T n_r``, with the sign that keeps it along ``d_r``.
    """
    c, s = np.cos(yaw_r), np.sin(yaw_r)
    zero = np.zeros_like(c)
    m = np.column_stack([-s, c, zero]) @ R_rl  # rows: R_rl^T n_r
    h = np.column_stack([m[:, 1], -m[:, 0], zero])
    h_r = h @ R_rl.T
    h *= np.where(h_r[:, 0] * c + h_r[:, 1] * s < 0, -1.0, 1.0)[:, None]
    return np.arctan2(h[:, 1], h[:, 0])


_CORNER_X = np.array([1, 1, -1, -1, 1, 1, -1, -1]) / 2  # corner offsets in units of l, w, h
_CORNER_Z = np.array([1, -1, -1, 1, 1, -1, -1, 1]) / 2
_CORNER_Y = np.array([0, 0, 0, 0, -1, -1, -1, -1])


def kitti_box_corners(kitti: KittiLabels) -> np.ndarray:
    """``(K, 8, 3)`` camera-frame corners of the boxes as KITTI tools read the label fields:
    bottom centre ``location``, height up the camera's -y axis, ``rotation_y`` about camera y.

    This is how VoD's own 2D boxes were made: projecting these corners with P2 and clipping
    reproduces the real ``label_2`` 2D boxes to 1e-3 px (tests/test_vod_files.py). It is not the
    devkit's 3D reading (box upright on lidar z), which the camera's ~6.8 deg pitch tilts against
    this one; the 2D box is kept as VoD makes it, so that the 40 px rule of the evaluation treats
    synthetic ground truth exactly like the real one.
    """
    loc = np.asarray(kitti.location, np.float64).reshape(-1, 3)
    k = len(loc)
    h, w, l = (np.asarray(kitti.dims, np.float64).reshape(k, 3)[:, j, None] for j in range(3))
    x = l * _CORNER_X
    z = w * _CORNER_Z
    y = h * _CORNER_Y
    ry = np.asarray(kitti.rotation_y, np.float64).reshape(k, 1)
    c, s = np.cos(ry), np.sin(ry)
    corners = np.stack([c * x + s * z, y, -s * x + c * z], axis=-1)
    return corners + loc[:, None, :]


# the 12 edges of a box in kitti_box_corners order (bottom ring, top ring, verticals)
_EDGES = np.array([[0, 1], [1, 2], [2, 3], [3, 0], [4, 5], [5, 6], [6, 7], [7, 4],
                   [0, 4], [1, 5], [2, 6], [3, 7]])


def project_boxes(corners_cam: np.ndarray, P2: np.ndarray, image_size=IMAGE_SIZE) -> np.ndarray:
    """2D boxes ``(K, 4)`` (left, top, right, bottom) of 3D boxes given by their camera-frame
    corners ``(K, 8, 3)``, projected with ``P2`` and clipped to ``[0, W-1] x [0, H-1]`` as VoD does.

    Behind the camera: the box is first cut by the plane ``z = NEAR_PLANE`` (1 mm): corners in
    front are kept and every edge that crosses the plane adds its crossing point, so the 2D box is
    that of the visible part (a box reaching behind the camera extends to the image border). A box
    entirely behind the plane, or whose projection misses the image, gets ``0 0 0 0`` (zero
    height, so the devkit's 40 px rule ignores it).
    """
    K = len(corners_cam)
    a, b = corners_cam[:, _EDGES[:, 0]], corners_cam[:, _EDGES[:, 1]]  # (K, 12, 3)
    za, zb = a[..., 2], b[..., 2]
    crosses = (za - NEAR_PLANE) * (zb - NEAR_PLANE) < 0
    t = np.divide(NEAR_PLANE - za, zb - za, out=np.zeros_like(za), where=crosses)
    cut = a + t[..., None] * (b - a)
    pts = np.concatenate([corners_cam, cut], axis=1)  # (K, 20, 3)
    valid = np.concatenate([corners_cam[..., 2] >= NEAR_PLANE, crosses], axis=1)
    uvw = pts @ P2[:, :3].T + P2[:, 3]
    z = np.where(valid, uvw[..., 2], 1.0)
    u, v = uvw[..., 0] / z, uvw[..., 1] / z
    big = np.inf
    left = np.where(valid, u, big).min(axis=1)
    right = np.where(valid, u, -big).max(axis=1)
    top = np.where(valid, v, big).min(axis=1)
    bottom = np.where(valid, v, -big).max(axis=1)
    W, H = image_size
    lo, hi = np.zeros(4), np.array([W - 1, H - 1, W - 1, H - 1], np.float64)
    box = np.minimum(np.maximum(np.column_stack([left, top, right, bottom]), lo), hi)  # clipped
    seen = valid.any(axis=1) & (right > 0) & (left < W - 1) & (bottom > 0) & (top < H - 1)
    box[~seen] = 0.0
    return box.reshape(K, 4)


_RIG_INVERSES: dict = {}  # (T_camera_lidar, T_camera_radar) bytes -> (T_lidar_radar, R_radar_lidar)


def _lidar_from_radar(T_cl: np.ndarray, T_cr: np.ndarray):
    """``inv(T_cl) @ T_cr`` and the rotation of its inverse: the same for every frame of a rig, so
    computed once (the same numbers: the same inputs go through the same calls)."""
    key = (T_cl.tobytes(), T_cr.tobytes())
    hit = _RIG_INVERSES.get(key)
    if hit is None:
        T_lr = np.linalg.inv(T_cl) @ T_cr
        if len(_RIG_INVERSES) > 64:
            _RIG_INVERSES.clear()
        R_rl = np.linalg.inv(T_lr)[:3, :3]
        T_lr.setflags(write=False)
        R_rl.setflags(write=False)
        hit = _RIG_INVERSES[key] = (T_lr, R_rl)
    return hit


def labels_to_kitti(labels: Labels, T_camera_radar: np.ndarray, P2: np.ndarray,
                    image_size=IMAGE_SIZE, T_camera_lidar: np.ndarray | None = None,
                    score: np.ndarray | None = None) -> KittiLabels:
    """Convert radar-frame :class:`radsim.frame.Labels` to VoD label fields (the inverse of
    :func:`kitti_to_labels`, exact to float64 rounding).

    The box is re-stood on the lidar z axis: bottom centre = geometric centre - h/2 * z_lidar,
    mapped to the camera; ``rotation = -(yaw_lidar + pi/2)`` (in [-3pi/2, pi/2) as in VoD);
    ``alpha = rotation - atan2(x, z)`` wrapped to [-pi, pi) (checked on the real files); the 2D box
    from :func:`project_boxes` of :func:`kitti_box_corners`, the way VoD made its own.
    ``score`` defaults to 1 (ground truth), ``occluded`` to 0 when the labels carry none.
    """
    T_cl = _default_T_camera_lidar() if T_camera_lidar is None else np.asarray(T_camera_lidar, np.float64)
    T_lr, R_rl = _lidar_from_radar(T_cl, np.asarray(T_camera_radar, np.float64))
    k = len(labels)
    size = np.asarray(labels.size, np.float64).reshape(k, 3)
    l, w, h = size[:, 0], size[:, 1], size[:, 2]
    centre_l = apply_T(T_lr, np.asarray(labels.center, np.float64).reshape(k, 3))
    bottom_l = centre_l - np.outer(h / 2, [0.0, 0.0, 1.0])
    yaw_l = _lidar_yaw(np.asarray(labels.yaw, np.float64).reshape(k), R_rl)
    dims = np.column_stack([h, w, l])
    location = apply_T(T_cl, bottom_l)
    rotation = -yaw_l - np.pi / 2
    alpha = _wrap(rotation - np.arctan2(location[:, 0], location[:, 2]))
    occ = np.zeros(k, np.int64) if labels.occluded is None else np.asarray(labels.occluded, np.int64)
    kitti = KittiLabels(
        cls=np.asarray(labels.cls).astype(str), track_id=np.asarray(labels.track_id, np.int64).copy(),
        occluded=occ.copy(), alpha=alpha, bbox=np.zeros((k, 4)), dims=dims, location=location,
        rotation_y=rotation, score=np.ones(k) if score is None else np.asarray(score, np.float64).reshape(k))
    kitti.bbox = project_boxes(kitti_box_corners(kitti), np.asarray(P2, np.float64), image_size)
    return kitti
