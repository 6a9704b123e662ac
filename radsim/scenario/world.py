"""A scenario: the ego trajectory, a static scene built once, and moving actors, in continuous time.

Object table: every mesh piece of the scene has an object index. Labelled objects (parked cars,
bicycle racks, parked bicycles, and every moving actor) carry a track id >= 0 and a VoD class;
unlabelled environment (road, sidewalks, facades, poles, trees, guard rails) has track id -1.
Object frames: origin at the box bottom centre, x along the length, y left, z up.
"""
from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from ..frame import STATIC, ObjectStates
from ..sensors.returns import ReflectingPlane
from .clearance import (EGO_CENTER_AHEAD_M, EGO_LENGTH_M, EGO_WIDTH_M, SAMPLE_S, Footprints, footprints,
                        too_close)
from .meshes import PartMesh
from .motion import Trajectory, states_at_times


@dataclass
class Actor:
    """A moving rigid body with a label."""

    track_id: int
    cls: str  # VoD class: Car, Cyclist, Pedestrian
    size: tuple[float, float, float]  # l, w, h of its label box
    trajectory: Trajectory
    mesh: PartMesh
    stride: float = 0.0  # gait: metres per full gait cycle (walkers and pedalling riders); 0 = none


@dataclass
class ObjectTable:
    """One row per object index."""

    track_id: np.ndarray  # (O,) int64, -1 for unlabelled environment
    cls: np.ndarray  # (O,) str, '' for unlabelled
    kind: np.ndarray  # (O,) str: road, sidewalk, facade, pole, tree, guard_rail, car, ...
    size: np.ndarray  # (O, 3) label box l, w, h (0 for unlabelled)
    actor: np.ndarray  # (O,) int64 actor index, -1 for static objects
    T_world_object: np.ndarray  # (O, 4, 4) pose of static objects (identity for actors)


@dataclass
class Scenario:
    """Everything that moves or stands, with exact state at any time."""

    name: str
    seed: int
    duration: float  # s; frames are delivered while t <= duration
    ego: Trajectory
    static_vertices: np.ndarray  # (V, 3) world
    static_faces: np.ndarray  # (F, 3)
    static_face_object: np.ndarray  # (F,) object index
    static_face_material: np.ndarray  # (F,)
    objects: ObjectTable
    actors: list[Actor]
    planes: list[ReflectingPlane] = field(default_factory=list)
    actor_object: np.ndarray = field(default_factory=lambda: np.zeros(0, np.int64))  # (A,) object index
    left_out: dict = field(default_factory=dict)  # actors refused by the clearance check, per group of the spec

    # --- exact states -----------------------------------------------------------------------
    def ego_state(self, t: float):
        return self.ego.state(t)

    def actor_states(self, t: float):
        """Poses (A, 4, 4), velocities (A, 3), angular velocities (A, 3), speeds and stations."""
        return self.actor_states_at([t])[0]

    def actor_states_at(self, times) -> list[tuple]:
        """:meth:`actor_states` at several times (one batched evaluation), one tuple per time."""
        return [(m.T_world_body, m.velocity, m.angular_velocity, m.speed, m.station)
                for m in states_at_times([a.trajectory for a in self.actors], times)]

    def micro_motion(self, speed: np.ndarray, station: np.ndarray):
        """What micro-Doppler needs, per actor, from its speed and distance travelled:
        wheel spin rate (rad/s; rolling without slip, 0 for walkers), gait phase (rad) and gait
        rate (rad/s) of walkers and pedalling riders (NaN / 0 where there is no gait)."""
        radius = np.array([a.mesh.wheel_radius for a in self.actors], dtype=np.float64)
        stride = np.array([a.stride for a in self.actors], dtype=np.float64)
        spin = np.divide(speed, radius, out=np.zeros_like(speed), where=radius > 0)
        has_gait = stride > 0
        safe = np.where(has_gait, stride, 1.0)
        phase = np.where(has_gait, 2 * np.pi * station / safe, np.nan)
        rate = np.where(has_gait, 2 * np.pi * speed / safe, 0.0)
        return spin, phase, rate

    @property
    def labelled(self) -> np.ndarray:
        """Object indices of labelled objects (track id >= 0)."""
        return np.flatnonzero(self.objects.track_id >= 0)

    def object_states(self, t: float, actor_states=None) -> ObjectStates:
        """Exact state of every labelled object (static ones have zero velocity)."""
        idx = self.labelled
        T = self.objects.T_world_object[idx].copy()
        v = np.zeros((len(idx), 3))
        w = np.zeros((len(idx), 3))
        is_actor = self.objects.actor[idx] >= 0
        if is_actor.any():
            Ta, va, wa, _, _ = actor_states if actor_states is not None else self.actor_states(t)
            ai = self.objects.actor[idx[is_actor]]
            T[is_actor], v[is_actor], w[is_actor] = Ta[ai], va[ai], wa[ai]
        return ObjectStates(self.objects.track_id[idx].copy(), self.objects.cls[idx].copy(),
                            self.objects.size[idx].copy(), T, v, w)

    @property
    def instance_of_object(self) -> np.ndarray:
        """radar/lidar instance code per object index: track id, or STATIC for the environment."""
        return np.where(self.objects.track_id >= 0, self.objects.track_id, STATIC)


