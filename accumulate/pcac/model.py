"""The PCAc-style network for sparse 3+1D radar: five parts, plain torch, CPU-sized.

Shapes: a batch of B windows of S scans, padded to N points a scan (``mask`` marks real ones);
scan 0 is the reference. Units: metres, seconds, m/s; every position is in a radar frame.

1. :class:`ScanEncoder` (per scan, shared): two k-NN edge convolutions within the scan
   (``torch.cdist`` + ``topk``) and a max-pooled scan context. Heads: a static logit (the weight
   of a point in the ego-motion fits), a matching-reliability logit and a unit descriptor.
2. :class:`EgoHead`: per scan, the radar velocity by weighted Doppler least squares
   (``v_r = -d . v_s`` over static points, Cauchy IRLS starting from the learned static
   probability) and the yaw rate from the single-track lever arm, i.e. a body twist per second.
   Per past scan k, a soft matching (log-domain Sinkhorn with a slack row and column) of its static
   points to the reference scan's. With Doppler, the twist fixes the direction and the matching
   fits the *interval* ``tau_k`` (Gauss-Newton on the matched displacements): a displacement is
   immune to VoD's 77/154 ms scan gaps, a velocity times 0.1 s is not. Without Doppler a weighted
   planar Kabsch per iteration registers the scan (PCAc's way, from the identity).
3. :class:`SpatioTemporal`: on the ego-compensated window, k-NN edge convolutions over all scans
   together; heads: static/dynamic/clutter logits, each point's ground velocity (xy) and a BEV
   offset from its position at the reference time to its instance's centre there.
4. Instances: the true ones during training; at test :func:`accumulate.pcac.clustering.cluster`
   on ``x + v_point tau + offset`` (each dynamic point carried to the reference time by its own
   velocity, then to its instance's centre), so an object's trail collapses onto one blob.
5. :class:`InstanceMotion`: a constant planar twist per instance over the window. Initialised by
   least squares on the instance's radial velocities (``u_i . v = v_rc_i``, Cauchy IRLS) and on
   its trail (per-scan centroids ``c_s = c - tau_s v``), then refined by a small point network.
"""
from __future__ import annotations

import math

import numpy as np
import torch
from scipy.spatial import cKDTree
from torch import nn

from ..ego.base import default_T_ego_radar
from .config import PcacConfig
from .geometry import motion_from_twist, planar_rigid, se2_exp_apply, transform, weighted_procrustes_2d

POS_SCALE = torch.tensor([50.0, 50.0, 5.0])  # m: input position scale (VoD's 50 m range, a few m of height)
BIG = 1e9  # a finite "infinity" for masked logits and distances (keeps logsumexp NaN-free)


# --------------------------------------------------------------------------------------------
# building blocks
# --------------------------------------------------------------------------------------------
def knn(pos: torch.Tensor, mask: torch.Tensor, k: int) -> torch.Tensor:
    """(G, n, k) indices of each point's k nearest valid points in its group (itself included);
    where a group has fewer than k valid points the missing neighbours are the point itself.

    Indices carry no gradient, so they come from scipy's k-d tree: on this 2-core CPU a
    ``torch.cdist`` + ``topk`` over 1500 points cost 19 ms against 7 ms (benchmarks/pcac_eval.py).
    """
    G, n, _ = pos.shape
    k = max(1, min(k, n))
    P, Mk = pos.detach().numpy(), mask.numpy()
    out = np.broadcast_to(np.arange(n)[None, :, None], (G, n, k)).copy()
    for g in range(G):  # a loop over scans / windows
        valid = np.flatnonzero(Mk[g])
        if len(valid) == 0:
            continue
        kk = min(k, len(valid))
        _, j = cKDTree(P[g, valid]).query(P[g, valid], kk)
        out[g, valid, :kk] = valid[np.asarray(j).reshape(len(valid), kk)]
    return torch.from_numpy(out)


def gather(f: torch.Tensor, idx: torch.Tensor) -> torch.Tensor:
    """(G, n, k, C) features of the neighbours ``idx`` (G, n, k) from ``f`` (G, n, C)."""
    G, n, k = idx.shape
    flat = (idx + torch.arange(G)[:, None, None] * f.shape[1]).reshape(-1)
    return f.reshape(G * f.shape[1], -1).index_select(0, flat).reshape(G, n, k, -1)


