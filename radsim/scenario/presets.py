"""Scenario presets: ``straight``, ``urban`` (default) and ``intersection``.

Each preset is a function ``(seed, duration, **options) -> Scenario``. The seed varies the
placements, the street furniture and the actors; the layout (and the ego's route) follows the
preset. Streets are built along a route centreline with a cross-section (:class:`StreetLayout`:
lanes, parking lanes, raised sidewalks with curbs) and what stands along them (:class:`Streetscape`:
facades behind front yards, open lots, hedges, poles, trees, bollards, parked cars and bicycles,
the road as a reflector), every geometric choice a named parameter (``docs/simulator.md``).
"""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from ..config import Config, ConfigError, require
from ..geometry import make_T
from ..sensors.returns import Material, ReflectingPlane
from . import meshes as M
from .motion import LateralProfile, Route, SpeedProfile, Trajectory
from .world import SceneBuilder, Scenario

KMH = 1.0 / 3.6
EGO_PITCH_GAIN = 0.006  # rad per m/s^2: ~0.35 deg nose-down per 1 m/s^2 of braking (passenger car)
EGO_ROLL_GAIN = 0.008  # rad per m/s^2 of lateral acceleration (outward roll)


@dataclass
class StreetLayout(Config):
    """Cross-section of a street, offsets from the centreline (left +), in m. Defaults: a Dutch
    town street (CROW design guidance for 30-50 km/h streets: lanes 2.75-3.25 m, parking 2.0 m,
    sidewalks 1.8-3 m)."""

    lanes_per_direction: int = 1
    lane_width: float = 3.0
    parking_width: float = 2.0
    sidewalk_width: float = 2.5
    sidewalk_height: float = 0.12

    def validate(self) -> None:
        require(int(self.lanes_per_direction) == self.lanes_per_direction and self.lanes_per_direction >= 1,
                "lanes_per_direction", f"must be an integer >= 1, got {self.lanes_per_direction!r}")
        for name in ("lane_width", "parking_width", "sidewalk_width"):
            require(getattr(self, name) > 0, name, f"must be > 0 (m), got {getattr(self, name)!r}")
        require(self.sidewalk_height >= 0, "sidewalk_height", f"must be >= 0 (m), got {self.sidewalk_height!r}")

    @property
    def road_edge(self) -> float:  # curb offset
        return self.lanes_per_direction * self.lane_width + self.parking_width

    @property
    def facade_offset(self) -> float:
        return self.road_edge + self.sidewalk_width

    def lane_center(self, lane: int) -> float:
        """Lane 0 = nearest the centre on the right side (d < 0); negative lanes are oncoming."""
        if lane >= 0:
            return -(lane + 0.5) * self.lane_width
        return (-lane - 0.5) * self.lane_width

    @property
    def parking_center(self) -> float:
        return self.lanes_per_direction * self.lane_width + self.parking_width / 2


def _ribbon(route: Route, s0: float, s1: float, d_inner: float, d_outer: float, z_inner: float,
            z_outer: float, step: float = 3.0):
    """Triangulated strip between two offsets along the route (road surface, sidewalk, curb face)."""
    s = np.linspace(s0, s1, max(2, int(np.ceil((s1 - s0) / step)) + 1))
    a, _ = route.frame_at(s, np.full_like(s, d_inner))
    b, _ = route.frame_at(s, np.full_like(s, d_outer))
    n = len(s)
    v = np.vstack([np.column_stack([a, np.full(n, z_inner)]), np.column_stack([b, np.full(n, z_outer)])])
    i = np.arange(n - 1)
    f = np.concatenate([np.stack([i, i + n, i + 1], -1), np.stack([i + 1, i + n, i + n + 1], -1)])
    return v, f


def _pose(route: Route, s: float, d: float, yaw_offset: float = 0.0, z: float = 0.0) -> np.ndarray:
    p, psi = route.frame_at(np.array([s]), np.array([d]))
    yaw = psi[0] + yaw_offset
    c, sn = np.cos(yaw), np.sin(yaw)
    return make_T(np.array([[c, -sn, 0.0], [sn, c, 0.0], [0.0, 0.0, 1.0]]), [p[0, 0], p[0, 1], z])


