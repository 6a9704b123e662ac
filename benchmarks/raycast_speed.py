"""Ray-casting speed on a representative street: median ms per cast for each backend.

Scene: a 200 m street (ground, two rows of facades, 40 poles and trees, 20 parked cars) and 15
moving actors (cars, cyclists, pedestrians) of a few hundred triangles each, moved every frame.
Rays: a lidar sweep (64 beams x 1029 azimuths from the roof) and a radar frame (121 x 61 rays
over +-60 deg azimuth, +-15 deg elevation from the bumper).

    python benchmarks/raycast_speed.py [--frames 30] [--out benchmarks/results/raycast_speed.md]
"""
from __future__ import annotations

import argparse
import os
import platform
import sys
import time
from pathlib import Path

import numpy as np
import trimesh

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))  # run from a checkout without installing
from radsim.raycast import TriangleScene, make_caster  # noqa: E402
from radsim.raycast.analytic import box_mesh, cylinder_mesh, rectangle_mesh  # noqa: E402
from machine import cpu_model, load_average  # noqa: E402  (benchmarks/machine.py)


def _merge(parts):
    """Concatenate (vertices, faces) meshes."""
    verts, faces, off = [], [], 0
    for v, f in parts:
        verts.append(v)
        faces.append(f + off)
        off += len(v)
    return np.vstack(verts), np.vstack(faces)


def car_mesh():
    """~380 triangles: a subdivided body and cabin (body frame, origin on the ground)."""
    body = trimesh.Trimesh(*box_mesh((4.4, 1.8, 0.8), (0, 0, 0.55))).subdivide().subdivide()
    cabin = trimesh.Trimesh(*box_mesh((2.2, 1.6, 0.6), (-0.3, 0, 1.25))).subdivide().subdivide()
    return _merge([(body.vertices, body.faces), (cabin.vertices, cabin.faces)])


def cyclist_mesh():
    """~300 triangles: a thin bicycle box and a rider cylinder with a head."""
    bike = trimesh.Trimesh(*box_mesh((1.8, 0.15, 1.0), (0, 0, 0.5))).subdivide().subdivide()
    head = trimesh.creation.icosphere(subdivisions=1, radius=0.12)
    return _merge([(bike.vertices, bike.faces), cylinder_mesh(0.2, 0.7, 16, (0, 0, 1.0)),
                   (head.vertices + [0, 0, 1.85], head.faces)])


def pedestrian_mesh():
    """~400 triangles: a body cylinder and a head sphere."""
    head = trimesh.creation.icosphere(subdivisions=2, radius=0.11)
    return _merge([cylinder_mesh(0.22, 1.5, 24), (head.vertices + [0, 0, 1.65], head.faces)])


def street_scene(seed: int = 0):
    """(TriangleScene, actor poses function t -> (15, 4, 4)) for the benchmark street."""  # noqa: D401
    rng = np.random.default_rng(seed)
    parts, objs = [], []

    def add(mesh):
        parts.append(mesh)
        objs.append(np.full(len(mesh[1]), len(objs)))

    add(rectangle_mesh((0, 0, 0), (1, 0, 0), (0, 1, 0), 110.0, 25.0))
    for side in (-1, 1):
        x = -100.0
        while x < 100:
            w = rng.uniform(8, 20)
            h = rng.uniform(8, 20)
            add(box_mesh((w, 10.0, h), (x + w / 2, side * 17.0, h / 2)))
            x += w + rng.uniform(0, 3)
    for k in range(40):
        x, y = rng.uniform(-100, 100), rng.choice([-1, 1]) * 10.5
        if k % 2:  # pole
            add(cylinder_mesh(0.08, 6.0, 16, (x, y, 0)))
        else:  # tree: trunk + crown
            crown = trimesh.creation.icosphere(subdivisions=2, radius=2.0)
            add(_merge([cylinder_mesh(0.2, 3.0, 16, (x, y, 0)), (crown.vertices + [x, y, 4.5], crown.faces)]))
    car_v, car_f = car_mesh()
    for _ in range(20):
        yaw = rng.normal(0, 0.05)
        R = trimesh.transformations.rotation_matrix(yaw, (0, 0, 1))[:3, :3]
        pos = np.array([rng.uniform(-95, 95), rng.choice([-1, 1]) * 7.5, 0.0])
        add((car_v @ R.T + pos, car_f))
    verts, faces = _merge(parts)
    kinds = [car_mesh()] * 8 + [cyclist_mesh()] * 4 + [pedestrian_mesh()] * 3
    actors = [(v, f, len(objs) + k) for k, (v, f) in enumerate(kinds)]
    scene = TriangleScene(verts, faces, np.concatenate(objs), actors=actors)
    # ego drives at 10 m/s in the lane y = -1.75 from x = -60 (see ego_position); 3 cars lead it at
    # its speed, 5 come the other way, cyclists ride the bike lane, pedestrians walk the sidewalks
    x0 = np.concatenate([[-45.0, -25.0, 0.0], rng.uniform(-80, 80, 5), rng.uniform(-80, 80, 7)])
    lane = np.array([-1.75] * 3 + [1.75] * 5 + [-4.5] * 4 + [-9.0, 9.0, 9.0])
    speed = np.array([10.0] * 3 + [-10.0] * 5 + [5.0] * 4 + [1.4, -1.4, 1.4])

    def poses(t: float) -> np.ndarray:
        T = np.tile(np.eye(4), (len(actors), 1, 1))
        T[:, 0, 3] = (x0 + speed * t + 100) % 200 - 100
        T[:, 1, 3] = lane
        T[speed < 0, :2, :2] = [[-1, 0], [0, -1]]  # heading -x
        return T

    return scene, poses