def mlp(*sizes: int, last_act: bool = False) -> nn.Sequential:
    layers = []
    for i, (a, b) in enumerate(zip(sizes[:-1], sizes[1:])):
        layers.append(nn.Linear(a, b))
        if i < len(sizes) - 2 or last_act:
            layers.append(nn.ReLU())
    return nn.Sequential(*layers)


class EdgeConv(nn.Module):
    """DGCNN's edge convolution with one linear edge function, then a point MLP and LayerNorm.

    ``h_i = max_j relu(A f_i + B (f_j - f_i) + C (p_j - p_i))``. The edge function is linear and
    relu monotone, so this equals ``relu(X_i + max_j Y_j)`` with ``X = (A - B) f - C p`` and
    ``Y = B f + C p`` per point: the k-NN max runs over C channels gathered once, not over an MLP
    evaluated on every edge (12-16x less work on a CPU, same function).
    """

    def __init__(self, c_in: int, c_out: int, pos_dim: int = 3):
        super().__init__()
        self.self_lin = nn.Linear(c_in, c_out)
        self.nbr_lin = nn.Linear(c_in, c_out, bias=False)
        self.pos_lin = nn.Linear(pos_dim, c_out, bias=False)
        self.post = nn.Linear(c_out, c_out)
        self.norm = nn.LayerNorm(c_out)

    def forward(self, f, pos, idx):
        P = self.pos_lin(pos)
        X = self.self_lin(f) - self.nbr_lin(f) - P
        Y = self.nbr_lin(f) + P
        h = torch.relu(X + gather(Y, idx).amax(dim=2))
        return torch.relu(self.norm(self.post(h)))


def masked_max(f: torch.Tensor, mask: torch.Tensor) -> torch.Tensor:
    """(G, C) max over the valid points of each group (zeros for an empty group)."""
    m = f.masked_fill(~mask[..., None], -BIG).max(dim=1).values
    return torch.where(mask.any(1, keepdim=True), m, torch.zeros_like(m))


def sinkhorn(logits: torch.Tensor, row_mask: torch.Tensor, col_mask: torch.Tensor, slack: torch.Tensor,
             iters: int) -> torch.Tensor:
    """Soft assignment (G, n, m) from ``logits`` with a slack row and column (log domain).

    Every valid row and column sums to one over the matrix plus its slack entry; padded rows and
    columns get zero mass. ``slack`` is the (learned) logit of leaving a point unmatched.

    Iterated in the exponential domain (one ``exp``, then sums and divisions): on a CPU the
    log-domain form's ``logsumexp`` per iteration cost ten times more. Safe here because the
    logits are bounded above (minus squared distances plus a bounded descriptor term) and the
    slack entry keeps every row and column sum away from zero.
    """
    G, n, m = logits.shape
    valid = row_mask[:, :, None] & col_mask[:, None, :]
    L = logits.masked_fill(~valid, -BIG)
    top = L.amax(dim=(1, 2), keepdim=True).clamp_min(slack.detach())
    # scaled by exp(-top): the same plan, no overflow. Floored at exp(-60): below ~exp(-87) float32
    # results are subnormal, and subnormal arithmetic made this exp 100x slower on the CPU
    K = torch.exp((L - top).clamp_min(-60.0)) * valid
    s = torch.exp(slack - top)  # (G, 1, 1)
    col = s.expand(G, n, 1)  # the slack column (one entry per row)
    row = s.expand(G, 1, m)  # the slack row (one entry per column)
    for _ in range(iters):
        r = K.sum(2, keepdim=True) + col
        K, col = K / r, col / r
        c = K.sum(1, keepdim=True) + row
        K, row = K / c, row / c
    return K * valid


def solve_spd(A: torch.Tensor, b: torch.Tensor) -> torch.Tensor:
    """Solve small symmetric positive-definite systems (..., p, p) x = (..., p)."""
    return torch.linalg.solve(A, b[..., None])[..., 0]


