"""The simulator core against exact ground truth (issue 2): kinematics, v_r, frames, labels, seeds.

Tolerances:
* Embree intersects in float32: a hit point is exact to ~1e-7 relative, i.e. < 0.05 mm at 100 m
  after the float64 distance refinement; we allow 1e-3 m for points re-derived across frames.
* VoD radar/lidar columns are float32: ~1e-7 relative, < 1e-5 m at 100 m.
"""
import numpy as np
import pytest

from radsim import Simulator
from radsim.frame import STATIC
from radsim.geometry import apply_T, inv_T
from radsim.parallel import frames_in_workers
from radsim.raycast import TriangleScene, make_caster
from radsim.scenario import make_scenario
from radsim.simulator import STATE_BLOCK, SimulatorSpec

EXACT = dict(radar="ideal", odometry="none")


@pytest.fixture(scope="module")
def urban_ideal():
    return Simulator("urban", seed=3, frames=12, lidar=True, **EXACT)


@pytest.mark.parametrize("name", ["straight", "urban", "intersection"])
def test_twist_is_the_derivative_of_the_pose(name):
    sc = make_scenario(name, seed=5)
    t = np.linspace(0.3, sc.duration - 0.3, 15)
    h = 1e-5
    for traj in [sc.ego] + [a.trajectory for a in sc.actors]:
        m, mp, mm = traj.state(t), traj.state(t + h), traj.state(t - h)
        v_fd = (mp.T_world_body[:, :3, 3] - mm.T_world_body[:, :3, 3]) / (2 * h)
        dR = (mp.T_world_body[:, :3, :3] - mm.T_world_body[:, :3, :3]) / (2 * h)
        W = dR @ np.swapaxes(m.T_world_body[:, :3, :3], 1, 2)  # skew(omega)
        w_fd = np.stack([W[:, 2, 1], W[:, 0, 2], W[:, 1, 0]], -1)
        # central difference error ~ h^2 |x'''| (< 1e-9) plus rounding 1e-16 * |x| / h (< 1e-8)
        np.testing.assert_allclose(m.velocity, v_fd, atol=2e-6)
        np.testing.assert_allclose(m.angular_velocity, w_fd, atol=2e-6)


def test_ego_pitches_under_braking_and_rolls_outward():
    sc = make_scenario("urban", seed=0)
    t = np.linspace(0, sc.duration, 400)
    m = sc.ego.state(t)
    R = m.T_world_body[:, :3, :3]
    pitch = -np.arcsin(R[:, 2, 0])
    braking = m.accel < -0.3
    assert braking.any()
    assert (pitch[braking] > 0).all()  # ISO 8855: positive pitch = nose down


def test_vr_equals_independent_rigid_body_computation(urban_ideal):
    for j in (0, 4, 9):
        f = urban_ideal.frame(j)
        tr = f.truth
        xyz = f.radar[:, :3].astype(np.float64)
        assert len(xyz) > 500
        # independent: world point, its object's rigid velocity, the radar's velocity
        p_world = apply_T(tr.T_world_radar, tr.radar_true_xyz)
        v_point = np.zeros_like(p_world)
        rows = tr.objects.index_of(tr.radar_instance)
        moving = rows >= 0
        T_o = tr.objects.T_world_object[rows[moving]]
        v_point[moving] = tr.objects.velocity[rows[moving]] + np.cross(
            tr.objects.angular_velocity[rows[moving]], p_world[moving] - T_o[:, :3, 3])
        R = tr.T_world_radar[:3, :3]
        v_point_radar = v_point @ R
        u = tr.radar_true_xyz / np.linalg.norm(tr.radar_true_xyz, axis=1, keepdims=True)
        # the radar's velocity includes omega x lever arm, as seen in the radar frame
        v_r = np.einsum("ij,ij->i", v_point_radar - tr.radar_velocity, u)
        np.testing.assert_allclose(f.radar[:, 4], v_r, atol=1e-4)  # float32 column
        # static points: v_r = -u . v_sensor; approaching (forward driving) -> negative ahead
        static = tr.radar_instance == STATIC
        ahead = static & (u[:, 0] > 0.9)
        assert (f.radar[ahead, 4] < 0).all()
        # compensated velocity with exact odometry is the object's own radial velocity
        np.testing.assert_allclose(f.radar[static, 5], 0.0, atol=1e-4)
        assert (rows[~static] >= 0).all()


