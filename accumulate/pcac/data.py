"""The model's inputs: windows of the last N radar scans, built from observations only.

A *window* is N consecutive scans of one sequence, newest first (scan 0 is the reference, the
frame every output is expressed in). :class:`WindowInputs` holds what the model reads, all of it
from :class:`radsim.frame.Observation`: per point x, y, z, RCS, v_r (radar frame of its own scan)
and its scan index; per scan the nominal time before the reference (delivery stamps, or the
radar's capture stamps where exposed), a robust Doppler velocity (RANSAC, the same fit as em-vrr)
as a starting point, and optionally a given ego-motion chain (the accumulator's, or the odometry
pose chain of em-p during training). Truth-derived training targets live in
:mod:`accumulate.pcac.targets`, never here.

:func:`collate` pads a list of windows into batch tensors ``(B, S, N, ...)`` with a point mask.
"""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import torch

from radsim.frame import Observation

from ..ego.doppler import fit_radar_velocity
from ..ego.pose import pose_chain

RADAR_INPUT_COLUMNS = (0, 1, 2, 3, 4)  # x, y, z, rcs, v_r of the VoD radar columns


@dataclass
class WindowInputs:
    """One window's observations, newest scan first (see the module docstring).

    ``radar`` (M, 5) float32 x, y, z, rcs, v_r, each scan in its own radar frame, scans
    concatenated newest first; ``scan`` (M,) int64 scan index (0 = reference); ``row`` (M,) the
    point's row in its scan's radar array; ``tau`` (S,) s before the reference scan (nominal or
    from exposed capture stamps, ``tau_known``); ``v_init`` (S, 3) m/s RANSAC radar velocity
    (zeros where the fit failed); ``T_given`` (S, 4, 4) a given ``T_ref_scan`` chain or None;
    ``frames`` the ``(sequence, index)`` of each scan.
    """

    radar: np.ndarray
    scan: np.ndarray
    row: np.ndarray
    tau: np.ndarray
    tau_known: bool
    v_init: np.ndarray
    T_given: np.ndarray | None
    frames: list[tuple[int, int]]

    @property
    def scans(self) -> int:
        return len(self.tau)

    def __len__(self) -> int:
        return len(self.radar)


def scan_velocity(obs: Observation) -> np.ndarray:
    """The RANSAC Doppler velocity of one scan (m/s, radar frame), zeros where it fails."""
    r = obs.radar
    rng = np.random.default_rng((0, max(obs.sequence, 0), max(obs.index, 0)))
    fit = fit_radar_velocity(r[:, :3], r[:, 4], "3d", rng=rng)
    return fit.velocity if fit.ok else np.zeros(3)


def odometry_chain(observations: list[Observation]) -> np.ndarray | None:
    """``T_ref_scan`` for every scan from the odometry poses (em-p's pose chain), newest first;
    None where a pose is missing. ``observations`` newest first."""
    ref = observations[0]
    out = []
    for o in observations:
        Ti, Tj = o.poses.T_odom_camera, ref.poses.T_odom_camera
        if Ti is None or Tj is None or not (np.all(np.isfinite(Ti)) and np.all(np.isfinite(Tj))):
            return None
        out.append(pose_chain(ref.calib.T_camera_radar, Ti, Tj))
    return np.stack(out)


def window_inputs(observations: list[Observation], T_given: np.ndarray | None = None,
                  velocities: list[np.ndarray] | None = None) -> WindowInputs:
    """Inputs of one window; ``observations`` newest first (all of one sequence).

    ``T_given``: optional (S, 4, 4) ``T_ref_scan`` chain. ``velocities``: the per-scan RANSAC
    velocities when already computed (streaming callers cache them), else computed here.
    """
    if not observations:
        raise ValueError("a window needs at least one scan")
    if len({o.sequence for o in observations}) != 1:
        raise ValueError("a window's scans must come from one sequence")
    radar = np.concatenate([o.radar[:, RADAR_INPUT_COLUMNS] for o in observations]).astype(np.float32)
    scan = np.concatenate([np.full(len(o.radar), s, np.int64) for s, o in enumerate(observations)])
    row = np.concatenate([np.arange(len(o.radar)) for o in observations])
    stamps = [o.radar_timestamp for o in observations]
    known = all(t is not None for t in stamps)
    times = np.array([float(t) for t in stamps] if known else [float(o.timestamp) for o in observations])
    tau = times[0] - times
    v = np.stack(velocities if velocities is not None else [scan_velocity(o) for o in observations])
    return WindowInputs(radar, scan, row, tau, known, v, None if T_given is None else np.asarray(T_given, float),
                        [(o.sequence, o.index) for o in observations])


