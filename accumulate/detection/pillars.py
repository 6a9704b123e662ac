"""Point-cloud -> pillars (voxelisation with ``np.unique``), PointPillars input features.

Points are radar points in the radar frame, VoD columns ``x, y, z, rcs, v_r, v_r_compensated,
time`` (``(N, 7)``, float32). The grid covers ``point_range = [x_min, y_min, z_min, x_max, y_max,
z_max]`` with square pillars of side ``pillar_size`` spanning the whole z range (one layer).
Grid index ``ix = floor((x - x_min) / size)``, ``iy`` likewise; the BEV canvas is ``(ny, nx)``
with row ``iy`` and column ``ix``.

Per point the network sees 13 features (OpenPCDet's ``PillarVFE`` with absolute xyz):
the 7 columns, the offset of xyz from the mean of its pillar's points (3) and the offset from
the pillar's centre (3). Padded point slots are all zero.
"""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np

NUM_POINT_FEATURES = 7
NUM_PILLAR_FEATURES = NUM_POINT_FEATURES + 6


@dataclass
class Pillars:
    """One point cloud as pillars.

    ``features (P, M, 13)`` float32, ``mask (P, M)`` bool (real points), ``coords (P, 2)`` int64
    ``(iy, ix)``; ``P <= max_pillars``, ``M = max_points``.
    """

    features: np.ndarray
    mask: np.ndarray
    coords: np.ndarray

    def __len__(self) -> int:
        return len(self.coords)


def grid_shape(point_range, pillar_size: float) -> tuple[int, int]:
    """``(ny, nx)`` of the BEV grid."""
    x0, y0, _, x1, y1, _ = point_range
    return int(round((y1 - y0) / pillar_size)), int(round((x1 - x0) / pillar_size))


def crop(points: np.ndarray, point_range) -> np.ndarray:
    """Points inside ``point_range`` (half-open on the upper x/y bounds, closed in z)."""
    x0, y0, z0, x1, y1, z1 = point_range
    p = points
    keep = (p[:, 0] >= x0) & (p[:, 0] < x1) & (p[:, 1] >= y0) & (p[:, 1] < y1) & (p[:, 2] >= z0) & (p[:, 2] <= z1)
    return points[keep]


def voxelize(points: np.ndarray, point_range, pillar_size: float, max_points: int = 10,
             max_pillars: int = 16000, rng: np.random.Generator | None = None) -> Pillars:
    """Group points into pillars and compute the 13 PointPillars features.

    ``points (N, 7)`` radar frame. Points outside ``point_range`` are dropped. A pillar keeps its
    first ``max_points`` points in input order; when there are more than ``max_pillars``
    pillars, the first ones in input order are kept (as OpenPCDet). With ``rng`` the points are
    shuffled first, so those caps drop a random subset (training).
    """
    pts = crop(np.asarray(points, dtype=np.float32).reshape(-1, NUM_POINT_FEATURES), point_range)
    if rng is not None and len(pts):
        pts = pts[rng.permutation(len(pts))]
    ny, nx = grid_shape(point_range, pillar_size)
    if len(pts) == 0:
        return Pillars(np.zeros((0, max_points, NUM_PILLAR_FEATURES), np.float32),
                       np.zeros((0, max_points), bool), np.zeros((0, 2), np.int64))
    x0, y0, z0, _, _, z1 = point_range
    ix = np.clip(np.floor((pts[:, 0] - x0) / pillar_size).astype(np.int64), 0, nx - 1)
    iy = np.clip(np.floor((pts[:, 1] - y0) / pillar_size).astype(np.int64), 0, ny - 1)
    key = iy * nx + ix
    # pillars in order of first appearance, as a hash-table voxeliser would give
    uniq, first, inverse = np.unique(key, return_index=True, return_inverse=True)
    appearance = np.argsort(first, kind="stable")  # appearance rank -> unique index
    rank_of_uniq = np.empty_like(appearance)
    rank_of_uniq[appearance] = np.arange(len(appearance))
    pillar = rank_of_uniq[inverse.reshape(-1)]  # per point, pillar id in appearance order
    # slot of each point inside its pillar (input order)
    order = np.argsort(pillar, kind="stable")
    sorted_p = pillar[order]
    starts = np.r_[0, np.flatnonzero(np.diff(sorted_p)) + 1]
    counts_all = np.diff(np.r_[starts, len(sorted_p)])
    slot = np.empty(len(pts), np.int64)
    slot[order] = np.arange(len(pts)) - np.repeat(starts, counts_all)
    keep = (slot < max_points) & (pillar < max_pillars)
    P = min(len(uniq), max_pillars)
    pil, sl, kp = pillar[keep], slot[keep], pts[keep]
    raw = np.zeros((P, max_points, NUM_POINT_FEATURES), np.float32)
    raw[pil, sl] = kp
    mask = np.zeros((P, max_points), bool)
    mask[pil, sl] = True
    count = mask.sum(1).astype(np.float32)
    mean = raw[:, :, :3].sum(1) / count[:, None]  # (P, 3)
    ukey = uniq[appearance[:P]]
    coords = np.column_stack([ukey // nx, ukey % nx])  # (iy, ix)
    centre = np.column_stack([x0 + (coords[:, 1] + 0.5) * pillar_size,
                              y0 + (coords[:, 0] + 0.5) * pillar_size,
                              np.full(P, (z0 + z1) / 2)]).astype(np.float32)
    feats = np.concatenate([raw, raw[:, :, :3] - mean[:, None], raw[:, :, :3] - centre[:, None]], axis=2)
    feats *= mask[..., None]
    return Pillars(feats.astype(np.float32), mask, coords.astype(np.int64))
