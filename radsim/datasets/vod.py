"""Read a View-of-Delft tree (the real dataset or one written by ``radsim generate``) as frames.

Layout read (see ``docs/datasets.md``)::

    ROOT/lidar/training/{calib,velodyne,label_2,pose}/NNNNN.*   lidar calib, lidar, labels, poses
    ROOT/radar/training/{calib,velodyne}/NNNNN.*                radar calib, single radar scans
    ROOT/radar_3frames/training/velodyne/NNNNN.bin              (radar="radar_3frames")
    ROOT/radar_5frames/training/velodyne/NNNNN.bin              (radar="radar_5frames")
    ROOT/lidar/ImageSets/{train,val,test}.txt                   (split=...)
    ROOT/ground_truth/NNNNN.npz, ROOT/radsim.json               (simulated data only)

The frame list is the chosen radar folder's ``.bin`` files; every other file a frame needs must
exist (checked up front, with the first missing names in the error). A file's content is checked
when it is read; :meth:`VodDataset.check_sizes` checks every point cloud's size at once.

Conventions of the frames it yields:

- ``Observation.sequence``: clip index, ``.index``: index within the clip, ``.frame_id``: the
  5-digit file name. Clips come from ``ROOT/radsim.json`` when present; for real VoD a new clip
  starts where the frame number jumps by more than one or the odometry camera position jumps by
  more than ``pose_jump`` (5 m; 10 Hz frames of a car move < 3 m).
- ``Observation.timestamp``: VoD publishes no timestamps, so real frames get ``index * 0.1`` s (the
  10 Hz frame rate); simulated trees store each sequence's delivery times (and, when the
  simulator exposes it, the radar's own stamp, ``Observation.radar_timestamp``) in ``radsim.json``.
- Labels are converted to the radar frame (:func:`~radsim.datasets.vod_files.kitti_to_labels`).
  VoD withholds the labels of its test frames (``label_2`` has fewer files than the sensor folders):
  a frame without a label file gets empty labels and ``has_labels(i)`` is False, so "not
  annotated" stays distinguishable from "no objects" (an exported frame with no objects has an
  empty label file).
- ``Frame.truth`` is read from ``ground_truth/NNNNN.npz`` when it exists, else None.

Nothing in the tree is executed: ``.npz`` files are read with ``allow_pickle=False`` and the
metadata is JSON.
"""
from __future__ import annotations

import json
import re
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from ..frame import Calibration, Frame, Labels, Observation
from . import vod_files as vf
from .truth_io import load_truth
from .vod_files import VodFormatError

RADAR_FOLDERS = ("radar", "radar_3frames", "radar_5frames")  # VoD's; any radar_<N>frames is read too
_RADAR_FOLDER = re.compile(r"^radar(_[1-9]\d*frames)?$")
SPLITS = ("train", "val", "test")
FRAME_PERIOD = 0.1  # s, VoD's 10 Hz frame rate (the lidar)
_ID = re.compile(r"^\d{5,}$")


def check_bin_sizes(folder, frame_ids, columns: int) -> None:
    """VodFormatError naming the first ``NNNNN.bin`` in ``folder`` whose size is not a whole number
    of ``columns``-wide float32 rows: a truncated file is named up front (a stat per file), not
    after a long run."""
    row = 4 * columns
    for fid in frame_ids:
        path = Path(folder) / f"{fid}.bin"
        size = path.stat().st_size
        if size % row:
            raise VodFormatError(path, f"truncated or wrong width: {size} bytes is not a whole number of "
                                       f"{columns}-column float32 rows ({row} bytes each)")


@dataclass
class Sequence:
    """One clip: its index and the dataset indices of its frames, in order."""

    sequence: int
    indices: list[int]
    timestamps: list[float]
    radar_timestamps: list[float | None] | None = None

    def __len__(self) -> int:
        return len(self.indices)

    def __iter__(self):
        return iter(self.indices)


def _ids_in(folder: Path, suffix: str) -> set[str]:
    if not folder.is_dir():
        return set()
    return {p.stem for p in folder.iterdir() if p.suffix == suffix and _ID.match(p.stem)}