@dataclass
class Streetscape(Config):
    """What stands along a street: buildings, open lots and street furniture (lengths in m).

    Ranges are ``(low, high)`` of a uniform draw per item. The defaults describe a Dutch town
    street (Delft, where View-of-Delft was recorded): blocks of houses behind front yards, with
    open lots (squares, lawns, canal banks, side yards) through which the next row of buildings
    is seen far off, trees and lamp posts along the curb, bollards, parked bicycles.

    The block, pole, tree, rack and parked-car fields are drawn from the scene's own stream, in the
    order the street always drew them: changing one of them re-draws the rest of the street and
    the actors. Setbacks, open lots, hedges, bollards and the road bounce come from a stream of
    their own (:func:`streetscape_rng`) and leave everything else in place.
    """

    block_length_m: tuple = (8.0, 25.0)  #: facade blocks along the street
    block_gap_m: tuple = (0.0, 4.0)  #: gaps between blocks
    facade_height_m: tuple = (6.0, 18.0)
    glass_fraction: float = 0.25  #: share of glass facades (the rest concrete / brick)
    setback_m: tuple = (0.0, 10.0)  #: front yard between the sidewalk and the facade
    open_lot_fraction: float = 0.45  #: share of blocks left open (square, lawn, canal, side yard)
    backdrop_setback_m: tuple = (25.0, 60.0)  #: how far behind an open lot the next buildings stand
    hedge_fraction: float = 0.45  #: share of front yards (setback >= 1.5 m) with a hedge along the sidewalk
    hedge_height_m: tuple = (0.8, 1.6)
    pole_spacing_m: tuple = (15.0, 30.0)  #: lamp posts near the curb
    pole_height_m: tuple = (4.0, 7.0)
    tree_spacing_m: tuple = (10.0, 20.0)  #: street trees on the sidewalk
    tree_fraction: float = 0.7  #: share of tree positions planted
    bollard_spacing_m: tuple = (5.0, 15.0)  #: metal bollards / sign posts at the curb ((0, 0): none)
    bicycle_racks_per_side: tuple = (0, 3)  #: racks with parked bicycles (integers, high exclusive)
    parked_fraction: float | None = None  #: share of parking slots taken (None: the preset's own)
    ground_bounce_loss_db: float | None = 24.0  #: two-way loss of the road-bounce multipath (None: none)

    def validate(self) -> None:
        for name in ("block_length_m", "block_gap_m", "facade_height_m", "setback_m", "backdrop_setback_m",
                     "hedge_height_m", "pole_spacing_m", "pole_height_m", "tree_spacing_m", "bollard_spacing_m",
                     "bicycle_racks_per_side"):
            value = tuple(getattr(self, name))
            require(len(value) == 2 and 0 <= value[0] <= value[1], name,
                    f"must be (low, high) with 0 <= low <= high, got {value!r}")
        for name in ("glass_fraction", "open_lot_fraction", "hedge_fraction", "tree_fraction", "parked_fraction"):
            v = getattr(self, name)
            require(v is None or 0 <= v <= 1, name, f"must be in [0, 1], got {v!r}")
        for name in ("block_length_m", "pole_spacing_m", "tree_spacing_m"):
            require(getattr(self, name)[0] > 0, name, f"must be longer than 0 m, got {getattr(self, name)!r}")
        require(self.bicycle_racks_per_side[1] >= 1, "bicycle_racks_per_side",
                f"high is exclusive and must be >= 1, got {self.bicycle_racks_per_side!r}")