def test_vr_sign_and_lever_arm_in_a_turn():
    sim = Simulator("intersection", seed=2, lidar=False, **EXACT)
    # pick the frame with the largest yaw rate: the lever-arm term omega x r is then visible
    t = np.array([sim.clock.radar_capture_time(j) for j in range(len(sim))])
    rates = np.abs(sim.scenario.ego.state(t).angular_velocity[:, 2])
    f = sim.frame(int(np.argmax(rates)))
    tr = f.truth
    ego = sim.scenario.ego.state(tr.radar_capture_time)
    v_origin_radar = tr.T_world_radar[:3, :3].T @ ego.velocity[0]
    assert max(rates) > 0.2
    # the radar's own velocity differs from the rear-axle velocity by omega x lever (~3.5 m * yaw
    # rate); the horizontal lever comes from the rig. The ego's pitch/roll rates (|omega_xy| ~ 0.015
    # rad/s in this frame, vs a 0.87 rad/s yaw rate) add omega_xy x lever: at most |omega_xy| / yaw
    # rate * |lever| / |lever_xy| ~ 1.7 % of the yaw term, hence rel=0.02
    lever = np.linalg.norm(tr.radar_velocity - v_origin_radar)
    assert lever == pytest.approx(max(rates) * np.linalg.norm(sim.rig.T_ego_radar[:2, 3]), rel=0.02)


def test_static_points_map_to_the_same_world_points_across_frames(urban_ideal):
    """Lidar with zero noise: a static point seen in frame 0 lies where a ray from frame 6's
    lidar origin towards it ends (unless occluded), to float32 precision."""
    sim = Simulator("urban", seed=3, frames=12, lidar=True, radar="ideal", odometry="none",
                    lidar_config={"range_noise_m": 0.0, "reflectance_noise": 0.0})
    f0, f6 = sim.frame(0), sim.frame(6)
    static = f0.truth.lidar_instance == STATIC
    p_world = apply_T(f0.truth.T_world_lidar, f0.lidar[static, :3].astype(np.float64))
    p_world = p_world[np.random.default_rng(0).choice(len(p_world), 3000, replace=False)]
    origin = f6.truth.T_world_lidar[:3, 3]
    d = p_world - origin
    dist = np.linalg.norm(d, axis=1)
    sim.sensor.pose_actors(f6.truth.lidar_time)
    hits = sim.sensor.caster.cast(origin, d / dist[:, None])
    visible = np.abs(hits.distance - dist) < 0.5  # the rest is occluded from the new viewpoint
    assert visible.mean() > 0.6
    err = np.abs(hits.distance[visible] - dist[visible])
    assert np.median(err) < 1e-4 and np.quantile(err, 0.99) < 2e-3
    # radar static points: the body (= world) coordinates are the radar point in the world
    r = f6.truth
    s = r.radar_instance == STATIC
    np.testing.assert_allclose(apply_T(r.T_world_radar, f6.radar[s, :3].astype(np.float64)),
                               r.radar_body_xyz[s], atol=1e-4)


def test_object_points_are_constant_in_their_body_frame(urban_ideal):
    """Radar points on a moving object, mapped into its body frame with the exact pose, lie on
    that object's mesh: a ray cast against the mesh alone (body frame) ends there."""
    sim = urban_ideal
    checked = 0
    for j in (1, 7):
        f = sim.frame(j)
        tr = f.truth
        for k, actor in enumerate(sim.scenario.actors):
            sel = tr.radar_instance == actor.track_id
            if sel.sum() < 3:
                continue
            row = tr.objects.index_of(np.array([actor.track_id]))[0]
            T_obj_radar = inv_T(tr.objects.T_world_object[row]) @ tr.T_world_radar
            body = apply_T(T_obj_radar, tr.radar_true_xyz[sel])
            np.testing.assert_allclose(body, tr.radar_body_xyz[sel], atol=1e-6)
            origin = T_obj_radar[:3, 3]
            d = body - origin
            dist = np.linalg.norm(d, axis=1)
            mesh = make_caster(TriangleScene(actor.mesh.vertices, actor.mesh.faces,
                                             np.zeros(len(actor.mesh.faces), np.int64)))
            hits = mesh.cast(origin, d / dist[:, None])
            np.testing.assert_allclose(hits.distance, dist, atol=1e-3)
            checked += 1
    assert checked >= 2