class VodDataset:
    """Frames of a VoD-layout tree, indexable, iterable and split into clips.

    Args:
        root: the folder holding ``lidar/``, ``radar/`` (and ``radar_3frames/``, ``radar_5frames/``).
        radar: which radar folder the scans come from: ``"radar"`` (single scans),
            ``"radar_3frames"`` or ``"radar_5frames"`` (VoD's stacked scans, time column 0, -1, ...).
        lidar: read the lidar point clouds (``Observation.lidar`` is None otherwise).
        split: ``None`` for every frame, or ``"train"``/``"val"``/``"test"`` (``lidar/ImageSets``).
        pose_jump: metres of camera motion between consecutive frames that start a new clip
            (real VoD only; simulated trees have their clips in ``radsim.json``).
    """

    def __init__(self, root, radar: str = "radar", lidar: bool = True, split: str | None = None,
                 pose_jump: float = 5.0):
        self.root = Path(root)
        if not _RADAR_FOLDER.match(str(radar)):
            raise ValueError(f"radar must be 'radar' or 'radar_<N>frames' (VoD has {RADAR_FOLDERS}; "
                             f"`radsim accumulate` writes any N), got {radar!r}")
        if split is not None and split not in SPLITS:
            raise ValueError(f"split must be None or one of {SPLITS}, got {split!r}")
        self.radar, self.lidar, self.split, self.pose_jump = radar, lidar, split, pose_jump
        lid, rad = self.root / "lidar" / "training", self.root / "radar" / "training"
        self._dirs = {"radar": self.root / radar / "training" / "velodyne", "radar_calib": rad / "calib",
                      "lidar_calib": lid / "calib", "pose": lid / "pose", "label": lid / "label_2",
                      "lidar": lid / "velodyne", "truth": self.root / "ground_truth"}
        if not self.root.is_dir():
            raise VodFormatError(self.root, "not a folder" if self.root.exists() else "no such folder")
        ids = sorted(_ids_in(self._dirs["radar"], ".bin"), key=int)
        if not ids:
            holds = sorted(p.name for p in self.root.iterdir() if not p.name.startswith("."))[:6]
            raise VodFormatError(self._dirs["radar"], f"no NNNNN.bin radar files: {self.root} is not a VoD tree "
                                 f"(it holds {', '.join(holds) if holds else 'nothing'})")
        if split is not None:
            ids = self._restrict_to_split(ids, split)
        self.frame_ids: list[str] = ids
        self._check_complete()
        self._labelled = _ids_in(self._dirs["label"], ".txt")
        self._with_truth = _ids_in(self._dirs["truth"], ".npz")
        self.meta: dict | None = self._read_meta()
        self._clips: list[Sequence] | None = None
        self._where: list[tuple[int, int]] | None = None  # dataset index -> (clip, index in clip)

    # ------------------------------------------------------------------ construction helpers
    def _restrict_to_split(self, ids: list[str], split: str) -> list[str]:
        path = self.root / "lidar" / "ImageSets" / f"{split}.txt"
        listed = [ln.strip() for ln in vf.read_text(path).splitlines() if ln.strip()]
        bad = [x for x in listed if not _ID.match(x)]
        if bad:
            raise VodFormatError(path, f"not a 5-digit frame id: {bad[0]!r}")
        have = set(ids)
        absent = [x for x in listed if x not in have]
        if absent:
            raise VodFormatError(path, f"{len(absent)} listed frames have no radar file, e.g. {absent[0]}")
        return sorted(set(listed), key=int)

    def _check_complete(self) -> None:
        need = [("radar_calib", ".txt"), ("lidar_calib", ".txt"), ("pose", ".json")]
        if self.lidar:
            need.append(("lidar", ".bin"))
        for key, suffix in need:
            folder = self._dirs[key]
            if not folder.is_dir():
                hint = " (pass lidar=False for a tree written with --no-lidar)" if key == "lidar" else ""
                raise VodFormatError(folder, f"missing folder{hint}")
            absent = sorted(set(self.frame_ids) - _ids_in(folder, suffix), key=int)
            if absent:
                raise VodFormatError(folder, f"missing files for {len(absent)} frames, e.g. {absent[0]}{suffix}")

    def check_sizes(self) -> None:
        """Check every point cloud's size (a stat per file) and name the first truncated one:
        what a command runs before a long job, so that it does not fail at frame 5000."""
        check_bin_sizes(self._dirs["radar"], self.frame_ids, vf.RADAR_WIDTH)
        if self.lidar:
            check_bin_sizes(self._dirs["lidar"], self.frame_ids, vf.LIDAR_WIDTH)

    def _read_meta(self) -> dict | None:
        path = self.root / "radsim.json"
        if not path.is_file():
            return None
        try:
            meta = json.loads(vf.read_text(path))
        except json.JSONDecodeError as e:
            raise VodFormatError(path, f"not JSON ({e.msg} at line {e.lineno})") from None
        if not isinstance(meta, dict) or not isinstance(meta.get("sequences"), list):
            raise VodFormatError(path, "expected an object with a 'sequences' list")
        return meta

    # ---------------------------------------------------------------------------- sequences
    def sequences(self) -> list[Sequence]:
        """The clips, in order; each holds the dataset indices of its frames (never empty)."""
        if self._clips is None:
            self._clips = self._clips_from_meta() if self.meta is not None else self._clips_from_files()
            self._where = [(0, 0)] * len(self)
            for c, clip in enumerate(self._clips):
                for j, i in enumerate(clip.indices):
                    self._where[i] = (c, j)
        return self._clips

    def _clips_from_meta(self) -> list[Sequence]:
        path = self.root / "radsim.json"
        number = np.array([int(f) for f in self.frame_ids])
        clips, covered = [], np.zeros(len(number), bool)
        for s in self.meta["sequences"]:
            try:
                first, last, seq = int(s["first_frame"]), int(s["last_frame"]), int(s["sequence"])
                stamps = [float(t) for t in s["timestamps"]]
            except (KeyError, TypeError, ValueError) as e:
                raise VodFormatError(path, f"sequence entry {s!r}: needs sequence, first_frame, "
                                           f"last_frame, timestamps ({e})") from None
            if len(stamps) != last - first + 1:
                raise VodFormatError(path, f"sequence {seq}: {len(stamps)} timestamps for frames {first}..{last}")
            idx = np.flatnonzero((number >= first) & (number <= last))
            covered[idx] = True
            radar = s.get("radar_timestamps")
            if radar is not None and len(radar) != len(stamps):
                raise VodFormatError(path, f"sequence {seq}: {len(radar)} radar_timestamps for {len(stamps)} frames")
            if len(idx):
                clips.append(Sequence(seq, idx.tolist(), [stamps[n - first] for n in number[idx]],
                                      None if radar is None else [radar[n - first] for n in number[idx]]))
        if not covered.all():
            raise VodFormatError(path, f"frame {self.frame_ids[int(np.argmin(covered))]} lies in no sequence")
        return clips

    def _clips_from_files(self) -> list[Sequence]:
        number = np.array([int(f) for f in self.frame_ids])
        pos = np.array([self._poses(f).T_odom_camera[:3, 3] for f in self.frame_ids])
        gap = np.diff(number) > 1
        jump = np.linalg.norm(np.diff(pos, axis=0), axis=1) > self.pose_jump
        starts = np.concatenate([[0], np.flatnonzero(gap | jump) + 1, [len(number)]])
        clips = []
        for c, (a, b) in enumerate(zip(starts[:-1], starts[1:])):
            idx = list(range(a, b))
            clips.append(Sequence(c, idx, [j * FRAME_PERIOD for j in range(len(idx))]))
        return clips

    # ---------------------------------------------------------------------------- frames
    def __len__(self) -> int:
        return len(self.frame_ids)

    def __iter__(self):
        for i in range(len(self)):
            yield self[i]

    def has_labels(self, i: int) -> bool:
        """Whether frame ``i`` has a label file (VoD's test frames do not)."""
        return self.frame_ids[i] in self._labelled

    def has_truth(self, i: int) -> bool:
        """Whether frame ``i`` has exact truth (``ground_truth/NNNNN.npz``: simulated data only)."""
        return self.frame_ids[i] in self._with_truth

    def _path(self, key: str, fid: str) -> Path:
        suffix = {"pose": ".json", "truth": ".npz", "radar": ".bin", "lidar": ".bin"}.get(key, ".txt")
        return self._dirs[key] / f"{fid}{suffix}"

    def _poses(self, fid: str):
        return vf.read_pose(self._path("pose", fid))

    def calibration(self, i: int) -> Calibration:
        fid = self.frame_ids[i]
        T_cr, P2_r = vf.read_calib(self._path("radar_calib", fid))
        T_cl, P2 = vf.read_calib(self._path("lidar_calib", fid))
        if not np.allclose(P2, P2_r, rtol=0, atol=1e-9):
            raise VodFormatError(self._path("radar_calib", fid),
                                 "P2 differs from the lidar calib's P2 (one camera, one projection)")
        return Calibration(T_camera_radar=T_cr, T_camera_lidar=T_cl, P2=P2)

    def labels(self, i: int, calib: Calibration | None = None) -> Labels:
        """Frame ``i``'s boxes in the radar frame (empty when it has no label file)."""
        if not self.has_labels(i):
            return Labels.empty()
        calib = self.calibration(i) if calib is None else calib
        kitti = vf.read_labels(self._path("label", self.frame_ids[i]))
        return vf.kitti_to_labels(kitti, calib.T_camera_radar, calib.T_camera_lidar)

    def __getitem__(self, i: int) -> Frame:
        if not -len(self) <= i < len(self):
            raise IndexError(f"frame index {i} out of range for {len(self)} frames")
        i %= len(self)
        self.sequences()
        clip, j = self._where[i]
        clip_ = self._clips[clip]
        fid = self.frame_ids[i]
        calib = self.calibration(i)
        obs = Observation(
            sequence=clip_.sequence, index=j, timestamp=clip_.timestamps[j],
            radar=vf.read_bin(self._path("radar", fid), vf.RADAR_WIDTH),
            lidar=vf.read_bin(self._path("lidar", fid), vf.LIDAR_WIDTH) if self.lidar else None,
            labels=self.labels(i, calib), calib=calib, poses=self._poses(fid), frame_id=fid,
            radar_timestamp=None if clip_.radar_timestamps is None else clip_.radar_timestamps[j])
        truth = load_truth(self._path("truth", fid)) if fid in self._with_truth else None
        return Frame(obs, truth)

    def __repr__(self) -> str:
        return (f"VodDataset({str(self.root)!r}, radar={self.radar!r}, lidar={self.lidar}, "
                f"split={self.split!r}: {len(self)} frames)")