# --------------------------------------------------------------------------------------------
# 1. per-scan encoder
# --------------------------------------------------------------------------------------------
class ScanEncoder(nn.Module):
    """Edge convolutions within each scan; see the module docstring."""

    def __init__(self, cfg: PcacConfig):
        super().__init__()
        self.cfg = cfg
        c = cfg.enc_channels
        self.c_in = 10 + (3 if cfg.doppler else 0)
        self.inp = mlp(self.c_in, c, last_act=True)
        self.conv1 = EdgeConv(c, c)
        self.conv2 = EdgeConv(c, c)
        self.fuse = mlp(3 * c, c, c, last_act=True)
        self.static_head = nn.Linear(c, 1)
        self.reliability_head = nn.Linear(c, 1)
        self.desc_head = nn.Linear(c, cfg.desc_dim)

    def features(self, pts: torch.Tensor, v_init: torch.Tensor) -> torch.Tensor:
        """Per-point input features (G, n, c_in) from x, y, z, rcs, v_r and the scan's RANSAC velocity."""
        xyz = pts[..., :3]
        rng = xyz.norm(dim=-1, keepdim=True).clamp_min(1e-3)
        d = xyz / rng
        f = [xyz / POS_SCALE, rng / 50.0, d, pts[..., 3:4] / 20.0, torch.log1p(rng) / 4.0, xyz[..., 2:3] / rng]
        if self.cfg.doppler:
            vr = pts[..., 4:5]
            resid = vr + (d * v_init[:, None, :]).sum(-1, keepdim=True)  # 0 for a static point under RANSAC's fit
            f += [vr / 10.0, resid / 2.0, torch.tanh(resid.abs() / 0.3)]
        return torch.cat(f, -1)

    def forward(self, pts: torch.Tensor, mask: torch.Tensor, v_init: torch.Tensor) -> dict:
        """``pts`` (G, n, 5), ``mask`` (G, n), ``v_init`` (G, 3) -> per-point features and heads."""
        xyz = pts[..., :3]
        idx = knn(xyz, mask, self.cfg.enc_k)
        h0 = self.inp(self.features(pts, v_init))
        h1 = self.conv1(h0, xyz / 5.0, idx)
        h2 = self.conv2(h1, xyz / 5.0, idx)
        g = masked_max(h2, mask)[:, None, :].expand_as(h2)
        f = self.fuse(torch.cat([h1, h2, g], -1))
        desc = nn.functional.normalize(self.desc_head(f), dim=-1)
        return {"feat": f, "static_logit": self.static_head(f)[..., 0],
                "reliability_logit": self.reliability_head(f)[..., 0], "desc": desc}


# --------------------------------------------------------------------------------------------
# 2. ego head
# --------------------------------------------------------------------------------------------
def doppler_velocity(xyz, v_r, weight, iters: int, cauchy: float, ridge: float = 1e-3):
    """Radar velocity (G, 3) by weighted least squares ``-d . v = v_r`` with Cauchy reweighting."""
    d = xyz / xyz.norm(dim=-1, keepdim=True).clamp_min(1e-3)
    H = -d
    eye = torch.eye(3, dtype=xyz.dtype)

    def fit(w):
        A = torch.einsum("gn,gni,gnj->gij", w, H, H) + ridge * (w.sum(-1)[:, None, None] + 1.0) * eye
        return solve_spd(A, torch.einsum("gn,gni,gn->gi", w, H, v_r))

    v = fit(weight)
    for _ in range(iters):
        r = (H * v[:, None, :]).sum(-1) - v_r
        v = fit(weight / (1.0 + (r / cauchy) ** 2))
    return v


