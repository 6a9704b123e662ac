"""The scene as sensors see it: one ray caster over a scenario, and the exact kinematics of hits.

:class:`SceneSensor` builds the caster once per sequence (static scene once, actors moved per
cast), looks up each hit's material, part and object, and computes the exact velocity of every
hit point from rigid-body kinematics, plus the micro-motion of wheels and legs.
"""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from .config import Config, require
from .geometry import apply_T, inv_T, skew, xyz_from_spherical
from .raycast import TriangleScene, make_caster
from .scenario.meshes import PART_LEG_LEFT, PART_LEG_RIGHT, PART_WHEEL
from .scenario.world import Scenario
from .sensors.returns import RadarReturns

LEG_SWING_RAD = 0.35  # pendulum amplitude of a leg about the hip (walking, ~20 deg)


@dataclass
class SceneHits:
    """Hits of one cast (only the rays that hit), world frame."""

    ray: np.ndarray  # (H,) index of the ray
    direction: np.ndarray  # (H, 3) unit direction of the ray
    point: np.ndarray | None  # (H, 3); None when cast with kinematics=False (the lidar needs none)
    distance: np.ndarray  # (H,)
    normal: np.ndarray  # (H, 3) unit, facing the ray
    object_index: np.ndarray  # (H,)
    actor: np.ndarray  # (H,) -1 for static
    material: np.ndarray  # (H,)
    # kinematics (None when cast with kinematics=False):
    velocity: np.ndarray | None  # (H, 3) rigid-body velocity of the hit point
    micro_velocity: np.ndarray | None  # (H, 3) extra velocity of spinning wheels / swinging legs
    body_point: np.ndarray | None  # (H, 3) hit in its object's frame (world frame for unlabelled static)


