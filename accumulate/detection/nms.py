"""Greedy non-maximum suppression with rotated BEV IoU (CPU, numpy)."""
from __future__ import annotations

import numpy as np

from .iou import paired_intersection_area


def rotated_nms(boxes_bev: np.ndarray, scores: np.ndarray, iou_threshold: float,
                pre_max: int | None = None, post_max: int | None = None) -> np.ndarray:
    """Indices of the boxes kept by greedy rotated NMS, highest score first.

    ``boxes_bev (N, 5)`` are ``[cx, cy, l, w, yaw]``; ``scores (N,)``. Boxes are visited in
    descending score order (ties keep input order); a box is dropped when its BEV IoU with an
    already kept box is *greater* than ``iou_threshold`` (OpenPCDet's ``nms_gpu`` rule).
    ``pre_max`` keeps only the top boxes before suppression, ``post_max`` caps the output.
    Each kept box is compared only with the boxes still alive whose circumscribed circles touch
    it, so the cost grows with (kept boxes x neighbours), not N^2.
    """
    scores = np.asarray(scores, dtype=np.float64).reshape(-1)
    order = np.argsort(-scores, kind="stable")
    if pre_max is not None:
        order = order[:pre_max]
    b = np.asarray(boxes_bev, dtype=np.float64).reshape(-1, 5)[order]
    radius = np.hypot(b[:, 2], b[:, 3]) / 2
    area = b[:, 2] * b[:, 3]
    alive = np.ones(len(order), dtype=bool)
    keep = []
    for i in range(len(order)):
        if not alive[i]:
            continue
        keep.append(i)
        if post_max is not None and len(keep) >= post_max:
            break
        alive[i] = False
        rest = np.flatnonzero(alive)
        near = rest[((b[rest, :2] - b[i, :2]) ** 2).sum(1) < (radius[rest] + radius[i]) ** 2]
        if len(near) == 0:
            continue
        inter = paired_intersection_area(np.broadcast_to(b[i], (len(near), 5)), b[near])
        union = area[near] + area[i] - inter
        iou = np.divide(inter, union, out=np.zeros_like(inter), where=union > 0)
        alive[near[iou > iou_threshold]] = False
    return order[np.asarray(keep, dtype=np.int64)]


def multiclass_nms(boxes_bev: np.ndarray, scores: np.ndarray, labels: np.ndarray, iou_threshold: float,
                   pre_max: int | None = None, post_max: int | None = None) -> np.ndarray:
    """Rotated NMS run separately per label; indices of kept boxes sorted by descending score."""
    labels = np.asarray(labels).reshape(-1)
    scores = np.asarray(scores, dtype=np.float64).reshape(-1)
    keep = [np.flatnonzero(labels == c)[rotated_nms(np.asarray(boxes_bev)[labels == c], scores[labels == c],
                                                    iou_threshold, pre_max, post_max)]
            for c in np.unique(labels)]
    keep = np.concatenate(keep) if keep else np.zeros(0, np.int64)
    keep = keep[np.argsort(-scores[keep], kind="stable")]
    return keep if post_max is None else keep[:post_max]
