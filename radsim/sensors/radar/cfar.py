"""Cell-averaging CFAR: the detection threshold follows the interference around each cell.

A radar does not detect against its thermal noise alone: each cell of its range-Doppler map is
compared with ``alpha`` times the mean power of its *training cells*, ``N`` range cells on either
side at the same Doppler, beyond ``G`` guard cells that keep the target's own spread out of the
estimate. A 3+1D imaging radar forms its beams before it detects, so this runs on the
range-Doppler map of each beam (azimuth x elevation cell): the training cells share the cell's
Doppler *and* direction. (A CFAR on the range-Doppler map summed over all beams would train
every target ahead against all the static scene ahead: at a few m/s everything within ~15 deg of
the driving direction shares one Doppler column, and the real scans do show long rows of
detections there.)
For exponentially distributed interference of mean ``Z`` (noise plus clutter, in noise units)
the threshold ``-ln(Pfa) Z`` keeps the false-alarm rate at ``Pfa`` whatever ``Z``: in noise alone
(``Z = 1``) it is the thermal threshold, next to clutter it rises with it. So an extended surface
that fills many consecutive range cells of a beam (road, sidewalk, lawn, a wall seen at grazing
incidence) is suppressed except where it ends, while compact objects (poles, cars, people,
corners) stand out. The interference is taken at its expected value (the estimate's own
fluctuation, about 1 dB of CFAR loss for 16 training cells, is part of the loop gain).

The echo power in the training cells comes from :class:`InterferenceMap`: every return spreads
its power uniformly over the range interval its ray footprint covers (a surface seen obliquely
spans many range cells, ``radsim.sensors.radar.model``), grouped by (Doppler, azimuth, elevation)
cell. The power of a group inside a range window is then a difference of a piecewise-linear
cumulative function, evaluated from prefix sums over the sorted interval ends: no loop over cells.
"""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from .config import RadarConfig
from .grouping import searchsorted_many, stable_argsort

_FIELD = 4096  # Doppler, azimuth and elevation bins per beam key, offset by half
_HALF = _FIELD // 2
_SPAN_M = 1.0e4  # metres per group on the sort axis (longer than any range)


def beam_key(d_bin, a_bin, e_bin) -> np.ndarray:
    """One int64 per (Doppler, azimuth, elevation) cell: the column of range cells a CFAR trains on."""
    def field(b):
        return np.minimum(np.maximum(np.asarray(b, np.int64) + _HALF, 0), _FIELD - 1)  # clip, without its overhead

    return (field(d_bin) * _FIELD + field(a_bin)) * _FIELD + field(e_bin)


@dataclass
class _Axis:
    """Entries at positions ``x_i`` of groups ``g_i``, sorted by ``g * SPAN + SPAN / 2 + x`` (for
    searching), with prefix sums of a weight ``c_i`` and of ``c_i x_i`` (``x_i`` local to its group,
    so the sums stay small enough to difference) and the index where each group's entries start."""

    key: np.ndarray
    c: np.ndarray  # (len + 1,) prefix sums
    cx: np.ndarray
    first: np.ndarray  # (G + 1,) index of the first entry of each group (and the end)

    @classmethod
    def build(cls, g: np.ndarray, x: np.ndarray, c: np.ndarray, n_groups: int) -> "_Axis":
        key = g * _SPAN_M + (0.5 * _SPAN_M + x)  # a group's positions lie in its own span, |x| < SPAN / 2
        order = stable_argsort(key)
        c, x = c[order], x[order]
        first = np.concatenate([[0], np.cumsum(np.bincount(g, minlength=n_groups))])  # entries sorted by group
        return cls(key[order], np.concatenate([[0.0], np.cumsum(c)]), np.concatenate([[0.0], np.cumsum(c * x)]),
                   first)

    @staticmethod
    def needles(gi: np.ndarray, x: np.ndarray) -> np.ndarray:
        """Search keys of positions ``x`` (K, Q) in groups ``gi`` (Q,)."""
        return gi * _SPAN_M + 0.5 * _SPAN_M + x

    def sums(self, gi: np.ndarray, needle: np.ndarray, rows_sorted: bool = False):
        """``(sum c_i, sum c_i x_i)`` over the entries of group ``gi`` (Q,) whose key is at most
        ``needle`` (K, Q, from :meth:`needles`); ``rows_sorted``: each row of ``needle`` is
        non-decreasing (searched row by row, as it is; otherwise the needles are sorted first).

        A group without entries sums to exactly 0 (``c[i1] - c[i0]`` with ``i1 = i0``): only the
        queries of groups with entries are searched (while the sums are finite, as they are)."""
        i0 = self.first[gi]
        if not (np.isfinite(self.c[-1]) and np.isfinite(self.cx[-1])):
            has = None  # an inf or NaN entry: differences of equal prefix sums are not 0, search all
        else:
            has = self.first[gi + 1] > i0
            has = None if has.all() else np.flatnonzero(has)
        if has is None:  # (the common case for the ramps: every query's group has entries)
            i1 = self._search(needle, rows_sorted)
            return self.c[i1] - self.c[i0], self.cx[i1] - self.cx[i0]
        out_c, out_cx = np.zeros(needle.shape), np.zeros(needle.shape)
        if len(has):
            i0 = i0[has]
            i1 = self._search(needle.take(has, axis=1), rows_sorted)
            out_c[:, has] = self.c[i1] - self.c[i0]
            out_cx[:, has] = self.cx[i1] - self.cx[i0]
        return out_c, out_cx

    def _search(self, needle: np.ndarray, rows_sorted: bool) -> np.ndarray:
        """Number of entries with keys at most each needle (K, Q)."""
        if not rows_sorted:
            return searchsorted_many(self.key, needle, side="right")
        i1 = np.empty(needle.shape, np.intp)
        for k, row in enumerate(needle):  # a loop over the (four) window edges
            i1[k] = np.searchsorted(self.key, row, side="right")
        return i1


