"""Differentiable rigid-motion helpers in torch (batched over leading dimensions).

Naming follows the rest of the project: ``T_a_b`` maps points of frame b into frame a; a twist is
``(w, v)`` (angular rad/s, linear m/s, body frame). ``motion_from_twist(w, v, tau)`` is the torch
twin of :func:`accumulate.ego.base.motion_from_twist`: the ``T_cur_prev`` of a sensor moving
with that constant twist for ``tau`` seconds.
"""
from __future__ import annotations

import torch

_SMALL = 1e-4  # rad: below this the closed forms switch to their Taylor series


def skew(w: torch.Tensor) -> torch.Tensor:
    """(..., 3, 3) cross-product matrices of (..., 3) vectors."""
    z = torch.zeros_like(w[..., 0])
    return torch.stack([torch.stack([z, -w[..., 2], w[..., 1]], -1),
                        torch.stack([w[..., 2], z, -w[..., 0]], -1),
                        torch.stack([-w[..., 1], w[..., 0], z], -1)], -2)


def se3_exp(w: torch.Tensor, v: torch.Tensor) -> torch.Tensor:
    """(..., 4, 4) ``exp([w, v])``: rotation vector ``w`` (rad) and translation part ``v`` (m)."""
    th2 = (w * w).sum(-1, keepdim=True)[..., None]  # (..., 1, 1)
    small = th2 < _SMALL ** 2
    th2s = torch.where(small, torch.ones_like(th2), th2)
    th = torch.sqrt(th2s)
    a = torch.where(small, 1 - th2 / 6, torch.sin(th) / th)
    b = torch.where(small, 0.5 - th2 / 24, (1 - torch.cos(th)) / th2s)
    c = torch.where(small, 1.0 / 6 - th2 / 120, (th - torch.sin(th)) / (th2s * th))
    K = skew(w)
    K2 = K @ K
    eye = torch.eye(3, dtype=w.dtype, device=w.device).expand(K.shape)
    R = eye + a * K + b * K2
    t = ((eye + b * K + c * K2) @ v[..., None])[..., 0]
    return rigid(R, t)


def rigid(R: torch.Tensor, t: torch.Tensor) -> torch.Tensor:
    """(..., 4, 4) from (..., 3, 3) rotations and (..., 3) translations."""
    top = torch.cat([R, t[..., None]], -1)
    bottom = torch.zeros(R.shape[:-2] + (1, 4), dtype=R.dtype, device=R.device)
    bottom[..., 0, 3] = 1
    return torch.cat([top, bottom], -2)


def inv_rigid(T: torch.Tensor) -> torch.Tensor:
    R, t = T[..., :3, :3], T[..., :3, 3]
    Rt = R.transpose(-1, -2)
    return rigid(Rt, -(Rt @ t[..., None])[..., 0])


def motion_from_twist(w: torch.Tensor, v: torch.Tensor, tau: torch.Tensor) -> torch.Tensor:
    """``T_cur_prev = inv(exp(tau [w, v]))`` of a sensor with body twist (w, v) over ``tau`` s."""
    return inv_rigid(se3_exp(w * tau[..., None], v * tau[..., None]))


def transform(T: torch.Tensor, p: torch.Tensor) -> torch.Tensor:
    """Points (..., n, 3) moved by T (..., 4, 4)."""
    return p @ T[..., :3, :3].transpose(-1, -2) + T[..., None, :3, 3]


def rot2(theta: torch.Tensor) -> torch.Tensor:
    """(..., 2, 2) planar rotations."""
    c, s = torch.cos(theta), torch.sin(theta)
    return torch.stack([torch.stack([c, -s], -1), torch.stack([s, c], -1)], -2)


def se2_exp_apply(p: torch.Tensor, centre: torch.Tensor, v: torch.Tensor, omega: torch.Tensor,
                  tau: torch.Tensor) -> torch.Tensor:
    """Planar points (n, 2) carried ``tau`` (n,) seconds by the constant twist (v (n, 2), omega (n,))
    of a rigid body whose frame sits at ``centre`` (n, 2): ``c + R(theta)(p - c) + V(theta) v tau``,
    ``theta = omega tau``, V the SE(2) left Jacobian."""
    th = omega * tau
    small = th.abs() < _SMALL
    ths = torch.where(small, torch.ones_like(th), th)
    s_over = torch.where(small, 1 - th * th / 6, torch.sin(ths) / ths)
    c_over = torch.where(small, th / 2, (1 - torch.cos(ths)) / ths)
    d = v * tau[:, None]
    moved = torch.stack([s_over * d[:, 0] - c_over * d[:, 1], c_over * d[:, 0] + s_over * d[:, 1]], -1)
    R = rot2(th)
    return centre + (R @ (p - centre)[..., None])[..., 0] + moved


def weighted_procrustes_2d(src: torch.Tensor, dst: torch.Tensor, w: torch.Tensor, eps: float = 1e-9):
    """Planar weighted Kabsch: (theta, t) minimising ``sum w |R(theta) src + t - dst|^2`` over xy.

    ``src``, ``dst`` (..., n, 2), ``w`` (..., n) >= 0. Returns theta (...,) and t (..., 2)."""
    W = w.sum(-1, keepdim=True) + eps
    cs = (w[..., None] * src).sum(-2) / W
    cd = (w[..., None] * dst).sum(-2) / W
    a, b = src - cs[..., None, :], dst - cd[..., None, :]
    sxx = (w * a[..., 0] * b[..., 0]).sum(-1)
    syy = (w * a[..., 1] * b[..., 1]).sum(-1)
    sxy = (w * a[..., 0] * b[..., 1]).sum(-1)
    syx = (w * a[..., 1] * b[..., 0]).sum(-1)
    theta = torch.atan2(sxy - syx, sxx + syy + eps)
    t = cd - (rot2(theta) @ cs[..., None])[..., 0]
    return theta, t


def planar_rigid(theta: torch.Tensor, t: torch.Tensor) -> torch.Tensor:
    """(..., 4, 4) rotation about z by theta plus an xy translation."""
    c, s = torch.cos(theta), torch.sin(theta)
    z, o = torch.zeros_like(theta), torch.ones_like(theta)
    R = torch.stack([torch.stack([c, -s, z], -1), torch.stack([s, c, z], -1), torch.stack([z, z, o], -1)], -2)
    return rigid(R, torch.cat([t, torch.zeros_like(t[..., :1])], -1))


__all__ = ["skew", "se3_exp", "rigid", "inv_rigid", "motion_from_twist", "transform", "rot2", "se2_exp_apply",
           "weighted_procrustes_2d", "planar_rigid"]
