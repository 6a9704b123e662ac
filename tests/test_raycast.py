"""Ray casting: every backend against exact analytic geometry (radsim.raycast.analytic).

Tolerances (derived here, used below)
-------------------------------------
* Float32 triangle choice (Embree; Bullet is float32 throughout). The test scene spans about
  200 m; Embree gets coordinates relative to the scene centre, so |x| <= ~110 m, whose float32
  spacing is ``ulp = 2**-17 m`` (7.6 um). Embree's intersection decides inside/outside from
  products of such coordinates, good to a few ulp; float32 rounding of the direction (relative
  ``2**-24``) moves the ray sideways by ``t * 2**-24`` at distance t. A ray can therefore be put on
  the wrong side of a triangle edge by ``DELTA32 = 8 ulp + t * 2**-23``, and its hit point lies
  within that distance of the true surface (``surface_distance``).
* Bullet (the pybullet wheel is built in double precision) accepts a hit slightly outside a
  triangle: its edge test allows ``cross(v_i - p, v_j - p) . n >= -1e-4 |n|^2`` (n the
  unnormalised triangle normal), i.e. a distance of up to ``1e-4 * |n| / |e| = 1e-4 * h`` beyond
  an edge e, h the triangle's height over it. So a Bullet hit point lies within
  ``BULLET_EDGE * size`` of the surface, size the primitive's largest extent (>= every h).
* Distances. Embree's distance is recomputed in float64 from the hit triangle's plane, so on flat
  faces it matches the analytic one to float64 round-off: ``|dt| <= FLAT_TOL = 1e-9 m`` for all but
  the few rays that float32 put on a neighbouring face at an edge.
* Cylinders are inscribed prisms of ``SEGMENTS`` sides: the facets lie inside the true surface by
  at most the sagitta ``s = r (1 - cos(pi / SEGMENTS))``. A ray crossing the gap (thickness <= s
  along the facet normal) at angle beta to the facet normal travels at most ``s / cos(beta)`` in
  it, and the facet normal is within ``pi / SEGMENTS`` of the true one, so
  ``|dt| <= (s + DELTA32) / cos(alpha + pi / SEGMENTS)`` for true incidence alpha, and facet
  normals agree with the true ones to ``cos(pi / SEGMENTS)``.
* Object ids: rays that disagree are those within DELTA32 of a silhouette edge, or, for a
  cylinder, those crossing only the sliver between the prism and the true surface (a fraction of
  about ``1 - cos(pi / SEGMENTS)`` (0.12 %) of the rays that hit a cylinder). Both together stay
  well under ``ID_MISMATCH = 0.2 %``.
"""
from __future__ import annotations

import numpy as np
import pytest

from radsim.raycast import BACKENDS, RayHits, TriangleScene, make_caster
from radsim.raycast.analytic import Box, Cylinder, Rectangle, cast_primitives, cylinder_chord_error

SEGMENTS = 64
ULP_SCENE = 2.0 ** -17
FLAT_TOL = 1e-9
BULLET_EDGE = 1e-4
ID_MISMATCH = 2e-3
ACTOR_BASE = 100  # object index of actor k is ACTOR_BASE + k


def delta32(t):
    return 8 * ULP_SCENE + np.asarray(t) * 2.0 ** -23


def backend_param():
    """Both backends; pybullet is skipped where it is not installed (it is a test extra)."""
    marks = {"pybullet": pytest.mark.skipif(_no_pybullet(), reason="pybullet not installed")}
    return [pytest.param(b, marks=marks.get(b, ())) for b in BACKENDS]


def _no_pybullet() -> bool:
    try:
        import pybullet  # noqa: F401
    except ImportError:
        return True
    return False


