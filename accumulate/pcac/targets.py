"""Exact training targets of one window, from the simulator's truth (the only module that reads it).

For a window of frames (newest first, scan 0 the reference) with :class:`radsim.frame.Truth`:

- ego: ``T_ref_scan = inv(T_world_radar(ref)) @ T_world_radar(scan)`` at the radar captures, the
  exact interval ``tau = t_ref - t_scan`` and each scan's exact radar velocity (its own frame);
- per point its class (0 static: environment or a parked object; 1 dynamic: an object faster
  than :data:`accumulate.evaluation.point_errors.MOVING_SPEED` at its scan or at the reference, as
  the accumulation metrics count it; 2 clutter: false alarm or multipath ghost), its window-local
  instance (dynamic points only, -1 else), its exact position at the reference capture in the
  reference radar frame (the scoring target of :mod:`accumulate.accumulation_metrics`; NaN for
  clutter), and for dynamic points its ground velocity at the reference capture (reference
  radar axes, xy).

Moving every point of a window by its true motion lands it exactly on ``target``: that is the
zero-loss property the tests check.
"""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from radsim.frame import FALSE_ALARM, GHOST, Frame
from radsim.geometry import apply_T, inv_T, point_velocity

from ..evaluation.point_errors import MOVING_SPEED

STATIC_CLASS, DYNAMIC_CLASS, CLUTTER_CLASS = 0, 1, 2
CLASS_NAMES = ("static", "dynamic", "clutter")


@dataclass
class WindowTargets:
    """Exact supervision of one window (arrays follow :class:`~accumulate.pcac.data.WindowInputs`' order)."""

    T_ref_scan: np.ndarray  # (S, 4, 4)
    tau: np.ndarray  # (S,) s
    velocity: np.ndarray  # (S, 3) m/s, each scan's radar velocity in its own frame
    cls: np.ndarray  # (M,) int64
    instance: np.ndarray  # (M,) int64, -1 where not a dynamic object point
    target: np.ndarray  # (M, 3) m, reference radar frame; NaN where not scored
    point_velocity: np.ndarray  # (M, 2) m/s, dynamic points (zeros else)


def window_targets(frames: list[Frame]) -> WindowTargets:
    """Targets of the window ``frames`` (newest first, each with ``.truth``)."""
    if any(f.truth is None for f in frames):
        raise ValueError("training targets need frames with truth (simulated data or a radsim generate tree)")
    tr = frames[0].truth
    T_ref_world = inv_T(tr.T_world_radar)
    R_ref_world = T_ref_world[:3, :3]
    T_ref_scan, tau, vel = [], [], []
    cls, inst_track, target, pvel = [], [], [], []
    for f in frames:
        ts = f.truth
        T_ref_scan.append(T_ref_world @ ts.T_world_radar)
        tau.append(tr.radar_capture_time - ts.radar_capture_time)
        vel.append(ts.radar_velocity)
        p = f.observation.radar[:, :3].astype(np.float64)
        inst = ts.radar_instance
        n = len(p)
        row_s = np.where(inst >= 0, ts.objects.index_of(inst), -1)
        row_r = np.where(inst >= 0, tr.objects.index_of(inst), -1)
        obj = (row_s >= 0) & (row_r >= 0)
        speed_s = np.where(row_s >= 0, np.linalg.norm(ts.objects.velocity[np.maximum(row_s, 0)], axis=1), 0.0)
        speed_r = np.where(row_r >= 0, np.linalg.norm(tr.objects.velocity[np.maximum(row_r, 0)], axis=1), 0.0)
        moving = (inst >= 0) & ((speed_s > MOVING_SPEED) | (speed_r > MOVING_SPEED))
        c = np.full(n, STATIC_CLASS, np.int64)
        c[moving] = DYNAMIC_CLASS
        c[(inst == FALSE_ALARM) | (inst == GHOST)] = CLUTTER_CLASS
        tgt = np.full((n, 3), np.nan)
        env = c == STATIC_CLASS
        env &= inst < 0  # the static environment (parked objects go through their own motion, = identity)
        tgt[env] = apply_T(T_ref_world @ ts.T_world_radar, p[env])
        pv = np.zeros((n, 2))
        if obj.any():
            idx = np.flatnonzero(obj)
            T_wo_r = tr.objects.T_world_object[row_r[idx]]
            T_wo_s = ts.objects.T_world_object[row_s[idx]]
            M = T_ref_world @ T_wo_r @ inv_T(T_wo_s) @ ts.T_world_radar  # (k, 4, 4)
            tgt[idx] = np.einsum("nij,nj->ni", M[:, :3, :3], p[idx]) + M[:, :3, 3]
            world = apply_T(tr.T_world_radar, tgt[idx])
            v = point_velocity(tr.objects.velocity[row_r[idx]], tr.objects.angular_velocity[row_r[idx]],
                               T_wo_r[:, :3, 3], world)
            pv[idx] = (v @ R_ref_world.T)[:, :2] * moving[idx, None]
        cls.append(c)
        inst_track.append(np.where(moving & obj, inst, -1))
        target.append(tgt)
        pvel.append(pv)
    tracks = np.concatenate(inst_track)
    ids = np.unique(tracks[tracks >= 0])
    instance = np.where(tracks >= 0, np.searchsorted(ids, tracks), -1)
    return WindowTargets(np.stack(T_ref_scan), np.array(tau), np.stack(vel), np.concatenate(cls), instance,
                         np.concatenate(target), np.concatenate(pvel))


def collate_targets(targets: list[WindowTargets], index) -> dict:
    """Pad targets like :func:`accumulate.pcac.data.collate` pads the inputs (``index`` from it)."""
    import torch

    idx = index.numpy()
    B, S, N = idx.shape
    sel = idx >= 0
    out = {"cls": np.full((B, S, N), -1, np.int64), "instance": np.full((B, S, N), -1, np.int64),
           "target": np.zeros((B, S, N, 3), np.float32), "scored": np.zeros((B, S, N), bool),
           "point_velocity": np.zeros((B, S, N, 2), np.float32)}
    offset = 0
    for b, t in enumerate(targets):
        ib = idx[b][sel[b]]
        out["cls"][b][sel[b]] = t.cls[ib]
        inst = t.instance[ib]
        out["instance"][b][sel[b]] = np.where(inst >= 0, inst + offset, -1)  # unique over the batch
        offset += int(t.instance.max()) + 1 if (t.instance >= 0).any() else 0
        tg = t.target[ib]
        ok = np.all(np.isfinite(tg), axis=1)
        out["target"][b][sel[b]] = np.where(ok[:, None], tg, 0.0)
        out["scored"][b][sel[b]] = ok
        out["point_velocity"][b][sel[b]] = t.point_velocity[ib]
    res = {k: torch.from_numpy(v) for k, v in out.items()}
    T, tau, vel = np.tile(np.eye(4), (B, S, 1, 1)), np.zeros((B, S)), np.zeros((B, S, 3))
    for b, t in enumerate(targets):  # windows shorter than the batch's (sequence starts) keep identity rows
        s = len(t.tau)
        T[b, :s], tau[b, :s], vel[b, :s] = t.T_ref_scan, t.tau, t.velocity
    res["T_ref_scan"] = torch.tensor(T, dtype=torch.float32)
    res["tau"] = torch.tensor(tau, dtype=torch.float32)
    res["velocity"] = torch.tensor(vel, dtype=torch.float32)
    return res


__all__ = ["WindowTargets", "window_targets", "collate_targets", "STATIC_CLASS", "DYNAMIC_CLASS", "CLUTTER_CLASS",
           "CLASS_NAMES"]