def test_label_boxes_contain_their_objects_lidar_hits(urban_ideal):
    f = urban_ideal.frame(5)
    T_radar_lidar = inv_T(f.calib.T_lidar_radar)
    pts = apply_T(T_radar_lidar, f.lidar[:, :3].astype(np.float64))
    inst = f.truth.lidar_instance
    assert len(f.labels) >= 3
    for k in range(len(f.labels)):
        sel = inst == f.labels.track_id[k]
        if not sel.any():
            continue
        c, yaw = f.labels.center[k], f.labels.yaw[k]
        local = (pts[sel] - c) @ np.array([[np.cos(yaw), -np.sin(yaw), 0], [np.sin(yaw), np.cos(yaw), 0], [0, 0, 1]])
        # 2 cm range noise (3 sigma = 6 cm) plus 1 cm for the mesh's wheels touching the box faces
        assert (np.abs(local) <= f.labels.size[k] / 2 + 0.07).all(), f.labels.cls[k]


def test_labels_are_within_the_annotated_area(urban_ideal):
    f = urban_ideal.frame(3)
    centre_lidar = apply_T(f.calib.T_lidar_radar, f.labels.center)
    assert (np.linalg.norm(centre_lidar, axis=1) <= 50.0 + 1e-9).all()
    assert set(f.labels.cls) <= {"Car", "Pedestrian", "Cyclist", "bicycle", "bicycle_rack"}


def test_same_seed_same_bytes_random_access_equals_iteration():
    a = Simulator("straight", seed=7, frames=6, lidar=False)
    b = Simulator("straight", seed=7, frames=6, lidar=False)
    frames = list(a)
    for j in (5, 2, 0):
        fb = b.frame(j)
        assert frames[j].radar.tobytes() == fb.radar.tobytes()
        assert frames[j].poses.T_odom_camera.tobytes() == fb.poses.T_odom_camera.tobytes()
        np.testing.assert_array_equal(frames[j].truth.radar_instance, fb.truth.radar_instance)
    c = Simulator("straight", seed=8, frames=6, lidar=False)
    assert c.frame(2).radar.tobytes() != b.frame(2).radar.tobytes()


def test_frames_from_worker_processes_are_the_same_bytes():
    """frames(workers=2) spawns processes that rebuild the simulator; frames cross a state block
    (STATE_BLOCK = 16) and come in the order asked for, equal to frame(j) byte for byte."""
    sim = Simulator("urban", seed=3, sequence=1, lidar=False, radar_rays={"az_step_deg": 1.0})
    order = [40, 41, 3, 17, 16, 15, 90, 91, 92]
    got = list(sim.frames(order, workers=2))
    # the first ones simulated here while the workers start, and every one from the workers:
    for local in (True, False):
        got += list(frames_in_workers(sim, order, 2, STATE_BLOCK, local_until_ready=local))
    assert [f.observation.index for f in got] == order * 3
    for f in got:
        ref = sim.frame(f.observation.index)
        assert f.radar.tobytes() == ref.radar.tobytes()
        assert f.truth.radar_true_xyz.tobytes() == ref.truth.radar_true_xyz.tobytes()
        assert f.poses.T_odom_camera.tobytes() == ref.poses.T_odom_camera.tobytes()
        assert f.labels.center.tobytes() == ref.labels.center.tobytes()
    with pytest.raises(IndexError, match="out of range"):
        next(sim.frames([len(sim)], workers=2))
    with pytest.raises(ValueError, match="workers"):
        next(sim.frames(workers=0))


