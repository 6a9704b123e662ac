"""Ray casting against static triangles and rigid moving actors.

::

    from radsim.raycast import TriangleScene, make_caster
    scene = TriangleScene(static_vertices, static_faces, static_face_object,
                          actors=[(verts_body, faces, object_index), ...])
    caster = make_caster(scene)                 # backend="embree" (default) or "pybullet"
    caster.set_actor_poses(T_world_actor)       # (A, 4, 4), once per frame
    hits = caster.cast(origins, directions, max_range=np.inf)
    hits.distance, hits.object_index, hits.normal, hits.face, hits.actor, hits.hit

Backends: ``embree`` (``embreex``, fast, float32 triangle choice with float64 distances) and
``pybullet`` (``rayTestBatch``; an optional test dependency, imported only when asked for).
``radsim.raycast.analytic`` holds exact ray/primitive intersections and small mesh builders.
See ``docs/raycast.md``.
"""
from __future__ import annotations

from .base import Actor, RayCaster, RayHits, TriangleScene, prepare_rays

BACKENDS = ("embree", "pybullet")

__all__ = ["Actor", "BACKENDS", "RayCaster", "RayHits", "TriangleScene", "make_caster", "prepare_rays"]


def make_caster(scene: TriangleScene, backend: str = "embree", **options) -> RayCaster:
    """A ray caster for ``scene``. ``backend``: one of :data:`BACKENDS`; ``options`` go to the
    backend's constructor (``EmbreeCaster(actor_mode=, robust=)``, ``PybulletCaster(body_faces=)``)."""
    if backend == "embree":
        from .embree import EmbreeCaster

        return EmbreeCaster(scene, **options)
    if backend == "pybullet":
        from .pybullet_backend import PybulletCaster

        return PybulletCaster(scene, **options)
    raise ValueError(f"unknown ray-casting backend {backend!r}; choose one of {', '.join(BACKENDS)}")