class EgoHead(nn.Module):
    """Doppler twist per scan and matching of every past scan to the reference; see the module docstring."""

    def __init__(self, cfg: PcacConfig):
        super().__init__()
        self.cfg = cfg
        self.slack = nn.Parameter(torch.tensor(-2.0))  # logit of "no partner" in the soft matching
        self.desc_gain = nn.Parameter(torch.tensor(1.0))  # weight of descriptor similarity against distance
        self.log_tau_scale = nn.Parameter(torch.tensor(0.0))  # learned calibration of the fitted interval
        T = torch.tensor(default_T_ego_radar(), dtype=torch.float32)
        self.register_buffer("R_ego_radar", T[:3, :3].clone())
        self.register_buffer("lever", T[:3, 3].clone())

    def yaw_rate_twist(self, v: torch.Tensor) -> torch.Tensor:
        """Angular velocity (G, 3) in the radar frame from its velocity: no lateral slip at the rear axle."""
        v_vehicle = v @ self.R_ego_radar.T
        w = v_vehicle[:, 1] / self.lever[0]
        omega_vehicle = torch.stack([torch.zeros_like(w), torch.zeros_like(w), w], -1)
        return omega_vehicle @ self.R_ego_radar  # R^T omega

    def similarity(self, desc_k, desc_0):
        """(B, n, m) descriptor term of the matching logits (fixed over the kernel schedule)."""
        return self.desc_gain * (desc_k @ desc_0.transpose(1, 2))

    def match(self, q, p0, sim, mask_k, mask_0, sigma):
        """Soft matches of q (B, n, 3) to p0 (B, m, 3): (B, n, m)."""
        scale = torch.tensor([sigma, sigma, self.cfg.match_sigma_z]) * math.sqrt(2.0)
        d2 = torch.cdist(q / scale, p0 / scale) ** 2  # dxy^2 / (2 sigma^2) + dz^2 / (2 sigma_z^2)
        return sinkhorn(sim - d2, mask_k, mask_0, self.slack, self.cfg.sinkhorn_iters)

    def forward(self, pts, mask, enc, tau0, tau_known):
        """Returns ``velocity`` (B, S, 3), ``omega`` (B, S, 3), ``tau`` (B, S), ``T_ref_scan`` (B, S, 4, 4)."""
        cfg = self.cfg
        B, S, N, _ = pts.shape
        xyz = pts[..., :3]
        w_static = torch.sigmoid(enc["static_logit"]) * mask
        # the matching runs on each scan's `match_points` most reliable static points (PCAc samples too)
        w_all = w_static * torch.sigmoid(enc["reliability_logit"])
        M = min(cfg.match_points, N)
        top = torch.topk(w_all.masked_fill(~mask, -1.0), M, dim=-1).indices  # (B, S, M)
        m_sel = torch.gather(mask, 2, top)
        w_match = torch.gather(w_all, 2, top) * m_sel
        xyz_m = torch.gather(xyz, 2, top[..., None].expand(B, S, M, 3))
        desc_m = torch.gather(enc["desc"], 2, top[..., None].expand(B, S, M, enc["desc"].shape[-1]))
        out = {}
        if cfg.doppler:
            v = doppler_velocity(xyz.reshape(B * S, N, 3), pts[..., 4].reshape(B * S, N), w_static.reshape(B * S, N),
                                 cfg.doppler_irls, cfg.doppler_cauchy).reshape(B, S, 3)
            omega = self.yaw_rate_twist(v.reshape(B * S, 3)).reshape(B, S, 3)
            out.update(velocity=v, omega=omega)
        if S == 1:
            out["T_ref_scan"], out["tau"] = torch.eye(4).expand(B, 1, 4, 4), torch.zeros(B, 1)
            return out
        # every past scan against the reference at once: (B * (S - 1), ...) batches
        K = S - 1

        def past(x):  # (B, S, ...) -> past scans flattened
            return x[:, 1:].reshape(B * K, *x.shape[2:])

        def ref(x):  # (B, S, ...) -> the reference scan repeated for every past scan
            return x[:, :1].expand(B, K, *x.shape[2:]).reshape(B * K, *x.shape[2:])

        args = (past(xyz_m), ref(xyz_m), past(desc_m), ref(desc_m), past(w_match), ref(w_match), past(m_sel),
                ref(m_sel))
        if cfg.doppler:
            # mean body twist over [t_k, t_ref] (a constant-twist arc has a constant body twist)
            n = torch.arange(1, S + 1, dtype=torch.float32)[None, :, None]
            v_bar = past(out["velocity"].cumsum(1) / n)
            w_bar = past(out["omega"].cumsum(1) / n)
            tau0_k = past(tau0)
            tau = self.fit_interval(*args, v_bar, w_bar, tau0_k)
            tau = torch.where(tau_known.repeat_interleave(K), tau0_k, tau)
            Tk = motion_from_twist(w_bar, v_bar, tau)
        else:
            Tk = self.register(*args)
            tau = past(tau0)
        out["T_ref_scan"] = torch.cat([torch.eye(4).expand(B, 1, 4, 4), Tk.reshape(B, K, 4, 4)], 1)
        out["tau"] = torch.cat([torch.zeros(B, 1), tau.reshape(B, K)], 1)
        return out

    def _soft_targets(self, q, p0, sim, wk, w0, mk, m0, sigma):
        P = self.match(q, p0, sim, mk, m0, sigma)
        mass = P.sum(-1)
        tgt = (P @ p0) / mass.clamp_min(1e-6)[..., None]
        partner_w = (P @ w0[..., None])[..., 0] / mass.clamp_min(1e-6)
        return tgt, mass * wk * partner_w

    def fit_interval(self, pk, p0, dk, d0, wk, w0, mk, m0, v, w, tau0):
        """Interval tau (B,) such that ``motion_from_twist(w, v, tau)`` carries scan k onto the reference.

        Gauss-Newton on the xy residuals of soft-matched points, ``dq/dtau = -(v + w x q)``, with a
        weak pull towards the nominal interval (it only matters when the radar stands still)."""
        tau, sim = tau0, self.similarity(dk, d0)
        for sigma in self.cfg.sigmas:
            q = transform(motion_from_twist(w, v, tau), pk)
            tgt, W = self._soft_targets(q, p0, sim, wk, w0, mk, m0, sigma)
            J = -(v[:, None, :] + torch.cross(w[:, None, :].expand_as(q), q, dim=-1))
            r = (q - tgt)[..., :2]
            J2 = J[..., :2]
            lam = 1e-2 * W.sum(-1)  # (0.1 m/s)^2 per unit weight
            num = (W * (r * J2).sum(-1)).sum(-1) + lam * (tau - tau0)
            den = (W * (J2 * J2).sum(-1)).sum(-1) + lam + 1e-9
            tau = tau - num / den
        return tau * torch.exp(self.log_tau_scale)

    def register(self, pk, p0, dk, d0, wk, w0, mk, m0):
        """``T_ref_scan`` (B, 4, 4) by planar weighted Kabsch on soft matches, from the identity."""
        B = pk.shape[0]
        T, sim = torch.eye(4).expand(B, 4, 4), self.similarity(dk, d0)
        for sigma in self.cfg.sigmas:
            q = transform(T, pk)
            tgt, W = self._soft_targets(q, p0, sim, wk, w0, mk, m0, sigma)
            theta, t = weighted_procrustes_2d(q[..., :2], tgt[..., :2], W)
            T = planar_rigid(theta, t) @ T
        return T


