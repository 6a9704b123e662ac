"""Exact analytic ray intersections with simple primitives, and small mesh builders.

The primitives (:class:`Rectangle`, :class:`Box`, :class:`Cylinder`) are the independent
reference the ray-casting tests check the mesh backends against, so they share no code with
them. Each one has

* ``intersect(origins, directions) -> (t, normal)``: nearest hit at ``t > 0`` (``inf`` where
  missed) and the unit normal oriented against the ray (0 where missed), vectorised, float64;
* ``surface_distance(points)``: unsigned distance of points to the primitive's surface;
* ``mesh() -> (vertices, faces)``: a triangle mesh of it, faces wound outward.

:func:`cast_primitives` returns the nearest hit over a list of primitives.
:func:`box_mesh`, :func:`cylinder_mesh` and :func:`rectangle_mesh` build meshes directly (for
test scenes; the simulator's part-tagged meshes are :mod:`radsim.scenario.meshes`). A cylinder mesh is an inscribed prism with ``segments`` sides; its
chord error (largest gap between the facets and the true circle) is
``radius * (1 - cos(pi / segments))``, see :func:`cylinder_chord_error`.
"""
from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

_TINY = 1e-300


def _rot_z(yaw: float) -> np.ndarray:
    c, s = np.cos(yaw), np.sin(yaw)
    return np.array([[c, -s, 0.0], [s, c, 0.0], [0.0, 0.0, 1.0]])


def _against(n: np.ndarray, d: np.ndarray) -> np.ndarray:
    """Flip normals so that ``dot(n, d) <= 0``."""
    return np.where((np.einsum("ij,ij->i", n, d) > 0)[:, None], -n, n)


def _safe(x: np.ndarray) -> np.ndarray:
    """Replace exact zeros by a tiny value so that divisions give huge, correctly signed t."""
    return np.where(np.abs(x) < _TINY, _TINY, x)


# -- mesh builders ----------------------------------------------------------------------------
def rectangle_mesh(center, axis_u, axis_v, half_u: float, half_v: float):
    """Two triangles spanning ``center +- half_u * axis_u +- half_v * axis_v``; the normal is
    ``axis_u x axis_v``."""
    c, u, v = (np.asarray(x, dtype=np.float64) for x in (center, axis_u, axis_v))
    verts = np.array([c - half_u * u - half_v * v, c + half_u * u - half_v * v,
                      c + half_u * u + half_v * v, c - half_u * u + half_v * v])
    return verts, np.array([[0, 1, 2], [0, 2, 3]])


def box_mesh(size, center=(0.0, 0.0, 0.0), yaw: float = 0.0, rotation=None):
    """12 outward-wound triangles of a box of ``size`` (length x, width y, height z) centred at
    ``center``, rotated by ``yaw`` about z (or by a full 3x3 ``rotation``)."""
    h = 0.5 * np.asarray(size, dtype=np.float64)
    R = _rot_z(yaw) if rotation is None else np.asarray(rotation, dtype=np.float64)
    corners = np.array([[x, y, z] for x in (-1, 1) for y in (-1, 1) for z in (-1, 1)], dtype=np.float64)
    verts = (corners * h) @ R.T + np.asarray(center, dtype=np.float64)
    # corner index = 4*(x>0) + 2*(y>0) + (z>0); each quad listed counter-clockwise seen from outside
    quads = [(0, 1, 3, 2), (4, 6, 7, 5), (0, 4, 5, 1), (2, 3, 7, 6), (0, 2, 6, 4), (1, 5, 7, 3)]
    faces = [(a, b, c) for a, b, c, dd in quads] + [(a, c, dd) for a, b, c, dd in quads]
    return verts, np.array(faces)


