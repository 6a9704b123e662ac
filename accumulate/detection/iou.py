"""Rotated bird's-eye-view (BEV) and 3D box overlap, vectorised in numpy.

Box conventions used throughout ``accumulate.detection``:

* **BEV box** ``(N, 5)``: ``[cx, cy, l, w, yaw]`` in a right-handed plane; the length axis points
  along ``(cos yaw, sin yaw)``, the width axis along ``(-sin yaw, cos yaw)``.
* **Radar box** ``(N, 7)``: ``[x, y, z, l, w, h, yaw]``, geometric centre in the radar frame
  (x forward, y left, z up), yaw about radar z, as :class:`radsim.frame.Labels`.
  Its BEV box is ``[x, y, l, w, yaw]``.
* **Camera (KITTI) box**: bottom centre ``location (N, 3)`` in the camera frame (x right, y down,
  z forward), ``dims (N, 3)`` as ``h, w, l`` (the label file order), ``rotation_y (N,)`` about
  camera y. The heading in the camera x-z plane is ``(cos ry, -sin ry)``, so the BEV box is
  ``[x, z, l, w, -ry]``. (The VoD devkit's numba kernel writes the same corners with a
  "clockwise" rotation; it is the same geometry.)

The intersection of two convex quadrilaterals is the convex polygon whose vertices are the
corners of each box inside the other plus the edge-edge crossings (at most 24 candidates). The
candidates are sorted by angle about their mean and the shoelace formula gives the area; invalid
candidates are replaced by the first sorted vertex so that they add zero-length edges. Pairs whose
circumscribed circles do not touch are skipped before any of this.
"""
from __future__ import annotations

import numpy as np

_CHUNK = 200_000  # box pairs per vectorised block (~24 candidates x 2 coordinates each)


def bev_corners(boxes: np.ndarray) -> np.ndarray:
    """Corners ``(N, 4, 2)`` of BEV boxes ``(N, 5)``, counter-clockwise."""
    boxes = np.asarray(boxes, dtype=np.float64).reshape(-1, 5)
    c, s = np.cos(boxes[:, 4]), np.sin(boxes[:, 4])
    hl, hw = boxes[:, 2] / 2, boxes[:, 3] / 2
    local = np.stack([np.stack([hl, -hw], -1), np.stack([hl, hw], -1),
                      np.stack([-hl, hw], -1), np.stack([-hl, -hw], -1)], axis=1)  # (N, 4, 2)
    rot = np.stack([np.stack([c, -s], -1), np.stack([s, c], -1)], axis=1)  # (N, 2, 2)
    return np.einsum("nij,nkj->nki", rot, local) + boxes[:, None, :2]


