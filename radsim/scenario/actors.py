"""Moving actors: cars, cyclists and pedestrians on a route, each with its label box and mesh.

Every function takes the actor's parameters as numbers (the builder has drawn them: see
:mod:`radsim.scenario.builder` for the order) and returns what :meth:`SceneBuilder.add_actor`
returns: the actor, or None when it would come too close to the ego or another actor.
"""
from __future__ import annotations

import numpy as np

from . import meshes as M
from .motion import LateralProfile, Route, SpeedProfile, Trajectory
from .world import SceneBuilder

CYCLIST_LENGTH_M, CYCLIST_WIDTH_M = 1.76, 0.6  # a city bicycle with its rider (one Cyclist box)
PEDESTRIAN_FOOTPRINT_M = 0.6  # label box length and width of a walker
PEDALLING_STRIDE_M = 5.0  # one crank turn per ~5 m of travel (gear ratio): the legs' cadence


def add_car(b: SceneBuilder, route: Route, s_start: float, d: float, profile: SpeedProfile, direction: int = 1,
            shifts=(), size=(4.4, 1.8, 1.5)):
    """A car of ``size`` (length, width, height) from station ``s_start`` at lateral offset ``d``;
    ``shifts`` are lane changes ``(s_start, length, d_end)``."""
    length, width, height = size
    traj = Trajectory(route, profile, s_start, LateralProfile(d, list(shifts)), direction)
    return b.add_actor("Car", (length, width, height), traj, M.car_mesh(length, width, height))


def add_cyclist(b: SceneBuilder, route: Route, s_start: float, d: float, profile: SpeedProfile,
                direction: int = 1, height: float = 1.75):
    traj = Trajectory(route, profile, s_start, LateralProfile(d), direction)
    return b.add_actor("Cyclist", (CYCLIST_LENGTH_M, CYCLIST_WIDTH_M, height), traj,
                       M.cyclist_mesh(CYCLIST_LENGTH_M, height), stride=PEDALLING_STRIDE_M)


def add_pedestrian(b: SceneBuilder, route: Route, s_start: float, d: float, profile: SpeedProfile,
                   direction: int = 1, height: float = 1.75):
    traj = Trajectory(route, profile, s_start, LateralProfile(d), direction)
    return b.add_actor("Pedestrian", (PEDESTRIAN_FOOTPRINT_M, PEDESTRIAN_FOOTPRINT_M, height), traj,
                       M.pedestrian_mesh(height), stride=1.45 * height / 1.75)


def add_crossing_pedestrian(b: SceneBuilder, street: Route, s_cross: float, half_width: float, t_start: float,
                            speed: float, from_right: bool = True, height: float = 1.75):
    """A pedestrian who waits at the curb, crosses the street at station ``s_cross`` from
    ``t_start`` at ``speed``, then stops on the other side."""
    side = -1.0 if from_right else 1.0
    p, psi = street.frame_at(np.array([s_cross]), np.array([side * half_width]))
    heading = psi[0] - side * np.pi / 2  # towards the other side
    cross = Route((float(p[0, 0]), float(p[0, 1])), float(heading), [(2 * half_width, 0.0)])
    walk = 2 * half_width / speed
    changes = [(t_start, 0.8, speed), (t_start + 0.4 + walk, 0.8, 0.0)]
    return add_pedestrian(b, cross, 0.0, 0.0, SpeedProfile(0.0, changes), 1, height)


PLACEMENT_TRIES = 8  # fresh draws for an actor the builder refuses (too close to another mover)


def place(draw) -> bool:
    """Add one actor with ``draw()`` (it draws the actor's parameters and returns the builder's
    answer), drawing again while the builder refuses it; False when it was left out after
    :data:`PLACEMENT_TRIES` tries."""
    for _ in range(PLACEMENT_TRIES):
        if draw() is not None:
            return True
    return False


__all__ = ["PLACEMENT_TRIES", "add_car", "add_crossing_pedestrian", "add_cyclist", "add_pedestrian", "place"]
