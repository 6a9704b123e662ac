"""Embree backend (through ``embreex``), the default.

Layout
------
* The static triangles are one Embree scene, built once when the caster is made. Its vertices
  are shifted by the centre of the static bounding box before the float32 conversion, so float32
  coordinates stay small (half the scene extent at most).
* Each actor is its own Embree scene, built once in its **body frame**. A cast transforms only
  the rays that can reach the actor (bounding-sphere cull, also against the nearest hit so far)
  into the body frame and casts them there. Moving actors therefore never rebuild anything:
  :meth:`set_actor_poses` only stores the poses. (``actor_mode="rebuild"`` instead rebuilds one
  world-frame scene of all actors whenever the poses change; it is kept to compare against, see
  ``benchmarks/raycast_speed.py``.)

Precision
---------
Embree intersects in float32 and decides *which* triangle a ray hits in float32 (a ray within
about 1e-5 m of an edge may land on the neighbouring triangle). The distance is then recomputed
in float64 from the hit triangle's float64 plane, ``t = (c - n.o) / (n.d)``, so a hit point lies
on its triangle's plane to float64 round-off (~1e-12 m at 100 m), not float32 (~1e-5 m). Rays
almost parallel to the plane (``|n.d| < 1e-6``) keep Embree's float32 distance. Normals are the
float64 face normals, oriented against the ray.
"""
from __future__ import annotations

import numpy as np

from .base import RayCaster, RayHits, TriangleScene, face_planes

# Rays nearly parallel to the hit plane keep Embree's float32 distance (the plane solve divides by n.d).
_MIN_COS = 1e-6
# Embree's "no limit" tfar (float32 max is 3.4e38).
_FAR = np.float32(1e37)


def _import_embreex():
    try:
        from embreex import rtcore_scene
        from embreex.mesh_construction import TriangleMesh
    except ImportError as exc:  # pragma: no cover - embreex is a runtime dependency
        raise ImportError("the 'embree' ray-casting backend needs the embreex package: pip install embreex") from exc
    return rtcore_scene, TriangleMesh


def _tfar32(limit: np.ndarray | float) -> np.ndarray:
    """float32 Embree ray limits a little above the float64 ``limit`` (the exact cut is made in
    float64 afterwards), capped at Embree's 'infinity'."""
    return np.minimum(np.asarray(limit) * (1 + 1e-6) + 1e-6, _FAR).astype(np.float32)


def _plane_distance(n, c, o, d, t32):
    """float64 distance to the plane ``n.x = c`` along the rays (falls back to ``t32`` where the
    ray is nearly parallel to the plane). Returns ``(t, n.d)``."""
    nd = np.einsum("ij,ij->i", n, d)
    ok = np.abs(nd) >= _MIN_COS
    t = np.where(ok, (c - np.einsum("ij,ij->i", n, o)) / np.where(ok, nd, 1.0), t32)
    return np.maximum(t, 0.0), nd