def build_street(b: SceneBuilder, rng: np.random.Generator, route: Route, s0: float, s1: float,
                 layout: StreetLayout, gaps=(), parked_density: float = 0.5, guard_rail: bool = False,
                 scape: Streetscape | None = None, extra_rng: np.random.Generator | None = None):
    """Static scene along ``route`` from station ``s0`` to ``s1``; ``gaps`` are (sa, sb) station
    intervals (junctions) left free of sidewalks, facades and furniture.

    ``rng`` draws what the original street had (blocks, poles, trees, parked cars, racks) in an
    unchanged order; ``extra_rng`` draws everything a :class:`Streetscape` adds (setbacks, open
    lots, hedges, bollards), so adding those leaves the rest of the scene as it was.
    """
    scape = scape or Streetscape()
    if scape.parked_fraction is not None:
        parked_density = scape.parked_fraction
    rx = extra_rng if extra_rng is not None else np.random.default_rng(0)
    edge, fac = layout.road_edge, layout.facade_offset
    h = layout.sidewalk_height
    b.add_triangles(*_ribbon(route, s0, s1, -edge, edge, 0.0, 0.0), Material.ROAD, "road")

    def free(s, margin=0.0):
        return all(not (sa - margin <= s <= sb + margin) for sa, sb in gaps)

    # sidewalk stretches between gaps
    cuts = [s0] + [x for g in sorted(gaps) for x in g] + [s1]
    for sa, sb in zip(cuts[0::2], cuts[1::2]):
        if sb - sa < 1.0:
            continue
        for side in (-1, 1):
            d_in, d_out = side * edge, side * (fac + 2.0)
            b.add_triangles(*_ribbon(route, sa, sb, d_in, d_out, h, h), Material.SIDEWALK, "sidewalk")
            b.add_triangles(*_ribbon(route, sa, sb, d_in, d_in, 0.0, h, step=3.0), Material.CONCRETE, "curb")
    for side in (-1, 1):
        # facade blocks with small gaps, concrete or glass; some blocks are open lots with the
        # next buildings far behind, some front yards have a hedge
        s = s0 + rng.uniform(0, 5)
        while s < s1:
            length = rng.uniform(*scape.block_length_m)
            mid = s + length / 2
            if free(s, 1.0) and free(s + length, 1.0) and free(mid):
                height = rng.uniform(*scape.facade_height_m)
                mat = Material.GLASS if rng.random() < scape.glass_fraction else Material.CONCRETE
                open_lot = rx.random() < scape.open_lot_fraction
                offset = fac + rx.uniform(*scape.setback_m)
                if open_lot:
                    offset += rx.uniform(*scape.backdrop_setback_m)
                elif offset - fac >= 1.5 and rx.random() < scape.hedge_fraction:
                    hh = rx.uniform(*scape.hedge_height_m)
                    T_h = _pose(route, mid, side * (fac + 0.5), z=h)
                    b.add_static(M.PartMesh.build([(M.box((length, 0.8, hh), (0, 0, hh / 2)), Material.VEGETATION,
                                                    M.PART_BODY)]), T_h, "hedge")
                _facade(b, route, mid, side, offset, length, height, mat)
            s += length + rng.uniform(*scape.block_gap_m)
        # poles near the curb, trees on the sidewalk
        s = s0 + rng.uniform(0, 10)
        while s < s1:
            if free(s, 2.0):
                T = _pose(route, s, side * (edge + 0.5))
                hgt = rng.uniform(*scape.pole_height_m)
                b.add_static(M.PartMesh.build([(M.cylinder(0.08, hgt, (0, 0, hgt / 2 + h), segments=10),
                                                 Material.METAL, M.PART_BODY)]), T, "pole")
            s += rng.uniform(*scape.pole_spacing_m)
        s = s0 + rng.uniform(0, 12)
        while s < s1:
            if free(s, 3.0) and rng.random() < scape.tree_fraction:
                T = _pose(route, s, side * (edge + 1.8))
                trunk = rng.uniform(2.0, 3.0)
                crown = rng.uniform(2.0, 4.0)
                mesh = M.PartMesh.build([
                    (M.cylinder(0.15, trunk, (0, 0, trunk / 2 + h), segments=8), Material.VEGETATION, M.PART_BODY),
                    (M.box((crown, crown, crown), (0, 0, trunk + h + crown / 2), yaw=rng.uniform(0, 1)),
                     Material.VEGETATION, M.PART_BODY)])
                b.add_static(mesh, T, "tree")
            s += rng.uniform(*scape.tree_spacing_m)
        if scape.bollard_spacing_m[1] > 0:  # bollards and sign posts at the curb
            s = s0 + rx.uniform(0, scape.bollard_spacing_m[1])
            while s < s1:
                if free(s, 2.0):
                    T = _pose(route, s, side * (edge + 0.25))
                    b.add_static(M.PartMesh.build([(M.cylinder(0.06, 1.0, (0, 0, 0.5 + h), segments=8),
                                                    Material.METAL, M.PART_BODY)]), T, "bollard")
                s += max(rx.uniform(*scape.bollard_spacing_m), 0.5)
        # parked cars in the parking lane (labelled Car, static)
        s = s0 + rng.uniform(0, 6)
        while s < s1:
            length = rng.uniform(3.8, 4.8)
            if free(s, 4.0) and rng.random() < parked_density:
                width, height = rng.uniform(1.7, 1.9), rng.uniform(1.4, 1.7)
                T = _pose(route, s, side * layout.parking_center, yaw_offset=0.0 if rng.random() < 0.8 else np.pi)
                b.add_static(M.car_mesh(length, width, height), T, "car", cls="Car",
                             size=(length, width, height), labelled=True)
            s += length + rng.uniform(0.8, 6.0)
        # a bicycle rack with parked bicycles, sometimes
        for _ in range(rng.integers(*scape.bicycle_racks_per_side)):
            s = rng.uniform(s0, s1)
            if not free(s, 5.0):
                continue
            rack_len = rng.uniform(2.0, 4.0)
            d_rack = side * (edge + 1.0)
            T = _pose(route, s, d_rack)
            b.add_static(M.bicycle_rack_mesh(rack_len), T, "bicycle_rack", cls="bicycle_rack",
                         size=(rack_len, 0.6, 0.8), labelled=True)
            for x in np.arange(-rack_len / 2 + 0.3, rack_len / 2, 0.6):
                if rng.random() < 0.6:
                    Tb = _pose(route, s + x, d_rack, yaw_offset=np.pi / 2)
                    Tb[2, 3] = h
                    b.add_static(M.bicycle_mesh(), Tb, "bicycle", cls="bicycle", size=(1.76, 0.6, 1.1),
                                 labelled=True)
    if guard_rail:  # a 40 m railing along the right curb (bridge-like), a strong radar reflector
        sa = rng.uniform(s0 + 20, max(s0 + 21, s1 - 60))
        if free(sa) and free(sa + 40):
            T = _pose(route, sa + 20, -(edge + 0.25), z=h)
            mesh = M.PartMesh.build([(M.box((40.0, 0.08, 0.35), (0, 0, 0.75)), Material.METAL, M.PART_BODY)] +
                                    [(M.box((0.1, 0.1, 0.9), (x, 0, 0.45)), Material.METAL, M.PART_BODY)
                                     for x in np.arange(-20, 20.1, 2.5)])
            b.add_static(mesh, T, "guard_rail")
            b.planes.append(ReflectingPlane(point=T[:3, 3] + 0.04 * T[:3, 1], normal=T[:3, 1].copy(),
                                            center=T[:3, 3] + np.array([0, 0, 0.75]),
                                            half_extent=np.array([20.0, 0.175]), along=T[:3, 0].copy()))