# -- scene ------------------------------------------------------------------------------------
def street_primitives(rng):
    """A ~200 m street: ground, two facade rows, parked boxes and poles (cylinders)."""
    prims = [Rectangle((0.0, 0.0, 0.0), (1, 0, 0), (0, 1, 0), 100.0, 20.0)]
    for side in (-1, 1):  # facades: vertical rectangles facing the street
        for k in range(4):
            prims.append(Rectangle((-75.0 + 50 * k, side * 12.0, 6.0), (1, 0, 0), (0, 0, 1), 24.0, 6.0))
    for _ in range(12):  # parked cars with random yaw
        x, y = rng.uniform(-90, 90), rng.choice([-1, 1]) * rng.uniform(5.5, 8.5)
        prims.append(Box((x, y, 0.75), (4.2, 1.8, 1.5), yaw=rng.uniform(-0.4, 0.4)))
    for _ in range(12):  # poles and trunks
        x, y = rng.uniform(-95, 95), rng.choice([-1, 1]) * rng.uniform(9.5, 11)
        prims.append(Cylinder((x, y, 0.0), rng.uniform(0.08, 0.4), rng.uniform(3, 8), SEGMENTS))
    return prims


def primitives_scene(prims, actors=()):
    """TriangleScene from primitive meshes; primitive i reports object index i."""
    verts, faces, objs, off = [], [], [], 0
    for i, p in enumerate(prims):
        v, f = p.mesh()
        verts.append(v)
        faces.append(f + off)
        objs.append(np.full(len(f), i))
        off += len(v)
    return TriangleScene(np.vstack(verts), np.vstack(faces), np.concatenate(objs), actors=actors)


def sensor_rays(rng, n, single_origin=True):
    """Rays from sensor heights inside the street, mostly hitting something. ``single_origin``:
    True (one origin), False (origins all over the street) or "sweep" (origins along 1.5 m, as a
    rolling lidar sweep)."""
    az = rng.uniform(-np.pi, np.pi, n)
    el = rng.uniform(np.radians(-30), np.radians(15), n)
    d = np.stack([np.cos(el) * np.cos(az), np.cos(el) * np.sin(az), np.sin(el)], axis=1)
    if single_origin == "sweep":
        return np.array([3.0, 0.5, 1.6]) + np.linspace(0, 1.5, n)[:, None] * [1.0, 0.2, 0.0], d
    if single_origin is True:
        return np.array([3.0, 0.5, 1.6]), d
    o = np.stack([rng.uniform(-80, 80, n), rng.uniform(-3, 3, n), rng.uniform(0.5, 2.0, n)], axis=1)
    return o, d


def aim_at(rng, o, d, targets):
    """Point the first ``len(targets)`` rays (in place) at ``targets``."""
    k = len(targets)
    d[:k] = targets - np.broadcast_to(o, d.shape)[:k]
    d[:k] /= np.linalg.norm(d[:k], axis=1, keepdims=True)


@pytest.fixture(scope="module")
def street():
    rng = np.random.default_rng(7)
    prims = street_primitives(rng)
    return prims, primitives_scene(prims)


# -- checks -----------------------------------------------------------------------------------
def extent(prim) -> float:
    """Largest extent of a primitive (bounds the height of any of its mesh triangles)."""
    if isinstance(prim, Box):
        return float(2 * prim.half.max())
    if isinstance(prim, Cylinder):
        return float(max(prim.height, 2 * prim.radius))
    return float(2 * max(prim.half_u, prim.half_v))


