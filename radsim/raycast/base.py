"""Backend-independent part of the ray casting: the scene description, the hit record and the
caster interface.

A :class:`TriangleScene` is static triangles (world frame, built once) plus rigid *actors*
(triangles in their body frame, posed every frame with :meth:`RayCaster.set_actor_poses`).
:meth:`RayCaster.cast` takes origins and directions in the world frame and returns a
:class:`RayHits`: distance, object index, unit normal, triangle index (misses marked).

Everything here is float64; a backend may compute in float32 internally and must say how
precise it is (see ``docs/raycast.md``).
"""
from __future__ import annotations

from abc import ABC, abstractmethod
from dataclasses import dataclass

import numpy as np


def face_planes(vertices: np.ndarray, faces: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Unit normals ``(F, 3)`` (right-hand rule over the face's vertex order) and plane offsets
    ``(F,)`` (``n . x = c`` on the face) of triangles, in float64. Degenerate faces get a zero
    normal."""
    v = vertices[faces]
    n = np.cross(v[:, 1] - v[:, 0], v[:, 2] - v[:, 0])
    length = np.linalg.norm(n, axis=1)
    n = np.divide(n, length[:, None], out=np.zeros_like(n), where=length[:, None] > 0)
    return n, np.einsum("ij,ij->i", n, v[:, 0])


def _check_mesh(vertices, faces, what: str) -> tuple[np.ndarray, np.ndarray]:
    vertices = np.ascontiguousarray(vertices, dtype=np.float64)
    faces = np.ascontiguousarray(faces, dtype=np.int64)
    if vertices.ndim != 2 or vertices.shape[1] != 3:
        raise ValueError(f"{what} vertices must be (V, 3), got shape {vertices.shape}")
    if faces.ndim != 2 or faces.shape[1] != 3:
        raise ValueError(f"{what} faces must be (F, 3), got shape {faces.shape}")
    if not np.isfinite(vertices).all():
        raise ValueError(f"{what} vertices contain NaN or inf")
    if faces.size and (faces.min() < 0 or faces.max() >= len(vertices)):
        raise ValueError(f"{what} faces index outside 0..{len(vertices) - 1}")
    return vertices, faces


@dataclass(frozen=True)
class Actor:
    """One rigid mover: a triangle mesh in its body frame and the object index it reports.

    ``center``/``radius`` is a bounding sphere in the body frame (centre of the vertices' box);
    ``normals``/``offsets`` are the face planes (see :func:`face_planes`)."""

    vertices: np.ndarray
    faces: np.ndarray
    object_index: int
    center: np.ndarray
    radius: float
    normals: np.ndarray
    offsets: np.ndarray


class TriangleScene:
    """Static triangles (world frame) and rigid actors (body frame) to cast rays against.

    Parameters
    ----------
    static_vertices : (V, 3) float64, world frame.
    static_faces : (F, 3) int, indices into ``static_vertices``.
    static_face_object : (F,) int, the object index each static triangle reports.
    actors : sequence of ``(vertices (Va, 3), faces (Fa, 3), object_index)``, meshes in the body
        frame; their poses are set per frame on the caster, in this order.
    """

    def __init__(self, static_vertices, static_faces, static_face_object, actors=()):
        self.static_vertices, self.static_faces = _check_mesh(static_vertices, static_faces, "static")
        self.static_face_object = np.ascontiguousarray(static_face_object, dtype=np.int64)
        if self.static_face_object.shape != (len(self.static_faces),):
            raise ValueError(
                f"static_face_object must be ({len(self.static_faces)},), got {self.static_face_object.shape}"
            )
        self.static_normals, self.static_offsets = face_planes(self.static_vertices, self.static_faces)
        self.actors: list[Actor] = []
        for k, item in enumerate(actors):
            try:
                verts, faces, obj = item
            except (TypeError, ValueError):
                raise ValueError(f"actor {k} must be (vertices, faces, object_index)") from None
            verts, faces = _check_mesh(verts, faces, f"actor {k}")
            if len(faces) == 0:
                raise ValueError(f"actor {k} has no faces")
            lo, hi = verts.min(axis=0), verts.max(axis=0)
            center = 0.5 * (lo + hi)
            radius = float(np.linalg.norm(verts - center, axis=1).max())
            normals, offsets = face_planes(verts, faces)
            self.actors.append(Actor(verts, faces, int(obj), center, radius, normals, offsets))

    @property
    def n_actors(self) -> int:
        return len(self.actors)

    def static_bounds(self) -> tuple[np.ndarray, np.ndarray]:
        """Axis-aligned box ``(lo, hi)`` of the static vertices (zeros when there are none)."""
        if len(self.static_vertices) == 0:
            return np.zeros(3), np.zeros(3)
        return self.static_vertices.min(axis=0), self.static_vertices.max(axis=0)


@dataclass
class RayHits:
    """Result of a cast, one entry per ray (all float64 / int64).

    distance : (N,) metric distance along the unit direction; ``inf`` where missed.
    object_index : (N,) the hit triangle's object index; -1 where missed.
    normal : (N, 3) unit world normal of the hit triangle, oriented against the ray
        (``dot(normal, direction) <= 0``); 0 where missed.
    face : (N,) triangle index within its mesh (the static mesh or the actor's mesh); -1 missed.
    actor : (N,) index of the actor hit (order of ``TriangleScene.actors``); -1 for static or miss.
    """

    distance: np.ndarray
    object_index: np.ndarray
    normal: np.ndarray
    face: np.ndarray
    actor: np.ndarray

    @property
    def hit(self) -> np.ndarray:
        """(N,) bool, True where the ray hit something within range."""
        return np.isfinite(self.distance)

    def point(self, origins, directions) -> np.ndarray:
        """(N, 3) world hit points ``origin + distance * direction``; NaN where missed. Pass the
        same origins and directions as to :meth:`RayCaster.cast`."""
        origins, directions = prepare_rays(origins, directions)
        t = np.where(self.hit, self.distance, np.nan)
        return origins + t[:, None] * directions

    def __len__(self) -> int:
        return len(self.distance)

    @classmethod
    def misses(cls, n: int) -> "RayHits":
        """A record of ``n`` misses, to be filled in."""
        return cls(
            distance=np.full(n, np.inf),
            object_index=np.full(n, -1, dtype=np.int64),
            normal=np.zeros((n, 3)),
            face=np.full(n, -1, dtype=np.int64),
            actor=np.full(n, -1, dtype=np.int64),
        )


def prepare_rays(origins, directions) -> tuple[np.ndarray, np.ndarray]:
    """Validate rays: returns float64 ``(N, 3)`` origins (a single ``(3,)`` origin is broadcast)
    and unit directions (renormalised in float64; zero or non-finite directions raise)."""
    d = np.asarray(directions, dtype=np.float64)
    if d.ndim != 2 or d.shape[1] != 3:
        raise ValueError(f"directions must be (N, 3), got shape {d.shape}")
    o = np.asarray(origins, dtype=np.float64)
    if not np.isfinite(o).all():
        raise ValueError("origins must be finite")
    if o.shape == (3,) or o.shape == (1, 3):
        o = np.broadcast_to(o.reshape(3), d.shape)  # stride 0: casters detect the single origin
    elif o.shape != d.shape:
        raise ValueError(f"origins must be (3,) or {d.shape}, got shape {o.shape}")
    l2 = np.einsum("ij,ij->i", d, d)
    if not (np.isfinite(l2).all() and (l2 > 0).all()):
        raise ValueError("directions must be finite and non-zero")
    if np.abs(l2 - 1.0).max(initial=0.0) > 1e-14:  # not unit to a few ulp (rotated unit vectors are): normalise
        d = d / np.sqrt(l2)[:, None]
    return o, d


class RayCaster(ABC):
    """Casts rays against a :class:`TriangleScene`. Build with :func:`radsim.raycast.make_caster`.

    Actors start at the identity pose; call :meth:`set_actor_poses` before each frame's casts.
    """

    backend: str = ""

    def __init__(self, scene: TriangleScene):
        self.scene = scene
        self.actor_poses = np.tile(np.eye(4), (scene.n_actors, 1, 1))

    def set_actor_poses(self, T_world_actor) -> None:
        """Pose every actor: ``(A, 4, 4)`` rigid transforms body -> world, in the scene's order."""
        T = np.array(T_world_actor, dtype=np.float64)
        A = self.scene.n_actors
        if A == 0 and T.size == 0:
            return
        if T.shape != (A, 4, 4):
            raise ValueError(f"T_world_actor must be ({A}, 4, 4), got shape {T.shape}")
        if not np.isfinite(T).all():
            raise ValueError("T_world_actor contains NaN or inf")
        R = T[:, :3, :3]
        if np.abs(R @ np.swapaxes(R, 1, 2) - np.eye(3)).max(initial=0.0) > 1e-6:
            raise ValueError("T_world_actor rotations must be orthonormal (rigid poses only)")
        self.actor_poses = T
        self._poses_changed()

    def _poses_changed(self) -> None:
        """Hook for backends that move geometry when poses change."""

    def cast(self, origins, directions, max_range: float = np.inf) -> RayHits:
        """Nearest hit of each ray within ``max_range``.

        origins : (N, 3) or one (3,) point, world frame. directions : (N, 3), normalised here.
        """
        o, d = prepare_rays(origins, directions)
        max_range = float(max_range)
        if not max_range > 0:
            raise ValueError(f"max_range must be > 0, got {max_range}")
        if len(d) == 0:
            return RayHits.misses(0)
        return self._cast(o, d, max_range)

    @abstractmethod
    def _cast(self, origins: np.ndarray, directions: np.ndarray, max_range: float) -> RayHits:
        """Backend cast on validated float64 rays."""

    def close(self) -> None:
        """Release backend resources (no-op unless the backend holds any)."""