# --------------------------------------------------------------------------------------------
# 3. spatio-temporal module
# --------------------------------------------------------------------------------------------
class SpatioTemporal(nn.Module):
    """Edge convolutions over the ego-compensated window; see the module docstring."""

    def __init__(self, cfg: PcacConfig):
        super().__init__()
        self.cfg = cfg
        c = cfg.st_channels
        self.c_in = cfg.enc_channels + 9 + (5 if cfg.doppler else 0)
        self.inp = mlp(self.c_in, c, last_act=True)
        self.conv1 = EdgeConv(c, c)
        self.conv2 = EdgeConv(c, c)
        self.fuse = mlp(3 * c, c, c, last_act=True)
        self.seg_head = nn.Linear(c, 3)
        self.offset_head = nn.Linear(c, 2)
        self.velocity_head = nn.Linear(c, 2)

    def forward(self, x_ref, u_ref, vrc, feat, static_prob, age, tau, mask):
        """All inputs flattened over the window: (B, S*N, ...)."""
        f = [feat, x_ref / POS_SCALE, age[..., None] / max(self.cfg.scans - 1, 1), tau[..., None] / 0.5,
             static_prob[..., None], x_ref[..., :2].norm(dim=-1, keepdim=True) / 50.0, x_ref[..., 2:3] / 2.0]
        if self.cfg.doppler:
            f += [vrc[..., None] / 5.0, torch.tanh(vrc.abs()[..., None] / 0.5), u_ref[..., :2], vrc[..., None].abs() / 5.0]
        f.append(torch.ones_like(age[..., None]))
        h0 = self.inp(torch.cat(f, -1))
        pos = torch.cat([x_ref[..., :2], x_ref[..., 2:3] / 3.0], -1)
        idx = knn(pos, mask, self.cfg.st_k)
        h1 = self.conv1(h0, pos / 2.0, idx)
        h2 = self.conv2(h1, pos / 2.0, idx)
        g = masked_max(h2, mask)[:, None, :].expand_as(h2)
        h = self.fuse(torch.cat([h1, h2, g], -1))
        return {"seg_logits": self.seg_head(h), "offset": self.offset_head(h) * 2.0,
                "point_velocity": self.velocity_head(h) * 5.0}