def _cross(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    return a[..., 0] * b[..., 1] - a[..., 1] * b[..., 0]


def _inside(points: np.ndarray, poly: np.ndarray, tol: np.ndarray) -> np.ndarray:
    """Whether ``points (P, K, 2)`` lie in the CCW convex quadrilaterals ``poly (P, 4, 2)``."""
    edges = np.roll(poly, -1, axis=1) - poly  # (P, 4, 2)
    rel = points[:, :, None, :] - poly[:, None, :, :]  # (P, K, 4, 2)
    return np.all(_cross(edges[:, None], rel) >= -tol[:, None, None], axis=-1)


def paired_intersection_area(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """Intersection area ``(P,)`` of BEV boxes ``a[p]`` and ``b[p]`` (both ``(P, 5)``)."""
    a = np.asarray(a, dtype=np.float64).reshape(-1, 5)
    b = np.asarray(b, dtype=np.float64).reshape(-1, 5)
    out = np.zeros(len(a))
    for start in range(0, len(a), _CHUNK):
        sl = slice(start, start + _CHUNK)
        out[sl] = _paired_area(a[sl], b[sl])
    return out


def _paired_area(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    P = len(a)
    if P == 0:
        return np.zeros(0)
    ca, cb = bev_corners(a), bev_corners(b)
    scale = np.maximum(a[:, 2:4].max(1), b[:, 2:4].max(1))
    tol = 1e-9 * scale * scale  # cross products have units of area
    a_in_b = _inside(ca, cb, tol)  # (P, 4)
    b_in_a = _inside(cb, ca, tol)
    # edge i of a against edge j of b: a0 + t da = b0 + u db
    a0, da = ca, np.roll(ca, -1, axis=1) - ca  # (P, 4, 2)
    b0, db = cb, np.roll(cb, -1, axis=1) - cb
    denom = _cross(da[:, :, None], db[:, None, :])  # (P, 4, 4)
    w = b0[:, None, :, :] - a0[:, :, None, :]  # (P, 4, 4, 2)
    ok = np.abs(denom) > 1e-12 * scale[:, None, None] ** 2
    safe = np.where(ok, denom, 1.0)
    t = _cross(w, db[:, None, :]) / safe
    u = _cross(w, da[:, :, None]) / safe
    ok &= (t >= 0) & (t <= 1) & (u >= 0) & (u <= 1)
    cross_pts = a0[:, :, None, :] + t[..., None] * da[:, :, None, :]  # (P, 4, 4, 2)
    pts = np.concatenate([ca, cb, cross_pts.reshape(P, 16, 2)], axis=1)  # (P, 24, 2)
    valid = np.concatenate([a_in_b, b_in_a, ok.reshape(P, 16)], axis=1)  # (P, 24)
    count = valid.sum(1)
    centre = (pts * valid[..., None]).sum(1) / np.maximum(count, 1)[:, None]
    rel = pts - centre[:, None]
    ang = np.where(valid, np.arctan2(rel[..., 1], rel[..., 0]), np.inf)
    order = np.argsort(ang, axis=1)
    rel = np.take_along_axis(rel, order[..., None], axis=1)
    valid = np.take_along_axis(valid, order, axis=1)
    rel = np.where(valid[..., None], rel, rel[:, :1])  # pad with the first vertex
    area = 0.5 * np.abs(_cross(rel, np.roll(rel, -1, axis=1)).sum(1))
    return np.where(count >= 3, area, 0.0)


def bev_intersection_area(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """Pairwise intersection area ``(N, M)`` of BEV boxes ``a (N, 5)`` and ``b (M, 5)``."""
    a = np.asarray(a, dtype=np.float64).reshape(-1, 5)
    b = np.asarray(b, dtype=np.float64).reshape(-1, 5)
    out = np.zeros((len(a), len(b)))
    if len(a) == 0 or len(b) == 0:
        return out
    ra = np.hypot(a[:, 2], a[:, 3]) / 2
    rb = np.hypot(b[:, 2], b[:, 3]) / 2
    d2 = ((a[:, None, :2] - b[None, :, :2]) ** 2).sum(-1)
    i, j = np.nonzero(d2 < (ra[:, None] + rb[None, :]) ** 2)
    out[i, j] = paired_intersection_area(a[i], b[j])
    return out


def bev_iou(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """Pairwise rotated BEV IoU ``(N, M)`` of BEV boxes ``(N, 5)`` and ``(M, 5)``."""
    a = np.asarray(a, dtype=np.float64).reshape(-1, 5)
    b = np.asarray(b, dtype=np.float64).reshape(-1, 5)
    inter = bev_intersection_area(a, b)
    union = (a[:, 2] * a[:, 3])[:, None] + (b[:, 2] * b[:, 3])[None, :] - inter
    return np.divide(inter, union, out=np.zeros_like(inter), where=union > 0)


def iou3d(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """Pairwise 3D IoU ``(N, M)`` of radar boxes ``[x, y, z, l, w, h, yaw]`` (z-up, centred)."""
    a = np.asarray(a, dtype=np.float64).reshape(-1, 7)
    b = np.asarray(b, dtype=np.float64).reshape(-1, 7)
    inter = bev_intersection_area(a[:, [0, 1, 3, 4, 6]], b[:, [0, 1, 3, 4, 6]])
    top = np.minimum((a[:, 2] + a[:, 5] / 2)[:, None], (b[:, 2] + b[:, 5] / 2)[None, :])
    bot = np.maximum((a[:, 2] - a[:, 5] / 2)[:, None], (b[:, 2] - b[:, 5] / 2)[None, :])
    inter = inter * np.clip(top - bot, 0, None)
    union = np.prod(a[:, 3:6], 1)[:, None] + np.prod(b[:, 3:6], 1)[None, :] - inter
    return np.divide(inter, union, out=np.zeros_like(inter), where=union > 0)


def camera_to_bev(location: np.ndarray, dims_hwl: np.ndarray, rotation_y: np.ndarray) -> np.ndarray:
    """KITTI camera boxes -> BEV boxes ``(N, 5)`` in the camera x-z plane: ``[x, z, l, w, -ry]``."""
    location = np.asarray(location, dtype=np.float64).reshape(-1, 3)
    dims_hwl = np.asarray(dims_hwl, dtype=np.float64).reshape(-1, 3)
    return np.column_stack([location[:, 0], location[:, 2], dims_hwl[:, 2], dims_hwl[:, 1],
                            -np.asarray(rotation_y, dtype=np.float64).reshape(-1)])


def camera_iou(loc_a, dims_a, ry_a, loc_b, dims_b, ry_b, metric: str = "3d") -> np.ndarray:
    """Pairwise IoU ``(N, M)`` of KITTI camera boxes (``location`` bottom centre, ``dims`` h, w, l).

    ``metric`` is ``"bev"`` (rotated overlap in the x-z plane) or ``"3d"`` (BEV overlap times the
    overlap along camera y, which points down: a box spans ``[y - h, y]``), as the KITTI/VoD
    evaluation computes them.
    """
    bev_a, bev_b = camera_to_bev(loc_a, dims_a, ry_a), camera_to_bev(loc_b, dims_b, ry_b)
    if metric == "bev":
        return bev_iou(bev_a, bev_b)
    if metric != "3d":
        raise ValueError(f"metric must be 'bev' or '3d', not {metric!r}")
    la, lb = np.asarray(loc_a, float).reshape(-1, 3), np.asarray(loc_b, float).reshape(-1, 3)
    ha, hb = np.asarray(dims_a, float).reshape(-1, 3)[:, 0], np.asarray(dims_b, float).reshape(-1, 3)[:, 0]
    inter = bev_intersection_area(bev_a, bev_b)
    overlap_y = np.minimum(la[:, None, 1], lb[None, :, 1]) - np.maximum((la[:, 1] - ha)[:, None],
                                                                        (lb[:, 1] - hb)[None, :])
    inter = inter * np.clip(overlap_y, 0, None)
    vol_a = np.prod(np.asarray(dims_a, float).reshape(-1, 3), 1)
    vol_b = np.prod(np.asarray(dims_b, float).reshape(-1, 3), 1)
    union = vol_a[:, None] + vol_b[None, :] - inter
    return np.divide(inter, union, out=np.zeros_like(inter), where=union > 0)


def nearest_bev_iou(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """Axis-aligned IoU ``(N, M)`` of BEV boxes after snapping each yaw to the nearest axis.

    OpenPCDet's target assignment for PointPillars uses this cheap overlap: a box whose yaw is
    nearer to +-90 deg swaps length and width, then both are compared as axis-aligned rectangles.
    """
    def aabb(x):
        x = np.asarray(x, dtype=np.float64).reshape(-1, 5)
        yaw = np.abs(np.arctan2(np.sin(x[:, 4]), np.cos(x[:, 4])))  # [0, pi]
        swap = (yaw > np.pi / 4) & (yaw < 3 * np.pi / 4)
        l = np.where(swap, x[:, 3], x[:, 2])
        w = np.where(swap, x[:, 2], x[:, 3])
        return np.column_stack([x[:, 0] - l / 2, x[:, 1] - w / 2, x[:, 0] + l / 2, x[:, 1] + w / 2])

    A, B = aabb(a), aabb(b)
    iw = np.clip(np.minimum(A[:, None, 2], B[None, :, 2]) - np.maximum(A[:, None, 0], B[None, :, 0]), 0, None)
    ih = np.clip(np.minimum(A[:, None, 3], B[None, :, 3]) - np.maximum(A[:, None, 1], B[None, :, 1]), 0, None)
    inter = iw * ih
    area_a = (A[:, 2] - A[:, 0]) * (A[:, 3] - A[:, 1])
    area_b = (B[:, 2] - B[:, 0]) * (B[:, 3] - B[:, 1])
    union = area_a[:, None] + area_b[None, :] - inter
    return np.divide(inter, union, out=np.zeros_like(inter), where=union > 0)