def check_against_analytic(hits: RayHits, prims, obj_of_prim, o, d, edge_slack=0.0):
    """Assert ids, distances, surface distances and normals of ``hits`` against the primitives.
    ``edge_slack``: relative edge tolerance of the backend (Bullet's ``BULLET_EDGE``)."""
    o = np.broadcast_to(o, d.shape)
    t_true, i_true, n_true = cast_primitives(prims, o, d)
    obj_true = np.where(i_true >= 0, np.asarray(obj_of_prim)[i_true], -1)
    agree = hits.object_index == obj_true
    assert 1 - agree.mean() <= ID_MISMATCH, f"object ids disagree on {100 * (1 - agree.mean()):.3f} %"
    assert hits.hit.mean() > 0.5  # the scene is really being hit

    both = agree & hits.hit
    p = hits.point(o, d)
    is_cyl = np.array([isinstance(prims[i], Cylinder) for i in i_true[both]])
    surf = np.array([prims[i].surface_distance(p[k:k + 1])[0] for k, i in zip(np.flatnonzero(both), i_true[both])])
    sag = np.array([cylinder_chord_error(prims[i].radius, SEGMENTS) if c else 0.0
                    for i, c in zip(i_true[both], is_cyl)])
    slack = edge_slack * np.array([extent(prims[i]) for i in i_true[both]])
    assert (surf <= sag + slack + delta32(t_true[both])).all(), f"hit point off the surface by {surf.max():.2e} m"

    dt = np.abs(hits.distance[both] - t_true[both])
    flat = ~is_cyl
    assert np.mean(dt[flat] <= FLAT_TOL) >= 1 - ID_MISMATCH, f"flat |dt| p99.9 {np.quantile(dt[flat], 0.999):.2e}"
    cos_a = -np.einsum("ij,ij->i", n_true[both], d[both])
    alpha = np.arccos(np.clip(cos_a, -1, 1))
    steep = is_cyl & (alpha + np.pi / SEGMENTS < np.radians(80))
    bound = (sag + slack + delta32(t_true[both]))[steep] / np.cos(alpha[steep] + np.pi / SEGMENTS)
    assert (dt[steep] <= bound).all(), "cylinder distance beyond the chord-error bound"

    n = hits.normal[hits.hit]
    assert np.allclose(np.linalg.norm(n, axis=1), 1.0, atol=1e-12)
    assert (np.einsum("ij,ij->i", n, d[hits.hit]) <= 0).all()
    assert (hits.normal[~hits.hit] == 0).all()
    cos_n = np.einsum("ij,ij->i", hits.normal[both], n_true[both])
    ok_n = np.where(is_cyl, cos_n >= np.cos(np.pi / SEGMENTS) - 1e-9, cos_n >= 1 - 1e-9)
    assert ok_n.mean() >= 1 - ID_MISMATCH


# -- analytic reference sanity -------------------------------------------------------------------
def test_analytic_primitives_hand_cases():
    o = np.zeros((3, 3))
    d = np.array([[1.0, 0, 0], [0, 1.0, 0], [0, 0, -1.0]])
    t, n = Box((10, 0, 0), (2, 4, 2), yaw=np.pi / 2).intersect(o, d)  # yawed: x extent is 4
    assert t[0] == pytest.approx(8.0) and np.allclose(n[0], [-1, 0, 0]) and np.isinf(t[1:]).all()
    cyl = Cylinder((0, 5, -1), 0.5, 2.0)
    t, n = cyl.intersect(o, d)
    assert t[1] == pytest.approx(4.5) and np.allclose(n[1], [0, -1, 0]) and np.isinf(t[[0, 2]]).all()
    t, n = cyl.intersect(np.array([[0, 5, 3.0]]), np.array([[0, 0, -1.0]]))  # top cap from above
    assert t[0] == pytest.approx(2.0) and np.allclose(n[0], [0, 0, 1])
    rect = Rectangle((0, 0, -2), (1, 0, 0), (0, 1, 0), 1.0, 1.0)
    t, n = rect.intersect(np.array([[0.5, 0.5, 0], [1.5, 0, 0]]), np.array([[0, 0, -1.0]] * 2))
    assert t[0] == pytest.approx(2.0) and np.allclose(n[0], [0, 0, 1]) and np.isinf(t[1])
    assert Box((0, 0, 0), (2, 2, 2)).surface_distance(np.array([[3.0, 0, 0], [0.5, 0, 0]])) == pytest.approx([2, 0.5])


# -- static scene ---------------------------------------------------------------------------------
@pytest.mark.parametrize("backend", backend_param())
@pytest.mark.parametrize("single_origin", [True, False])
def test_static_scene_matches_analytic(street, backend, single_origin):
    prims, scene = street
    rng = np.random.default_rng(1 + single_origin)
    o, d = sensor_rays(rng, 20000, single_origin)
    # aim a third of the rays at poles and cars, where the faceting and the edges are
    targets = [p for p in prims if isinstance(p, (Box, Cylinder))]
    centers = np.array([p.base + [0, 0, p.height / 2] if isinstance(p, Cylinder) else p.center for p in targets])
    aim_at(rng, o, d, centers[rng.integers(0, len(targets), 7000)] + rng.normal(0, 0.5, (7000, 3)))
    hits = make_caster(scene, backend=backend).cast(o, d)
    check_against_analytic(hits, prims, np.arange(len(prims)), o, d, edge_slack=edge_slack(backend))


