"""Training losses, each in physical units (m or m/s) so that the weights stay readable.

=============  ============================================================================
term           what it compares (over which points)
=============  ============================================================================
doppler        |v_est - v_true|_1 of each scan's radar velocity (m/s; with Doppler only)
static         binary cross-entropy of the encoder's static logit (all points)
ego            |T_est p - T_true p| of static points of the past scans (m)
seg            weighted cross-entropy static / dynamic / clutter (all points)
offset         |offset - (centroid - x)|_1 in BEV: from the point's position at the reference
               capture to its instance's centroid there (dynamic points, m)
velocity       |v_point_est - v_point_true|_1 in BEV (dynamic points, m/s)
motion         |x_corrected - target| of dynamic past-scan points, true instances (m):
               the accumulation error the metrics score
=============  ============================================================================

A prediction that moves every point by its true motion scores zero on ``ego`` and ``motion``
(tested). Test-time instances cluster ``x_ref + v_point tau + offset``: the point carried to the
reference time by its predicted velocity, then to its instance's centre.
"""
from __future__ import annotations

import torch
import torch.nn.functional as F

from .config import PcacConfig
from .geometry import transform
from .targets import DYNAMIC_CLASS, STATIC_CLASS


def _mean(x: torch.Tensor) -> torch.Tensor:
    return x.mean() if x.numel() else torch.zeros(())


def ego_point_error(T_est: torch.Tensor, T_true: torch.Tensor, xyz: torch.Tensor, sel: torch.Tensor) -> torch.Tensor:
    """(n,) |T_est p - T_true p| over the points ``sel`` (B, S, N) of ``xyz`` (B, S, N, 3)."""
    B, S, N, _ = xyz.shape
    a = transform(T_est.reshape(B * S, 4, 4), xyz.reshape(B * S, N, 3)).reshape(B, S, N, 3)
    b = transform(T_true.reshape(B * S, 4, 4), xyz.reshape(B * S, N, 3)).reshape(B, S, N, 3)
    return (a - b)[sel].norm(dim=-1)


def instance_centroids(x: torch.Tensor, instance: torch.Tensor) -> torch.Tensor:
    """Per point the BEV centroid of its instance's points (points with ``instance >= 0``)."""
    sel = instance >= 0
    ids, inv = torch.unique(instance[sel], return_inverse=True)
    s = torch.zeros(len(ids), 2).index_add_(0, inv, x[sel][:, :2])
    n = torch.zeros(len(ids)).index_add_(0, inv, torch.ones(len(inv)))
    return (s / n.clamp_min(1)[:, None])[inv]


def pcac_loss(cfg: PcacConfig, batch: dict, targets: dict, out: dict) -> dict:
    """The weighted sum ``loss`` and every term (detached floats for the log under ``terms``)."""
    mask = batch["mask"]
    cls = targets["cls"]
    B, S, N = mask.shape
    past = torch.arange(S)[None, :, None].expand(B, S, N) >= 1
    dyn = mask & (cls == DYNAMIC_CLASS) & (targets["instance"] >= 0)
    terms = {}
    if cfg.doppler:
        err = (out["ego"]["velocity"] - targets["velocity"]).abs().sum(-1)
        terms["doppler"] = _mean(err[batch["scan_valid"]])
    terms["static"] = F.binary_cross_entropy_with_logits(out["enc"]["static_logit"][mask],
                                                         (cls[mask] == STATIC_CLASS).float())
    st_past = mask & past & (cls == STATIC_CLASS)
    terms["ego"] = _mean(ego_point_error(out["ego"]["T_ref_scan"], targets["T_ref_scan"], batch["points"][..., :3], st_past))
    weight = torch.tensor([1.0, cfg.dynamic_class_weight, 1.0])
    terms["seg"] = F.cross_entropy(out["seg_logits"][mask], cls[mask], weight=weight)
    if dyn.any():
        x = targets["target"][dyn]  # where the points are at the reference capture
        centre = instance_centroids(x, targets["instance"][dyn])
        terms["offset"] = (out["offset"][dyn] - (centre - x[:, :2])).abs().sum(-1).mean()
        terms["velocity"] = (out["point_velocity"][dyn] - targets["point_velocity"][dyn]).abs().sum(-1).mean()
    else:
        terms["offset"] = terms["velocity"] = torch.zeros(())
    mot = dyn & past & targets["scored"]
    if "motion" in out and mot.any():
        terms["motion"] = (out["motion"]["x_corr"][mot] - targets["target"][mot]).norm(dim=-1).mean()
    else:
        terms["motion"] = torch.zeros(())
    w = {"doppler": cfg.w_doppler, "static": cfg.w_static, "ego": cfg.w_ego, "seg": cfg.w_seg,
         "offset": cfg.w_offset, "velocity": cfg.w_velocity, "motion": cfg.w_motion}
    loss = sum(w[k] * v for k, v in terms.items())
    return {"loss": loss, "terms": {k: float(v.detach()) for k, v in terms.items()}}


__all__ = ["pcac_loss", "ego_point_error", "instance_centroids"]