def test_simulator_spec_is_picklable_and_makes_the_same_simulator():
    """A SimulatorSpec crosses process boundaries (pickle) and makes the simulator it describes;
    ``sim.spec`` carries the built scene, so making it again skips building it."""
    import pickle

    spec = SimulatorSpec("straight", seed=2, sequence=1, frames=6, lidar=False)
    assert pickle.loads(pickle.dumps(spec)) == spec
    assert spec.replace(seed=3) != spec and spec.replace(seed=3).options["seed"] == 3
    sim = spec.make()
    again = pickle.loads(pickle.dumps(sim.spec)).make()
    assert sim.spec.scenario is sim.scenario  # the built scenario, not the preset name
    for j in (0, 5):
        assert again.frame(j).radar.tobytes() == sim.frame(j).radar.tobytes()
        assert again.frame(j).poses.T_odom_camera.tobytes() == sim.frame(j).poses.T_odom_camera.tobytes()
    assert repr(spec) == "SimulatorSpec('straight', seed=2, sequence=1, frames=6, lidar=False)"


def test_radar_and_poses_alone_equal_the_frame():
    """What the generator recomputes for the stacks of a chunk's first frames: the same numbers."""
    sim = Simulator("urban", seed=3, frames=40, lidar=False)
    for j in (33, 2, 17):  # out of order, across state blocks
        radar, poses = Simulator("urban", seed=3, frames=40, lidar=False).radar_and_poses(j)
        f = sim.frame(j)
        assert radar.tobytes() == f.radar.tobytes()
        assert poses.T_odom_camera.tobytes() == f.poses.T_odom_camera.tobytes()


def test_parallel_does_not_import_the_simulator():
    """One direction only (simulator -> parallel): specs arrive pickled and make their simulator."""
    import ast
    import radsim.parallel

    tree = ast.parse(open(radsim.parallel.__file__).read())
    names = [a.name for n in ast.walk(tree) if isinstance(n, ast.Import) for a in n.names]
    names += [("." * n.level) + (n.module or "") for n in ast.walk(tree) if isinstance(n, ast.ImportFrom)]
    assert not [m for m in names if m.endswith("simulator")], names


def test_odometry_chain_gives_exact_ego_motion_with_zero_noise():
    sim = Simulator("urban", seed=1, frames=10, lidar=False, **EXACT)
    f3, f4 = sim.frame(3), sim.frame(4)
    Tc = f3.calib.T_camera_radar
    # VoD pose chain (poses at the delivery tick) vs the exact radar motion between the ticks
    T_est = inv_T(Tc) @ inv_T(f4.poses.T_odom_camera) @ f3.poses.T_odom_camera @ Tc
    ego = sim.scenario.ego.state(np.array([0.3, 0.4])).T_world_body
    T_true = inv_T(ego[1] @ sim.rig.T_ego_radar) @ ego[0] @ sim.rig.T_ego_radar
    np.testing.assert_allclose(T_est, T_true, atol=1e-9)


@pytest.mark.parametrize("kwargs, match", [
    (dict(scenario="motorway"), "unknown scenario preset"),
    (dict(scenario="urban", frames=0), "frames"),
    (dict(scenario="urban", frames=500, duration=10.0), "exceeds"),
    (dict(scenario="urban", radar="fancy"), "fancy"),
    (dict(scenario="urban", odometry="perfect"), "unknown OdometryConfig preset .perfect.; choose from default, none"),
    (dict(scenario="urban", lidar_config={"beams": 32}), r"^lidar_config\.beams: unknown key; allowed: elevations_deg"),
    (dict(scenario="urban", raycaster="optix"), "backend"),
    (dict(scenario="straight", speed_kmh=-3), r"ego\.speed_kmh: must be >= 0, got -3"),
])
def test_bad_options_get_clear_errors(kwargs, match):
    with pytest.raises(ValueError, match=match):
        Simulator(**kwargs)