def edge_slack(backend):
    return BULLET_EDGE if backend == "pybullet" else 0.0


# -- moving actors --------------------------------------------------------------------------------
def actor_poses(rng, n):
    """Random rigid poses near the street: yaw anything, small pitch/roll, lifted off the ground."""
    from scipy.spatial.transform import Rotation

    T = np.tile(np.eye(4), (n, 1, 1))
    T[:, :3, :3] = Rotation.from_euler("zyx", np.stack([rng.uniform(-np.pi, np.pi, n),
                                                       rng.uniform(-0.1, 0.1, n), rng.uniform(-0.1, 0.1, n)], 1)).as_matrix()
    T[:, :3, 3] = np.stack([rng.uniform(-25, 25, n), rng.uniform(-4, 4, n), np.full(n, 1.2)], axis=1)
    return T


@pytest.mark.parametrize("backend,options", [("embree", {}), ("embree", {"actor_mode": "rebuild"})]
                         + [pytest.param("pybullet", {}, marks=pytest.mark.skipif(_no_pybullet(), reason="no pybullet"))])
def test_actors_follow_poses(street, backend, options):
    prims, _ = street
    sizes = [(4.5, 1.9, 1.6), (1.8, 0.6, 1.7), (0.6, 0.6, 1.8), (2.0, 1.0, 1.0)]
    actor_meshes = [Box((0, 0, 0), s).mesh() for s in sizes]
    scene = primitives_scene(prims, actors=[(v, f, ACTOR_BASE + k) for k, (v, f) in enumerate(actor_meshes)])
    caster = make_caster(scene, backend=backend, **options)
    rng = np.random.default_rng(3)
    obj_of = np.concatenate([np.arange(len(prims)), ACTOR_BASE + np.arange(len(sizes))])
    for _ in range(3):
        T = actor_poses(rng, len(sizes))
        caster.set_actor_poses(T)
        boxes = [Box(T[k, :3, 3], s, rotation=T[k, :3, :3]) for k, s in enumerate(sizes)]
        for single in (True, False, "sweep"):
            o, d = sensor_rays(rng, 6000, single)
            aim_at(rng, o, d, T[rng.integers(0, len(sizes), 3000), :3, 3] + rng.normal(0, 1.0, (3000, 3)))
            hits = caster.cast(o, d)
            check_against_analytic(hits, prims + boxes, obj_of, o, d, edge_slack=edge_slack(backend))
            on_actor = hits.object_index >= ACTOR_BASE
            assert on_actor.mean() > 0.2
            assert (hits.actor[on_actor] == hits.object_index[on_actor] - ACTOR_BASE).all()
            assert (hits.actor[~on_actor] == -1).all()


def test_no_actor_poses_means_identity(street):
    prims, _ = street
    scene = primitives_scene(prims, actors=[(*Box((0, 0, 0), (1, 1, 1)).mesh(), ACTOR_BASE)])
    hits = make_caster(scene).cast(np.array([0.0, -5.0, 0.0]), np.array([[0.0, 1.0, 0.0]]))
    assert hits.object_index[0] == ACTOR_BASE and hits.distance[0] == pytest.approx(4.5)


# -- misses, range, determinism -------------------------------------------------------------------
@pytest.mark.parametrize("backend", backend_param())
def test_misses_and_max_range(street, backend):
    prims, scene = street
    caster = make_caster(scene, backend=backend)
    up = np.tile([0.0, 0.0, 1.0], (5, 1))
    hits = caster.cast(np.array([0.0, 0.0, 1.0]), up)  # straight up into the sky
    assert not hits.hit.any() and np.isinf(hits.distance).all()
    assert (hits.object_index == -1).all() and (hits.face == -1).all() and (hits.normal == 0).all()
    assert np.isnan(hits.point(np.zeros(3), up)).all()

    rng = np.random.default_rng(5)
    o, d = sensor_rays(rng, 5000)
    full = caster.cast(o, d)
    for max_range in (5.0, 30.0):
        cut = caster.cast(o, d, max_range=max_range)
        inside = full.distance <= max_range
        assert np.array_equal(cut.hit, inside)
        # same hits; Bullet's segment length changes with the range, so equal to float64 round-off
        assert np.allclose(cut.distance[inside], full.distance[inside], rtol=0, atol=FLAT_TOL)
        assert (cut.object_index[~inside] == -1).all()


