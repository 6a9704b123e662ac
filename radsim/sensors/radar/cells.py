"""Resolution cells: returns in one range x Doppler x azimuth x elevation cell become one detection.

Angles are binned in direction cosine (``sin az``, ``sin el``), as a planar array resolves them,
so the azimuth cell widens as ``1 / cos(az)`` off boresight (ARS548: 1.2 deg at boresight,
1.68 deg at 45 deg). All returns in one cell add their power and become one candidate at the
power-weighted position; the candidate belongs to the object (instance) bringing most power to
the cell. Angle finding then resolves only a few angle cells per range-Doppler cell.

Cells are grouped by sorting integer keys (one ``argsort`` per scan, grouped sums by
``bincount``): no loop over returns or cells.
"""
from __future__ import annotations

import math
from dataclasses import dataclass, fields

import numpy as np

from ...frame import STATIC
from .cfar import CellAveragingCfar, InterferenceMap, beam_key
from .config import RadarConfig
from .grouping import first_max_per_run, run_ids, run_starts, top_k_per_group

_DEG = math.pi / 180.0


@dataclass
class SeenReturns:
    """The returns inside the field of view, with what the cells are built from (one row each)."""

    x: np.ndarray  # radar-frame position
    y: np.ndarray
    z: np.ndarray
    rho: np.ndarray  # sqrt(x^2 + y^2)
    r: np.ndarray  # range
    inv_r: np.ndarray  # 1 / range
    index: np.ndarray | None  # rows of the scan's RadarReturns (None: all of them, in order)
    instance: np.ndarray
    object_index: np.ndarray
    v_true: np.ndarray  # exact radial velocity (micro-Doppler included when on)
    v_meas: np.ndarray  # the same, aliased when aliasing is on
    sigma: np.ndarray  # RCS of the ray inside its own range cell (m^2)
    power: np.ndarray  # received power in its own range cell / loop gain: share sigma_ray G_ant / R^4
    echo: np.ndarray  # received power of the whole footprint / loop gain (power / share)
    extent: np.ndarray  # range interval its footprint covers (m; 0: a point)

    def __len__(self) -> int:
        return len(self.r)

    def select(self, a, dtype=None) -> np.ndarray:
        """Rows of a per-return array of the whole scan that are in the field of view."""
        a = np.asarray(a) if dtype is None else np.asarray(a, dtype=dtype)
        return a if self.index is None else a[self.index]

    def source(self, rows: np.ndarray) -> np.ndarray:
        """Rows of the whole scan of the seen returns ``rows``."""
        return rows if self.index is None else self.index[rows]


@dataclass
class Cells:
    """Candidate detections before the detection draw (one row per resolution cell or ghost)."""

    xyz: np.ndarray  # power-weighted position of everything in the cell
    v: np.ndarray  # power-weighted (aliased when enabled) radial velocity of the cell
    snr: np.ndarray  # expected SNR, linear
    rcs: np.ndarray  # summed RCS (m^2)
    instance: np.ndarray
    true_xyz: np.ndarray
    body_xyz: np.ndarray
    true_v: np.ndarray
    object_index: np.ndarray
    n_returns: np.ndarray
    interference: np.ndarray  # CFAR interference estimate of the cell (noise units; 1 = noise only)
    v_point: np.ndarray | None = None  # (C, 3) mean point velocity, radar frame (for ghosts)
    v_sensor: np.ndarray | None = None  # (3,) radar velocity, radar frame (for ghosts)

    def __len__(self) -> int:
        return len(self.snr)

    @classmethod
    def empty(cls, v_point: bool, v_sensor) -> "Cells":
        z3, z0, zi = np.zeros((0, 3)), np.zeros(0), np.zeros(0, np.int64)
        return cls(z3, z0, z0, z0, zi, z3, z3, z0, zi, zi, z0, z3 if v_point else None, v_sensor)

    def concatenate(self, other: "Cells") -> "Cells":
        """These cells followed by ``other`` (``v_sensor`` is this scan's, shared)."""
        out = {}
        for f in fields(Cells):
            x, y = getattr(self, f.name), getattr(other, f.name)
            if f.name == "v_sensor":
                out[f.name] = x
            else:
                out[f.name] = None if (x is None or y is None) else np.concatenate([x, y])
        return Cells(**out)