def window_ends(sequence_lengths: list[int], scans: int, partial: bool = True) -> list[tuple[int, int]]:
    """``(sequence position, frame position)`` of every window's newest frame: every frame with
    ``partial`` (the first ``scans - 1`` of a sequence give shorter windows, as the accumulator
    sees them at a sequence start), else only those with a full window."""
    return [(k, j) for k, n in enumerate(sequence_lengths) for j in range(0 if partial else scans - 1, n)]


# --------------------------------------------------------------------------------------------
# batches
# --------------------------------------------------------------------------------------------
def collate(inputs: list[WindowInputs], use_given: list[bool] | None = None) -> dict:
    """Pad windows into tensors; a window with fewer scans (a sequence start) gets empty older scans.

    Returns ``points`` (B, S, N, 5) float32, ``mask`` (B, S, N) bool, ``scan_valid`` (B, S) bool,
    ``tau`` (B, S), ``tau_known`` (B,) bool, ``v_init`` (B, S, 3), ``T_given`` (B, S, 4, 4)
    (identity where none) and ``use_given`` (B,) bool: compensate this window with ``T_given``
    instead of the model's own ego-motion. ``index`` (B, S, N) long: the point's position in its
    window's ``radar`` (-1 = pad).
    """
    S = max(w.scans for w in inputs)
    B = len(inputs)
    counts = np.zeros((B, S), np.int64)
    for b, w in enumerate(inputs):
        counts[b] = np.bincount(w.scan, minlength=S)
    N = max(int(counts.max()), 1)
    points = np.zeros((B, S, N, 5), np.float32)
    mask = np.zeros((B, S, N), bool)
    index = np.full((B, S, N), -1, np.int64)
    for b, w in enumerate(inputs):
        order = np.argsort(w.scan, kind="stable")
        starts = np.r_[0, np.cumsum(counts[b])]
        for s in range(S):
            sel = order[starts[s]:starts[s + 1]]
            points[b, s, :len(sel)] = w.radar[sel]
            mask[b, s, :len(sel)] = True
            index[b, s, :len(sel)] = sel
    T_given = np.tile(np.eye(4), (B, S, 1, 1))
    given = np.zeros(B, bool)
    tau = np.zeros((B, S))
    v_init = np.zeros((B, S, 3))
    valid = np.zeros((B, S), bool)
    for b, w in enumerate(inputs):
        s = w.scans
        valid[b, :s] = True
        tau[b, :s], v_init[b, :s] = w.tau, w.v_init
        if w.T_given is not None:
            T_given[b, :s] = w.T_given
            given[b] = True if use_given is None else bool(use_given[b])
    return {"points": torch.from_numpy(points), "mask": torch.from_numpy(mask), "index": torch.from_numpy(index),
            "scan_valid": torch.from_numpy(valid), "tau": torch.tensor(tau, dtype=torch.float32),
            "tau_known": torch.tensor([w.tau_known for w in inputs]),
            "v_init": torch.tensor(v_init, dtype=torch.float32),
            "T_given": torch.tensor(T_given, dtype=torch.float32), "use_given": torch.from_numpy(given)}


def scatter_padded(values: torch.Tensor, index: torch.Tensor, lengths: list[int]) -> list[np.ndarray]:
    """Per-window arrays in the windows' own point order from padded ``values`` (B, S, N, ...)."""
    out = []
    for b, n in enumerate(lengths):
        sel = index[b] >= 0
        arr = np.zeros((n,) + tuple(values.shape[3:]), np.float64)
        arr[index[b][sel].numpy()] = values[b][sel].detach().double().numpy()
        out.append(arr)
    return out


__all__ = ["WindowInputs", "window_inputs", "window_ends", "odometry_chain", "scan_velocity", "collate",
           "scatter_padded"]
