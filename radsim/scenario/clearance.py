"""Ground footprints of movers over time, and whether two of them ever come too close.

Scenes are generated at random, so without a check a faster car in the ego's lane drives through
the ego and a crossing pedestrian walks through a passing car. The builder therefore samples every
mover's footprint (an oriented rectangle on the ground) over the scenario's duration and rejects an
actor whose footprint ever comes within a clearance of the ego's or of an accepted actor's
(separating-axis test, vectorised over time samples and movers).
"""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from .motion import Trajectory

SAMPLE_S = 0.05  # time step of the check: movers close at < 60 m/s, i.e. < 3 m a step, less than a car
CLEARANCE_M = 0.3  # the smallest gap allowed between two footprints
# the ego car: 4.5 m x 1.8 m, centre 1.35 m ahead of the rear axle (as render.ego_footprint_box)
EGO_LENGTH_M, EGO_WIDTH_M, EGO_CENTER_AHEAD_M = 4.5, 1.8, 1.35


@dataclass
class Footprints:
    """Oriented rectangles of one mover at the sample times: centres (S, 2), unit axes (S, 2, 2)
    (rows: along, across) and half extents (2,)."""

    center: np.ndarray
    axes: np.ndarray
    half: np.ndarray


def footprints(trajectory: Trajectory, times: np.ndarray, length: float, width: float,
               ahead: float = 0.0) -> Footprints:
    """Footprints of a ``length`` x ``width`` mover whose rectangle centre lies ``ahead`` metres in
    front of its body origin (0 for actors: bottom centre; the ego's origin is its rear axle)."""
    T = trajectory.state(times).T_world_body
    along = T[:, :2, 0] / np.linalg.norm(T[:, :2, 0], axis=1, keepdims=True)
    across = np.stack([-along[:, 1], along[:, 0]], axis=1)
    return Footprints(T[:, :2, 3] + ahead * along, np.stack([along, across], axis=1),
                      np.array([length / 2.0, width / 2.0]))


def too_close(a: Footprints, others: list[Footprints], clearance: float = CLEARANCE_M) -> np.ndarray:
    """(K,) bool: whether ``a`` comes within ``clearance`` of each of ``others`` at any sample.

    Two rectangles are apart by more than the clearance when, on one of their four axes, the gap
    between their projections exceeds it (separating axis theorem). The test runs only at the
    samples where the centres are near: one of ``a``'s two orthonormal axes carries at least
    ``|c| / sqrt(2)`` of the centres' offset ``c``, and each rectangle projects within its
    circumradius ``R``, so ``|c| > sqrt(2) (R_a + R_o + clearance)`` has a separating axis already
    (most pairs of a street scene are far apart most of the time)."""
    if not others:
        return np.zeros(0, bool)
    c = np.stack([o.center for o in others]) - a.center  # (K, S, 2)
    h = np.stack([o.half for o in others])  # (K, 2)
    reach = np.hypot(*a.half) + np.hypot(h[:, 0], h[:, 1]) + clearance + 1e-6  # margin >> round-off
    k, s = np.nonzero(np.einsum("ksj,ksj->ks", c, c) <= 2.0 * reach[:, None] ** 2)
    close = np.zeros(len(others), bool)
    if not len(k):
        return close
    c, h = c[k, s], h[k]  # (N, 2): the near samples only
    ax = np.stack([o.axes for o in others])[k, s]  # (N, 2, 2) rows: along, across
    a_axes = a.axes[s]
    apart = np.zeros(len(k), bool)
    for axes in (a_axes, ax):
        for i in range(2):
            u = axes[:, i]  # (N, 2)
            r_a = np.abs(np.einsum("nj,nij->ni", u, a_axes)) @ a.half
            r_o = (np.abs(np.einsum("nj,nij->ni", u, ax)) * h).sum(-1)
            apart |= np.abs(np.einsum("nj,nj->n", c, u)) > r_a + r_o + clearance
    close[k[~apart]] = True
    return close
