"""Oriented boxes: their poses, corners, and which points lie inside them.

Two box frames are in use, both with x along the length, y along the width, z up:

- labels (:class:`radsim.frame.Labels`): the geometric centre, ``size = (l, w, h)`` and a yaw
  about the sensor's z axis, in the radar frame;
- objects (:class:`radsim.frame.ObjectStates`): the origin at the bottom centre (on the ground),
  the pose a full ``T_world_object``.

Every function is vectorised over boxes and points; loops run over chunks of points only, so
that a lidar sweep against a few dozen boxes stays within a few MB.
"""
from __future__ import annotations

import numpy as np

_CHUNK = 1 << 18  #: point x box pairs per step of assign_to_boxes (~2 MB per float64 array)


def box_poses(labels) -> np.ndarray:
    """(K, 4, 4) ``T_radar_box`` of labels: box frame at the geometric centre, z = radar z."""
    k = len(labels)
    T = np.tile(np.eye(4), (k, 1, 1))
    c, s = np.cos(labels.yaw), np.sin(labels.yaw)
    T[:, 0, 0], T[:, 0, 1], T[:, 1, 0], T[:, 1, 1] = c, -s, s, c
    T[:, :3, 3] = labels.center
    return T


def box_corners(size: np.ndarray) -> np.ndarray:
    """(K, 8, 3) corners of boxes in their object frame (origin at the bottom centre).

    Order: the bottom ring front-left, front-right, rear-right, rear-left, then the top ring alike.
    """
    size = np.asarray(size, dtype=np.float64).reshape(-1, 3)
    l, w, h = (size[:, i, None] for i in range(3))
    sx = np.array([1, 1, -1, -1, 1, 1, -1, -1]) * 0.5
    sy = np.array([1, -1, -1, 1, 1, -1, -1, 1]) * 0.5
    sz = np.array([0, 0, 0, 0, 1, 1, 1, 1], dtype=np.float64)
    return np.stack([l * sx, w * sy, h * sz], axis=-1)


def box_corners_xy(center_xy, length, width, yaw) -> np.ndarray:
    """``(K, 4, 2)`` bird's-eye corners of boxes (front-left, rear-left, rear-right, front-right)."""
    c = np.asarray(center_xy, dtype=np.float64).reshape(-1, 2)
    length = np.asarray(length, dtype=np.float64).reshape(-1)
    width = np.asarray(width, dtype=np.float64).reshape(-1)
    yaw = np.asarray(yaw, dtype=np.float64).reshape(-1)
    local = box_corners(np.column_stack([length, width, np.zeros_like(length)]))[:, [0, 3, 2, 1], :2]
    cos, sin = np.cos(yaw)[:, None], np.sin(yaw)[:, None]
    x = cos * local[..., 0] - sin * local[..., 1]
    y = sin * local[..., 0] + cos * local[..., 1]
    return np.stack([x, y], axis=-1) + c[:, None, :]


def inside_object_box(local: np.ndarray, size: np.ndarray, margin: float = 0.0) -> np.ndarray:
    """Mask of points given in their object's frame (bottom-centre origin) inside its box grown by ``margin``.

    ``local`` (n, 3) and ``size`` (n, 3): each point with the size of its own box.
    """
    m = margin
    return ((np.abs(local[:, 0]) <= size[:, 0] / 2 + m) & (np.abs(local[:, 1]) <= size[:, 1] / 2 + m)
            & (local[:, 2] >= -m) & (local[:, 2] <= size[:, 2] + m))


def assign_to_boxes(xyz: np.ndarray, labels, margin: float = 0.0) -> np.ndarray:
    """Row of the label box (grown by ``margin`` per side) each point lies in, -1 for none.

    Points and labels in the same frame (radar). Where grown boxes overlap, the point goes to the
    box whose centre is nearest in the box's own size-normalised coordinates, so a point deep
    inside a small box beats the edge of a big one.
    """
    n, k = len(xyz), len(labels)
    out = np.full(n, -1, np.int64)
    if n == 0 or k == 0:
        return out
    xyz = np.asarray(xyz, np.float64)
    c, s = np.cos(labels.yaw), np.sin(labels.yaw)
    half = labels.size / 2 + margin  # (k, 3)
    step = max(1, _CHUNK // k)
    for a in range(0, n, step):
        p = xyz[a:a + step]
        dx = p[:, 0:1] - labels.center[:, 0]  # (n, k)
        dy = p[:, 1:2] - labels.center[:, 1]
        nz = np.abs(p[:, 2:3] - labels.center[:, 2]) / half[:, 2]
        nx = np.abs(c * dx + s * dy) / half[:, 0]  # |local x| / half length: <= 1 inside
        ny = np.abs(c * dy - s * dx) / half[:, 1]
        score = nx * nx + ny * ny + nz * nz
        score[(nx > 1.0) | (ny > 1.0) | (nz > 1.0)] = np.inf
        best = np.argmin(score, axis=1)
        out[a:a + step] = np.where(np.isfinite(score[np.arange(len(p)), best]), best, -1)
    return out


def points_in_boxes(xyz: np.ndarray, labels, margin: float = 0.0) -> np.ndarray:
    """Mask of points inside any label box grown by ``margin`` per side (same frame as the labels)."""
    return assign_to_boxes(xyz, labels, margin) >= 0


__all__ = ["assign_to_boxes", "box_corners", "box_corners_xy", "box_poses", "inside_object_box",
           "points_in_boxes"]
