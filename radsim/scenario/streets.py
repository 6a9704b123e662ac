"""Streets: the cross-section (:class:`StreetLayout`), what stands along it (:class:`Streetscape`)
and :func:`build_street`, which lays both out along a route.

A street is built along a route centreline from one station to another: the road surface, raised
sidewalks with curbs, facade blocks behind front yards (some of them open lots with the next
buildings far behind, some with hedges), lamp posts, trees, bollards, parked cars and bicycle
racks with bicycles, sometimes a guard rail; every geometric choice is a named parameter
(``docs/simulator.md``, ``docs/specs.md``). A scenario spec (:mod:`radsim.scenario.builder`) says
which streets to build; the presets are spec files.
"""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from ..config import Config, finite, require
from ..geometry import make_T
from ..sensors.returns import Material, ReflectingPlane
from . import meshes as M
from .motion import Route
from .world import SceneBuilder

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
        lanes = self.lanes_per_direction
        require(finite(lanes) and float(lanes).is_integer() and lanes >= 1,
                "lanes_per_direction", f"must be an integer >= 1, got {lanes!r}")
        for name in ("lane_width", "sidewalk_width"):
            v = getattr(self, name)
            require(finite(v) and v > 0, name, f"must be > 0 (m), got {v!r}")
        require(finite(self.parking_width) and self.parking_width >= 0, "parking_width",
                f"must be >= 0 (m; 0: no parking lane), got {self.parking_width!r}")
        require(finite(self.sidewalk_height) and self.sidewalk_height >= 0, "sidewalk_height",
                f"must be >= 0 (m), got {self.sidewalk_height!r}")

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
            value = getattr(self, name)
            value = tuple(value) if isinstance(value, (tuple, list)) else value
            require(isinstance(value, tuple) and len(value) == 2 and all(finite(v) for v in value)
                    and 0 <= value[0] <= value[1], name, f"must be (low, high) with 0 <= low <= high, got {value!r}")
        for name in ("glass_fraction", "open_lot_fraction", "hedge_fraction", "tree_fraction", "parked_fraction"):
            v = getattr(self, name)
            require(v is None and name == "parked_fraction" or finite(v) and 0 <= v <= 1, name,
                    f"must be in [0, 1], got {v!r}")
        require(self.ground_bounce_loss_db is None or finite(self.ground_bounce_loss_db), "ground_bounce_loss_db",
                f"must be a loss in dB or None (no road bounce), got {self.ground_bounce_loss_db!r}")
        for name in ("block_length_m", "pole_spacing_m", "tree_spacing_m"):
            require(getattr(self, name)[0] > 0, name, f"must be longer than 0 m, got {getattr(self, name)!r}")
        require(self.bicycle_racks_per_side[1] >= 1, "bicycle_racks_per_side",
                f"high is exclusive and must be >= 1, got {self.bicycle_racks_per_side!r}")