def add_ground_reflection(b: SceneBuilder, scape: Streetscape, extent_m: float = 2000.0) -> None:
    """The road as a reflector: a horizontal plane at z = 0 whose double bounce mirrors every
    target under the road (the image-source ghost at negative elevation), ``scape.ground_bounce_loss_db``."""
    if scape.ground_bounce_loss_db is None:
        return
    b.planes.append(ReflectingPlane(point=np.zeros(3), normal=np.array([0.0, 0.0, 1.0]), center=np.zeros(3),
                                    half_extent=np.array([extent_m, extent_m]), along=np.array([1.0, 0.0, 0.0]),
                                    loss_db=float(scape.ground_bounce_loss_db)))


def _facade(b: SceneBuilder, route: Route, mid: float, side: int, offset: float, length: float, height: float,
            mat: int) -> None:
    """A building block of ``length`` x 1 m x ``height`` whose street face is ``offset`` from the
    centreline on ``side``, at station ``mid``; its face is a reflecting plane for ghosts."""
    T = _pose(route, mid, side * (offset + 0.5))
    mesh = M.PartMesh.build([(M.box((length, 1.0, height), (0, 0, height / 2)), mat, M.PART_BODY)])
    b.add_static(mesh, T, "facade")
    normal = -side * T[:3, 1]  # facing the street
    b.planes.append(ReflectingPlane(point=T[:3, 3] + normal * 0.5, normal=normal,
                                    center=T[:3, 3] + normal * 0.5 + np.array([0, 0, height / 2]),
                                    half_extent=np.array([length / 2, height / 2]), along=T[:3, 0].copy()))