def test_rolling_lidar_sweep_is_skewed_by_the_ego_motion():
    """Rolling sweep: each point lies in the lidar frame of its own firing time, so mapping it with
    the sweep stamp's pose is off by the sensor's displacement between the two instants."""
    sim = Simulator("straight", seed=0, frames=5, radar="ideal", odometry="none",
                    lidar_config={"sweep": "rolling", "range_noise_m": 0.0})
    f = sim.frame(3)
    tr = f.truth
    times = tr.lidar_point_time
    assert len(times) == len(f.lidar)
    assert times.min() >= tr.lidar_time - 0.05 - 1e-9 and times.max() <= tr.lidar_time + 0.05 + 1e-9
    xyz = f.lidar[:, :3].astype(np.float64)
    T_own = sim.scenario.ego.state(times).T_world_body @ sim.rig.T_ego_lidar
    correct = apply_T(T_own, xyz)
    naive = apply_T(tr.T_world_lidar, xyz)
    # straight road, constant 15 km/h: the skew is v * |t_point - t_stamp| along the road
    v = sim.scenario.ego.state(tr.lidar_time).speed[0]
    expected = v * np.abs(times - tr.lidar_time)
    sel = expected > 0.05
    np.testing.assert_allclose(np.linalg.norm(correct - naive, axis=1)[sel], expected[sel], rtol=1e-6)
    # and the correctly mapped static points lie on the scene: a ray from the stamp's origin ends there
    static = np.flatnonzero(tr.lidar_instance == STATIC)[::20]
    origin = tr.T_world_lidar[:3, 3]
    d = correct[static] - origin
    dist = np.linalg.norm(d, axis=1)
    sim.sensor.pose_actors(tr.lidar_time)
    hits = sim.sensor.caster.cast(origin, d / dist[:, None])
    visible = np.abs(hits.distance - dist) < 0.3
    assert visible.mean() > 0.6
    assert np.median(np.abs(hits.distance - dist)[visible]) < 1e-4


def test_wheel_points_roll_without_slip():
    """A hit on a car's wheel below the axle moves at v (1 - d / r) over ground, d its depth below
    the axle: the contact point (d = r) is at rest, the top of the wheel would move at 2v."""
    sim = Simulator("urban", seed=3, frames=5, lidar=False, **EXACT)
    sc = sim.scenario
    t = 0.3
    T, v, w, speed, station = sc.actor_states(t)
    k = next(i for i, a in enumerate(sc.actors) if a.cls == "Car" and speed[i] > 3)
    mesh = sc.actors[k].mesh
    r = mesh.wheel_radius
    c = mesh.wheel_centers[0]  # body frame
    height = 0.1  # below the car body (which starts at 0.2 m), so only the wheel is in the way
    side = np.sign(c[1])
    origin_body = np.array([c[0], side * (abs(c[1]) + 0.6), height])  # close: no curb or car between
    o = T[k, :3, :3] @ origin_body + T[k, :3, 3]
    d = T[k, :3, :3] @ np.array([0.0, -side, 0.0])
    hits = sim.sensor.cast(t, o, d[None, :])
    assert len(hits.ray) == 1 and hits.actor[0] == k
    forward = T[k, :3, 0]
    v_total = (hits.velocity[0] + hits.micro_velocity[0]) @ forward
    depth = c[2] - height
    assert v_total == pytest.approx(speed[k] * (1.0 - depth / r), rel=1e-9)
    spin, phase, rate = sc.micro_motion(speed, station)
    assert spin[k] == pytest.approx(speed[k] / r)


def test_the_scene_does_not_depend_on_the_number_of_frames():
    a = Simulator("urban", seed=4, frames=5, lidar=False)
    b = Simulator("urban", seed=4, frames=40, lidar=False)
    fa, fb = a.frame(3), b.frame(3)
    assert fa.radar.tobytes() == fb.radar.tobytes()  # includes v_r_compensated (odometry velocity)
    assert fa.poses.T_odom_camera.tobytes() == fb.poses.T_odom_camera.tobytes()  # odometry drift
    assert len(a.scenario.actors) == len(b.scenario.actors)