@pytest.mark.parametrize("backend", backend_param())
def test_repeated_casts_bitwise_identical(street, backend):
    prims, _ = street
    scene = primitives_scene(prims, actors=[(*Box((0, 0, 0), (4, 2, 1.5)).mesh(), ACTOR_BASE)])
    caster = make_caster(scene, backend=backend)
    caster.set_actor_poses(actor_poses(np.random.default_rng(0), 1))
    o, d = sensor_rays(np.random.default_rng(9), 4000, single_origin=False)
    a, b = caster.cast(o, d), caster.cast(o, d)
    for name in ("distance", "object_index", "normal", "face", "actor"):
        assert getattr(a, name).tobytes() == getattr(b, name).tobytes(), name


def test_instanced_and_rebuild_modes_agree(street):
    prims, _ = street
    scene = primitives_scene(prims, actors=[(*Box((0, 0, 0), s).mesh(), ACTOR_BASE + k)
                                            for k, s in enumerate([(4, 2, 1.5), (1, 1, 1.8)])])
    a, b = make_caster(scene), make_caster(scene, actor_mode="rebuild")
    T = actor_poses(np.random.default_rng(4), 2)
    a.set_actor_poses(T)
    b.set_actor_poses(T)
    o, d = sensor_rays(np.random.default_rng(2), 8000)
    ha, hb = a.cast(o, d), b.cast(o, d)
    assert (ha.object_index == hb.object_index).mean() > 0.999
    same = ha.object_index == hb.object_index
    assert np.allclose(ha.distance[same], hb.distance[same], rtol=0, atol=1e-9)


# -- pybullet batch chunking ----------------------------------------------------------------------
@pytest.mark.skipif(_no_pybullet(), reason="pybullet not installed")
@pytest.mark.parametrize("n", [16383, 16384, 16385])
def test_pybullet_chunk_boundaries_lose_nothing(n):
    """Bullet silently drops a ray from a batch of exactly 16384: every ray must still come back."""
    rect = Rectangle((0, 0, 0), (1, 0, 0), (0, 1, 0), 50.0, 50.0)
    scene = primitives_scene([rect])
    rng = np.random.default_rng(n)
    o = np.stack([rng.uniform(-40, 40, n), rng.uniform(-40, 40, n), np.full(n, 2.0)], axis=1)
    d = np.tile([0.0, 0.0, -1.0], (n, 1))
    o[-1] = [0.0, 0.0, 7.0]  # the last ray is the one a 16384 batch would drop: make it distinct
    hits = make_caster(scene, backend="pybullet").cast(o, d)
    assert len(hits) == n and hits.hit.all()
    assert np.allclose(hits.distance[:-1], 2.0, atol=1e-5) and hits.distance[-1] == pytest.approx(7.0, abs=1e-5)


# -- API errors -----------------------------------------------------------------------------------
def test_bad_inputs_raise_clear_errors(street):
    _, scene = street
    with pytest.raises(ValueError, match="embree, pybullet"):
        make_caster(scene, backend="optix")
    caster = make_caster(scene)
    with pytest.raises(ValueError, match=r"\(0, 4, 4\)"):
        caster.set_actor_poses(np.eye(4)[None])
    with pytest.raises(ValueError, match="origins"):
        caster.cast(np.zeros((2, 3)), np.ones((3, 3)))
    with pytest.raises(ValueError, match="non-zero"):
        caster.cast(np.zeros(3), np.zeros((1, 3)))
    with pytest.raises(ValueError, match="static_face_object"):
        TriangleScene(np.eye(3), [[0, 1, 2]], [0, 1])
    assert len(caster.cast(np.zeros(3), np.zeros((0, 3)))) == 0