def cylinder_mesh(radius: float, height: float, segments: int = 64, base=(0.0, 0.0, 0.0)):
    """Closed vertical prism inscribed in the cylinder of ``radius`` whose bottom cap centre is
    ``base`` and which reaches ``height`` up; ``segments`` sides, outward-wound."""
    if segments < 3:
        raise ValueError(f"segments must be >= 3, got {segments}")
    a = 2 * np.pi * np.arange(segments) / segments
    ring = np.stack([radius * np.cos(a), radius * np.sin(a), np.zeros(segments)], axis=1)
    top = ring + [0.0, 0.0, height]
    verts = np.vstack([ring, top, [[0, 0, 0], [0, 0, height]]]) + np.asarray(base, dtype=np.float64)
    i = np.arange(segments)
    j = (i + 1) % segments
    bottom_c, top_c = 2 * segments, 2 * segments + 1
    faces = np.vstack([
        np.stack([i, j, segments + j], axis=1),             # side, lower triangle
        np.stack([i, segments + j, segments + i], axis=1),  # side, upper triangle
        np.stack([np.full(segments, bottom_c), j, i], axis=1),
        np.stack([np.full(segments, top_c), segments + i, segments + j], axis=1),
    ])
    return verts, faces


def cylinder_chord_error(radius: float, segments: int) -> float:
    """Largest distance between the inscribed prism's facets and the true circle (the sagitta)."""
    return radius * (1.0 - np.cos(np.pi / segments))


# -- primitives -------------------------------------------------------------------------------
@dataclass
class Rectangle:
    """Finite plane: ``center + a * axis_u + b * axis_v`` with ``|a| <= half_u``, ``|b| <= half_v``
    (``axis_u``, ``axis_v`` orthonormal)."""

    center: np.ndarray
    axis_u: np.ndarray
    axis_v: np.ndarray
    half_u: float
    half_v: float

    def __post_init__(self):
        self.center, self.axis_u, self.axis_v = (np.asarray(x, dtype=np.float64)
                                                 for x in (self.center, self.axis_u, self.axis_v))
        self.normal = np.cross(self.axis_u, self.axis_v)

    def intersect(self, o, d):
        o, d = np.asarray(o, dtype=np.float64), np.asarray(d, dtype=np.float64)
        nd = d @ self.normal
        t = ((self.center - o) @ self.normal) / _safe(nd)
        p = o + t[:, None] * d - self.center
        inside = (np.abs(p @ self.axis_u) <= self.half_u) & (np.abs(p @ self.axis_v) <= self.half_v)
        ok = (t > 0) & inside & np.isfinite(t)
        n = _against(np.broadcast_to(self.normal, d.shape), d)
        return np.where(ok, t, np.inf), np.where(ok[:, None], n, 0.0)

    def surface_distance(self, p):
        q = np.asarray(p, dtype=np.float64) - self.center
        du = np.maximum(np.abs(q @ self.axis_u) - self.half_u, 0.0)
        dv = np.maximum(np.abs(q @ self.axis_v) - self.half_v, 0.0)
        return np.sqrt(du ** 2 + dv ** 2 + (q @ self.normal) ** 2)

    def mesh(self):
        return rectangle_mesh(self.center, self.axis_u, self.axis_v, self.half_u, self.half_v)


@dataclass
class Box:
    """Oriented box: ``size`` (x, y, z extents in its own frame) centred at ``center``, rotated by
    ``yaw`` about z or by a full 3x3 ``rotation`` (which wins when given)."""

    center: np.ndarray
    size: np.ndarray
    yaw: float = 0.0
    rotation: np.ndarray | None = field(default=None)

    def __post_init__(self):
        self.center = np.asarray(self.center, dtype=np.float64)
        self.half = 0.5 * np.asarray(self.size, dtype=np.float64)
        self.R = _rot_z(self.yaw) if self.rotation is None else np.asarray(self.rotation, dtype=np.float64)

    def intersect(self, o, d):
        """Slab method in the box frame; a ray starting inside reports its exit."""
        ol = (np.asarray(o, dtype=np.float64) - self.center) @ self.R
        dl = _safe(np.asarray(d, dtype=np.float64) @ self.R)
        t1, t2 = (-self.half - ol) / dl, (self.half - ol) / dl
        tmin, tmax = np.minimum(t1, t2), np.maximum(t1, t2)
        k_in, k_out = tmin.argmax(axis=1), tmax.argmin(axis=1)
        rows = np.arange(len(ol))
        t_near, t_far = tmin[rows, k_in], tmax[rows, k_out]
        ok = (t_near <= t_far) & (t_far > 0)
        inside = t_near <= 0
        t = np.where(inside, t_far, t_near)
        k = np.where(inside, k_out, k_in)
        n_local = np.zeros_like(ol)
        n_local[rows, k] = -np.sign(dl[rows, k])  # the face whose normal opposes the ray
        n = n_local @ self.R.T
        return np.where(ok, t, np.inf), np.where(ok[:, None], n, 0.0)

    def surface_distance(self, p):
        q = np.abs((np.asarray(p, dtype=np.float64) - self.center) @ self.R) - self.half
        outside = np.linalg.norm(np.maximum(q, 0.0), axis=1)
        return np.abs(outside + np.minimum(q.max(axis=1), 0.0))

    def mesh(self):
        return box_mesh(2 * self.half, self.center, rotation=self.R)