# --- actors ---------------------------------------------------------------------------------

def _car_size(rng):
    return rng.uniform(3.9, 4.9), rng.uniform(1.7, 1.95), rng.uniform(1.4, 1.7)


def add_car(b, rng, route, s_start, lane_d, speed, direction=1, changes=(), shifts=()):
    l, w, h = _car_size(rng)
    traj = Trajectory(route, SpeedProfile(speed, list(changes)), s_start,
                      LateralProfile(lane_d, list(shifts)), direction)
    return b.add_actor("Car", (l, w, h), traj, M.car_mesh(l, w, h))


def add_cyclist(b, rng, route, s_start, d, speed, direction=1):
    traj = Trajectory(route, SpeedProfile(speed), s_start, LateralProfile(d), direction)
    h = rng.uniform(1.65, 1.85)
    # pedalling: one crank turn per ~5 m of travel (gear ratio), legs move at that cadence
    return b.add_actor("Cyclist", (1.76, 0.6, h), traj, M.cyclist_mesh(1.76, h), stride=5.0)


def add_pedestrian(b, rng, route, s_start, d, speed, direction=1, changes=()):
    h = rng.uniform(1.55, 1.9)
    traj = Trajectory(route, SpeedProfile(speed, list(changes)), s_start, LateralProfile(d), direction)
    return b.add_actor("Pedestrian", (0.6, 0.6, h), traj, M.pedestrian_mesh(h), stride=1.45 * h / 1.75)


def add_crossing_pedestrian(b, rng, street: Route, s_cross: float, half_width: float, t_start: float,
                            speed: float, from_right: bool = True):
    """A pedestrian who waits at the curb, crosses the street at station ``s_cross``, then stops."""
    side = -1.0 if from_right else 1.0
    p, psi = street.frame_at(np.array([s_cross]), np.array([side * half_width]))
    heading = psi[0] - side * np.pi / 2  # towards the other side
    cross = Route((float(p[0, 0]), float(p[0, 1])), float(heading), [(2 * half_width, 0.0)])
    walk = 2 * half_width / speed
    changes = [(t_start, 0.8, speed), (t_start + 0.4 + walk, 0.8, 0.0)]
    return add_pedestrian(b, rng, cross, 0.0, 0.0, 0.0, 1, changes)


PLACEMENT_TRIES = 8  # fresh draws for an actor the builder refuses (too close to another mover)


def _place(draw) -> None:
    """Add one actor with ``draw()`` (it draws the actor's parameters and returns the builder's
    answer), drawing again while the builder refuses it; after PLACEMENT_TRIES it is left out."""
    for _ in range(PLACEMENT_TRIES):
        if draw() is not None:
            return


