"""Greedy non-maximum suppression with rotated BEV IoU (CPU, numpy)."""
from __future__ import annotations

import numpy as np

from .iou import bev_iou


def rotated_nms(boxes_bev: np.ndarray, scores: np.ndarray, iou_threshold: float,
                pre_max: int | None = None, post_max: int | None = None) -> np.ndarray:
    """Indices of the boxes kept by greedy rotated NMS, highest score first.

    ``boxes_bev (N, 5)`` are ``[cx, cy, l, w, yaw]``; ``scores (N,)``. Boxes are visited in
    descending score order (ties keep input order); a box is dropped when its BEV IoU with an
    already kept box is *greater* than ``iou_threshold`` (OpenPCDet's ``nms_gpu`` rule).
    ``pre_max`` keeps only the top boxes before suppression, ``post_max`` caps the output.
    """
    scores = np.asarray(scores, dtype=np.float64).reshape(-1)
    order = np.argsort(-scores, kind="stable")
    if pre_max is not None:
        order = order[:pre_max]
    if len(order) == 0:
        return order.astype(np.int64)
    iou = bev_iou(np.asarray(boxes_bev)[order], np.asarray(boxes_bev)[order])
    over = iou > iou_threshold
    suppressed = np.zeros(len(order), dtype=bool)
    keep = []
    for i in range(len(order)):
        if suppressed[i]:
            continue
        keep.append(i)
        if post_max is not None and len(keep) >= post_max:
            break
        suppressed |= over[i]
    return order[np.asarray(keep, dtype=np.int64)]


def multiclass_nms(boxes_bev: np.ndarray, scores: np.ndarray, labels: np.ndarray, iou_threshold: float,
                   pre_max: int | None = None, post_max: int | None = None) -> np.ndarray:
    """Rotated NMS run separately per label; indices of kept boxes sorted by descending score."""
    labels = np.asarray(labels).reshape(-1)
    keep = [np.flatnonzero(labels == c)[rotated_nms(np.asarray(boxes_bev)[labels == c],
                                                    np.asarray(scores)[labels == c],
                                                    iou_threshold, pre_max, post_max)]
            for c in np.unique(labels)]
    keep = np.concatenate(keep) if keep else np.zeros(0, np.int64)
    keep = keep[np.argsort(-np.asarray(scores)[keep], kind="stable")]
    return keep if post_max is None else keep[:post_max]
