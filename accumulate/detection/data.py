"""Detection samples from a VoD-layout tree, augmentation and batching.

A tree as VoD (``lidar/training/label_2``, ``radar/training/{calib,velodyne}``, optional
``lidar/training/calib``, ``radar_5frames/training/velodyne``, ``{lidar,radar}/ImageSets/*.txt``) or an
accumulated tree written by ``radsim accumulate``. Labels are converted to radar-frame boxes
``[x, y, z, l, w, h, yaw]`` (:func:`radsim.datasets.vod_files.kitti_to_labels`); only the
detector's classes are kept, and only boxes whose centre lies in the point range.
"""
from __future__ import annotations

from pathlib import Path

import numpy as np
import torch

from radsim.datasets.vod import check_bin_sizes
from radsim.datasets.vod_files import (IMAGE_SIZE, RADAR_WIDTH, VodFormatError, kitti_to_labels, read_bin, read_calib,
                                       read_labels, read_text)
from radsim.geometry import apply_T

from .config import DetectorConfig
from .pillars import voxelize


ALL = "all"  #: the split name meaning every frame


def radar_dir(root: Path, radar: str) -> Path:
    """Folder of the radar ``.bin`` files: a flavour name (``radar``, ``radar_5frames``, ...)
    under ``root``, or a path (a tree with ``training/velodyne``, or a folder of ``.bin`` files)."""
    root = Path(root)
    for cand in (root / radar / "training" / "velodyne", Path(radar) / "training" / "velodyne",
                 Path(radar) / "velodyne", Path(radar)):
        if cand.is_dir() and any(cand.glob("*.bin")):
            return cand
    raise ValueError(f"radar {radar!r}: no .bin files in {root / radar}/training/velodyne, nor in {radar} as a "
                     "folder")


def split_file(root, split: str, sensors=("lidar", "radar")) -> Path | None:
    """The file listing ``split``'s frame ids: ``split`` itself when it is a file, else
    ``root/SENSOR/ImageSets/{split}.txt`` for the first sensor folder that has one (VoD keeps
    ``ImageSets/`` in every sensor folder); None when there is none."""
    if Path(split).is_file():
        return Path(split)
    return next((p for p in (Path(root) / d / "ImageSets" / f"{split}.txt" for d in sensors) if p.is_file()), None)


def read_split(path) -> list[str]:
    """The 5-digit frame ids of an ImageSets file (one a line), in file order, each once."""
    ids = [ln.strip() for ln in read_text(path).splitlines() if ln.strip()]
    bad = [i for i in ids if not (len(i) >= 5 and i.isdigit())]
    if bad:
        raise VodFormatError(path, f"not a 5-digit frame id: {bad[0]!r}")
    return list(dict.fromkeys(ids))


def fov_mask(points: np.ndarray, T_camera_radar: np.ndarray, P2: np.ndarray, image_size=IMAGE_SIZE) -> np.ndarray:
    """Points ``(N, >=3)`` (radar frame) that project inside the camera image (in front of it)."""
    cam = apply_T(T_camera_radar, np.asarray(points)[:, :3])
    uvw = cam @ P2[:, :3].T + P2[:, 3]
    z = uvw[:, 2]
    with np.errstate(divide="ignore", invalid="ignore"):
        u, v = uvw[:, 0] / z, uvw[:, 1] / z
    W, H = image_size
    return (cam[:, 2] > 0) & (u >= 0) & (u < W) & (v >= 0) & (v < H)