def ego_position(t: float) -> np.ndarray:
    """The ego's rear axle on the ground at time t (10 m/s along +x)."""
    return np.array([-60.0 + 10.0 * t, -1.75, 0.0])


def lidar_rays(n_beams: int = 64, n_azimuth: int = 1029):
    """HDL-64-like directions (elevation -24.9..+2 deg) and its roof origin."""
    el = np.radians(np.linspace(-24.9, 2.0, n_beams))
    az = np.linspace(-np.pi, np.pi, n_azimuth, endpoint=False)
    E, A = np.meshgrid(el, az, indexing="ij")
    d = np.stack([np.cos(E) * np.cos(A), np.cos(E) * np.sin(A), np.sin(E)], axis=-1).reshape(-1, 3)
    return np.array([0.0, 0.0, 1.9]), d


def radar_rays(n_az: int = 121, n_el: int = 61):
    """Radar-like directions (+-60 deg azimuth, +-15 deg elevation) and a bumper origin."""
    az = np.radians(np.linspace(-60, 60, n_az))
    el = np.radians(np.linspace(-15, 15, n_el))
    E, A = np.meshgrid(el, az, indexing="ij")
    d = np.stack([np.cos(E) * np.cos(A), np.cos(E) * np.sin(A), np.sin(E)], axis=-1).reshape(-1, 3)
    return np.array([3.5, 0.0, 0.5]), d


def time_backend(scene, poses, backend, frames, **options):
    """Median ms: build, set_actor_poses + lidar cast, radar cast; and hit fractions."""
    t0 = time.perf_counter()
    caster = make_caster(scene, backend=backend, **options)
    build = time.perf_counter() - t0
    (lo, ld), (ro, rd) = lidar_rays(), radar_rays()
    lidar, radar, pose, rolling, cpu_lidar, cpu_radar = [], [], [], [], [], []
    sweep = np.linspace(0.0, 1.0, len(ld), endpoint=False)[:, None] * [1.0, 0, 0]  # 1 m of travel per sweep
    for k in range(frames + 1):  # frame 0 warms up
        ego = ego_position(0.1 * k)
        t0 = time.perf_counter()
        caster.set_actor_poses(poses(0.1 * k))
        t1, c1 = time.perf_counter(), time.process_time()
        h = caster.cast(lo + ego, ld)
        t2, c2 = time.perf_counter(), time.process_time()
        caster.cast(ro + ego, rd)
        t3, c3 = time.perf_counter(), time.process_time()
        if backend == "embree":  # rolling sweep: one origin per ray
            caster.cast(lo + ego + sweep, ld)
        t4 = time.perf_counter()
        if k:
            pose.append(t1 - t0)
            lidar.append(t2 - t1)
            radar.append(t3 - t2)
            rolling.append(t4 - t3)
            cpu_lidar.append(c2 - c1)
            cpu_radar.append(c3 - c2)
    caster.close()
    ms = lambda x: 1e3 * float(np.median(x))  # noqa: E731
    return {"build": 1e3 * build, "pose": ms(pose), "lidar": ms(lidar), "radar": ms(radar),
            "rolling": ms(rolling) if backend == "embree" else None,
            "cpu_lidar": ms(cpu_lidar), "cpu_radar": ms(cpu_radar),
            "hit": float(h.hit.mean()), "actor_hit": float((h.actor >= 0).mean())}


