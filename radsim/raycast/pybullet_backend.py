"""pybullet backend: Bullet's ``rayTestBatch`` on triangle-mesh bodies.

A second, independent implementation to cross-check Embree against (pybullet is a test extra,
imported only when this backend is asked for). Each caster owns its own ``p.DIRECT`` client.
Static triangles become mesh bodies of one object index each, objects of more than
``body_faces`` triangles split into spatially coherent bodies (faces sorted along the object's
longest axis); each actor is one mesh body moved with ``resetBasePositionAndOrientation``. Rays go in batches of at most 16383: Bullet's limit is
16384, and a batch of exactly 16384 silently returns one result fewer.

Precision and limits: Bullet is float32 throughout (coordinates are shifted by the static scene
centre as for Embree); the distance is the projection of Bullet's hit position on the ray and the
normal Bullet's world normal, renormalised and oriented against the ray. Bullet reports no
triangle index: ``hits.face`` is recovered as the triangle of the hit body whose plane holds the
hit point (within 1e-6 m) and which contains it best (largest smallest barycentric coordinate;
Bullet accepts points slightly outside a triangle). That search is why bodies are kept small.
It is slow (~1 M rays/s at best): for tests, not for simulation.
"""
from __future__ import annotations

import numpy as np

from .base import RayCaster, RayHits, TriangleScene

BATCH = 16383  # rays per rayTestBatch call (see the module docstring)
_PLANE_TOL = 1e-6  # m: a hit point is on its triangle's plane to double round-off; far less than this


def _face_locator(tris: np.ndarray):
    """Precompute ``(G (3F, 3), c (3F,), degenerate (F,))`` so that for a point p,
    ``p @ G.T - c`` gives, per face, the barycentric coordinates b1, b2 (of vertices 1 and 2) and
    the signed distance to the face's plane."""
    v0, e0, e1 = tris[:, 0], tris[:, 1] - tris[:, 0], tris[:, 2] - tris[:, 0]
    n = np.cross(e0, e1)
    n2 = np.einsum("ij,ij->i", n, n)
    degenerate = n2 <= 0
    n2 = np.where(degenerate, 1.0, n2)
    g1 = np.cross(e1, n) / n2[:, None]  # q = b1 e0 + b2 e1  =>  b1 = q . g1, b2 = q . g2
    g2 = np.cross(n, e0) / n2[:, None]
    unit = n / np.sqrt(n2)[:, None]
    G = np.vstack([g1, g2, unit])
    return G, np.einsum("ij,ij->i", G, np.vstack([v0, v0, v0])), degenerate


def _locate(locator, points: np.ndarray, chunk: int = 4096) -> np.ndarray:
    """Index of the face holding each point (see :func:`_face_locator`); -1 where none does."""
    G, c, degenerate = locator
    F = len(degenerate)
    out = np.empty(len(points), dtype=np.int64)
    for start in range(0, len(points), chunk):
        X = points[start:start + chunk] @ G.T - c
        b1, b2, h = X[:, :F], X[:, F:2 * F], X[:, 2 * F:]
        score = np.minimum(np.minimum(b1, b2), 1.0 - b1 - b2)
        score[(np.abs(h) > _PLANE_TOL) | degenerate] = -np.inf
        best = score.argmax(axis=1)
        ok = np.isfinite(score[np.arange(len(best)), best])
        out[start:start + chunk] = np.where(ok, best, -1)
    return out


def _import_pybullet():
    try:
        import pybullet
    except ImportError as exc:
        raise ImportError(
            "the 'pybullet' ray-casting backend needs pybullet, a test extra: pip install 'radsim[test]' "
            "(or pip install pybullet); the default backend 'embree' does not"
        ) from exc
    return pybullet