def _populate_street(b, rng, route, layout, s_lo, s_hi, ego_s, duration, n_same, n_oncoming, n_cyc, n_ped,
                     ego_speed, lane_changes=0):
    """Mixed traffic on one street."""
    lanes = layout.lanes_per_direction
    def same_direction():
        nonlocal lane_changes  # the lane changes still to hand out
        lane = int(rng.integers(0, lanes))
        s = ego_s + rng.choice([-1, 1]) * rng.uniform(12, 70)
        shifts = []
        change = bool(lane_changes and lanes > 1 and rng.random() < 0.6)
        if change:
            s_lc = s + rng.uniform(10, 60)
            shifts = [(s_lc, rng.uniform(30, 50), layout.lane_center(1 - lane))]
        car = add_car(b, rng, route, s, layout.lane_center(lane), ego_speed * rng.uniform(0.8, 1.25), 1, shifts=shifts)
        if car is not None and change:
            lane_changes -= 1
        return car

    def oncoming():
        lane = -int(rng.integers(1, lanes + 1))
        return add_car(b, rng, route, rng.uniform(ego_s + 30, s_hi), layout.lane_center(lane),
                       rng.uniform(20, 40) * KMH, -1)

    def cyclist():
        d = -(lanes * layout.lane_width - 0.8)
        direction = 1 if rng.random() < 0.6 else -1
        return add_cyclist(b, rng, route, rng.uniform(ego_s - 20, ego_s + 80), d * direction, rng.uniform(3.5, 6.0),
                           direction)

    sw = layout.road_edge + layout.sidewalk_width / 2

    def pedestrian():
        if rng.random() < 0.35:
            return add_crossing_pedestrian(b, rng, route, rng.uniform(ego_s + 15, ego_s + 120), layout.road_edge + 0.5,
                                           rng.uniform(0.0, max(0.1, duration - 4)), rng.uniform(1.1, 1.6),
                                           bool(rng.random() < 0.5))
        side = rng.choice([-1.0, 1.0])
        return add_pedestrian(b, rng, route, rng.uniform(ego_s - 10, ego_s + 100), side * sw + rng.uniform(-1, 1),
                              rng.uniform(1.0, 1.6), int(rng.choice([-1, 1])))

    for draw, count in ((same_direction, n_same), (oncoming, n_oncoming), (cyclist, n_cyc), (pedestrian, n_ped)):
        for _ in range(count):
            _place(draw)


def _ego(route, profile, s_start, d):
    return Trajectory(route, profile, s_start, LateralProfile(d), 1, EGO_PITCH_GAIN, EGO_ROLL_GAIN)


# --- presets --------------------------------------------------------------------------------

def scenario_rng(seed: int, sequence: int) -> np.random.Generator:
    """The scene's own random stream: ``spawn_key=(sequence, 0)`` (sensors use 3-element keys)."""
    return np.random.default_rng(np.random.SeedSequence(seed, spawn_key=(sequence, 0)))


def streetscape_rng(seed: int, sequence: int) -> np.random.Generator:
    """The stream of what a :class:`Streetscape` adds to the streets: ``spawn_key=(sequence, 0, 0, 1)``
    (apart from the scene's own stream, so that the rest of the scene does not move)."""
    return np.random.default_rng(np.random.SeedSequence(seed, spawn_key=(sequence, 0, 0, 1)))


def _layout(overrides: dict | None, **preset) -> StreetLayout:
    """The preset's street cross-section, with ``overrides`` (a dict of StreetLayout fields) applied."""
    if overrides is not None and not isinstance(overrides, dict):
        raise ConfigError("street", f"must be a dict of StreetLayout fields, got {type(overrides).__name__}")
    return StreetLayout.from_dict({**preset, **(overrides or {})}, "street")


def _streetscape(value) -> Streetscape:
    """None (the defaults), a Streetscape or a dict of its fields (ConfigError naming the key)."""
    return Streetscape.coerce(value, "streetscape")