# --------------------------------------------------------------------------------------------
# 5. per-instance motion
# --------------------------------------------------------------------------------------------
def scatter_mean(values: torch.Tensor, index: torch.Tensor, size: int, weight: torch.Tensor | None = None):
    w = torch.ones(len(index)) if weight is None else weight
    s = torch.zeros((size,) + values.shape[1:]).index_add_(0, index, values * w.reshape(-1, *([1] * (values.dim() - 1))))
    n = torch.zeros(size).index_add_(0, index, w)
    return s / n.clamp_min(1e-9).reshape(-1, *([1] * (values.dim() - 1))), n


class InstanceMotion(nn.Module):
    """A constant planar twist per instance: Doppler + trail least squares, refined by a point network."""

    def __init__(self, cfg: PcacConfig):
        super().__init__()
        self.cfg = cfg
        c = cfg.motion_channels
        self.c_in = 12 + (4 if cfg.doppler else 0)
        self.point = mlp(self.c_in, c, c, last_act=True)
        self.head = mlp(2 * c + 3, c, 3)
        nn.init.zeros_(self.head[-1].weight)  # start at the least-squares initialisation
        nn.init.zeros_(self.head[-1].bias)

    def init_velocity(self, p, u, vrc, tau, scan, inst, w, K: int, S: int):
        """Per instance (K, 2) velocity and (K, 2) reference-time centroid by weighted least squares.

        Unknowns x = (v_x, v_y, c_x, c_y). Doppler rows ``u . v = v_rc`` (weight ``w / sigma_v^2``,
        Cauchy IRLS, 0.3 m/s), trail rows ``c - tau_s v = mean_s`` per scan with points (weight
        ``n_s / sigma_trail^2``), a small ridge on v (m/s) and on c around the instance's mean."""
        cfg = self.cfg
        cell = inst * S + scan
        cen, cnt = scatter_mean(p, cell, K * S, w)
        tau_cell = torch.zeros(K * S).index_add_(0, cell, tau * w) / cnt.clamp_min(1e-9)
        has = cnt > 0
        g = cnt / cfg.trail_sigma ** 2  # (K*S,)
        A = torch.zeros(K, 4, 4)
        b = torch.zeros(K, 4)
        # trail rows: x: [-tau, 0, 1, 0] . x = cen_x ; y: [0, -tau, 0, 1] . x = cen_y
        kk = torch.arange(K * S) // S
        t = tau_cell * has
        for dim in range(2):
            row = torch.zeros(K * S, 4)
            row[:, dim] = -t
            row[:, 2 + dim] = 1.0
            A.index_add_(0, kk, g[:, None, None] * row[:, :, None] * row[:, None, :])
            b.index_add_(0, kk, g[:, None] * row * cen[:, dim:dim + 1])
        mean_c, _ = scatter_mean(p, inst, K, w)
        ridge = torch.diag(torch.tensor([1e-2, 1e-2, 1e-4, 1e-4]))
        A_geo = A + ridge
        b_geo = b + torch.cat([torch.zeros(K, 2), 1e-4 * mean_c], 1)
        x = solve_spd(A_geo, b_geo)
        if not cfg.doppler:
            return x[:, :2], x[:, 2:]
        Hd = torch.cat([u, torch.zeros_like(u)], 1)  # (n, 4) Doppler rows
        for it in range(cfg.doppler_irls + 1):
            wd = w / cfg.doppler_sigma ** 2
            if it:  # Cauchy reweighting (0.3 m/s) against the last fit: wheels, ground returns in the cluster
                wd = wd / (1.0 + (((u * x[inst, :2]).sum(-1) - vrc) / 0.3) ** 2)
            Ad = torch.zeros(K, 4, 4).index_add_(0, inst, wd[:, None, None] * Hd[:, :, None] * Hd[:, None, :])
            bd = torch.zeros(K, 4).index_add_(0, inst, (wd * vrc)[:, None] * Hd)
            x = solve_spd(A_geo + Ad, b_geo + bd)
        return x[:, :2], x[:, 2:]

    def forward(self, p, z, u, vrc, tau, scan, inst, w, vel_pred, K: int, S: int):
        """Corrected xy (n, 2) of instance points and per-instance (v (K, 2), omega (K,), v_init)."""
        v0, c0 = self.init_velocity(p, u, vrc, tau, scan, inst, w, K, S)
        rel = p - c0[inst] + v0[inst] * tau[:, None]  # where the point sits relative to the centre at t_ref
        f = [rel / 2.0, z[:, None] / 2.0, tau[:, None] / 0.5, w[:, None], vel_pred / 5.0, v0[inst] / 5.0,
             (v0[inst] * tau[:, None]) / 2.0, (vel_pred - v0[inst]).norm(dim=-1, keepdim=True) / 2.0]
        if self.cfg.doppler:
            f += [u, vrc[:, None] / 5.0, ((u * v0[inst]).sum(-1) - vrc)[:, None]]
        h = self.point(torch.cat(f, -1))
        hmax = torch.full((K, h.shape[1]), -BIG).scatter_reduce(0, inst[:, None].expand_as(h), h, "amax")
        hmean, cnt = scatter_mean(h, inst, K)
        speed0 = v0.norm(dim=-1, keepdim=True)
        delta = self.head(torch.cat([hmax, hmean, v0 / 5.0, torch.log1p(cnt)[:, None]], -1))
        v = v0 + delta[:, :2] * 2.0
        omega = delta[:, 2] * 0.5 * torch.tanh(speed0[:, 0])  # rad/s; a still object does not turn
        xy = se2_exp_apply(p, c0[inst], v[inst], omega[inst], tau)
        return xy, {"velocity": v, "omega": omega, "velocity_init": v0, "centre": c0}


