"""Anchors, the residual box coder and anchor-target assignment (OpenPCDet's PointPillars rules).

Boxes are radar boxes ``[x, y, z, l, w, h, yaw]`` (geometric centre, radar frame). Anchors lie at
the centres of the head's cells, ``(H, W, K, R, 7)`` flattened to ``(H*W*K*R, 7)`` (K classes,
R rotations), the order the head's outputs are flattened in.
"""
from __future__ import annotations

import numpy as np
import torch

from .config import DetectorConfig
from .iou import nearest_bev_iou


def limit_period(x, offset: float = 0.5, period: float = np.pi):
    """``x - floor(x / period + offset) * period`` (numpy or torch): into ``[-offset, 1 - offset) * period``."""
    if isinstance(x, torch.Tensor):
        return x - torch.floor(x / period + offset) * period
    return x - np.floor(x / period + offset) * period


def make_anchors(cfg: DetectorConfig) -> np.ndarray:
    """Anchors ``(H*W*K*R, 7)`` (float64) for the head grid of ``cfg``."""
    ny, nx = cfg.grid
    s = cfg.feature_stride
    H, W = ny // s, nx // s
    x0, y0 = cfg.point_range[0], cfg.point_range[1]
    step = cfg.pillar_size * s
    ys = y0 + (np.arange(H) + 0.5) * step
    xs = x0 + (np.arange(W) + 0.5) * step
    K, R = len(cfg.classes), len(cfg.anchor_rotations)
    a = np.zeros((H, W, K, R, 7))
    a[..., 0] = xs[None, :, None, None]
    a[..., 1] = ys[:, None, None, None]
    sizes = np.asarray(cfg.anchor_sizes, dtype=np.float64)  # (K, 3)
    a[..., 2] = (np.asarray(cfg.anchor_bottoms) + sizes[:, 2] / 2)[None, None, :, None]
    a[..., 3:6] = sizes[None, None, :, None, :]
    a[..., 6] = np.asarray(cfg.anchor_rotations)[None, None, None, :]
    return a.reshape(-1, 7)


def anchor_classes(cfg: DetectorConfig) -> np.ndarray:
    """Class index ``(H*W*K*R,)`` of every anchor."""
    ny, nx = cfg.grid
    s = cfg.feature_stride
    K, R = len(cfg.classes), len(cfg.anchor_rotations)
    return np.broadcast_to(np.arange(K)[None, :, None], ((ny // s) * (nx // s), K, R)).reshape(-1)


def encode(boxes, anchors):
    """Residuals ``(N, 7)`` of boxes against anchors (numpy): centre / anchor diagonal (z / h),
    log size ratios, yaw difference."""
    d = np.hypot(anchors[:, 3], anchors[:, 4])
    return np.column_stack([(boxes[:, 0] - anchors[:, 0]) / d, (boxes[:, 1] - anchors[:, 1]) / d,
                            (boxes[:, 2] - anchors[:, 2]) / anchors[:, 5],
                            np.log(boxes[:, 3] / anchors[:, 3]), np.log(boxes[:, 4] / anchors[:, 4]),
                            np.log(boxes[:, 5] / anchors[:, 5]), boxes[:, 6] - anchors[:, 6]])


def decode(res: torch.Tensor, anchors: torch.Tensor) -> torch.Tensor:
    """Inverse of :func:`encode` (torch, any leading shape ``(..., 7)``)."""
    d = torch.sqrt(anchors[..., 3] ** 2 + anchors[..., 4] ** 2)
    return torch.stack([res[..., 0] * d + anchors[..., 0], res[..., 1] * d + anchors[..., 1],
                        res[..., 2] * anchors[..., 5] + anchors[..., 2],
                        torch.exp(res[..., 3]) * anchors[..., 3], torch.exp(res[..., 4]) * anchors[..., 4],
                        torch.exp(res[..., 5]) * anchors[..., 5], res[..., 6] + anchors[..., 6]], dim=-1)


def direction_bin(yaw, dir_offset: float):
    """2-bin direction label of a heading: ``floor(((yaw - offset) mod 2 pi) / pi)``."""
    rot = limit_period(np.asarray(yaw) - dir_offset, 0.0, 2 * np.pi)
    return np.clip(np.floor(rot / np.pi).astype(np.int64), 0, 1)


def assign(cfg: DetectorConfig, anchors: np.ndarray, anchor_cls: np.ndarray,
           gt_boxes: np.ndarray, gt_cls: np.ndarray) -> dict:
    """Targets of one sample.

    Per class, an anchor is positive when its nearest-axis BEV IoU with a GT of its class is
    >= the matched threshold, or when it is a GT's best anchor (ties included, IoU > 0); negative
    when its best IoU is < the unmatched threshold and it is not forced positive; ignored otherwise.
    Returns ``labels (N,)`` (-1 ignore, 0 background, k + 1 class k), ``box_targets (N, 7)``
    residuals and ``dir_targets (N,)`` (valid where labels > 0).
    """
    N = len(anchors)
    labels = np.full(N, -1, np.int64)
    box_t = np.zeros((N, 7), np.float32)
    dir_t = np.zeros(N, np.int64)
    for k in range(len(cfg.classes)):
        ia = np.flatnonzero(anchor_cls == k)
        g = gt_boxes[gt_cls == k]
        if len(g) == 0:
            labels[ia] = 0
            continue
        iou = nearest_bev_iou(anchors[ia][:, [0, 1, 3, 4, 6]], g[:, [0, 1, 3, 4, 6]])  # (n, G)
        best_gt = iou.argmax(1)
        best = iou[np.arange(len(ia)), best_gt]
        gt_best = iou.max(0)
        forced = np.flatnonzero(((iou == gt_best[None, :]) & (gt_best[None, :] > 0)).any(1))
        lab = np.full(len(ia), -1, np.int64)
        lab[best >= cfg.matched_thresholds[k]] = k + 1
        lab[best < cfg.unmatched_thresholds[k]] = 0
        lab[forced] = k + 1
        labels[ia] = lab
        pos = lab > 0
        gp = g[best_gt[pos]]
        box_t[ia[pos]] = encode(gp, anchors[ia[pos]])
        dir_t[ia[pos]] = direction_bin(gp[:, 6], cfg.dir_offset)
    return {"labels": labels, "box_targets": box_t, "dir_targets": dir_t}