class SceneBuilder:
    """Collects static pieces and actors, then freezes them into a :class:`Scenario`.

    With the ego trajectory and the duration given, :meth:`add_actor` refuses (returns None) an
    actor whose ground footprint would come within ``clearance.CLEARANCE_M`` of the ego's or of an
    accepted actor's at any time of the scenario (sampled every ``clearance.SAMPLE_S``).
    """

    def __init__(self, ego: Trajectory | None = None, duration: float = 0.0):
        self._ego_footprint = None
        self._footprints: list[Footprints] = []  # of the accepted actors
        if ego is not None:
            self.avoid(ego, duration)
        self._verts, self._faces, self._fobj, self._fmat = [], [], [], []
        self._nverts = 0
        self._rows: list[tuple] = []  # (track_id, cls, kind, size, actor, T)
        self.actors: list[Actor] = []
        self.actor_object: list[int] = []
        self.planes: list[ReflectingPlane] = []
        self._next_track = 0

    def avoid(self, ego: Trajectory, duration: float) -> None:
        """From now on refuse actors that would come too close to ``ego`` (or to each other)."""
        self._times = np.arange(0.0, duration + 1e-9, SAMPLE_S)
        self._ego_footprint = footprints(ego, self._times, EGO_LENGTH_M, EGO_WIDTH_M, EGO_CENTER_AHEAD_M)

    def new_track_id(self) -> int:
        self._next_track += 1
        return self._next_track - 1

    def _row(self, track_id, cls, kind, size, actor, T) -> int:
        self._rows.append((track_id, cls, kind, size, actor, T))
        return len(self._rows) - 1

    def add_static(self, mesh: PartMesh, T_world_object: np.ndarray, kind: str, cls: str = "",
                   size=(0.0, 0.0, 0.0), labelled: bool = False) -> int:
        track = self.new_track_id() if labelled else -1
        obj = self._row(track, cls, kind, tuple(size), -1, T_world_object)
        v = mesh.transformed(T_world_object)
        self._verts.append(v)
        self._faces.append(mesh.faces + self._nverts)
        self._nverts += len(v)
        self._fobj.append(np.full(len(mesh.faces), obj, np.int64))
        self._fmat.append(mesh.material)
        return obj

    def add_triangles(self, vertices, faces, material: int, kind: str) -> int:
        """Unlabelled world-frame triangles (road ribbons, sidewalks)."""
        obj = self._row(-1, "", kind, (0.0, 0.0, 0.0), -1, np.eye(4))
        self._verts.append(np.asarray(vertices, dtype=np.float64))
        self._faces.append(np.asarray(faces) + self._nverts)
        self._nverts += len(vertices)
        self._fobj.append(np.full(len(faces), obj, np.int64))
        self._fmat.append(np.full(len(faces), material, np.int64))
        return obj

    def add_actor(self, cls: str, size, trajectory: Trajectory, mesh: PartMesh, stride: float = 0.0) -> Actor | None:
        """Add a mover; None (nothing added) when it would come too close to the ego or another actor."""
        if self._ego_footprint is not None:
            fp = footprints(trajectory, self._times, float(size[0]), float(size[1]))
            if too_close(fp, [self._ego_footprint] + self._footprints).any():
                return None
            self._footprints.append(fp)
        actor = Actor(self.new_track_id(), cls, tuple(float(x) for x in size), trajectory, mesh, stride)
        obj = self._row(actor.track_id, cls, cls.lower(), actor.size, len(self.actors), np.eye(4))
        self.actors.append(actor)
        self.actor_object.append(obj)
        return actor

    def build(self, name: str, seed: int, duration: float, ego: Trajectory) -> Scenario:
        rows = self._rows
        objects = ObjectTable(
            track_id=np.array([r[0] for r in rows], np.int64),
            cls=np.array([r[1] for r in rows], dtype="<U16"),
            kind=np.array([r[2] for r in rows], dtype="<U16"),
            size=np.array([r[3] for r in rows], np.float64).reshape(-1, 3),
            actor=np.array([r[4] for r in rows], np.int64),
            T_world_object=np.array([r[5] for r in rows], np.float64).reshape(-1, 4, 4),
        )
        return Scenario(name, seed, duration, ego, np.vstack(self._verts), np.vstack(self._faces).astype(np.int64),
                        np.concatenate(self._fobj), np.concatenate(self._fmat), objects, self.actors,
                        self.planes, np.array(self.actor_object, np.int64))