# --------------------------------------------------------------------------------------------
# the model
# --------------------------------------------------------------------------------------------
class PcacModel(nn.Module):
    """The five parts wired together. :meth:`forward` runs 1-3 (and 5 on given instances);
    :meth:`motion` runs 5 on any instance assignment (test-time clusters)."""

    def __init__(self, cfg: PcacConfig):
        super().__init__()
        self.cfg = cfg
        self.encoder = ScanEncoder(cfg)
        self.ego = EgoHead(cfg)
        self.st = SpatioTemporal(cfg)
        self.instance_motion = InstanceMotion(cfg)

    def forward(self, batch: dict, instances: torch.Tensor | None = None, enc: dict | None = None) -> dict:
        """``batch`` from :func:`accumulate.pcac.data.collate`; ``instances`` (B, S, N) ids (-1 none,
        unique over the batch) to run the motion head on (the true ones in training); ``enc``: the
        encoder's outputs when already known (streaming: each scan is encoded once)."""
        cfg = self.cfg
        pts, mask = batch["points"], batch["mask"]
        B, S, N, _ = pts.shape
        enc, ego = self._encode_and_ego(batch, enc)
        # compensation: the model's own (detached) ego-motion, or the given chain where asked
        T_comp = torch.where(batch["use_given"][:, None, None, None], batch["T_given"], ego["T_ref_scan"].detach())
        xyz = pts[..., :3]
        x_ref = transform(T_comp.reshape(B * S, 4, 4), xyz.reshape(B * S, N, 3)).reshape(B, S, N, 3)
        d = xyz / xyz.norm(dim=-1, keepdim=True).clamp_min(1e-3)
        u_ref = (d.reshape(B * S, N, 3) @ T_comp.reshape(B * S, 4, 4)[:, :3, :3].transpose(1, 2)).reshape(B, S, N, 3)
        if cfg.doppler:  # radial velocity over ground with the model's own radar velocity
            vrc = pts[..., 4] + (d * ego["velocity"].detach()[:, :, None, :]).sum(-1)
        else:
            vrc = torch.zeros(B, S, N)
        tau = ego["tau"].detach()
        age = torch.arange(S, dtype=torch.float32)[None, :, None].expand(B, S, N)
        st = self.st(x_ref.reshape(B, S * N, 3), u_ref.reshape(B, S * N, 3), vrc.reshape(B, S * N),
                     enc["feat"].reshape(B, S * N, -1), torch.sigmoid(enc["static_logit"]).reshape(B, S * N),
                     age.reshape(B, S * N), tau[:, :, None].expand(B, S, N).reshape(B, S * N), mask.reshape(B, S * N))
        st = {k: v.reshape(B, S, N, *v.shape[2:]) for k, v in st.items()}
        out = {"enc": enc, "ego": ego, "T_comp": T_comp, "x_ref": x_ref, "u_ref": u_ref, "vrc": vrc, "tau": tau,
               **st}
        if instances is not None:
            out["motion"] = self.motion(out, instances, mask)
        return out

    def encode(self, batch: dict) -> dict:
        """Part 1 on every scan of the batch: ``feat``, ``static_logit``, ``reliability_logit``, ``desc``
        (B, S, N, ...)."""
        pts, mask = batch["points"], batch["mask"]
        B, S, N, _ = pts.shape
        v_init = batch["v_init"] if self.cfg.doppler else torch.zeros(B, S, 3)
        enc = self.encoder(pts.reshape(B * S, N, 5), mask.reshape(B * S, N), v_init.reshape(B * S, 3))
        return {k: v.reshape(B, S, N, *v.shape[2:]) for k, v in enc.items()}

    def _encode_and_ego(self, batch: dict, enc: dict | None = None):
        enc = self.encode(batch) if enc is None else enc
        return enc, self.ego(batch["points"], batch["mask"], enc, batch["tau"], batch["tau_known"])

    def ego_only(self, batch: dict, enc: dict | None = None) -> dict:
        """Parts 1 and 2 alone (what em-pcac needs)."""
        return self._encode_and_ego(batch, enc)[1]

    def motion(self, out: dict, instances: torch.Tensor, mask: torch.Tensor, weight: torch.Tensor | None = None):
        """Run part 5 on ``instances`` (B, S, N) (ids >= 0, any labels). Returns the corrected
        positions ``x_corr`` (B, S, N, 3) (= ``x_ref`` outside instances) and per-instance results."""
        B, S, N = instances.shape
        sel = (instances >= 0) & mask
        x_corr = out["x_ref"].clone()
        if not sel.any():
            return {"x_corr": x_corr, "ids": torch.zeros(0, dtype=torch.long), "velocity": torch.zeros(0, 2),
                    "omega": torch.zeros(0), "velocity_init": torch.zeros(0, 2)}
        ids, inst = torch.unique(instances[sel], return_inverse=True)
        K = len(ids)
        scan = torch.arange(S)[None, :, None].expand(B, S, N)[sel]
        w = torch.ones(int(sel.sum())) if weight is None else weight[sel]
        x = out["x_ref"][sel]
        vel_pred = out["point_velocity"][sel]
        xy, res = self.instance_motion(x[:, :2], x[:, 2], out["u_ref"][sel][:, :2], out["vrc"][sel],
                                       out["tau"][:, :, None].expand(B, S, N)[sel], scan, inst, w, vel_pred, K, S)
        x_corr[sel] = torch.cat([xy, x[:, 2:3]], -1)
        return {"x_corr": x_corr, "ids": ids, **res}


def count_parameters(model: nn.Module) -> int:
    return sum(int(np.prod(p.shape)) for p in model.parameters())


__all__ = ["PcacModel", "ScanEncoder", "EgoHead", "SpatioTemporal", "InstanceMotion", "sinkhorn", "knn",
           "doppler_velocity", "count_parameters"]