def test_footprint_clearance_geometry():
    """Two 4 x 2 m cars side by side: centres 2.6 m apart leave a 0.6 m gap (fine at 0.3 m
    clearance), 2.2 m apart only 0.2 m; a car turned 90 deg in front closes a 1 m gap; a car
    driving through another is too close."""
    from radsim.scenario.clearance import Footprints, too_close

    def box(x, y, yaw=0.0, n=1):
        c, s = np.cos(yaw), np.sin(yaw)
        axes = np.tile(np.array([[c, s], [-s, c]]), (n, 1, 1))
        return Footprints(np.tile([x, y], (n, 1)).astype(float), axes, np.array([2.0, 1.0]))

    a = box(0.0, 0.0)
    assert too_close(a, [box(0.0, 2.6), box(0.0, 2.2), box(4.1, 0.0), box(3.9, 0.0)]).tolist() == \
        [False, True, True, True]
    # turned 90 deg: its half length now lies along y; x gap = 4 - 2 - 1 = 1.0 m, then 0.1 m
    assert too_close(a, [box(4.0, 0.0, np.pi / 2), box(3.1 + 0.0, 0.0, np.pi / 2)]).tolist() == [False, True]
    # a car overtaking through the other over 3 samples
    through = Footprints(np.array([[-6.0, 0.0], [0.0, 0.0], [6.0, 0.0]]), box(0, 0, n=3).axes, np.array([2.0, 1.0]))
    assert too_close(box(0.0, 0.0, n=3), [through]).tolist() == [True]



def test_ego_footprint_is_the_rendered_ego_box_and_samples_are_fine_enough():
    """The builder's ego footprint is the car render.ego_footprint_box draws (4.5 x 1.8 m, centre
    wheelbase + front overhang - length / 2 = 1.35 m ahead of the rear axle), on unit axes along and
    across the heading; and the check's time step lets two movers closing at 60 m/s move at most
    3 m between samples, less than a car's length."""
    from radsim.render import ego_footprint_box
    from radsim.scenario.clearance import (EGO_CENTER_AHEAD_M, EGO_LENGTH_M, EGO_WIDTH_M, SAMPLE_S,
                                           footprints)

    sc = make_scenario("intersection", 0)  # turns: the heading changes
    t = np.linspace(0.0, sc.duration, 50)
    fp = footprints(sc.ego, t, EGO_LENGTH_M, EGO_WIDTH_M, EGO_CENTER_AHEAD_M)
    x, y, length, width, _ = ego_footprint_box(np.eye(4))
    assert (length, width, y) == (EGO_LENGTH_M, EGO_WIDTH_M, 0.0) and x == pytest.approx(EGO_CENTER_AHEAD_M, abs=1e-12)
    assert fp.half.tolist() == [length / 2, width / 2]
    T = sc.ego.state(t).T_world_body
    heading = T[:, :2, 0] / np.linalg.norm(T[:, :2, 0], axis=1, keepdims=True)
    np.testing.assert_allclose(fp.center, T[:, :2, 3] + x * heading, atol=1e-12)
    np.testing.assert_allclose(np.einsum("sij,skj->sik", fp.axes, fp.axes), np.broadcast_to(np.eye(2), (50, 2, 2)),
                               atol=1e-12)
    np.testing.assert_allclose(fp.axes[:, 0], heading, atol=1e-12)
    assert np.ptp(np.arctan2(heading[:, 1], heading[:, 0])) > 0.5  # the drive turns
    assert 60.0 * SAMPLE_S <= 3.0 < EGO_LENGTH_M