class CellGrid:
    """The radar's resolution grid: range x Doppler x sin(az) x sin(el) cells, and angle finding."""

    def __init__(self, config: RadarConfig):
        self.config = c = config
        self.du = c.az_res_deg * _DEG  # cell width in sin(az) (= az resolution at boresight)
        self.dv = c.el_res_deg * _DEG  # cell width in sin(el)
        self.cfar = CellAveragingCfar(c)

    def bins(self, r, v_meas, sin_az, sin_el) -> list[np.ndarray]:
        """Range, Doppler, azimuth and elevation bin of each point (int64; the Doppler bins of an
        aliasing radar are ``[0, 2 v_max / v_res)``)."""
        c = self.config
        if c.has_aliasing:
            n_d = int(math.ceil(2.0 * c.v_max_mps / c.v_res_mps))
            d_bin = np.minimum(np.floor((v_meas + c.v_max_mps) / c.v_res_mps).astype(np.int64), n_d - 1)
        else:
            d_bin = np.floor(v_meas / c.v_res_mps).astype(np.int64)
        return [np.floor(r * (1.0 / c.range_res_m)).astype(np.int64), d_bin,
                np.floor(sin_az * (1.0 / self.du)).astype(np.int64),
                np.floor(sin_el * (1.0 / self.dv)).astype(np.int64)]

    @property
    def n_cells(self) -> float:
        """Number of range x azimuth x elevation x Doppler cells inside the FoV and range limits."""
        c = self.config
        n_r = (c.range_max_m - c.range_min_m) / c.range_res_m
        n_a = 2.0 * math.sin(c.az_fov_deg * _DEG) / self.du
        n_e = 2.0 * math.sin(c.el_fov_deg * _DEG) / self.dv
        n_d = 2.0 * c.v_max_mps / c.v_res_mps
        return n_r * n_a * n_e * n_d

    def beams_and_ranges(self, xyz: np.ndarray, v_meas: np.ndarray):
        """CFAR beam keys and range bins of cells at ``xyz`` (radar frame) with radial velocity ``v_meas``."""
        r = np.linalg.norm(xyz, axis=1)
        rho = np.hypot(xyz[:, 0], xyz[:, 1])
        b = self.bins(r, v_meas, xyz[:, 1] / np.maximum(rho, 1e-300), xyz[:, 2] / np.maximum(r, 1e-300))
        return beam_key(b[1], b[2], b[3]), b[0]

    def merge(self, seen: SeenReturns, body_xyz: np.ndarray, loop_gain: float, v_point: np.ndarray | None,
              v_sensor: np.ndarray | None, need_v_point: bool) -> tuple[Cells, InterferenceMap | None]:
        """The candidate cells of one scan's seen returns, and the scan's CFAR interference map
        (the echoes of every return, by beam; None without CFAR).

        Returns are grouped by (cell, object) with one sort of integer keys: STATIC returns share
        one object (their body_xyz is the world frame). A cell's power is the sum of its groups'
        and it belongs to its strongest group; after the angle-peak limit, the power-weighted
        centroid and truth are summed over the returns of the kept cells only.

        Args:
            body_xyz: (R, 3) of the whole scan (``RadarReturns.body_xyz``).
            v_point: (R, 3) every return's velocity over ground (whole scan), or None.
            need_v_point: give the cells a velocity (for ghosts); without ``v_point`` it is taken
                along the line of sight, ``u (v_r + u . v_sensor)``, exact for static points.
        """
        c = self.config
        n = len(seen)
        if n == 0:
            return Cells.empty(need_v_point, v_sensor), None
        x, y, z, w = seen.x, seen.y, seen.z, seen.power
        instance, object_index, v_true, v_meas = seen.instance, seen.object_index, seen.v_true, seen.v_meas
        bins = self.bins(seen.r, v_meas, y / np.maximum(seen.rho, 1e-300), z * seen.inv_r)
        if not c.has_merging:
            xyz = np.column_stack([x, y, z])
            if v_point is not None:
                v_point = seen.select(v_point)
            elif need_v_point:  # velocity along the line of sight: exact for static points
                u = xyz * seen.inv_r[:, None]
                v_point = u * (seen.v_true + u @ v_sensor)[:, None]
            imap, z_int = self._interference(seen, bins, loop_gain, np.arange(n))  # each return its own cell
            return Cells(xyz, seen.v_meas, loop_gain * w, seen.sigma, seen.instance, xyz.copy(),
                         seen.select(body_xyz, np.float64).copy(), seen.v_true, seen.object_index,
                         np.ones(n, np.int64), z_int, v_point, v_sensor), imap

        # Integer cell key per return: range x Doppler x sin(az) x sin(el) bins (spans of this
        # scan), range and Doppler leading so that each range-Doppler pair is one run of cells.
        bins = bins + [np.where(instance == STATIC, -1, object_index)]  # the object: STATIC returns share one
        key = np.zeros(n, np.int64)
        span = []
        for b in bins:
            lo = b.min()
            span.append(int(b.max() - lo) + 1)
            key = key * span[-1] + (b - lo)
        n_obj, n_angle = span[4], span[2] * span[3]
        # groups = (cell, object) runs of the sorted keys; cells = runs of groups
        order = np.argsort(key)
        sk = key[order]
        gstart = run_starts(sk)
        ginv = np.empty(n, np.int64)
        ginv[order] = run_ids(gstart, n)  # group of each return
        gw = np.bincount(ginv, weights=w, minlength=len(gstart))  # power per group
        gcell = sk[gstart] // n_obj
        cstart = run_starts(gcell)
        cell_of_group = run_ids(cstart, len(gstart))
        cell_power = np.bincount(cell_of_group, weights=gw, minlength=len(cstart))
        # the dominant (strongest) group of each cell, the first one on a tie
        dom = first_max_per_run(gw, cstart, cell_of_group)
        if c.max_angles_per_rd_cell is not None:
            # Angle finding resolves only a few peaks per range-Doppler cell: keep the strongest
            # angle cells of each (range, Doppler) pair, and none masked by the strongest one's sidelobes.
            kept = np.flatnonzero(top_k_per_group(gcell[cstart] // n_angle, cell_power, c.max_angles_per_rd_cell,
                                                  10.0 ** (-c.angle_sidelobe_db / 10.0)))
        else:
            kept = np.arange(len(cstart))
        # Power-weighted sums over the returns of the kept cells, and over those of their dominant
        # groups (bincount is numpy's fastest grouped sum).
        n_k = len(kept)
        cell_id = np.full(len(cstart), -1)
        cell_id[kept] = np.arange(n_k)
        rc = cell_id[cell_of_group[ginv]]
        in_cell = np.flatnonzero(rc >= 0)
        group_id = np.full(len(gstart), -1)
        group_id[dom[kept]] = np.arange(n_k)
        rg = group_id[ginv]
        in_dom = np.flatnonzero(rg >= 0)
        src_cell, src_dom = seen.source(in_cell), seen.source(in_dom)
        rc, rg = rc[in_cell], rg[in_dom]

        def csum(v):
            return np.bincount(rc, weights=v, minlength=n_k)

        def dsum(v):
            return np.bincount(rg, weights=v, minlength=n_k)

        wc, wd = w[in_cell], w[in_dom]
        cw = csum(wc)
        cwxyz = [csum(wc * x[in_cell]), csum(wc * y[in_cell]), csum(wc * z[in_cell])]
        cxyz = np.column_stack(cwxyz) / cw[:, None]
        if v_point is not None:
            vp = v_point.take(src_cell, axis=0)  # (take: the rows of a[rows], several times faster)
            cell_v_point = np.column_stack([csum(wc * vp[:, i]) for i in range(3)]) / cw[:, None]
        elif need_v_point:  # the cell's velocity along its line of sight: exact for static cells
            u = cxyz / np.linalg.norm(cxyz, axis=1, keepdims=True)
            cell_v_point = u * (csum(wc * v_true[in_cell]) / cw + u @ v_sensor)[:, None]
        else:
            cell_v_point = None
        body = np.asarray(body_xyz, dtype=np.float64).take(src_dom, axis=0)
        # Most cells hold one (cell, object) group: its dominant group's returns are the cell's own,
        # in the same order, so their sums are the same numbers. Only cells of several groups are
        # summed again (bincount adds each bin's values in input order).
        several = np.diff(np.append(cstart, len(gstart)))[kept] > 1
        dw, dwxyz = cw.copy(), [v.copy() for v in cwxyz]
        m = np.flatnonzero(several[rg])  # returns of the dominant groups of those cells
        if len(m):
            rgm, wdm, dm = rg[m], wd[m], in_dom[m]
            dw[several] = np.bincount(rgm, weights=wdm, minlength=n_k)[several]
            for v, coord in zip(dwxyz, (x, y, z)):
                v[several] = np.bincount(rgm, weights=wdm * coord[dm], minlength=n_k)[several]
        true_xyz = np.column_stack(dwxyz) / dw[:, None]
        body_cell = np.column_stack([dsum(wd * body[:, i]) for i in range(3)]) / dw[:, None]
        # the first return of each dominant group (instance and object are shared; STATIC cells
        # take the object of their first return), whatever order the sort left equal keys in
        rep = np.minimum.reduceat(order, gstart)[dom[kept]]
        # CFAR of each kept cell in its beam, against the echoes of every return (a return of the
        # cell gives its bins)
        imap, z_int = self._interference(seen, bins, loop_gain, order[gstart[cstart[kept]]])
        return Cells(
            xyz=cxyz, v=csum(wc * v_meas[in_cell]) / cw, snr=loop_gain * cw, rcs=csum(seen.sigma[in_cell]),
            instance=instance[rep], true_xyz=true_xyz, body_xyz=body_cell, true_v=dsum(wd * v_true[in_dom]) / dw,
            object_index=object_index[rep], n_returns=np.bincount(rc, minlength=n_k), interference=z_int,
            v_point=cell_v_point, v_sensor=v_sensor), imap

    def _interference(self, seen: SeenReturns, bins: list[np.ndarray], loop_gain: float, rows: np.ndarray):
        """The scan's CFAR interference map (every return's echo spread over its footprint's range
        interval, by beam) and the interference of the cells of returns ``rows``."""
        if not self.cfar.on:
            return None, np.ones(len(rows))
        beams = beam_key(bins[1], bins[2], bins[3])
        half = 0.5 * seen.extent
        imap = InterferenceMap.build(beams, seen.r - half, seen.r + half, loop_gain * seen.echo,
                                     self.config.range_res_m)
        return imap, self.cfar.interference(imap, beams[rows], bins[0][rows], group=imap.return_group[rows])


__all__ = ["Cells", "CellGrid", "SeenReturns", "first_max_per_run", "run_ids", "run_starts", "top_k_per_group"]
