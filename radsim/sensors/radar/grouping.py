"""Grouping helpers: runs of equal keys in sorted arrays, per-run maxima, and fast exact sorting.

The radar groups returns into cells and cells into range-Doppler pairs by sorting integer keys
once per scan; these helpers then work on the runs of equal keys without a loop over points.

Two of them exist for speed only and give exactly what the plain numpy call gives:
:func:`stable_argsort` (``np.argsort(kind="stable")``) and :func:`searchsorted_many`
(``np.searchsorted``). numpy's default sort is several times faster than its stable one, and
``searchsorted`` runs several times faster on sorted needles (measured on this VM for the ~10^4
keys of a scan: 0.7 ms -> 0.15 ms and 0.8 ms -> 0.25 ms), which is what these use.
"""
from __future__ import annotations

import numpy as np


def run_starts(sorted_keys: np.ndarray) -> np.ndarray:
    """Start index of each run of equal values in a sorted, non-empty array."""
    brk = np.empty(len(sorted_keys), bool)
    brk[0] = True
    np.not_equal(sorted_keys[1:], sorted_keys[:-1], out=brk[1:])
    return np.flatnonzero(brk)


def run_ids(starts: np.ndarray, n: int) -> np.ndarray:
    """(n,) the run number of every element, for runs beginning at ``starts`` (ascending, from 0)."""
    return np.repeat(np.arange(len(starts)), np.diff(np.append(starts, n)))


def first_max_per_run(values: np.ndarray, starts: np.ndarray, run: np.ndarray | None = None) -> np.ndarray:
    """Index of the first maximum of ``values`` within each run ``starts[i]:starts[i + 1]``
    (``run``: :func:`run_ids` of ``starts``, when the caller has it)."""
    run = run_ids(starts, len(values)) if run is None else run
    cand = np.flatnonzero(values >= np.maximum.reduceat(values, starts)[run])
    return cand[run_starts(run[cand])]


def top_k_per_group(group: np.ndarray, power: np.ndarray, k: int, rel_floor: float) -> np.ndarray:
    """Mask of the ``k`` strongest rows of each group, dropping rows below ``rel_floor`` x the
    group's max (the first row on a tie of powers).

    The rows kept are those ranked ``< k`` by ``np.lexsort((-power, group))`` (power descending,
    then row order). Sorted groups with finite powers (the radar's case) take ``k`` passes of
    :func:`first_max_per_run` instead of the sort: pass ``i`` finds the rank-``i`` row of every
    group (the first maximum of the rows not yet taken), exactly the row the sort ranks ``i``.
    """
    n = len(group)
    keep = np.zeros(n, bool)
    if n == 0 or k <= 0:
        return keep
    if (group[1:] >= group[:-1]).all() and np.isfinite(power).all():
        starts = run_starts(group)
        run = run_ids(starts, n)
        left = np.asarray(power, np.float64).copy()
        for _ in range(k):  # a loop over angle peaks, not over rows
            peak = first_max_per_run(left, starts, run)
            peak = peak[left[peak] > -np.inf]  # groups with fewer than k rows are exhausted
            if len(peak) == 0:
                break
            keep[peak] = True
            left[peak] = -np.inf
        group_max = np.maximum.reduceat(power, starts)[run]
        return keep & (power >= rel_floor * group_max)
    order = np.lexsort((-power, group))
    g = group[order]
    start = np.empty(len(g), bool)
    start[:1] = True
    np.not_equal(g[1:], g[:-1], out=start[1:])
    pos = np.arange(len(g))
    first = np.maximum.accumulate(np.where(start, pos, 0))
    rank = pos - first
    p = power[order]
    ok = (rank < k) & (p >= rel_floor * p[first])
    keep[order[ok]] = True
    return keep


def stable_argsort(keys: np.ndarray) -> np.ndarray:
    """``np.argsort(keys, kind="stable")``, exactly, in the time of the default (unstable) sort
    when the keys are distinct.

    Where the sorted keys are all distinct there is one sorting permutation, so any sort gives
    it; only when there are equal keys (or NaNs, which compare unequal and sort last) is the
    stable sort run.
    """
    keys = np.asarray(keys)
    order = np.argsort(keys)
    s = keys[order]
    if len(s) > 1 and (not (s[1:] != s[:-1]).all() or (keys.dtype.kind == "f" and np.isnan(s[-1]))):
        return np.argsort(keys, kind="stable")
    return order


def searchsorted_many(a: np.ndarray, v: np.ndarray, side: str = "left") -> np.ndarray:
    """``np.searchsorted(a, v, side)`` for many needles ``v`` (any shape): each needle's answer
    depends on its value alone, so they are searched in sorted order (faster) and put back."""
    v = np.asarray(v)
    flat = v.ravel()
    order = np.argsort(flat)
    out = np.empty(len(flat), np.intp)
    out[order] = np.searchsorted(a, flat[order], side=side)
    return out.reshape(v.shape)


__all__ = ["first_max_per_run", "run_ids", "run_starts", "searchsorted_many", "stable_argsort", "top_k_per_group"]
