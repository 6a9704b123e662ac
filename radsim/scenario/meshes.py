"""Small triangle-mesh builders for scene objects, and a part-tagged mesh container.

A :class:`PartMesh` is a triangle soup with, per face, a material code (radar RCS, lidar
reflectance) and a part code (body, wheel, left/right leg: what micro-Doppler needs), built in
the object's own frame: x along its length, y left, z up, origin on the ground at the box centre.
"""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from ..sensors.returns import Material

PART_BODY, PART_WHEEL, PART_LEG_LEFT, PART_LEG_RIGHT = 0, 1, 2, 3

_BOX_FACES = np.array([
    [0, 2, 1], [0, 3, 2],  # bottom (z-)
    [4, 5, 6], [4, 6, 7],  # top (z+)
    [0, 1, 5], [0, 5, 4],  # y-
    [2, 3, 7], [2, 7, 6],  # y+
    [1, 2, 6], [1, 6, 5],  # x+
    [3, 0, 4], [3, 4, 7],  # x-
])


def box(size, center=(0.0, 0.0, 0.0), yaw: float = 0.0):
    """Axis-aligned (then yawed) box: ``size`` = (lx, ly, lz) about ``center``."""
    lx, ly, lz = np.asarray(size, dtype=np.float64) / 2.0
    v = np.array([[-lx, -ly, -lz], [lx, -ly, -lz], [lx, ly, -lz], [-lx, ly, -lz],
                  [-lx, -ly, lz], [lx, -ly, lz], [lx, ly, lz], [-lx, ly, lz]])
    c, s = np.cos(yaw), np.sin(yaw)
    v = v @ np.array([[c, -s, 0.0], [s, c, 0.0], [0.0, 0.0, 1.0]]).T
    return v + np.asarray(center, dtype=np.float64), _BOX_FACES.copy()


def cylinder(radius: float, height: float, center=(0.0, 0.0, 0.0), axis: str = "z", segments: int = 16):
    """Closed cylinder (with caps) of ``radius`` and ``height`` about ``center``, along ``axis``."""
    ang = 2 * np.pi * np.arange(segments) / segments
    ring = np.stack([radius * np.cos(ang), radius * np.sin(ang)], -1)
    bottom = np.column_stack([ring, np.full(segments, -height / 2)])
    top = np.column_stack([ring, np.full(segments, height / 2)])
    v = np.vstack([bottom, top, [[0, 0, -height / 2], [0, 0, height / 2]]])
    i = np.arange(segments)
    j = (i + 1) % segments
    side = np.concatenate([np.stack([i, j, j + segments], -1), np.stack([i, j + segments, i + segments], -1)])
    cb, ct = 2 * segments, 2 * segments + 1
    caps = np.concatenate([np.stack([np.full(segments, cb), j, i], -1),
                           np.stack([np.full(segments, ct), i + segments, j + segments], -1)])
    if axis == "y":  # z -> y (wheels)
        v = v[:, [0, 2, 1]] * np.array([1.0, -1.0, 1.0])
    elif axis != "z":
        raise ValueError(f"cylinder: axis must be 'z' or 'y', got {axis!r}")
    return v + np.asarray(center, dtype=np.float64), np.concatenate([side, caps])


@dataclass
class PartMesh:
    """Triangles with per-face material and part codes; ``wheel_centers`` per wheel part index."""

    vertices: np.ndarray  # (V, 3)
    faces: np.ndarray  # (F, 3)
    material: np.ndarray  # (F,) Material code
    part: np.ndarray  # (F,) PART_* code
    wheel: np.ndarray  # (F,) wheel index for PART_WHEEL faces, -1 otherwise
    wheel_centers: np.ndarray  # (W, 3) in the object frame
    wheel_radius: float = 0.0

    @classmethod
    def build(cls, pieces, wheel_radius: float = 0.0) -> "PartMesh":
        """``pieces``: list of ``((vertices, faces), material, part)``; wheels get an index each."""
        verts, faces, mats, parts, wheels, centers = [], [], [], [], [], []
        offset = 0
        for (v, f), mat, part in pieces:
            verts.append(v)
            faces.append(f + offset)
            offset += len(v)
            mats.append(np.full(len(f), mat, np.int64))
            parts.append(np.full(len(f), part, np.int64))
            if part == PART_WHEEL:
                wheels.append(np.full(len(f), len(centers), np.int64))
                centers.append(v.mean(axis=0))
            else:
                wheels.append(np.full(len(f), -1, np.int64))
        return cls(np.vstack(verts), np.vstack(faces), np.concatenate(mats), np.concatenate(parts),
                   np.concatenate(wheels), np.array(centers).reshape(-1, 3), wheel_radius)

    def transformed(self, T: np.ndarray) -> np.ndarray:
        """Vertices mapped by a 4x4 transform."""
        return self.vertices @ T[:3, :3].T + T[:3, 3]