class DetectionDataset:
    """Frames of a VoD-layout tree as detector samples (``__len__`` / ``__getitem__``).

    ``radar``: flavour name or folder (see :func:`radar_dir`); ``split``: an ImageSets name
    (``train``, ``val``, ...; :func:`split_file`) or a text file of 5-digit ids. Every frame a
    split lists must have a radar file (and, with ``require_labels``, a label file): a split is
    never silently shrunk. ``split=None`` or ``"all"``: every frame that has a radar file (with
    ``require_labels``, those that also have a label file: VoD's test frames have none).
    ``split_source`` says where the frame list came from. Radar files are checked for their
    size up front.
    """

    def __init__(self, root, cfg: DetectorConfig, radar: str = "radar", split: str | None = None,
                 require_labels: bool = True):
        self.root = Path(root)
        self.cfg = cfg
        self.velodyne = radar_dir(self.root, radar)
        self.calib_dir = self.root / "radar" / "training" / "calib"
        self.lidar_calib_dir = self.root / "lidar" / "training" / "calib"
        self.label_dir = self.root / "lidar" / "training" / "label_2"
        have = sorted(p.stem for p in self.velodyne.glob("*.bin"))
        labelled = {p.stem for p in self.label_dir.glob("*.txt")} if self.label_dir.is_dir() else set()
        if split is None or split == ALL:
            ids = [i for i in have if i in labelled] if require_labels else have
            self.split_source = f"every {'labelled ' if require_labels else ''}frame"
        else:
            path = split_file(self.root, split)
            if path is None:
                raise ValueError(f"split {split!r}: no ImageSets/{split}.txt under {self.root / 'lidar'} or "
                                 f"{self.root / 'radar'}, and no such id file")
            ids = read_split(path)
            lacking = [i for i in ids if i not in set(have)]
            if lacking:
                raise VodFormatError(path, f"{len(lacking)} of {len(ids)} listed frames have no radar file in "
                                           f"{self.velodyne} (first {lacking[0]}.bin)")
            if require_labels:
                lacking = [i for i in ids if i not in labelled]
                if lacking:
                    raise VodFormatError(path, f"{len(lacking)} of {len(ids)} listed frames have no label file in "
                                               f"{self.label_dir} (first {lacking[0]}.txt)")
            ids = sorted(ids)
            self.split_source = f"split {split} ({path})"
        if ids and not self.calib_dir.is_dir():
            raise VodFormatError(self.calib_dir, "missing folder (the radar calibration)")
        no_calib = [i for i in ids if not (self.calib_dir / f"{i}.txt").is_file()]
        if no_calib:
            raise VodFormatError(self.calib_dir, f"missing files for {len(no_calib)} frames, e.g. {no_calib[0]}.txt")
        check_bin_sizes(self.velodyne, ids, RADAR_WIDTH)
        self.frame_ids = ids

    def __len__(self) -> int:
        return len(self.frame_ids)

    def calib(self, frame_id: str) -> tuple[np.ndarray, np.ndarray, np.ndarray | None]:
        """``(T_camera_radar, P2, T_camera_lidar or None)``."""
        T_cr, P2 = read_calib(self.calib_dir / f"{frame_id}.txt")
        lc = self.lidar_calib_dir / f"{frame_id}.txt"
        return T_cr, P2, (read_calib(lc)[0] if lc.is_file() else None)

    def __getitem__(self, i: int) -> dict:
        fid = self.frame_ids[i]
        T_cr, P2, T_cl = self.calib(fid)
        pts = read_bin(self.velodyne / f"{fid}.bin", RADAR_WIDTH)
        if self.cfg.fov_only and len(pts):
            pts = pts[fov_mask(pts, T_cr, P2)]
        boxes, cls = np.zeros((0, 7)), np.zeros(0, np.int64)
        lp = self.label_dir / f"{fid}.txt"
        if lp.is_file():
            lab = kitti_to_labels(read_labels(lp), T_cr, T_cl)
            names = list(self.cfg.classes)
            keep = np.isin(lab.cls, names)
            b = np.column_stack([lab.center, lab.size, lab.yaw])[keep]
            x0, y0, _, x1, y1, _ = self.cfg.point_range
            inside = (b[:, 0] >= x0) & (b[:, 0] < x1) & (b[:, 1] >= y0) & (b[:, 1] < y1)
            boxes = b[inside]
            cls = np.array([names.index(c) for c in lab.cls[keep][inside]], np.int64)
        return {"frame_id": fid, "points": pts, "boxes": boxes, "classes": cls,
                "T_camera_radar": T_cr, "P2": P2, "T_camera_lidar": T_cl}


def augment(sample: dict, cfg: DetectorConfig, rng: np.random.Generator) -> dict:
    """Random mirror about the radar x axis (y -> -y, yaw -> -yaw; p = 0.5) and global scaling.

    Radial velocities are unchanged by both (a mirror keeps ranges; the scale is a small
    perturbation of geometry only, as OpenPCDet's ``random_world_scaling``).
    """
    pts, boxes = sample["points"].copy(), sample["boxes"].copy()
    if cfg.flip_x and rng.random() < 0.5:
        pts[:, 1] = -pts[:, 1]
        boxes[:, 1] = -boxes[:, 1]
        boxes[:, 6] = -boxes[:, 6]
    lo, hi = cfg.scale_range
    if hi > lo:
        s = rng.uniform(lo, hi)
        pts[:, :3] *= s
        boxes[:, :6] *= s
    return {**sample, "points": pts, "boxes": boxes}


def collate(samples: list[dict], cfg: DetectorConfig, train: bool, rng: np.random.Generator | None = None) -> dict:
    """Voxelise every sample and stack: ``features (P, M, 13)``, ``mask (P, M)``,
    ``coords (P, 3)`` = (batch index, iy, ix) as torch tensors, plus the samples themselves."""
    max_pillars = cfg.max_pillars_train if train else cfg.max_pillars_test
    feats, masks, coords = [], [], []
    for b, s in enumerate(samples):
        p = voxelize(s["points"], cfg.point_range, cfg.pillar_size, cfg.max_points, max_pillars, rng)
        feats.append(p.features)
        masks.append(p.mask)
        coords.append(np.column_stack([np.full(len(p), b, np.int64), p.coords]))
    return {"features": torch.from_numpy(np.concatenate(feats)), "mask": torch.from_numpy(np.concatenate(masks)),
            "coords": torch.from_numpy(np.concatenate(coords)), "batch_size": len(samples), "samples": samples}