def build_street(b: SceneBuilder, rng: np.random.Generator, route: Route, s0: float, s1: float,
                 layout: StreetLayout, gaps=(), parked_density: float = 0.5, guard_rail: bool = False,
                 scape: Streetscape | None = None, extra_rng: np.random.Generator | None = None,
                 buildings=(-1, 1), canal: tuple[int, float] | None = None, squares=()):
    """Static scene along ``route`` from station ``s0`` to ``s1``; ``gaps`` are (sa, sb) station
    intervals (junctions) left free of sidewalks, facades and furniture.

    ``rng`` draws what the original street had (blocks, poles, trees, parked cars, racks) in an
    unchanged order; ``extra_rng`` draws everything a :class:`Streetscape` adds (setbacks, open
    lots, hedges, bollards), so adding those leaves the rest of the scene as it was.

    Open sides, canals and squares change where things stand, never what is drawn, so a street
    with them keeps every other draw of the same street without them:

    * ``buildings``: the sides (-1 right, 1 left) with facades; an open side (a park, a field, the
      water) has none;
    * ``canal = (side, width)``: on that side the sidewalk is a quay with a railing, then ``width``
      m of water (nothing the sensors see), then the far bank and its buildings;
    * ``squares``: ``(sa, sb, sides, depth)``: from station ``sa`` to ``sb`` an open paved square
      ``depth`` m deep beside the sidewalk on ``sides``; the facades there stand at its far side.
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
            quay = canal is not None and canal[0] == side
            d_in, d_out = side * edge, side * (fac if quay else fac + 2.0)
            b.add_triangles(*_ribbon(route, sa, sb, d_in, d_out, h, h), Material.SIDEWALK, "sidewalk")
            b.add_triangles(*_ribbon(route, sa, sb, d_in, d_in, 0.0, h, step=3.0), Material.CONCRETE, "curb")
            if quay:  # the far bank, across the water
                far = fac + canal[1]
                b.add_triangles(*_ribbon(route, sa, sb, side * far, side * (far + 15.0), h, h), Material.SIDEWALK,
                                "sidewalk")
    for sa, sb, sides, depth in squares:  # paved squares beside the sidewalk
        sa, sb = max(sa, s0), min(sb, s1)
        for side in sides:
            if sb - sa >= 1.0 and depth > 2.0:
                b.add_triangles(*_ribbon(route, sa, sb, side * (fac + 2.0), side * (fac + depth), h, h),
                                Material.SIDEWALK, "square")

    def square_depth(side, s):
        return max([depth for sa, sb, sides, depth in squares if side in sides and sa <= s <= sb], default=0.0)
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
                hedge = None
                if open_lot:
                    offset += rx.uniform(*scape.backdrop_setback_m)
                elif offset - fac >= 1.5 and rx.random() < scape.hedge_fraction:
                    hedge = rx.uniform(*scape.hedge_height_m)
                depth = square_depth(side, mid)
                if depth > 0:  # the square's far side
                    offset, hedge = max(offset, fac + depth), None
                if canal is not None and canal[0] == side:  # across the water
                    offset, hedge = offset + canal[1], None
                if side in buildings:
                    if hedge is not None:
                        T_h = _pose(route, mid, side * (fac + 0.5), z=h)
                        b.add_static(M.PartMesh.build([(M.box((length, 0.8, hedge), (0, 0, hedge / 2)),
                                                        Material.VEGETATION, M.PART_BODY)]), T_h, "hedge")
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
                if layout.parking_width > 0:  # no parking lane: the draws are kept, the cars left out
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
    if canal is not None:  # a railing along the quay edge, posts every 2.5 m
        _railing(b, route, s0, s1, canal[0] * (fac - 0.1), h, gaps)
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


def _railing(b: SceneBuilder, route: Route, s0: float, s1: float, d: float, z: float, gaps, piece_m: float = 20.0):
    """A 1 m high metal railing at offset ``d`` from ``s0`` to ``s1`` (outside ``gaps``), in straight
    pieces of ``piece_m`` that follow the route."""
    s = s0
    while s + 1.0 < s1:
        length = min(piece_m, s1 - s)
        mid = s + length / 2
        if all(not (sa - 1.0 <= x <= sb + 1.0) for sa, sb in gaps for x in (s, mid, s + length)):
            T = _pose(route, mid, d, z=z)
            mesh = M.PartMesh.build([(M.box((length, 0.06, 0.06), (0, 0, 1.0)), Material.METAL, M.PART_BODY)] +
                                    [(M.box((0.06, 0.06, 1.0), (x, 0, 0.5)), Material.METAL, M.PART_BODY)
                                     for x in np.arange(-length / 2, length / 2 + 1e-9, 2.5)])
            b.add_static(mesh, T, "railing")
        s += length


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


def scenario_rng(seed: int, sequence: int) -> np.random.Generator:
    """The scene's own random stream: ``spawn_key=(sequence, 0)`` (sensors use 3-element keys)."""
    return np.random.default_rng(np.random.SeedSequence(seed, spawn_key=(sequence, 0)))


def streetscape_rng(seed: int, sequence: int) -> np.random.Generator:
    """The stream of what a :class:`Streetscape` adds to the streets: ``spawn_key=(sequence, 0, 0, 1)``
    (apart from the scene's own stream, so that the rest of the scene does not move)."""
    return np.random.default_rng(np.random.SeedSequence(seed, spawn_key=(sequence, 0, 0, 1)))