@dataclass
class Cylinder:
    """Vertical cylinder with caps: bottom cap centre ``base``, ``radius``, ``height`` up.
    ``segments`` only sets how finely :meth:`mesh` facets it."""

    base: np.ndarray
    radius: float
    height: float
    segments: int = 64

    def __post_init__(self):
        self.base = np.asarray(self.base, dtype=np.float64)

    def intersect(self, o, d):
        with np.errstate(over="ignore", invalid="ignore"):  # rays parallel to a cap: huge t, rejected
            return self._intersect(o, d)

    def _intersect(self, o, d):
        q = np.asarray(o, dtype=np.float64) - self.base
        d = np.asarray(d, dtype=np.float64)
        r, h = self.radius, self.height
        cands, normals = [], []
        # side: |q_xy + t d_xy| = r
        a = d[:, 0] ** 2 + d[:, 1] ** 2
        b = q[:, 0] * d[:, 0] + q[:, 1] * d[:, 1]
        c = q[:, 0] ** 2 + q[:, 1] ** 2 - r * r
        disc = b * b - a * c
        sq = np.sqrt(np.maximum(disc, 0.0))
        for sign in (-1.0, 1.0):
            t = (-b + sign * sq) / _safe(a)
            p = q + t[:, None] * d
            ok = (disc >= 0) & (a > 0) & (t > 0) & (p[:, 2] >= 0) & (p[:, 2] <= h)
            cands.append(np.where(ok, t, np.inf))
            normals.append(np.stack([p[:, 0] / r, p[:, 1] / r, np.zeros(len(p))], axis=1))
        # caps: z = 0 and z = h inside the disc
        for z, nz in ((0.0, -1.0), (h, 1.0)):
            t = (z - q[:, 2]) / _safe(d[:, 2])
            p = q + t[:, None] * d
            ok = (t > 0) & (p[:, 0] ** 2 + p[:, 1] ** 2 <= r * r)
            cands.append(np.where(ok, t, np.inf))
            normals.append(np.broadcast_to([0.0, 0.0, nz], d.shape))
        cands = np.stack(cands, axis=1)
        k = cands.argmin(axis=1)
        rows = np.arange(len(d))
        t = cands[rows, k]
        n = _against(np.stack(normals, axis=1)[rows, k], d)
        ok = np.isfinite(t)
        return t, np.where(ok[:, None], n, 0.0)

    def surface_distance(self, p):
        q = np.asarray(p, dtype=np.float64) - self.base
        dr = np.hypot(q[:, 0], q[:, 1]) - self.radius
        dz = np.abs(q[:, 2] - 0.5 * self.height) - 0.5 * self.height
        outside = np.hypot(np.maximum(dr, 0.0), np.maximum(dz, 0.0))
        return np.abs(outside + np.minimum(np.maximum(dr, dz), 0.0))

    def mesh(self):
        return cylinder_mesh(self.radius, self.height, self.segments, self.base)


def cast_primitives(primitives, origins, directions):
    """Nearest hit over ``primitives``: ``(t (N,), index (N,) into primitives or -1, normal (N, 3))``."""
    d = np.asarray(directions, dtype=np.float64)
    o = np.broadcast_to(np.asarray(origins, dtype=np.float64), d.shape)
    best = np.full(len(d), np.inf)
    index = np.full(len(d), -1, dtype=np.int64)
    normal = np.zeros(d.shape)
    for i, prim in enumerate(primitives):
        t, n = prim.intersect(o, d)
        closer = t < best
        best[closer], index[closer], normal[closer] = t[closer], i, n[closer]
    return best, index, normal