@pytest.mark.parametrize("backend", backend_param())
def test_origin_inside_actor_bounding_sphere(backend):
    """A sensor beside a long actor sits inside its bounding sphere (Embree then culls by its box)."""
    ground = Rectangle((0, 0, -1.0), (1, 0, 0), (0, 1, 0), 100.0, 100.0)
    size = (10.0, 0.5, 0.5)
    scene = primitives_scene([ground], actors=[(*Box((0, 0, 0), size).mesh(), ACTOR_BASE)])
    caster = make_caster(scene, backend=backend)
    T = actor_poses(np.random.default_rng(11), 1)
    caster.set_actor_poses(T)
    rng = np.random.default_rng(12)
    o = T[0, :3, 3] + T[0, :3, :3] @ [1.0, 1.0, 0.0]  # 1 m beside the box, 1.5 m inside the sphere
    d = rng.normal(size=(20000, 3))
    d[:, 2] = -np.abs(d[:, 2])  # all around and down: the actor or the ground
    d /= np.linalg.norm(d, axis=1, keepdims=True)
    hits = caster.cast(o, d)
    prims = [ground, Box(T[0, :3, 3], size, rotation=T[0, :3, :3])]
    check_against_analytic(hits, prims, [0, ACTOR_BASE], o, d, edge_slack=edge_slack(backend))
    assert (hits.actor == 0).mean() > 0.05


@pytest.mark.parametrize("backend", backend_param())
def test_face_index_is_the_hit_triangle(street, backend):
    """``face`` names the triangle hit: the hit point lies on it (its plane, inside its edges up to
    the backend's edge tolerance), and its face normal is the reported normal."""
    prims, _ = street
    actor_v, actor_f = Box((0, 0, 0), (4.5, 1.9, 1.6)).mesh()
    scene = primitives_scene(prims, actors=[(actor_v, actor_f, ACTOR_BASE)])
    caster = make_caster(scene, backend=backend)
    T = actor_poses(np.random.default_rng(8), 1)
    caster.set_actor_poses(T)
    o, d = sensor_rays(np.random.default_rng(6), 8000)
    aim_at(np.random.default_rng(6), o, d, T[0, :3, 3] + np.random.default_rng(6).normal(0, 1, (2000, 3)))
    hits = caster.cast(o, d)
    assert (hits.face[~hits.hit] == -1).all() and (hits.face[hits.hit] >= 0).all()
    on_actor = hits.actor == 0
    assert on_actor.sum() > 500
    p = hits.point(o, d)
    tri = np.where(on_actor[:, None, None],
                   (actor_v[actor_f] @ T[0, :3, :3].T + T[0, :3, 3])[np.maximum(hits.face, 0) % len(actor_f)],
                   scene.static_vertices[scene.static_faces][np.maximum(hits.face, 0)])[hits.hit]
    p = p[hits.hit]
    n = np.cross(tri[:, 1] - tri[:, 0], tri[:, 2] - tri[:, 0])
    n /= np.linalg.norm(n, axis=1, keepdims=True)
    assert np.abs(np.einsum("ij,ij->i", p - tri[:, 0], n)).max() <= 1e-6  # on the plane
    assert np.allclose(np.abs(np.einsum("ij,ij->i", n, hits.normal[hits.hit])), 1.0, atol=1e-9)
    # inside: every edge's outward distance <= the edge slack (float32: DELTA32; Bullet: 1e-4 h)
    size = np.linalg.norm(tri - tri.mean(axis=1, keepdims=True), axis=2).max(axis=1)
    tol = delta32(hits.distance[hits.hit]) + edge_slack(backend) * 2 * size
    for i, j in ((0, 1), (1, 2), (2, 0)):
        edge = tri[:, j] - tri[:, i]
        outward = np.cross(edge, n)
        outward /= np.linalg.norm(outward, axis=1, keepdims=True)
        assert (np.einsum("ij,ij->i", p - tri[:, i], outward) <= tol).all()
