"""pybullet backend: Bullet's ``rayTestBatch`` on triangle-mesh bodies.

A second, independent implementation to cross-check Embree against (pybullet is a test extra,
imported only when this backend is asked for). Each caster owns its own ``p.DIRECT`` client.
Static triangles become one mesh body per object index (split into bodies of at most
``static_chunk`` triangles, since Bullet refuses very large meshes), each actor one mesh body moved
with ``resetBasePositionAndOrientation``. Rays go in batches of at most 16383: Bullet's limit is
16384, and a batch of exactly 16384 silently returns one result fewer.

Precision and limits: Bullet is float32 throughout (coordinates are shifted by the static scene
centre as for Embree); the distance is the projection of Bullet's hit position on the ray and the
normal Bullet's world normal, renormalised and oriented against the ray. Bullet reports no
triangle index, so ``hits.face`` is -1 for every hit of this backend. It is slow (~1 M rays/s at
best): for tests, not for simulation.
"""
from __future__ import annotations

import numpy as np

from .base import RayCaster, RayHits, TriangleScene

BATCH = 16383  # rays per rayTestBatch call (see the module docstring)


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
    """Bullet ray caster; see the module docstring. ``static_chunk``: most triangles per body."""

    backend = "pybullet"

    def __init__(self, scene: TriangleScene, static_chunk: int = 65536):
        super().__init__(scene)
        self._p = p = _import_pybullet()
        self._client = p.connect(p.DIRECT)
        lo, hi = scene.static_bounds()
        self._shift = 0.5 * (lo + hi)
        self._static_radius = 0.5 * float(np.linalg.norm(hi - lo))
        body_object = {}  # Bullet body id -> object index
        for obj in np.unique(scene.static_face_object):
            faces = np.flatnonzero(scene.static_face_object == obj)
            for start in range(0, len(faces), static_chunk):
                f = scene.static_faces[faces[start:start + static_chunk]]
                used, local = np.unique(f, return_inverse=True)
                body = self._mesh_body(scene.static_vertices[used] - self._shift, local.reshape(-1, 3))
                body_object[body] = int(obj)
        self._actor_bodies = []
        for k, actor in enumerate(scene.actors):
            body = self._mesh_body(actor.vertices, actor.faces)
            body_object[body] = actor.object_index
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
        return hits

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