def straight(seed: int, duration: float = 20.0, speed_kmh: float = 15.0, actors: int = 4,
             sequence: int = 0, streetscape: Streetscape | dict | None = None,
             street: dict | None = None) -> Scenario:
    """Ego at a constant ``speed_kmh`` down a straight urban street with parked cars, poles and a
    few moving actors: the situation of the paper's Fig. 2."""
    rng = scenario_rng(seed, sequence)
    layout = _layout(street, lanes_per_direction=1)
    route = Route((-60.0, 0.0), 0.0, [(400.0, 0.0)])
    ego_s = 60.0
    v = speed_kmh * KMH
    ego = _ego(route, SpeedProfile(v), ego_s, layout.lane_center(0))
    b = SceneBuilder(ego, duration)
    scape = _streetscape(streetscape)
    build_street(b, rng, route, 0.0, ego_s + v * duration + 130, layout, parked_density=0.6,
                 scape=scape, extra_rng=streetscape_rng(seed, sequence))
    add_ground_reflection(b, scape)
    n_on = actors // 2
    _populate_street(b, rng, route, layout, 0.0, ego_s + v * duration + 120, ego_s, duration, 1, n_on,
                     max(0, actors - n_on - 2), 1, v)
    return b.build("straight", seed, duration, ego)


def urban(seed: int, duration: float = 20.0, actors: int | None = None, sequence: int = 0,
          streetscape: Streetscape | dict | None = None, street: dict | None = None) -> Scenario:
    """Mixed traffic on a two-lane-per-direction street with two turns; the ego speeds up, slows
    for the turns and may stop; 10-30 actors (cars, lane changes, oncoming traffic, cyclists,
    pedestrians walking and crossing)."""
    rng = scenario_rng(seed, sequence)
    layout = _layout(street, lanes_per_direction=2)
    first = rng.uniform(40, 90)
    turn1 = rng.choice([-1.0, 1.0]) * np.pi / 2
    turn2 = rng.choice([-1.0, 1.0]) * rng.uniform(np.pi / 6, np.pi / 2)
    segs = [(60.0 + first, 0.0), (55.0, turn1), (rng.uniform(50, 90), 0.0), (50.0, turn2), (300.0, 0.0)]
    route = Route((-60.0, 0.0), 0.0, segs)
    scape = _streetscape(streetscape)
    ego_s = 60.0
    v_cruise = rng.uniform(20, 32) * KMH
    v_turn = rng.uniform(12, 18) * KMH
    # slow down before the first turn (distance-based timing is approximate; speeds stay smooth)
    t_turn = first / v_cruise
    changes = [(0.5, 2.5, v_cruise), (max(3.1, t_turn - 3.0), 2.5, v_turn), (t_turn + 4.0, 3.0, v_cruise)]
    if rng.random() < 0.3:  # a short stop (red light) later on
        ts = t_turn + 7.5
        changes += [(ts, 3.0, 0.0), (ts + 5.0, 3.0, v_cruise)]
    changes = [c for c in changes if c[0] < duration]
    s_end = ego_s + 35 * KMH * duration + 130
    ego = _ego(route, SpeedProfile(v_turn, changes), ego_s, layout.lane_center(0))
    b = SceneBuilder(ego, duration)
    build_street(b, rng, route, 0.0, s_end, layout, parked_density=0.45, guard_rail=bool(rng.random() < 0.5),
                 scape=scape, extra_rng=streetscape_rng(seed, sequence))
    add_ground_reflection(b, scape)
    n = int(rng.integers(10, 31)) if actors is None else int(actors)
    n_same = max(1, int(round(0.3 * n)))
    n_on = max(1, int(round(0.3 * n)))
    n_cyc = max(1, int(round(0.15 * n)))
    n_ped = max(0, n - n_same - n_on - n_cyc)
    _populate_street(b, rng, route, layout, 0.0, s_end - 60, ego_s, duration, n_same, n_on, n_cyc, n_ped,
                     v_cruise, lane_changes=2)
    return b.build("urban", seed, duration, ego)