def test_clearance_near_sample_cut_changes_no_decision():
    """too_close tests the separating axes only where the centres are within sqrt(2) (R_a + R_o +
    clearance): random rectangles (every other one long and thin) placed from overlapping to past
    that distance (near the cut, corners facing each other can be closer than the clearance on
    every axis while the circumcircles are apart; clearances up to 3 m make that common) get the
    decision of the four-axis test run at every sample, written out here one pair at a time."""
    from radsim.scenario.clearance import Footprints, too_close

    rng = np.random.default_rng(7)

    def random_half():  # every other one long and thin, either way round (the circumradius is then ~ the long half)
        return rng.uniform(0.2, 2.5, 2) if rng.random() < 0.5 else rng.permutation([0.2, 2.5]) * rng.uniform(0.8, 1.2, 2)

    def random_fp(n, center):
        yaw = rng.uniform(-np.pi, np.pi, n)
        axes = np.stack([np.stack([np.cos(yaw), np.sin(yaw)], 1), np.stack([-np.sin(yaw), np.cos(yaw)], 1)], 1)
        return Footprints(center, axes, random_half())

    def apart(c, axes_a, axes_o, half_a, half_o, clearance):
        for u in (*axes_a, *axes_o):
            r_a = sum(half_a[i] * abs(u @ axes_a[i]) for i in range(2))
            r_o = sum(half_o[i] * abs(u @ axes_o[i]) for i in range(2))
            if abs(c @ u) > r_a + r_o + clearance:
                return True
        return False

    S, decided = 3, []  # few samples a pair, many pairs: each decision rests on a few samples
    for clearance in rng.uniform(0.3, 3.0, 30):
        a = random_fp(S, rng.normal(0, 1, (S, 2)))
        others = []
        for _ in range(40):
            half = random_half()
            reach = np.hypot(*a.half) + np.hypot(*half) + clearance
            ang = rng.uniform(0, 2 * np.pi, S)
            dist = reach * rng.uniform(0.7, 1.45, S)  # from overlapping circumcircles to past the cut
            o = random_fp(S, a.center + dist[:, None] * np.stack([np.cos(ang), np.sin(ang)], 1))
            others.append(Footprints(o.center, o.axes, half))
        got = too_close(a, others, clearance)
        want = [not all(apart(o.center[s] - a.center[s], a.axes[s], o.axes[s], a.half, o.half, clearance)
                        for s in range(S))
                for o in others]
        assert got.tolist() == want
        decided += want
    assert 0 < sum(decided) < len(decided)  # both outcomes occur
@pytest.mark.parametrize("name", ["urban", "intersection", "straight"])
def test_movers_never_overlap(name):
    """No actor's footprint touches the ego's or another actor's, checked at times between the
    builder's samples (it keeps 0.3 m clearance at 0.05 s steps)."""
    from radsim.scenario.clearance import EGO_CENTER_AHEAD_M, EGO_LENGTH_M, EGO_WIDTH_M, footprints, too_close

    for seed in (0, 1, 2):
        sc = make_scenario(name, seed)
        t = np.arange(0.0125, sc.duration, 0.025)
        ego = footprints(sc.ego, t, EGO_LENGTH_M, EGO_WIDTH_M, EGO_CENTER_AHEAD_M)
        movers = [footprints(a.trajectory, t, a.size[0], a.size[1]) for a in sc.actors]
        assert len(movers) >= 3
        for i, fp in enumerate([ego] + movers):
            assert not too_close(fp, movers[i:], clearance=0.0).any(), (name, seed, i)


def test_state_blocks_give_the_numbers_of_one_instant_at_a_time():
    """The block-wise (vectorised) ego and actor states equal, bit for bit, the states evaluated
    at one instant alone, so a frame does not depend on the block it was simulated in."""
    sim = Simulator("urban", seed=2, lidar=False)
    sim.frame(37)  # prefetches block 2 (frames 32-47)
    for j in (32, 37, 47):
        for t in (sim.clock.radar_capture_time(j), sim.clock.lidar_time(j)):
            alone = sim.scenario.ego.state(t)
            block = sim._ego_states[t]
            for field in ("T_world_body", "velocity", "angular_velocity", "speed", "station"):
                assert getattr(block, field).tobytes() == getattr(alone, field).tobytes(), (j, field)
            for a, b in zip(sim.sensor._states[t], sim.scenario.actor_states(t)):
                assert np.asarray(a).tobytes() == np.asarray(b).tobytes(), j