def bare_embree(scene, frames):
    """Median ms of the raw embreex call alone on the static scene (the floor for any wrapper)."""
    from embreex import rtcore_scene
    from embreex.mesh_construction import TriangleMesh

    emb = rtcore_scene.EmbreeScene(robust=True)
    TriangleMesh(emb, scene.static_vertices.astype(np.float32), scene.static_faces.astype(np.int32))
    lo, ld = lidar_rays()
    o = np.broadcast_to(lo, ld.shape).astype(np.float32)
    d = ld.astype(np.float32)
    emb.run(o[:1], d[:1])
    times = []
    for _ in range(frames):
        t0 = time.perf_counter()
        emb.run(o, d, output=1)
        times.append(time.perf_counter() - t0)
    return 1e3 * float(np.median(times))


def cross_check(scene, poses, t: float = 2.0) -> str:
    """Embree against pybullet on one lidar sweep of the benchmark scene."""
    lo, ld = lidar_rays()
    o = lo + ego_position(t)
    hits = []
    for backend in ("embree", "pybullet"):
        caster = make_caster(scene, backend=backend)
        caster.set_actor_poses(poses(t))
        hits.append(caster.cast(o, ld))
        caster.close()
    a, b = hits
    same = a.object_index == b.object_index
    both = same & a.hit
    dt = np.abs(a.distance[both] - b.distance[both])
    return (f"Embree vs pybullet on one lidar sweep of this scene: object ids agree on {100 * same.mean():.3f} % "
            f"of rays, triangle indices on {100 * np.mean(a.face[both] == b.face[both]):.3f} % of the hits both "
            f"put on the same object; |distance difference| median {np.median(dt):.1e} m, 99.9 % {np.quantile(dt, 0.999):.1e} m, "
            f"max {dt.max():.1e} m.")


def machine() -> str:
    load = ", 1-min load average at start %.1f (other jobs on the machine inflate every figure)" % load_average()
    return f"{os.cpu_count()} cores (nproc), {cpu_model()}, Python {platform.python_version()}, {platform.system()}{load}"


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--frames", type=int, default=30, help="timed frames per backend (pybullet: a fifth)")
    ap.add_argument("--out", default=str(Path(__file__).parent / "results" / "raycast_speed.md"))
    ap.add_argument("--no-pybullet", action="store_true")
    args = ap.parse_args(argv)

    scene, poses = street_scene()
    n_actor_tris = sum(len(a.faces) for a in scene.actors)
    rows = [("embree (actors: body-frame scenes, moved every frame)", time_backend(scene, poses, "embree", args.frames)),
            ("embree, actor_mode='rebuild' (world actor scene rebuilt per frame)",
             time_backend(scene, poses, "embree", args.frames, actor_mode="rebuild")),
            ("embree, static scene only (no actors)",
             time_backend(TriangleScene(scene.static_vertices, scene.static_faces, scene.static_face_object),
                          lambda t: np.zeros((0, 4, 4)), "embree", args.frames))]
    if not args.no_pybullet:
        rows.append(("pybullet (mesh bodies)", time_backend(scene, poses, "pybullet", max(3, args.frames // 5))))
    bare = bare_embree(scene, args.frames)

    lines = [
        "# Ray-casting speed (benchmarks/raycast_speed.py)", "",
        f"Machine: {machine()}.", "",
        f"Scene: {len(scene.static_faces)} static triangles ({len(np.unique(scene.static_face_object))} objects), "
        f"{scene.n_actors} moving actors with {n_actor_tris} triangles in all, moved every frame. "
        f"Lidar: 64 x 1029 = {64 * 1029} rays from one origin; radar: 121 x 61 = {121 * 61} rays. "
        f"Medians over {args.frames} frames (pybullet {max(3, args.frames // 5)}), ms of wall-clock time, and of "
        "this process's CPU time for the two main casts (less sensitive to other jobs on the machine).", "",
        "| backend | build | set poses | lidar cast | radar cast | lidar, one origin per ray "
        "| lidar cast, CPU time | radar cast, CPU time | lidar hit % | on actors % |",
        "|---|---|---|---|---|---|---|---|---|---|",
    ]
    for name, r in rows:
        rolling = "-" if r["rolling"] is None else f"{r['rolling']:.1f}"
        lines.append(f"| {name} | {r['build']:.1f} | {r['pose']:.3f} | {r['lidar']:.1f} | {r['radar']:.2f} "
                     f"| {rolling} | {r['cpu_lidar']:.1f} | {r['cpu_radar']:.2f} "
                     f"| {100 * r['hit']:.1f} | {100 * r['actor_hit']:.1f} |")
    lines += ["", f"Bare embreex `run` on the static scene, same lidar rays, no wrapper: {bare:.1f} ms.", ""]
    if not args.no_pybullet:
        lines += [cross_check(scene, poses), ""]
    text = "\n".join(lines)
    print(text)
    Path(args.out).parent.mkdir(parents=True, exist_ok=True)
    Path(args.out).write_text(text)


if __name__ == "__main__":
    main()