def intersection(seed: int, duration: float = 20.0, actors: int | None = None, sequence: int = 0,
                 streetscape: Streetscape | dict | None = None, street: dict | None = None) -> Scenario:
    """The ego approaches a four-way junction, slows and turns (left or right) into the crossing
    street while crossing traffic and pedestrians pass."""
    rng = scenario_rng(seed, sequence)
    layout = _layout(street, lanes_per_direction=1)
    turn = rng.choice([-1.0, 1.0]) * np.pi / 2
    approach = rng.uniform(40, 60)  # metres from the ego start to the turn entry
    ego_d = layout.lane_center(0)
    turn_len = 22.0 if turn > 0 else 14.0  # left turns sweep wider than right turns
    ego_route = Route((0.0, ego_d), 0.0, [(approach, 0.0), (turn_len, turn), (300.0, 0.0)])
    # the crossing street passes through where the ego's turn ends, so the ego lands in its right lane
    p_end = ego_route.evaluate(np.array([approach + turn_len]))
    x_cross = p_end[0][0, 0] - np.sign(turn) * (-ego_d)  # centreline of the crossing street
    main = Route((-100.0, 0.0), 0.0, [(500.0, 0.0)])
    cross = Route((x_cross, -250.0), np.pi / 2, [(500.0, 0.0)])
    half = layout.facade_offset + 2.0
    b = SceneBuilder()
    x_main = 100.0 + x_cross  # station of the junction on the main street
    scape, extra = _streetscape(streetscape), streetscape_rng(seed, sequence)
    build_street(b, rng, main, 0.0, 350.0, layout, gaps=[(x_main - half, x_main + half)], parked_density=0.4,
                 scape=scape, extra_rng=extra)
    build_street(b, rng, cross, 100.0, 400.0, layout, gaps=[(250.0 - half, 250.0 + half)], parked_density=0.4,
                 scape=scape, extra_rng=extra)
    add_ground_reflection(b, scape)
    v_app = rng.uniform(25, 35) * KMH
    v_turn = rng.uniform(10, 15) * KMH
    t_turn = approach / v_app
    profile = SpeedProfile(v_app, [(max(0.1, t_turn - 3.5), 3.0, v_turn), (t_turn + 3.0, 3.0, v_app)])
    ego = _ego(ego_route, profile, 0.0, 0.0)
    b.avoid(ego, duration)
    n = int(rng.integers(10, 25)) if actors is None else int(actors)

    def actor():  # crossing traffic most often, then oncoming, cyclists, pedestrians at the corners
        r = rng.random()
        if r < 0.45:
            direction = int(rng.choice([-1, 1]))
            lane = layout.lane_center(0) if direction > 0 else layout.lane_center(-1)
            s0 = 250.0 - direction * rng.uniform(20, 120)
            return add_car(b, rng, cross, s0, lane, rng.uniform(20, 40) * KMH, direction)
        if r < 0.65:
            return add_car(b, rng, main, x_main + rng.uniform(15, 120), -ego_d, rng.uniform(20, 40) * KMH, -1)
        if r < 0.75:
            return add_cyclist(b, rng, cross, 250.0 + rng.uniform(-60, 60), -(layout.lane_width - 0.8),
                               rng.uniform(3.5, 6.0))
        street, s_c = (main, x_main + rng.choice([-1, 1]) * (half - 1.0)) if rng.random() < 0.5 else \
            (cross, 250.0 + rng.choice([-1, 1]) * (half - 1.0))
        return add_crossing_pedestrian(b, rng, street, s_c, layout.road_edge + 0.5,
                                       rng.uniform(0, max(0.1, duration - 4)), rng.uniform(1.1, 1.6),
                                       bool(rng.random() < 0.5))

    for _ in range(n):
        _place(actor)
    return b.build("intersection", seed, duration, ego)


PRESETS = {"straight": straight, "urban": urban, "intersection": intersection}


def make_scenario(name: str = "urban", seed: int = 0, sequence: int = 0, **options) -> Scenario:
    """Build a preset scenario by name for (seed, sequence); options go to the preset (e.g. ``duration``)."""
    if name not in PRESETS:
        raise ValueError(f"unknown scenario preset {name!r}; choose one of: {', '.join(PRESETS)}")
    try:
        return PRESETS[name](seed, sequence=sequence, **options)
    except TypeError as err:
        raise ValueError(f"scenario {name!r}: bad option ({err}); see radsim.scenario.presets.{name}") from None