@dataclass
class InterferenceMap:
    """Echo power of a scan over range, per beam (a Doppler x azimuth x elevation cell).

    A return whose footprint spans less than ``POINT_FRACTION`` of a range cell is a point at its
    range; any other spreads its power uniformly over ``[lo, hi]``. The power of group ``g`` below
    range ``x`` is ``F_g(x) = sum_points P_i [r_i <= x] + sum_ramps w_j (x - a_j)^+``: each spread
    return is a ramp up at ``lo`` (``w = P / (hi - lo)``) and down at ``hi`` (``w = -P / (hi - lo)``),
    so ``F_g`` comes from two prefix-summed axes, ``x sum w - sum w a`` over the ramps below ``x``.
    """

    groups: np.ndarray  # (G,) sorted unique beam keys
    points: _Axis
    ramps: _Axis
    return_group: np.ndarray  # (R,) row of ``groups`` of each return the map was built from

    POINT_FRACTION = 0.125

    @classmethod
    def build(cls, beam: np.ndarray, lo: np.ndarray, hi: np.ndarray, power: np.ndarray,
              range_res: float) -> "InterferenceMap":
        groups, g = np.unique(beam, return_inverse=True)
        power, lo, hi = np.asarray(power, np.float64), np.asarray(lo), np.asarray(hi)
        pt = (hi - lo) < cls.POINT_FRACTION * range_res
        pt, sp = np.flatnonzero(pt), np.flatnonzero(~pt)  # index arrays: take is faster than masks
        lo_s, hi_s, g_s = lo.take(sp), hi.take(sp), g.take(sp)
        w = power.take(sp) / (hi_s - lo_s)
        mid = 0.5 * (lo.take(pt) + hi.take(pt))
        return cls(groups, _Axis.build(g.take(pt), mid, power.take(pt), len(groups)),
                   _Axis.build(np.concatenate([g_s, g_s]), np.concatenate([lo_s, hi_s]),
                               np.concatenate([w, -w]), len(groups)), g)

    def group_index(self, beam: np.ndarray, beam_sorted: bool = False) -> np.ndarray:
        """Row of ``groups`` of each beam key, -1 for a beam with no returns (``beam_sorted``:
        the keys are in ascending order, searched as they are)."""
        beam = np.asarray(beam, np.int64)
        if len(self.groups) == 0:
            return np.full(beam.shape, -1, np.int64)
        gi = np.searchsorted(self.groups, beam) if beam_sorted else searchsorted_many(self.groups, beam)
        gi = np.minimum(gi, len(self.groups) - 1)
        return np.where(self.groups[gi] == beam, gi, -1)

    def below(self, beam: np.ndarray, x: np.ndarray) -> np.ndarray:
        """Power of each query's group below range ``x`` (0 for a group with no returns); ``x`` is
        (Q,) or (K, Q) for K ranges per query."""
        return self.below_in(self.group_index(beam), x)

    def below_in(self, gi: np.ndarray, x: np.ndarray, rows_sorted: bool = False) -> np.ndarray:
        """:meth:`below` by group row ``gi`` (:meth:`group_index`; -1: no returns, power 0);
        ``rows_sorted``: the queries are in ascending group order and each row of ``x`` is
        non-decreasing within a group (then no sort is needed to search them fast)."""
        x = np.asarray(x, dtype=np.float64)
        x2 = np.atleast_2d(x)
        known = gi >= 0
        if known.all():
            p, cw, cwa = self._sums(gi, x2, rows_sorted)
            return (p + x2 * cw - cwa).reshape(x.shape)
        out = np.zeros(x2.shape)
        q = np.flatnonzero(known)  # queries in beams without returns need no search
        if len(q):
            g, xq = gi[q], x2.take(q, axis=1)
            p, cw, cwa = self._sums(g, xq, rows_sorted)
            out[:, q] = p + xq * cw - cwa
        return out.reshape(x.shape)

    def _sums(self, g, x, rows_sorted):
        needle = _Axis.needles(g, x)
        p, _ = self.points.sums(g, needle, rows_sorted)
        cw, cwa = self.ramps.sums(g, needle, rows_sorted)
        return p, cw, cwa

    def window(self, beam: np.ndarray, x0: np.ndarray, x1: np.ndarray) -> np.ndarray:
        """Power of each query's group in the range window ``(x0, x1]`` (0 where ``x1 <= x0``)."""
        x0, x1 = np.broadcast_arrays(np.asarray(x0, np.float64), np.asarray(x1, np.float64))
        b = self.below(beam, np.stack([np.minimum(x0, x1), x1]))
        return np.where(x1 > x0, b[1] - b[0], 0.0)


