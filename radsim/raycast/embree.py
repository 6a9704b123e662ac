"""Embree backend (through ``embreex``), the default.

Layout
------
* The static triangles are one Embree scene, built once when the caster is made. Its vertices
  are shifted by the centre of the static bounding box before the float32 conversion, so float32
  coordinates stay small (half the scene extent at most).
* Each actor is its own Embree scene, built once in its **body frame**. A cast transforms only
  the rays that can reach the actor into the body frame and casts them there, with the nearest
  hit so far as Embree's ``tfar``. The cull: the actor's bounding sphere must be reachable before
  the nearest hit so far; from one origin it is a cone test (one mat-vec per actor), from an
  origin inside the sphere a slab test against the body-frame box, from many origins the cone
  test from one of them with the radius grown by the origins' spread, then the exact ray/sphere
  test. Moving actors therefore never rebuild anything:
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

# Rows of 2-D arrays are gathered with ``a.take(rows, axis=0)``: the same elements as ``a[rows]``,
# several times faster in numpy 2 (measured 7 vs 50 us for 5000 rows of 3).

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


def _plane_hits(r: dict, planes: np.ndarray, o: np.ndarray, d: np.ndarray, single: bool):
    """Turn an Embree result into float64 hits on the rays ``o``, ``d`` (in the frame of
    ``planes``; one row per ray, or ``o`` one origin when ``single``).

    ``planes`` is ``(F, 4)``: unit normal and offset ``c`` (``n.x = c``) of each face.
    Returns ``(hit, face, t, n, nd)`` over all rays (``face`` 0 and ``t`` meaningless on misses)."""
    hit = r["geomID"] >= 0
    face = np.where(hit, r["primID"], 0)
    t, n, nd = _plane_distance(planes.take(face, axis=0), o, d, r["tfar"], single)
    return hit, face, t, n, nd


def _plane_distance(plane: np.ndarray, o: np.ndarray, d: np.ndarray, tfar: np.ndarray, single: bool):
    """float64 distance ``t = (c - n.o) / (n.d)`` along each ray to its hit face's plane (rows of
    ``plane``: normal, offset); rays nearly parallel to the plane keep Embree's float32 ``tfar``.
    Returns ``(t, n, nd)``."""
    n = plane[:, :3]
    nd = np.einsum("ij,ij->i", n, d)
    no = n @ o if single else np.einsum("ij,ij->i", n, o)
    ok = np.abs(nd) >= _MIN_COS
    t = np.where(ok, (plane[:, 3] - no) / np.where(ok, nd, 1.0), tfar)
    return np.maximum(t, 0.0), n, nd


def _against(n: np.ndarray, nd: np.ndarray) -> np.ndarray:
    """Normals flipped to face the ray (``nd = n.d``)."""
    return n * np.where(nd > 0, -1.0, 1.0)[:, None]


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
            self._static_planes = np.hstack([scene.static_normals,
                                             (scene.static_offsets - scene.static_normals @ self._shift)[:, None]])
        self._actor_scenes = [self._build(a.vertices, a.faces) for a in scene.actors]
        self._actor_planes = [np.hstack([a.normals, a.offsets[:, None]]) for a in scene.actors]
        self._actor_planes_all = np.concatenate(self._actor_planes + [np.zeros((0, 4))])  # all actors' faces
        self._actor_face_start = np.cumsum([0] + [len(a.faces) for a in scene.actors])[:-1]
        self._actor_object = np.array([a.object_index for a in scene.actors], dtype=np.int64)
        self._actor_centers = np.array([a.center for a in scene.actors]).reshape(-1, 3)
        self._actor_radii = np.array([a.radius for a in scene.actors]) * (1 + 1e-9) + 1e-9
        pad = 1e-6  # body boxes, a little padded
        self._actor_boxes = [(a.vertices.min(axis=0) - pad, a.vertices.max(axis=0) + pad) for a in scene.actors]
        self._merged = None  # rebuild mode: (embree scene, per-actor (normals, offsets)) or None
        self._rotations = None  # (A, 3, 3) contiguous actor rotations, made when first needed

    # -- construction -------------------------------------------------------------------------
    def _build(self, vertices: np.ndarray, faces: np.ndarray):
        """A committed Embree scene of one float32 triangle mesh (primID = face index)."""
        emb = self._rtcs.EmbreeScene(robust=self._robust)
        self._TriangleMesh(emb, np.ascontiguousarray(vertices, dtype=np.float32), faces.astype(np.int32))
        emb.run(np.zeros((1, 3), np.float32), np.array([[0, 0, 1]], np.float32))  # commit (BVH build) now
        return emb

    def _poses_changed(self) -> None:
        self._merged = None
        self._rotations = None

    def _actor_rotations(self) -> np.ndarray:
        """(A, 3, 3) contiguous rotations of the actor poses."""
        if self._rotations is None:
            self._rotations = np.ascontiguousarray(self.actor_poses[:, :3, :3])
        return self._rotations

    def _build_merged(self):
        """Rebuild mode: one world-frame (shifted) scene, one geometry per actor."""
        emb = self._rtcs.EmbreeScene(robust=self._robust)
        planes = []
        for actor, T in zip(self.scene.actors, self.actor_poses):
            v = actor.vertices @ T[:3, :3].T + (T[:3, 3] - self._shift)
            self._TriangleMesh(emb, v.astype(np.float32), actor.faces.astype(np.int32))
            normals, offsets = face_planes(v, actor.faces)
            planes.append(np.hstack([normals, offsets[:, None]]))
        emb.run(np.zeros((1, 3), np.float32), np.array([[0, 0, 1]], np.float32))
        return emb, planes

    # -- casting ------------------------------------------------------------------------------
    def _cast(self, o: np.ndarray, d: np.ndarray, max_range: float) -> RayHits:
        n_rays = len(d)
        single = o.strides[0] == 0 or bool((o == o[0]).all())
        o_s = (o[0] - self._shift) if single else (o - self._shift)  # shifted origin(s), float64
        o32 = np.broadcast_to(o_s.astype(np.float32), d.shape)
        d32 = d.astype(np.float32)
        if self._static is None:
            hits = RayHits.misses(n_rays)
        else:
            s = self.scene
            r = self._static.run(o32, d32, dists=np.full(n_rays, _tfar32(max_range), np.float32), output=1)
            hit, f, t, n, nd = _plane_hits(r, self._static_planes, o_s, d, single)
            hit &= t <= max_range
            hits = RayHits(
                distance=np.where(hit, t, np.inf),
                object_index=np.where(hit, s.static_face_object[f], -1),
                normal=n * np.where(hit, np.where(nd > 0, -1.0, 1.0), 0.0)[:, None],  # oriented, 0 on misses
                face=np.where(hit, f, -1).astype(np.int64),
                actor=np.full(n_rays, -1, dtype=np.int64),
            )
        if self.scene.n_actors:
            best = np.where(hits.hit, hits.distance, max_range)  # nearest accepted so far, or the limit
            if self.actor_mode == "instanced":
                self._cast_actors_instanced(o, d, d32, single, best, hits)
            else:
                self._cast_actors_merged(o, o_s, d, d32, single, best, hits)
        return hits

    @staticmethod
    def _cos_cone(sin_half: float) -> np.float32:
        """float32 cosine threshold of a cone of half angle ``asin(sin_half)``, widened by 1 mrad:
        float32 dot products of unit vectors are good to ~1e-7, i.e. ~0.5 mrad near cos = 1."""
        return np.float32(np.cos(min(np.arcsin(sin_half) + 1e-3, np.pi)))

    def _actor_candidates(self, o, d, single, best, d32=None):
        """Yield ``(actor, ray indices)`` for the rays that can reach each actor's bounding sphere
        before their nearest hit so far (``best``, read as it is updated between actors)."""
        R = self.actor_poses[:, :3, :3]
        centers = np.einsum("aij,aj->ai", R, self._actor_centers) + self.actor_poses[:, :3, 3]
        radii = self._actor_radii
        d32 = d.astype(np.float32) if d32 is None else d32
        if single:
            yield from self._candidates_one_origin(o[0], d, d32, centers, radii, best)
            return
        # Many origins: all lie in a ball (o_c, rho); a ray from inside it can only reach the sphere
        # (c, r) if the parallel ray from o_c reaches (c, r + rho), and its entry distance is then
        # >= |c - o_c| - r - rho, so the same ``best`` cut holds. Cone-test that first (cheap), then
        # the exact ray/sphere test on the survivors.
        o_c = o[0]  # any origin serves (rho at most twice the smallest); cheaper than a bounding box
        rho = float(np.sqrt(np.einsum("ij,ij->i", o - o_c, o - o_c).max()))
        for a, pre in self._candidates_one_origin(o_c, d, d32, centers, radii + rho, best, box=False):
            v = centers[a] - o.take(pre, axis=0)
            tc = np.einsum("ij,ij->i", v, d.take(pre, axis=0))
            miss2 = np.einsum("ij,ij->i", v, v) - tc * tc
            yield a, pre[(miss2 <= radii[a] ** 2) & (tc >= -radii[a]) & (tc - radii[a] <= best[pre])]

    def _candidates_one_origin(self, origin, d, d32, centers, radii, best, box=True):
        """Cull of :meth:`_actor_candidates` for rays from one ``origin``: cone test, or (origin
        inside the sphere) the body-frame box when ``box``, else every ray."""
        v = centers - origin
        dist = np.linalg.norm(v, axis=1)
        near = dist - radii <= best.max()
        if near.sum() > 4:
            # the rays' own cone (axis: their mean direction): actors wholly outside it are skipped
            # without a per-ray test (a sensor's rays cover a part of the sphere around it)
            sample = d[:: max(1, len(d) // 64)]  # a quick look first: most of a lidar's rays span 360 deg
            axis = sample.sum(axis=0)
            norm = np.linalg.norm(axis)
            if norm > 1e-6 * len(sample) and (sample @ axis).min() > 0.0:
                axis /= norm
                cos_half = float((d32 @ axis.astype(np.float32)).min()) - 1e-3  # all rays; float32 margin
                if cos_half > 0.0:  # the cone is narrower than a half-space
                    half = np.arccos(min(cos_half, 1.0))
                    ang = np.arccos(np.clip((v @ axis) / np.maximum(dist, 1e-300), -1.0, 1.0))
                    reach = half + np.arcsin(np.minimum(radii / np.maximum(dist, 1e-300), 1.0))
                    near &= (dist <= radii) | (ang <= reach)
        for a in near.nonzero()[0]:
            if dist[a] <= radii[a]:  # origin inside the sphere
                idx = self._box_candidates(a, origin, d) if box else np.arange(len(d))
            else:  # cone test, one float32 mat-vec ((N,3)@(3,A) is oddly slow in OpenBLAS)
                idx = (d32 @ (v[a] / dist[a]).astype(np.float32) >= self._cos_cone(radii[a] / dist[a])).nonzero()[0]
            yield a, idx[best[idx] >= dist[a] - radii[a]]

    def _box_candidates(self, a: int, origin: np.ndarray, d: np.ndarray) -> np.ndarray:
        """Rays from ``origin`` that cross actor ``a``'s body-frame bounding box (slab test)."""
        T = self.actor_poses[a]
        ob = (origin - T[:3, 3]) @ T[:3, :3]
        db = d @ T[:3, :3]
        lo, hi = self._actor_boxes[a]
        with np.errstate(divide="ignore", invalid="ignore"):
            t1, t2 = (lo - ob) / db, (hi - ob) / db
        t_in = np.fmax(np.fmin(t1, t2).max(axis=1), 0.0)  # fmin/fmax: NaN (0/0 on a slab face) counts as no bound
        t_out = np.fmax(t1, t2).min(axis=1)
        return np.flatnonzero(t_out >= t_in - 1e-6)

    def _accept(self, idx, hit, t, n, nd, f, actor_index, best, hits):
        """Record the actor hits among rays ``idx`` whose distance beats the best so far."""
        better = hit & (t < best[idx])
        rows = idx[better]
        best[rows] = t[better]
        hits.distance[rows] = t[better]
        hits.object_index[rows] = self.scene.actors[actor_index].object_index
        hits.face[rows] = f[better]
        hits.actor[rows] = actor_index
        hits.normal[rows] = _against(n[better], nd[better])

    def _cast_actors_instanced(self, o, d, d32, single, best, hits):
        # Each actor's candidate rays are cast in its body frame against the static hits; the
        # float64 distances and the nearest actor hit of every ray are then found in one pass over
        # all actors' hits (the first actor on an exact tie).
        parts = []  # per actor: (actor, rays, Embree result, body-frame origin(s), body-frame directions)
        tfar32 = _tfar32(best)  # best does not change in this loop: the limits of every ray at once
        origin32 = np.empty((len(d), 3), np.float32) if single else None  # one origin, repeated per actor
        for a, idx in self._actor_candidates(o, d, single, best, d32):
            if idx.size == 0:
                continue
            T = self.actor_poses[a]
            R, p = T[:3, :3], T[:3, 3]
            ob = (o[0] - p) @ R if single else (o.take(idx, axis=0) - p) @ R  # body frame: x_b = R^T (x - p)
            db = d.take(idx, axis=0) @ R
            if single:
                ob32 = origin32[:len(idx)]
                ob32[:] = ob.astype(np.float32)
            else:
                ob32 = ob.astype(np.float32)
            r = self._actor_scenes[a].run(ob32, db.astype(np.float32), dists=tfar32[idx], output=1)
            parts.append((a, idx, r, ob, db))
        if not parts:
            return
        counts = [len(idx) for _, idx, *_ in parts]
        actor = np.repeat([a for a, *_ in parts], counts)
        rows = np.concatenate([p[1] for p in parts])
        face = np.concatenate([p[2]["primID"] for p in parts])
        tfar = np.concatenate([p[2]["tfar"] for p in parts])
        ob = np.repeat(np.stack([p[3] for p in parts]), counts, axis=0) if single else np.concatenate([p[3] for p in parts])
        db = np.concatenate([p[4] for p in parts])
        h = np.flatnonzero(face >= 0)
        actor, rows, face, ob, db = actor[h], rows[h], face[h], ob.take(h, axis=0), db.take(h, axis=0)
        t, n, nd = _plane_distance(self._actor_planes_all.take(self._actor_face_start[actor] + face, axis=0), ob, db, tfar[h],
                                   single=False)
        better = np.flatnonzero(t < best[rows])
        k = better[np.argsort(rows[better], kind="stable")]  # by ray, in actor order (nearly sorted: fast)
        new = np.ones(len(k), bool)
        new[1:] = rows[k[1:]] != rows[k[:-1]]
        if not new.all():  # rays that hit several actors keep the nearest (the first on a tie)
            run = np.cumsum(new) - 1
            near = np.flatnonzero(t[k] <= np.minimum.reduceat(t[k], np.flatnonzero(new))[run])
            first = np.ones(len(near), bool)
            first[1:] = run[near[1:]] != run[near[:-1]]
            k = k[near[first]]
        r = rows[k]
        best[r] = hits.distance[r] = t[k]
        hits.object_index[r] = self._actor_object[actor[k]]
        hits.face[r] = face[k]
        hits.actor[r] = actor[k]
        n_world = np.einsum("kij,kj->ki", self._actor_rotations().take(actor[k], axis=0), n.take(k, axis=0))
        hits.normal[r] = _against(n_world, nd[k])

    def _cast_actors_merged(self, o, o_s, d, d32, single, best, hits):
        if self._merged is None:
            self._merged = self._build_merged()
        emb, planes = self._merged
        idx = np.unique(np.concatenate([i for _, i in self._actor_candidates(o, d, single, best, d32)] + [[]]).astype(np.int64))
        if idx.size == 0:
            return
        o_rows = o_s if single else o_s[idx]
        r = emb.run(np.broadcast_to(o_rows.astype(np.float32), (len(idx), 3)), d[idx].astype(np.float32),
                    dists=_tfar32(best[idx]), output=1)
        geom = r["geomID"]
        for a in np.unique(geom[geom >= 0]):
            j = np.flatnonzero(geom == a)
            sub = {key: val[j] for key, val in r.items()}
            hit, f, t, n, nd = _plane_hits(sub, planes[a], o_rows if single else o_rows[j], d[idx[j]], single)
            self._accept(idx[j], hit, t, n, nd, f, int(a), best, hits)
