"""Accumulation error against exact truth: per point, static and dynamic apart, and the paper's "tails".

For an accumulated point from scan ``i`` (captured at ``t_i``) in the reference scan's radar frame
(captured at ``t_ref``), with ``p`` its measured position in scan i's radar frame:

- object k (``Truth.radar_instance == k >= 0``): the exact motion target is
  ``inv(T_world_radar(t_ref)) @ T_world_obj_k(t_ref) @ inv(T_world_obj_k(t_i)) @ T_world_radar(t_i) @ p``
  (the measured point carried rigidly with its object, then seen from the reference radar);
- static environment (``STATIC``): ``inv(T_world_radar(t_ref)) @ T_world_radar(t_i) @ p``;
- false alarms and ghosts have no motion and are not scored (``scored`` False).

``motion`` error = |corrected - target|: what ego-motion and dynamic correction got wrong; it is
zero for the newest scan. ``total`` error = |corrected - noise-free position at t_ref| with the
noise-free position from ``Truth.radar_body_xyz`` (object frame; world frame for static): the
motion error plus the measurement noise. A point is *dynamic* when its object moves faster than
``moving_speed`` (0.1 m/s) at ``t_i`` or ``t_ref``; parked cars (labelled, still) count as static.
*Tails*: a dynamic point from a past scan that lies outside its object's true box at ``t_ref``
grown by ``tail_margin`` per side (default 0.2 m, the paper's box extension, which also absorbs
most of the radar's noise).

The summary takes past-scan points only (age >= 1): the newest scan has no motion error.
"""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from radsim.boxes import inside_object_box
from radsim.frame import STATIC
from radsim.geometry import apply_per_point, inv_T

MOVING_SPEED = 0.1  # m/s
TAIL_MARGIN = 0.2  # m


@dataclass
class PointErrors:
    """Per-point errors of one accumulated cloud (arrays of its length M)."""

    motion: np.ndarray  # (M,) m, NaN where not scored
    total: np.ndarray  # (M,) m, NaN where not scored
    scored: np.ndarray  # (M,) bool: static environment or labelled object
    dynamic: np.ndarray  # (M,) bool: point of a moving object
    outside: np.ndarray  # (M,) bool: dynamic and outside its true box (grown by tail_margin) at t_ref
    age: np.ndarray  # (M,) int

    @staticmethod
    def concatenate(parts: list["PointErrors"]) -> "PointErrors":
        fields = {"motion": float, "total": float, "scored": bool, "dynamic": bool, "outside": bool, "age": np.int64}
        return PointErrors(*(np.concatenate([getattr(p, f) for p in parts]) if parts else np.zeros(0, dtype)
                             for f, dtype in fields.items()))