class CellAveragingCfar:
    """CA-CFAR along range in each Doppler x direction cell (see the module docstring)."""

    def __init__(self, config: RadarConfig):
        self.on = config.has_cfar
        self.n = int(config.cfar_training_cells)  # per side
        self.g = int(config.cfar_guard_cells)  # per side
        self.res = config.range_res_m

    def interference(self, imap: InterferenceMap | None, beam: np.ndarray, r_bin: np.ndarray,
                     group: np.ndarray | None = None) -> np.ndarray:
        """Mean power of the training cells of cells in range bin ``r_bin`` of Doppler bin ``beam``
        (noise units; 1 = noise only). Training cells are range bins ``r +- (G+1 .. G+N)``, none
        below bin 0 (a cell near the radar averages over fewer). Empty ones hold noise only.
        ``group``: the beams' rows in ``imap`` (:meth:`InterferenceMap.group_index`), when known."""
        r_bin = np.asarray(r_bin, np.int64)
        if not self.on or imap is None or len(r_bin) == 0:
            return np.ones(len(r_bin))
        # The queries are answered in (beam, range) order: then every window edge is a sorted row
        # of positions per beam, which searches several times faster than scattered ones (each
        # query's numbers are the same in any order; they are put back at the end).
        beam = np.asarray(beam, np.int64)
        r0 = int(r_bin.min())
        span = int(r_bin.max()) - r0 + 1
        if beam.max(initial=0) < np.iinfo(np.int64).max // (2 * span) and beam.min(initial=0) >= 0:
            order = np.argsort(beam * span + (r_bin - r0))
        else:
            order = np.lexsort((r_bin, beam))
        r_bin = r_bin[order]
        gi = imap.group_index(beam[order], beam_sorted=True) if group is None else np.asarray(group)[order]
        n, g, res = self.n, self.g, self.res
        n_left = np.minimum(np.maximum(r_bin - g, 0), n)
        # the four window edges in one lookup: left (lo, hi], right (lo, hi]
        edges = np.stack([np.maximum(r_bin - g - n, 0), np.maximum(r_bin - g, 0), r_bin + g + 1,
                          r_bin + g + n + 1]) * res
        b = imap.below_in(gi, edges, rows_sorted=True)
        left = np.where(edges[1] > edges[0], b[1] - b[0], 0.0)
        out = np.empty(len(r_bin))
        out[order] = 1.0 + (left + b[3] - b[2]) / (n_left + n)
        return out


__all__ = ["CellAveragingCfar", "InterferenceMap", "beam_key"]