class EmbreeCaster(RayCaster):
    """Embree ray caster; see the module docstring for the layout and the precision.

    Parameters
    ----------
    scene : TriangleScene
    actor_mode : ``"instanced"`` (default: per-actor body-frame scenes, nothing rebuilt per
        frame) or ``"rebuild"`` (one world-frame actor scene rebuilt when poses change).
    robust : Embree's robust mode (watertight edges, a little slower); default True.
    """

    backend = "embree"

    def __init__(self, scene: TriangleScene, actor_mode: str = "instanced", robust: bool = True):
        super().__init__(scene)
        if actor_mode not in ("instanced", "rebuild"):
            raise ValueError(f"actor_mode must be 'instanced' or 'rebuild', got {actor_mode!r}")
        self.actor_mode = actor_mode
        self._robust = bool(robust)
        self._rtcs, self._TriangleMesh = _import_embreex()
        lo, hi = scene.static_bounds()
        self._shift = 0.5 * (lo + hi)  # float32 coordinates relative to the scene centre
        self._static = None
        if len(scene.static_faces):
            self._static = self._build(scene.static_vertices - self._shift, scene.static_faces)
            self._static_offsets = scene.static_offsets - scene.static_normals @ self._shift
        self._actor_scenes = [self._build(a.vertices, a.faces) for a in scene.actors]
        self._merged = None  # rebuild mode: (embree scene, per-actor (normals, offsets)) or None

    # -- construction -------------------------------------------------------------------------
    def _build(self, vertices: np.ndarray, faces: np.ndarray):
        """A committed Embree scene of one float32 triangle mesh (primID = face index)."""
        emb = self._rtcs.EmbreeScene(robust=self._robust)
        self._TriangleMesh(emb, np.ascontiguousarray(vertices, dtype=np.float32), faces.astype(np.int32))
        emb.run(np.zeros((1, 3), np.float32), np.array([[0, 0, 1]], np.float32))  # commit (BVH build) now
        return emb

    def _poses_changed(self) -> None:
        self._merged = None

    def _build_merged(self):
        """Rebuild mode: one world-frame (shifted) scene, one geometry per actor."""
        emb = self._rtcs.EmbreeScene(robust=self._robust)
        planes = []
        for actor, T in zip(self.scene.actors, self.actor_poses):
            v = actor.vertices @ T[:3, :3].T + (T[:3, 3] - self._shift)
            self._TriangleMesh(emb, v.astype(np.float32), actor.faces.astype(np.int32))
            planes.append(face_planes(v, actor.faces))
        emb.run(np.zeros((1, 3), np.float32), np.array([[0, 0, 1]], np.float32))
        return emb, planes

    # -- casting ------------------------------------------------------------------------------
    def _cast(self, o: np.ndarray, d: np.ndarray, max_range: float) -> RayHits:
        n_rays = len(d)
        hits = RayHits.misses(n_rays)
        best = np.full(n_rays, max_range)  # nearest accepted distance so far (or the range limit)
        single = o.strides[0] == 0 or bool((o == o[0]).all())
        o_s = o - self._shift  # shifted origins, float64
        d32 = d.astype(np.float32)

        if self._static is not None:
            s = self.scene
            r = self._static.run(o_s.astype(np.float32), d32, dists=_tfar32(np.full(n_rays, max_range)), output=1)
            idx = np.flatnonzero(r["geomID"] >= 0)
            f = r["primID"][idx].astype(np.int64)
            n = s.static_normals[f]
            t, nd = _plane_distance(n, self._static_offsets[f], o_s[idx], d[idx], r["tfar"][idx])
            keep = t <= max_range
            idx, f, n, t, nd = idx[keep], f[keep], n[keep], t[keep], nd[keep]
            best[idx] = t
            hits.distance[idx] = t
            hits.object_index[idx] = s.static_face_object[f]
            hits.face[idx] = f
            hits.normal[idx] = np.where((nd > 0)[:, None], -n, n)

        if self.scene.n_actors:
            if self.actor_mode == "instanced":
                self._cast_actors_instanced(o, o_s, d, single, best, hits)
            else:
                self._cast_actors_merged(o, o_s, d, single, best, hits)
        return hits

    def _candidates(self, o, d, single, center, radius, best) -> np.ndarray:
        """Indices of rays that can reach the sphere (``center``, ``radius``) before ``best``."""
        r = radius * (1 + 1e-9) + 1e-9
        if single:
            v = center - o[0]
            dist = float(np.linalg.norm(v))
            if dist - r > best.max():
                return np.empty(0, dtype=np.int64)
            if dist <= r:
                idx = np.arange(len(d))
            else:  # cone test: angle between ray and centre within the sphere's half angle
                cos_half = np.sqrt(1.0 - (r / dist) ** 2)
                idx = np.flatnonzero(d @ (v / dist) >= cos_half - 1e-12)
            return idx[best[idx] >= dist - r]
        v = center - o
        tc = np.einsum("ij,ij->i", v, d)
        miss2 = np.einsum("ij,ij->i", v, v) - tc * tc
        return np.flatnonzero((miss2 <= r * r) & (tc >= -r) & (tc - r <= best))

    def _accept(self, idx, j, t, n, nd, f, actor_index, best, hits):
        """Record actor hits ``idx[j]`` whose float64 distance beats the best so far."""
        better = t < best[idx[j]]
        rows = idx[j][better]
        n = n[better]
        best[rows] = t[better]
        hits.distance[rows] = t[better]
        hits.object_index[rows] = self.scene.actors[actor_index].object_index
        hits.face[rows] = f[better]
        hits.actor[rows] = actor_index
        hits.normal[rows] = np.where((nd[better] > 0)[:, None], -n, n)

    def _cast_actors_instanced(self, o, o_s, d, single, best, hits):
        for a, (actor, emb, T) in enumerate(zip(self.scene.actors, self._actor_scenes, self.actor_poses)):
            R, p = T[:3, :3], T[:3, 3]
            idx = self._candidates(o, d, single, R @ actor.center + p, actor.radius, best)
            if idx.size == 0:
                continue
            ob = (o[idx] - p) @ R  # body frame: x_b = R^T (x - p)
            db = d[idx] @ R
            r = emb.run(ob.astype(np.float32), db.astype(np.float32), dists=_tfar32(best[idx]), output=1)
            j = np.flatnonzero(r["geomID"] >= 0)
            if j.size == 0:
                continue
            f = r["primID"][j].astype(np.int64)
            t, nd = _plane_distance(actor.normals[f], actor.offsets[f], ob[j], db[j], r["tfar"][j])
            self._accept(idx, j, t, actor.normals[f] @ R.T, nd, f, a, best, hits)

    def _cast_actors_merged(self, o, o_s, d, single, best, hits):
        if self._merged is None:
            self._merged = self._build_merged()
        emb, planes = self._merged
        cand = [self._candidates(o, d, single, T[:3, :3] @ a.center + T[:3, 3], a.radius, best)
                for a, T in zip(self.scene.actors, self.actor_poses)]
        idx = np.unique(np.concatenate(cand))
        if idx.size == 0:
            return
        r = emb.run(o_s[idx].astype(np.float32), d[idx].astype(np.float32), dists=_tfar32(best[idx]), output=1)
        geom = r["geomID"]
        for a in np.unique(geom[geom >= 0]):
            j = np.flatnonzero(geom == a)
            f = r["primID"][j].astype(np.int64)
            normals, offsets = planes[a]
            t, nd = _plane_distance(normals[f], offsets[f], o_s[idx[j]], d[idx[j]], r["tfar"][j])
            self._accept(idx, j, t, normals[f], nd, f, int(a), best, hits)