# --- object meshes in their own frame (origin: box bottom centre) ---------------------------

def car_mesh(length: float, width: float, height: float) -> PartMesh:
    r = 0.32
    body_h = 0.55 * height
    cabin_h = height - body_h - 0.2
    wx = 0.34 * length
    pieces = [
        (box((length, width, body_h), (0.0, 0.0, 0.2 + body_h / 2)), Material.METAL, PART_BODY),
        (box((0.55 * length, 0.92 * width, cabin_h), (-0.05 * length, 0.0, 0.2 + body_h + cabin_h / 2)),
         Material.GLASS, PART_BODY),
    ]
    for x in (-wx, wx):
        for y in (-(width / 2 - 0.12), width / 2 - 0.12):
            pieces.append((cylinder(r, 0.22, (x, y, r), axis="y", segments=12), Material.METAL, PART_WHEEL))
    return PartMesh.build(pieces, wheel_radius=r)


def pedestrian_mesh(height: float = 1.75) -> PartMesh:
    hip = 0.52 * height
    return PartMesh.build([
        (box((0.16, 0.14, hip), (0.0, 0.1, hip / 2)), Material.HUMAN, PART_LEG_LEFT),
        (box((0.16, 0.14, hip), (0.0, -0.1, hip / 2)), Material.HUMAN, PART_LEG_RIGHT),
        (box((0.26, 0.46, 0.33 * height), (0.0, 0.0, hip + 0.165 * height)), Material.HUMAN, PART_BODY),
        (box((0.22, 0.2, 0.15 * height), (0.0, 0.0, height - 0.075 * height)), Material.HUMAN, PART_BODY),
    ])


def bicycle_pieces(length: float = 1.76):
    r = 0.34
    wx = length / 2 - r
    return [
        (cylinder(r, 0.05, (-wx, 0.0, r), axis="y", segments=12), Material.BICYCLE, PART_WHEEL),
        (cylinder(r, 0.05, (wx, 0.0, r), axis="y", segments=12), Material.BICYCLE, PART_WHEEL),
        (box((2 * wx, 0.06, 0.08), (0.0, 0.0, 0.62)), Material.BICYCLE, PART_BODY),
        (box((0.06, 0.06, 0.55), (-0.15, 0.0, 0.55)), Material.BICYCLE, PART_BODY),
        (box((0.06, 0.5, 0.05), (wx - 0.1, 0.0, 1.0)), Material.BICYCLE, PART_BODY),  # handlebar
    ], r


def bicycle_mesh(length: float = 1.76) -> PartMesh:
    pieces, r = bicycle_pieces(length)
    return PartMesh.build(pieces, wheel_radius=r)


def cyclist_mesh(length: float = 1.76, height: float = 1.75) -> PartMesh:
    pieces, r = bicycle_pieces(length)
    pieces += [
        (box((0.14, 0.12, 0.5), (-0.05, 0.1, 0.75)), Material.HUMAN, PART_LEG_LEFT),
        (box((0.14, 0.12, 0.5), (-0.05, -0.1, 0.75)), Material.HUMAN, PART_LEG_RIGHT),
        (box((0.3, 0.42, 0.55), (0.0, 0.0, height - 0.45)), Material.HUMAN, PART_BODY),
        (box((0.2, 0.2, 0.22), (0.1, 0.0, height - 0.11)), Material.HUMAN, PART_BODY),
    ]
    return PartMesh.build(pieces, wheel_radius=r)


def bicycle_rack_mesh(length: float, height: float = 0.8) -> PartMesh:
    n = max(2, int(length / 0.6))
    xs = np.linspace(-length / 2 + 0.1, length / 2 - 0.1, n)
    pieces = [(box((0.05, 0.6, height), (x, 0.0, height / 2)), Material.METAL, PART_BODY) for x in xs]
    pieces.append((box((length, 0.05, 0.05), (0.0, 0.0, height - 0.025)), Material.METAL, PART_BODY))
    return PartMesh.build(pieces)