def point_errors(acc, frames, moving_speed: float = MOVING_SPEED, tail_margin: float = TAIL_MARGIN) -> PointErrors:
    """Errors of one :class:`~accumulate.accumulator.Accumulated` cloud.

    ``frames``: mapping ``(sequence, index) -> Frame`` (with truth), or a list of the sequence's
    frames indexed by ``Observation.index``.
    """
    def get(index):
        f = frames[(acc.sequence, index)] if isinstance(frames, dict) else frames[index]
        if f.truth is None:
            raise ValueError(f"frame {index} of sequence {acc.sequence} has no truth: accumulation needs simulated data")
        return f

    M = len(acc.points)
    motion, total = np.full(M, np.nan), np.full(M, np.nan)
    scored, dynamic, outside = np.zeros(M, bool), np.zeros(M, bool), np.zeros(M, bool)
    tr = get(acc.frames[0]).truth
    T_ref_world = inv_T(tr.T_world_radar)
    xyz = acc.xyz
    starts = np.flatnonzero(np.r_[True, acc.frame[1:] != acc.frame[:-1]])
    ends = np.r_[starts[1:], M]
    for a, b in zip(starts, ends):
        f = get(int(acc.frame[a]))
        ts, idx = f.truth, acc.point[a:b]
        p = f.observation.radar[idx, :3].astype(np.float64)
        inst = ts.radar_instance[idx]
        body = ts.radar_body_xyz[idx]
        row_i = np.where(inst >= 0, ts.objects.index_of(inst), -1)
        row_r = tr.objects.index_of(ts.objects.track_id)  # scan's object rows -> reference rows
        K = len(ts.objects)
        ok = row_r >= 0
        # per object: measured-point motion (scan radar -> ref radar) and body -> ref radar
        T_meas = np.tile(np.eye(4), (K + 1, 1, 1))
        T_body = np.tile(np.eye(4), (K + 1, 1, 1))
        T_wo_ref = tr.objects.T_world_object[row_r[ok]]
        T_meas[:K][ok] = T_ref_world @ T_wo_ref @ inv_T(ts.objects.T_world_object[ok]) @ ts.T_world_radar
        T_body[:K][ok] = T_ref_world @ T_wo_ref
        T_meas[K] = T_ref_world @ ts.T_world_radar  # static environment
        T_body[K] = T_ref_world
        which = np.where(inst == STATIC, K, np.where((row_i >= 0) & ok[np.maximum(row_i, 0)], row_i, -1))
        good = which >= 0
        target = apply_per_point(p, T_meas, which)
        truth_pos = apply_per_point(body, T_body, which)
        d = xyz[a:b] - target
        motion[a:b] = np.where(good, np.linalg.norm(d, axis=1), np.nan)
        total[a:b] = np.where(good, np.linalg.norm(xyz[a:b] - truth_pos, axis=1), np.nan)
        scored[a:b] = good
        # dynamic objects and tails
        speed_i = np.linalg.norm(ts.objects.velocity, axis=1)
        speed_r = np.zeros(K)
        speed_r[ok] = np.linalg.norm(tr.objects.velocity[row_r[ok]], axis=1)
        moving_obj = np.r_[(speed_i > moving_speed) | (speed_r > moving_speed), False]
        dyn = good & (inst >= 0) & moving_obj[np.where(good, which, K)]
        dynamic[a:b] = dyn
        if dyn.any():
            rows = which[dyn]
            T_obj_ref = inv_T(T_body[rows])  # ref radar -> object frame at t_ref
            q = np.einsum("nij,nj->ni", T_obj_ref[:, :3, :3], xyz[a:b][dyn]) + T_obj_ref[:, :3, 3]
            inside = inside_object_box(q, ts.objects.size[rows], tail_margin)
            out = np.zeros(b - a, bool)
            out[dyn] = ~inside
            outside[a:b] = out
    return PointErrors(motion, total, scored, dynamic, outside, acc.age.copy())


def _stat(x: np.ndarray, fn) -> float:
    return float(fn(x)) if len(x) else float("nan")


def summarize(err: PointErrors) -> dict:
    """Medians, 90th percentiles and the tail fraction over past-scan points (age >= 1)."""
    past = err.age >= 1
    st = past & err.scored & ~err.dynamic
    dy = past & err.dynamic
    p90 = lambda x: np.percentile(x, 90)  # noqa: E731
    return {
        "static_points": int(st.sum()), "dynamic_points": int(dy.sum()),
        "static_err_median_m": _stat(err.motion[st], np.median), "static_err_p90_m": _stat(err.motion[st], p90),
        "dynamic_err_median_m": _stat(err.motion[dy], np.median), "dynamic_err_p90_m": _stat(err.motion[dy], p90),
        "dynamic_err_mean_m": _stat(err.motion[dy], np.mean),
        "static_total_median_m": _stat(err.total[st], np.median),
        "dynamic_total_median_m": _stat(err.total[dy], np.median),
        "current_total_median_m": _stat(err.total[(err.age == 0) & err.scored], np.median),
        "tail_fraction": _stat(err.outside[dy].astype(float), np.mean),
    }


__all__ = ["PointErrors", "point_errors", "summarize", "MOVING_SPEED", "TAIL_MARGIN"]
