"""Radar returns: the geometry half of the radar (ray hits with exact radial velocity).

The simulator casts a fine grid of rays from the radar at its capture time; every hit inside the
field of view becomes a :class:`RadarReturns` row with its exact kinematics. The radar model
(:mod:`radsim.sensors.radar`) turns returns into detections; with the ``ideal`` preset every
return is a detection, unchanged.
"""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np


class Material:
    """Surface material codes carried per triangle and per return (drive RCS and reflectance)."""

    ROAD = 0
    SIDEWALK = 1
    CONCRETE = 2  # curbs, building facades
    GLASS = 3
    METAL = 4  # poles, guard rails, car bodies, bicycle racks
    VEGETATION = 5
    HUMAN = 6
    BICYCLE = 7  # bicycle frame and wheels (metal, thin)

    NAMES = ("road", "sidewalk", "concrete", "glass", "metal", "vegetation", "human", "bicycle")


@dataclass
class RadarReturns:
    """Ray hits inside the radar FoV at one capture instant, in the radar frame.

    Every array has one row per return. ``v_r`` follows VoD: ``(v_point - v_sensor) . u`` with
    ``u`` the unit vector from the radar to the point (negative when approaching).
    """

    xyz: np.ndarray  # (R, 3) exact hit positions, radar frame
    v_r: np.ndarray  # (R,) exact radial velocity, m/s
    instance: np.ndarray  # (R,) track id >= 0, or STATIC (-1) for unlabelled environment
    object_index: np.ndarray  # (R,) row in the world's object table
    material: np.ndarray  # (R,) Material code
    cos_incidence: np.ndarray  # (R,) |n . u| in [0, 1]; 1 = normal incidence
    normal: np.ndarray  # (R, 3) unit surface normal, radar frame, facing the radar
    body_xyz: np.ndarray  # (R, 3) hit in the object's own frame (world frame for STATIC)
    cls: np.ndarray  # (R,) str: VoD class of the hit object ('' for unlabelled environment)
    # Micro-Doppler, computed by the scene from the parts' own motion: the radial velocity that a
    # spinning wheel or a swinging limb adds at this hit on top of the rigid-body v_r (0 elsewhere).
    # The radar model adds it when its micro-Doppler switch is on.
    micro_v_r: np.ndarray  # (R,) m/s
    ray_az_step: float  # azimuth spacing of the ray grid (rad)
    ray_el_step: float  # elevation spacing of the ray grid (rad)
    velocity: np.ndarray | None = None  # (R, 3) rigid-body velocity of each hit point over ground, radar frame

    def __len__(self) -> int:
        return len(self.v_r)

    @property
    def range(self) -> np.ndarray:
        return np.linalg.norm(self.xyz, axis=1)


@dataclass
class ReflectingPlane:
    """A large flat reflector (facade, guard rail, the ground) for multipath ghosts, world frame."""

    point: np.ndarray  # (3,) a point on the plane
    normal: np.ndarray  # (3,) unit normal
    center: np.ndarray  # (3,) centre of the reflecting patch
    half_extent: np.ndarray  # (2,) half extents along ``along`` and along normal x along
    along: np.ndarray  # (3,) unit direction in the plane (horizontal for walls)
    # two-way loss of the double bounce off this surface (dB); None: the radar's ghost_loss_db
    loss_db: float | None = None