class SceneSensor:
    """Casts rays into a scenario at a given time and returns :class:`SceneHits`."""

    def __init__(self, scenario: Scenario, backend: str = "embree"):
        self.scenario = sc = scenario
        actors = [(a.mesh.vertices, a.mesh.faces, int(obj)) for a, obj in zip(sc.actors, sc.actor_object)]
        self.caster = make_caster(TriangleScene(sc.static_vertices, sc.static_faces, sc.static_face_object,
                                                actors), backend=backend)
        # per-face lookups over "static faces, then each actor's faces"
        offsets = np.cumsum([0, len(sc.static_faces)] + [len(a.mesh.faces) for a in sc.actors])
        self._face_offset = offsets[:-1]  # [static, actor 0, actor 1, ...]
        self._material = np.concatenate([sc.static_face_material] + [a.mesh.material for a in sc.actors])
        self._part = np.concatenate([np.zeros(len(sc.static_faces), np.int64)] + [a.mesh.part for a in sc.actors])
        self._wheel = np.concatenate([np.full(len(sc.static_faces), -1, np.int64)] + [a.mesh.wheel for a in sc.actors])
        self._hip = np.array([_hip_height(a.mesh) for a in sc.actors] + [0.0])
        W = max([len(a.mesh.wheel_centers) for a in sc.actors] + [1])
        self._wheel_centers = np.zeros((len(sc.actors) + 1, W, 3))
        for i, a in enumerate(sc.actors):
            self._wheel_centers[i, :len(a.mesh.wheel_centers)] = a.mesh.wheel_centers
        self._T_object_world = inv_T(sc.objects.T_world_object)  # static objects never move
        self._instance = sc.instance_of_object
        self._states: dict[float, tuple] = {}  # prefetched actor states by time
        self._extra: dict[float, tuple] = {}  # the latest state evaluated outside them
        self._caster_time = None

    def actor_state(self, t: float):
        """Actor states at ``t``: a lookup for prefetched times, else evaluated (and kept as the
        one extra entry: the lidar, radar and labels of one frame ask for the same instants)."""
        state = self._states.get(t)
        if state is None:
            if t not in self._extra:
                self._extra = {t: self.scenario.actor_states(t)}
            state = self._extra[t]
        return state

    def prefetch_actor_states(self, times) -> None:
        """Evaluate the actor states of several times in one batched call (the radar, lidar and
        pose instants of a block of frames), replacing the prefetched set; later
        :meth:`actor_state` calls at them are lookups."""
        times = list(dict.fromkeys(times))
        self._states = dict(zip(times, self.scenario.actor_states_at(times)))

    def pose_actors(self, t: float):
        """Move the caster's actors to time ``t`` (only when it changed)."""
        state = self.actor_state(t)
        if self._caster_time != t:
            self.caster.set_actor_poses(state[0])
            self._caster_time = t
        return state

    def cast(self, t: float, origins: np.ndarray, directions: np.ndarray, max_range: float = np.inf,
             kinematics: bool = True) -> SceneHits:
        """Cast world-frame rays with the actors posed at time ``t``."""
        T_act, v_act, w_act, speed, station = self.pose_actors(t)
        hits = self.caster.cast(origins, directions, max_range=max_range)
        ray = np.flatnonzero(hits.hit)
        # rows of 2-D arrays are gathered with take: the same elements as fancy indexing, several
        # times faster in numpy 2 (7 vs 50 us for 5000 rows of 3)
        d = directions.take(ray, axis=0)
        o = np.asarray(origins).take(ray, axis=0) if np.ndim(origins) == 2 else np.asarray(origins)
        dist = hits.distance[ray]
        actor = hits.actor[ray]
        gface = self._face_offset[actor + 1] + hits.face[ray]
        obj = hits.object_index[ray]
        normal = hits.normal.take(ray, axis=0)
        if not kinematics:  # the lidar needs distances, normals and materials only
            return SceneHits(ray, d, None, dist, normal, obj, actor, self._material[gface], None, None, None)
        point = o + dist[:, None] * d
        H = len(ray)
        vel = np.zeros((H, 3))
        micro = np.zeros((H, 3))
        body = point.copy()
        objects = self.scenario.objects
        labelled_static = np.flatnonzero((actor < 0) & (objects.track_id[obj] >= 0))
        if len(labelled_static):
            body[labelled_static] = apply_T(self._T_object_world.take(obj[labelled_static], axis=0),
                                            point.take(labelled_static, axis=0))
        on_actor = np.flatnonzero(actor >= 0)
        if len(on_actor):
            a = actor[on_actor]
            Ta = T_act.take(a, axis=0)
            rel = point.take(on_actor, axis=0) - Ta[:, :3, 3]
            vel[on_actor] = v_act.take(a, axis=0) + np.einsum("nij,nj->ni", skew(w_act).take(a, axis=0), rel)  # v + w x rel
            body_on = np.einsum("nji,nj->ni", Ta[:, :3, :3], rel)  # R^T (p - o)
            body[on_actor] = body_on
            spin, phase, rate = self.scenario.micro_motion(speed, station)
            micro[on_actor] = self._micro(a, Ta, body_on, gface[on_actor], spin[a], phase[a], rate[a])
        return SceneHits(ray, d, point, dist, normal, obj, actor, self._material[gface], vel, micro, body)

    def _micro(self, a, Ta, body, gface, spin, phase, phase_rate):
        """World-frame extra velocity of wheel and leg hits (per hit: actor ``a``, its pose, the
        hit in its frame, the face, and the actor's wheel spin, gait phase and gait rate)."""
        part = self._part[gface]
        out_body = np.zeros_like(body)
        wheel = np.flatnonzero(part == PART_WHEEL)
        if len(wheel):
            # rolling without slip: spin about the body y axis; contact point at rest, top at 2v
            centers = self._wheel_centers.reshape(-1, 3)  # (actor, wheel) flattened: rows read with take
            q = body.take(wheel, axis=0) - centers.take(a[wheel] * self._wheel_centers.shape[1]
                                                        + self._wheel[gface[wheel]], axis=0)
            w = spin[wheel]
            out_body[wheel, 0] = w * q[:, 2]  # (0, w, 0) x q
            out_body[wheel, 2] = -w * q[:, 0]
        leg = np.flatnonzero(((part == PART_LEG_LEFT) | (part == PART_LEG_RIGHT)) & np.isfinite(phase))
        if len(leg):
            # each leg a pendulum about the hip, the right one half a cycle behind the left
            ph = phase[leg] + np.where(part[leg] == PART_LEG_RIGHT, np.pi, 0.0)
            swing_rate = LEG_SWING_RAD * np.cos(ph) * phase_rate[leg]  # d/dt of the leg angle
            below_hip = np.clip(self._hip[a[leg]] - body[:, 2][leg], 0.0, None)
            out_body[leg, 0] = swing_rate * below_hip
        return np.einsum("nij,nj->ni", Ta[:, :3, :3], out_body)


