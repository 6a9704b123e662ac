"""PointPillars losses: sigmoid focal (classes), smooth-L1 with sin-difference (boxes), direction CE.

All inputs are batched over anchors: logits ``cls (B, N, K)``, ``box (B, N, 7)``, ``dir (B, N, 2)``;
targets ``labels (B, N)`` (-1 ignore, 0 background, k + 1 class k), ``box_targets (B, N, 7)``,
``dir_targets (B, N)``. As OpenPCDet: each sample's terms are divided by its number of positive
anchors (at least 1) and summed over the batch, then divided by the batch size.
"""
from __future__ import annotations

import torch
import torch.nn.functional as F

from .config import DetectorConfig


def sigmoid_focal(logits: torch.Tensor, targets: torch.Tensor, alpha: float, gamma: float) -> torch.Tensor:
    """Element-wise focal loss ``-alpha_t (1 - p_t)^gamma log p_t`` (same shape as ``logits``)."""
    p = torch.sigmoid(logits)
    ce = F.binary_cross_entropy_with_logits(logits, targets, reduction="none")
    p_t = p * targets + (1 - p) * (1 - targets)
    a_t = alpha * targets + (1 - alpha) * (1 - targets)
    return a_t * (1 - p_t) ** gamma * ce


def smooth_l1(x: torch.Tensor, beta: float) -> torch.Tensor:
    ax = x.abs()
    return torch.where(ax < beta, 0.5 * ax ** 2 / beta, ax - 0.5 * beta)


def detection_loss(cfg: DetectorConfig, cls: torch.Tensor, box: torch.Tensor, dir_: torch.Tensor,
                   labels: torch.Tensor, box_targets: torch.Tensor, dir_targets: torch.Tensor) -> dict:
    """``{"loss", "cls", "loc", "dir"}``: the weighted total and its three parts (scalars)."""
    B, N, K = cls.shape
    pos = labels > 0
    care = labels >= 0
    norm = pos.sum(1, keepdim=True).clamp(min=1).float()  # (B, 1)
    onehot = F.one_hot(labels.clamp(min=0), K + 1)[..., 1:].to(cls.dtype)  # background -> all zero
    w_cls = care.float() / norm
    l_cls = (sigmoid_focal(cls, onehot, cfg.focal_alpha, cfg.focal_gamma).sum(-1) * w_cls).sum() / B
    w_reg = pos.float() / norm
    # sin(a - b) = sin a cos b - cos a sin b: put the angle residual on both sides of that identity
    pb = torch.cat([box[..., :6], torch.sin(box[..., 6:]) * torch.cos(box_targets[..., 6:])], -1)
    tb = torch.cat([box_targets[..., :6], torch.cos(box[..., 6:]) * torch.sin(box_targets[..., 6:])], -1)
    l_loc = (smooth_l1(pb - tb, cfg.smooth_l1_beta).sum(-1) * w_reg).sum() / B
    ce = F.cross_entropy(dir_.reshape(-1, 2), dir_targets.reshape(-1), reduction="none").view(B, N)
    l_dir = (ce * w_reg).sum() / B
    total = cfg.w_cls * l_cls + cfg.w_loc * l_loc + cfg.w_dir * l_dir
    return {"loss": total, "cls": l_cls.detach(), "loc": l_loc.detach(), "dir": l_dir.detach()}
