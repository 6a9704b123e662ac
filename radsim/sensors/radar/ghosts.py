"""Multipath ghosts by the image-source method: each cell mirrored across each reflecting plane.

For a plane with unit normal ``n`` at signed distance ``s0`` from the radar, a cell at ``P``
(signed distance ``sP``, same side as the radar) has the image ``P' = P - 2 sP n``; the
radar -> wall -> target -> wall -> radar path appears at ``P'`` with range
``|P'|^2 = |P|^2 + 4 s0 sP`` (longer than ``|P|``). The path is valid when the specular point,
where the line from the radar to ``P'`` crosses the plane, lies inside the reflecting patch. Its
Doppler is ``d . v_P - u' . v_radar`` with ``u'`` the unit vector to ``P'`` and ``d`` the unit
vector from the radar's mirror image to ``P`` (the time derivative of ``|P'|``). The RCS is
attenuated by the plane's own ``loss_db`` (the two bounces' reflection losses), else the radar's
``ghost_loss_db``. Occlusion of the bounce paths is not modelled.
"""
from __future__ import annotations

import math

import numpy as np

from ...frame import GHOST
from ...geometry import inv_T
from ..returns import ReflectingPlane
from .antenna import AntennaPattern
from .cells import Cells
from .config import RadarConfig
from .measurement import alias

_DEG = math.pi / 180.0


