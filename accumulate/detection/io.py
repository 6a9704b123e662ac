"""Prediction files (KITTI / VoD ``label_2`` format with scores) and reading label folders."""
from __future__ import annotations

import re
from pathlib import Path

import numpy as np

from radsim.datasets.vod_files import KittiLabels, labels_to_kitti, read_labels, write_labels
from radsim.frame import Labels

from .evaluate import EvalBoxes

_FRAME = re.compile(r"^\d{5}\.txt$")


def detections_to_kitti(det: dict, classes, T_camera_radar, P2, T_camera_lidar=None) -> KittiLabels:
    """Radar-frame detections ``{"boxes" (K, 7), "scores", "classes"}`` -> the 16 label fields
    (camera frame, projected and clipped 2D box, alpha, score; track id and occlusion 0)."""
    b = np.asarray(det["boxes"], np.float64).reshape(-1, 7)
    names = np.array([classes[int(c)] for c in det["classes"]], dtype="<U16")
    labels = Labels(names, np.zeros(len(b), np.int64), b[:, :3], b[:, 3:6], b[:, 6], np.zeros(len(b), np.int64))
    return labels_to_kitti(labels, T_camera_radar, P2, T_camera_lidar=T_camera_lidar,
                           score=np.asarray(det["scores"], np.float64))


def write_predictions(path, kitti: KittiLabels) -> None:
    """One prediction file: 16 fields a line, an empty file when there is no detection."""
    write_labels(path, kitti)


def frame_ids(folder) -> list[str]:
    """Sorted 5-digit frame ids of the ``NNNNN.txt`` files in ``folder``."""
    return sorted(p.stem for p in Path(folder).iterdir() if _FRAME.match(p.name))


def load_pairs(gt_dir, pred_dir, missing: str = "skip", frames=None) -> tuple[list[EvalBoxes], list[EvalBoxes], dict]:
    """GT and prediction boxes for evaluation, frame by frame.

    ``missing="skip"`` (the devkit): only frames with a prediction file are evaluated, so GT of a
    frame without one is silently left out. ``missing="empty"``: every GT frame is evaluated and a
    missing prediction file counts as no detections (its GT become misses). A prediction file
    without a GT file is an error either way (the devkit crashes on it), naming the file.
    ``frames``: the frame ids to consider (a split; None: all); prediction files of other frames
    are left out and counted. Returns the two lists and ``{"frames",
    "gt_frames_without_predictions", "outside_split"}``.
    """
    if missing not in ("skip", "empty"):
        raise ValueError(f"missing must be 'skip' or 'empty', not {missing!r}")
    gt_ids, pred_ids = frame_ids(gt_dir), frame_ids(pred_dir)
    orphan = sorted(set(pred_ids) - set(gt_ids))
    if orphan:
        raise ValueError(f"{Path(pred_dir) / (orphan[0] + '.txt')} has no ground truth in {gt_dir}"
                         + (f" (nor have {len(orphan) - 1} more)" if len(orphan) > 1 else "")
                         + ": a stale prediction file? radsim detect writes a fresh folder")
    outside = 0
    if frames is not None:
        wanted = set(frames)
        outside = sum(i not in wanted for i in pred_ids)
        gt_ids, pred_ids = [i for i in gt_ids if i in wanted], [i for i in pred_ids if i in wanted]
    no_pred = sorted(set(gt_ids) - set(pred_ids))
    ids = pred_ids if missing == "skip" else gt_ids
    gt, dt = [], []
    for i in ids:
        gt.append(EvalBoxes.from_kitti(read_labels(Path(gt_dir) / f"{i}.txt")))
        p = Path(pred_dir) / f"{i}.txt"
        dt.append(EvalBoxes.from_kitti(read_labels(p) if p.is_file() else KittiLabels.empty()))
    return gt, dt, {"frames": ids, "gt_frames_without_predictions": no_pred, "outside_split": outside}