class PybulletCaster(RayCaster):
    """Bullet ray caster; see the module docstring. ``body_faces``: most static triangles per body."""

    backend = "pybullet"

    def __init__(self, scene: TriangleScene, body_faces: int = 256):
        super().__init__(scene)
        self._p = p = _import_pybullet()
        self._client = p.connect(p.DIRECT)
        lo, hi = scene.static_bounds()
        self._shift = 0.5 * (lo + hi)
        self._static_radius = 0.5 * float(np.linalg.norm(hi - lo))
        body_object = {}  # Bullet body id -> object index
        self._body_faces = {}  # Bullet body id -> (face indices in its mesh, face locator)
        static_tris = scene.static_vertices[scene.static_faces] - self._shift
        for obj in np.unique(scene.static_face_object):
            faces = np.flatnonzero(scene.static_face_object == obj)
            if len(faces) > body_faces:  # spatially coherent pieces: sort along the longest axis
                centroid = static_tris[faces].mean(axis=1)
                axis = np.ptp(centroid, axis=0).argmax()
                faces = faces[np.argsort(centroid[:, axis], kind="stable")]
            for start in range(0, len(faces), body_faces):
                piece = faces[start:start + body_faces]
                used, local = np.unique(scene.static_faces[piece], return_inverse=True)
                body = self._mesh_body(scene.static_vertices[used] - self._shift, local.reshape(-1, 3))
                body_object[body] = int(obj)
                self._body_faces[body] = (piece, _face_locator(static_tris[piece]))
        self._actor_bodies = []
        for k, actor in enumerate(scene.actors):
            body = self._mesh_body(actor.vertices, actor.faces)
            body_object[body] = actor.object_index
            self._body_faces[body] = (np.arange(len(actor.faces)), _face_locator(actor.vertices[actor.faces]))
            self._actor_bodies.append(body)
        self._actor_of_body = {b: k for k, b in enumerate(self._actor_bodies)}
        n_ids = max(body_object, default=-1) + 2  # lookup tables indexed by body id + 1 (miss -> 0)
        self._object_lut = np.full(n_ids, -1, dtype=np.int64)
        self._actor_lut = np.full(n_ids, -1, dtype=np.int64)
        for body, obj in body_object.items():
            self._object_lut[body + 1] = obj
        for body, k in self._actor_of_body.items():
            self._actor_lut[body + 1] = k
        self._poses_changed()

    def _mesh_body(self, vertices: np.ndarray, faces: np.ndarray) -> int:
        p = self._p
        shape = p.createCollisionShape(p.GEOM_MESH, vertices=vertices.tolist(),
                                       indices=faces.astype(np.int64).ravel().tolist(),
                                       physicsClientId=self._client)
        return p.createMultiBody(baseMass=0, baseCollisionShapeIndex=shape, physicsClientId=self._client)

    def _poses_changed(self) -> None:
        from scipy.spatial.transform import Rotation

        for body, T in zip(self._actor_bodies, self.actor_poses):
            quat = Rotation.from_matrix(T[:3, :3]).as_quat()  # x, y, z, w as Bullet wants
            self._p.resetBasePositionAndOrientation(body, (T[:3, 3] - self._shift).tolist(), quat.tolist(),
                                                    physicsClientId=self._client)

    def _ray_length(self, o_s: np.ndarray, max_range: float) -> np.ndarray:
        """Per-ray segment length: ``max_range``, or (if infinite) far enough to leave everything."""
        if np.isfinite(max_range):
            return np.full(len(o_s), max_range)
        reach = self._static_radius
        for actor, T in zip(self.scene.actors, self.actor_poses):
            c = T[:3, :3] @ actor.center + T[:3, 3] - self._shift
            reach = max(reach, float(np.linalg.norm(c)) + actor.radius)
        return np.linalg.norm(o_s, axis=1) + reach + 1.0

    def _cast(self, o: np.ndarray, d: np.ndarray, max_range: float) -> RayHits:
        n_rays = len(d)
        o_s = o - self._shift
        length = self._ray_length(o_s, max_range)
        to = o_s + d * length[:, None]
        body = np.empty(n_rays, dtype=np.int64)
        pos = np.empty((n_rays, 3))
        nrm = np.empty((n_rays, 3))
        for start in range(0, n_rays, BATCH):
            stop = min(start + BATCH, n_rays)
            res = self._p.rayTestBatch(o_s[start:stop].tolist(), to[start:stop].tolist(),
                                       physicsClientId=self._client)
            if len(res) != stop - start:  # would be Bullet's silent drop; never accept it
                raise RuntimeError(f"rayTestBatch returned {len(res)} results for {stop - start} rays")
            body[start:stop] = [r[0] for r in res]
            pos[start:stop] = [r[3] for r in res]
            nrm[start:stop] = [r[4] for r in res]
        hits = RayHits.misses(n_rays)
        idx = np.flatnonzero(body >= 0)
        t = np.einsum("ij,ij->i", pos[idx] - o_s[idx], d[idx])
        keep = t <= max_range
        idx, t = idx[keep], np.maximum(t[keep], 0.0)
        n = nrm[idx]
        n /= np.linalg.norm(n, axis=1, keepdims=True)
        n = np.where((np.einsum("ij,ij->i", n, d[idx]) > 0)[:, None], -n, n)
        hits.distance[idx] = t
        hits.object_index[idx] = self._object_lut[body[idx] + 1]
        hits.actor[idx] = self._actor_lut[body[idx] + 1]
        hits.normal[idx] = n
        hits.face[idx] = self._faces_of(body[idx], pos[idx])
        return hits

    def _faces_of(self, body: np.ndarray, pos: np.ndarray) -> np.ndarray:
        """Triangle index (within its mesh) of each hit, from its body and Bullet-frame position."""
        face = np.full(len(body), -1, dtype=np.int64)
        order = np.argsort(body, kind="stable")
        bodies, starts = np.unique(body[order], return_index=True)
        for b, rows in zip(bodies, np.split(order, starts[1:])):
            faces, locator = self._body_faces[int(b)]
            p = pos[rows]
            k = self._actor_lut[b + 1]
            if k >= 0:  # actor: into its body frame
                T = self.actor_poses[k]
                p = (p + self._shift - T[:3, 3]) @ T[:3, :3]
            local = _locate(locator, p)
            face[rows] = np.where(local >= 0, faces[np.maximum(local, 0)], -1)
        return face

    def close(self) -> None:
        """Disconnect this caster's Bullet client (also done when the caster is collected)."""
        if getattr(self, "_client", None) is not None:
            try:
                self._p.disconnect(physicsClientId=self._client)
            except Exception:  # already gone
                pass
            self._client = None

    def __del__(self):
        self.close()