class GhostModel:
    """Image-source ghosts of a scan's cells (radar frame).

    Args:
        config: the radar's configuration (FoV, range limits, ``ghost_loss_db``, ...).
        loop_gain: the radar equation's constant (linear).
        min_snr: expected SNR below which a candidate is skipped (the SNR of Pd = 1e-6; 0 keeps all).
        antenna: the radar's antenna pattern (a ghost is received from its mirror direction).
    """

    def __init__(self, config: RadarConfig, loop_gain: float, min_snr: float, antenna: AntennaPattern):
        self.config = c = config
        self.loop_gain = loop_gain
        self.antenna = antenna
        self.min_snr = min_snr
        # FoV edges widened by 1e-9 rad, as for the returns
        self._cos_az_fov = math.cos(c.az_fov_deg * _DEG + 1e-9)
        self._sin_el_fov = math.sin(c.el_fov_deg * _DEG + 1e-9)
        self._plane_cache = None

    def __call__(self, cells: Cells, planes: list[ReflectingPlane], T_world_radar) -> Cells | None:
        """The ghost candidates of ``cells`` across ``planes`` (world frame), or None."""
        c = self.config
        if len(cells.snr) == 0:
            return None
        T_rw = np.eye(4) if T_world_radar is None else inv_T(np.asarray(T_world_radar, dtype=np.float64))
        R, t = T_rw[:3, :3], T_rw[:3, 3]
        dmin = c.ghost_min_plane_distance_m
        # planes in the radar frame, stacked: (L, 3) normals etc., (L,) linear losses
        n_w, p0_w, ctr_w, along_w, up_w, half, loss = self._plane_stack(planes)
        # A ghost's expected SNR is at most LoopGain * rcs * loss / |P'|^4 (antenna gain <= 1):
        # candidates below the SNR of Pd = 1e-6 are skipped (~1e-6 ghosts lost per candidate).
        min_snr = self.min_snr
        loss_max = loss.max()
        strength = self.loop_gain * cells.rcs * loss_max  # >= bound * R'^4 for every plane
        r_cell = np.linalg.norm(cells.xyz, axis=1)
        src = np.flatnonzero(strength >= min_snr * np.maximum(r_cell, 1e-9) ** 4)
        if len(src) == 0:
            return None
        P_all = cells.xyz.take(src, axis=0)
        v_s = cells.v_sensor if cells.v_sensor is not None else np.zeros(3)
        n = n_w @ R.T
        p0 = p0_w @ R.T + t
        ctr = ctr_w @ R.T + t
        along = along_w @ R.T
        up = up_w @ R.T
        s0 = -np.einsum("lk,lk->l", p0, n)  # signed distance of the radar from each plane
        live = np.abs(s0) >= dmin
        if c.has_fov_limits:
            # The ghost is seen in the direction of its specular point, which lies on the patch and
            # nearer than the ghost: skip patches beyond the range limit or wholly outside one of the
            # two half-spaces whose intersection is the azimuth FoV (max over the patch of a linear
            # function g: g.ctr + |g.along| half_0 + |g.up| half_1).
            on_plane = ctr - (np.einsum("lk,lk->l", ctr, n) + s0)[:, None] * n  # patch centre on its plane
            live &= np.linalg.norm(on_plane, axis=1) - np.hypot(half[:, 0], half[:, 1]) <= c.range_max_m
            sa, ca = math.sin(c.az_fov_deg * _DEG), math.cos(c.az_fov_deg * _DEG)
            for g in (np.array([sa, -ca, 0.0]), np.array([sa, ca, 0.0])):
                live &= on_plane @ g + np.abs(along @ g) * half[:, 0] + np.abs(up @ g) * half[:, 1] >= 0.0
        if not live.any():
            return None
        n, ctr, along, up, half, s0, loss = n[live], ctr[live], along[live], up[live], half[live], s0[live], loss[live]
        S = P_all @ n.T + s0  # (C', L) signed distance of each cell from each plane
        # |P'|^2 = |P - S'|^2 = |P|^2 + 4 s0 sP, with S' = -2 s0 n the radar's mirror image
        r2 = np.einsum("ik,ik->i", P_all, P_all)
        R2g = r2[:, None] + 4.0 * s0 * S
        # (cell, plane) pairs, row-major as np.nonzero gives them; matrices are read at the flat
        # index with take (the same elements as S[ci, li], several times faster in numpy 2)
        pair = np.flatnonzero((S * np.sign(s0) >= dmin) & (strength[src][:, None] * (loss / loss_max) >= min_snr * R2g ** 2))
        # specular point lam * P' with lam = s0 / (s0 + sP), inside the patch; in-plane coordinates
        # of P' are those of P (P' - P is along n). Tested on the pairs left (about a sixth).
        ci = pair // S.shape[1]
        li = pair - ci * S.shape[1]
        s0l = s0[li]
        lam = s0l / (s0l + S.take(pair))
        on = np.abs(lam * (P_all @ along.T).take(pair) - np.einsum("lk,lk->l", ctr, along)[li]) <= half[:, 0][li]
        on &= np.abs(lam * (P_all @ up.T).take(pair) - np.einsum("lk,lk->l", ctr, up)[li]) <= half[:, 1][li]
        on = np.flatnonzero(on)
        pair, ci, li = pair[on], ci[on], li[on]
        if len(ci) == 0:
            return None
        nl = n.take(li, axis=0)
        P = P_all.take(ci, axis=0)
        img = P - 2.0 * S.take(pair)[:, None] * nl
        keep = np.ones(len(ci), bool)
        if c.has_fov_limits:
            rg = np.sqrt(R2g.take(pair))
            keep &= ((rg >= c.range_min_m) & (rg <= c.range_max_m) & (img[:, 0] >= self._cos_az_fov *
                     np.hypot(img[:, 0], img[:, 1])) & (np.abs(img[:, 2]) <= self._sin_el_fov * rg))
        k = np.flatnonzero(keep)
        if len(k) == 0:
            return None
        if len(k) < len(keep):
            img, P, nl = img.take(k, axis=0), P.take(k, axis=0), nl.take(k, axis=0)
        rows, s0k, lossk = src[ci[k]], s0[li[k]], loss[li[k]]
        rg = np.linalg.norm(img, axis=1)
        d = P + 2.0 * s0k[:, None] * nl  # from the radar's mirror image (-2 s0 n) to P
        d /= np.linalg.norm(d, axis=1, keepdims=True)
        v_true = np.einsum("ik,ik->i", d, cells.v_point.take(rows, axis=0)) - (img / rg[:, None]) @ v_s
        rcs = cells.rcs[rows] * lossk
        snr = self.loop_gain * rcs / rg ** 4 * self.antenna.gain_at(img[:, 0], img[:, 1], img[:, 2], rg)
        v_meas = alias(v_true, c.v_max_mps) if c.has_aliasing else v_true
        k = len(rows)
        return Cells(xyz=img, v=v_meas, snr=snr, rcs=rcs, instance=np.full(k, GHOST, np.int64),
                     true_xyz=img.copy(), body_xyz=np.full((k, 3), np.nan), true_v=v_true,
                     object_index=np.full(k, -1, np.int64), n_returns=cells.n_returns[rows],
                     interference=np.ones(k), v_point=None, v_sensor=cells.v_sensor)

    def _plane_stack(self, planes: list[ReflectingPlane]):
        """World-frame (L, 3) unit normals, points, centres, unit along vectors (made exactly
        orthogonal to the normals), up vectors (normal x along), (L, 2) half extents and (L,)
        linear two-way losses (the plane's own ``loss_db``, else the radar's ``ghost_loss_db``).

        Stacked once per planes list: a scenario's planes are the same every scan, and stacking
        tens of them cost ~0.1 ms a scan. Keyed on the plane objects' identities (the cache holds
        the planes, so an id cannot be reused); planes edited in place are not noticed.
        """
        ids = tuple(map(id, planes))
        cached = self._plane_cache
        if cached is None or cached[0] != ids:
            stack = [np.stack([np.asarray(getattr(pl, name), dtype=np.float64) for pl in planes])
                     for name in ("normal", "point", "center", "along", "half_extent")]
            n, along = stack[0], stack[3]
            n /= np.linalg.norm(n, axis=1, keepdims=True)
            along -= np.einsum("lk,lk->l", along, n)[:, None] * n  # exactly in the plane
            along /= np.linalg.norm(along, axis=1, keepdims=True)
            stack.insert(4, np.cross(n, along))  # up: the patch's second in-plane axis
            loss_db = np.array([np.nan if pl.loss_db is None else float(pl.loss_db) for pl in planes])
            stack.append(10.0 ** (-np.where(np.isnan(loss_db), self.config.ghost_loss_db, loss_db) / 10.0))
            self._plane_cache = cached = (ids, stack, list(planes))
        return cached[1]


__all__ = ["GhostModel"]