@dataclass
class RadarRays(Config):
    """The grid of rays cast from the radar: finer than its resolution cells, covering its field of
    view. The field of view itself is the radar's (``RadarConfig.az_fov_deg`` / ``el_fov_deg``),
    given to :meth:`directions`: one source for both."""

    az_step_deg: float = 0.5  #: deg between rays in azimuth (the ARS548's cell is 1.2 deg)
    el_step_deg: float = 1.0  #: deg between rays in elevation (its cell is 2.3 deg)
    max_range_m: float = 150.0  #: m; rays are cast no farther (nor beyond the radar's range limit)

    def validate(self):
        require(0 < self.az_step_deg <= 5, "az_step_deg", f"must be in (0, 5] deg, got {self.az_step_deg!r}")
        require(0 < self.el_step_deg <= 5, "el_step_deg", f"must be in (0, 5] deg, got {self.el_step_deg!r}")
        require(self.max_range_m > 0, "max_range_m", f"must be > 0, got {self.max_range_m!r}")

    def directions(self, az_fov_deg: float, el_fov_deg: float) -> np.ndarray:
        """(R, 3) unit directions in the radar frame over the half fields of view given (deg)."""
        az = np.deg2rad(np.arange(-az_fov_deg, az_fov_deg + 1e-9, self.az_step_deg))
        el = np.deg2rad(np.arange(-el_fov_deg, el_fov_deg + 1e-9, self.el_step_deg))
        A, E = np.meshgrid(az, el, indexing="ij")
        return xyz_from_spherical(np.ones(A.size), A.ravel(), E.ravel())


def radar_returns(sensor: SceneSensor, t: float, T_world_radar: np.ndarray, v_radar_world: np.ndarray,
                  rays: RadarRays, directions: np.ndarray, max_range: float | None = None) -> RadarReturns:
    """Exact returns of the radar at capture time ``t``; ``v_radar_world`` is the radar's own
    velocity (ego velocity plus the ego's angular velocity times the lever arm). Rays are cast
    to ``max_range`` (default ``rays.max_range_m``)."""
    R = T_world_radar[:3, :3]
    origin = T_world_radar[:3, 3]
    hits = sensor.cast(t, origin, directions @ R.T, max_range=rays.max_range_m if max_range is None else max_range)
    u = hits.direction  # world-frame unit line of sight
    # only actor hits move (static ones have zero velocity and micro-motion)
    on = np.flatnonzero(hits.actor >= 0)
    v_r = -(u @ v_radar_world)
    u_on, v_on = u.take(on, axis=0), hits.velocity.take(on, axis=0)  # (take: see SceneSensor.cast)
    v_r[on] += np.einsum("ij,ij->i", v_on, u_on)
    micro = np.zeros(len(v_r))
    micro[on] = np.einsum("ij,ij->i", hits.micro_velocity.take(on, axis=0), u_on)
    velocity = np.zeros_like(hits.velocity)
    velocity[on] = v_on @ R
    objects = sensor.scenario.objects
    return RadarReturns(
        xyz=hits.distance[:, None] * directions.take(hits.ray, axis=0),
        v_r=v_r,
        instance=sensor._instance[hits.object_index],
        object_index=hits.object_index,
        material=hits.material,
        cos_incidence=np.abs(np.einsum("ij,ij->i", hits.normal, u)),
        normal=hits.normal @ R,
        body_xyz=hits.body_point,
        cls=objects.cls.take(hits.object_index),
        micro_v_r=micro,
        velocity=velocity,
        ray_az_step=np.deg2rad(rays.az_step_deg),
        ray_el_step=np.deg2rad(rays.el_step_deg),
    )


def _hip_height(mesh) -> float:
    legs = (mesh.part == PART_LEG_LEFT) | (mesh.part == PART_LEG_RIGHT)
    if not legs.any():
        return 0.0
    return float(mesh.vertices[np.unique(mesh.faces[legs])][:, 2].max())
