"""Scenarios from specs: the ``[scenario]`` table of a spec file, validated and built into a :class:`Scenario`.

::

    spec = ScenarioSpec.from_dict({"preset": "urban", "actors": {"pedestrians": {"count": 12}}})
    scenario = spec.build(seed=0, sequence=0)
    ScenarioSpec.preset("straight", speed_kmh=30).build(1)      # a preset with options

A scenario spec says what the street looks like (``street``: the cross-section, ``streetscape``:
what stands along it), which roads there are (``roads``: a route centreline each, with a street
built along it), what else stands there (``objects``, ``meshes``), how the ego drives (``ego``)
and who else moves (``actors``: ``cars``, ``cyclists`` and ``pedestrians`` in groups). Every
number may be a range, a choice or an expression (:mod:`radsim.scenario.values`); the presets
(``straight``, ``urban``, ``intersection``, ``campus``, ``old_town``) are spec files in
``radsim/scenario/specs/`` built by this same code. Every key, its unit, default and range:
``docs/specs.md`` (made from the tables below).

**The order of the draws.** Every random value comes from the scene's stream
(:func:`scenario_rng`; what the streetscape adds from :func:`streetscape_rng`) in the order the
build reaches it, so the same spec and seed give the same scene, and a preset gives the same scene
as the code it replaced:

1. ``values``, in the order the file lists them;
2. the routes: the ego's own ``ego.route`` if it has one, then each road's, in the file's order;
3. the streets along the roads, in order (per road: ``from_m``, ``to_m``, ``gaps``, ``parked``,
   ``guard_rail``, then the street's own draws: facades, poles, trees, bollards, parked cars,
   racks, one side after the other), then the road as a reflector;
4. ``objects`` and static ``meshes``, in order;
5. the ego: ``ego.values``, then its keys in the order of :data:`EGO_KEYS`; moving ``meshes``;
6. the actors: ``actors.count``, ``actors.values``, then the groups: cars, cyclists, pedestrians,
   each class's own group first, then its named groups in order; per actor the keys in the order
   of its class's table (:data:`GROUP_KEYS`). Groups with a ``share`` are one mixture of
   ``actors.count`` actors: per actor one draw picks the group (the first share group's place in
   the order). An actor that would come within 0.3 m of the ego or of another actor is drawn
   again, up to 8 times, then left out (``Scenario.left_out`` counts them). Moving meshes are
   placed before the actors (after the ego), so that the actors make way for them.
"""
from __future__ import annotations

import copy
import hashlib
import math
import re
import tomllib
from dataclasses import dataclass
from functools import lru_cache
from pathlib import Path

import numpy as np

from ..config import ConfigError, plain, unknown_key
from ..geometry import T_from_xyz_rpy
from ..sensors.returns import Material
from ..specs.errors import SpecError
from . import meshes as M
from .actors import add_car, add_crossing_pedestrian, add_cyclist, add_pedestrian, place
from .motion import LateralProfile, Route, SpeedProfile, Trajectory
from .streets import StreetLayout, Streetscape, _pose, add_ground_reflection, build_street, scenario_rng, \
    streetscape_rng
from .values import KMH, Context, check as check_value, decimal_sum, evaluate, is_choice, is_range
from .world import SceneBuilder, Scenario

SPEC_DIR = Path(__file__).with_name("specs")
#: the presets, each a spec file ``specs/NAME.toml`` (``urban`` is the default everywhere)
PRESET_NAMES = ("straight", "urban", "intersection", "campus", "old_town")
EGO_PITCH_GAIN = 0.006  # rad per m/s^2: ~0.35 deg nose-down per 1 m/s^2 of braking (passenger car)
EGO_ROLL_GAIN = 0.008  # rad per m/s^2 of lateral acceleration (outward roll)
CLASSES = {"cars": "Car", "cyclists": "Cyclist", "pedestrians": "Pedestrian"}
VOD_CLASSES = ("Car", "Pedestrian", "Cyclist", "rider", "bicycle", "bicycle_rack", "human_depiction", "moped_scooter",
               "motor", "truck", "ride_other", "vehicle_other", "ride_uncertain")
_MISSING = object()


# =============================================================================================
# the schema: every key of [scenario], its kind, default, unit and range (docs/specs.md is made
# from these tables; the checks read the same ``allowed`` text)
# =============================================================================================
@dataclass(frozen=True)
class Key:
    """One key of a spec table. ``kind``: ``number`` / ``integer`` / ``bool`` (a value: a constant, a
    range, a choice or an expression), ``road`` (a road's name or an expression giving one),
    ``text`` (a plain string), ``word`` (one of ``allowed``, or an expression giving one: ``"choice('left',
    'right')"``), ``point`` ([x, y] values), ``list:TABLE`` (a list of tables),
    ``intervals`` ([[a, b], ...]), ``values`` (named values), ``table`` (its own keys),
    ``named`` (tables by name), ``config`` (a radsim Config's fields). ``group``: keys of which at
    most one may be given (units: ``speed_kmh`` or ``speed_mps``)."""

    name: str
    kind: str
    default: object = _MISSING
    unit: str = ""
    allowed: str = ""
    doc: str = ""
    group: str = ""

    @property
    def integer(self) -> bool:
        return self.kind == "integer"


def _keys(*keys: Key) -> dict[str, Key]:
    return {k.name: k for k in keys}


def _speed(default_unit: str | None, default, allowed: str = ">= 0", doc: str = "speed") -> list[Key]:
    out = []
    for unit, name in (("km/h", "speed_kmh"), ("m/s", "speed_mps")):
        out.append(Key(name, "number", default if name == default_unit else _MISSING, unit, allowed,
                       f"{doc} (give speed_kmh or speed_mps)", group="speed"))
    return out


SEGMENT_KEYS = _keys(
    Key("length_m", "number", _MISSING, "m", "> 0", "length of the segment along the route"),
    Key("turn_deg", "number", 0.0, "deg", "", "heading change over the segment (left +; a smooth turn)",
        group="turn"),
    Key("turn_rad", "number", _MISSING, "rad", "", "the same in radians", group="turn"),
)
CHANGE_KEYS = _keys(
    Key("start_s", "number", _MISSING, "s", ">= 0", "when the speed change starts"),
    Key("duration_s", "number", _MISSING, "s", "> 0", "how long it takes (a smooth S-curve)"),
    *_speed(None, _MISSING, doc="the speed at its end"),
    Key("if", "bool", True, "", "", "leave the change out when false (an expression: a condition)"),
)
SQUARE_KEYS = _keys(
    Key("from_m", "number", _MISSING, "m", "", "station where the square starts"),
    Key("to_m", "number", _MISSING, "m", "", "station where it ends"),
    Key("side", "word", "both", "", "both | left | right", "which side of the street"),
    Key("depth_m", "number", 30.0, "m", "> 2", "how far it reaches back from the sidewalk"),
)
ROUTE_KEYS = _keys(
    Key("start", "point", [-60.0, 0.0], "m", "", "world x, y of the centreline's start"),
    Key("heading_deg", "number", 0.0, "deg", "", "its heading at the start (0: +x; left +)", group="heading"),
    Key("heading_rad", "number", _MISSING, "rad", "", "the same in radians", group="heading"),
    Key("segments", "list:segment", [{"length_m": 400.0}], "", "", "the route: straight (turn 0) and turning "
        "segments in order; beyond its end it goes on straight"),
)
ROAD_KEYS = _keys(
    *ROUTE_KEYS.values(),
    Key("street", "bool", True, "", "", "build a street along the route (false: a route only, for actors)"),
    Key("from_m", "number", 0.0, "m", "", "the street starts at this station"),
    Key("to_m", "number", _MISSING, "m", "", "and ends at this one (default: the route's end)"),
    Key("gaps", "intervals", [], "m", "", "station intervals [a, b] left open (junctions): no sidewalk, facades, "
        "furniture"),
    Key("parked", "number", 0.5, "", "[0, 1]", "share of the parking slots taken (streetscape.parked_fraction, "
        "when set, wins)"),
    Key("guard_rail", "bool", False, "", "", "a 40 m railing along the right curb somewhere (a strong reflector)"),
    Key("buildings", "word", "both", "", "both | left | right | none", "the sides with facades (an open side: a "
        "park, a field, water)"),
    Key("canal", "word", "none", "", "none | left | right", "a canal on this side: a quay with a railing, the "
        "water, the far bank and its buildings"),
    Key("canal_width_m", "number", 20.0, "m", "> 0", "width of the water"),
    Key("squares", "list:square", [], "", "", "open paved squares beside the sidewalk (from_m, to_m, side, depth_m)"),
)
OBJECT_KINDS = ("pole", "tree", "bollard", "bicycle_rack", "bicycle", "car", "building", "hedge")
OBJECT_KEYS = _keys(
    Key("kind", "text", _MISSING, "", " | ".join(OBJECT_KINDS), "what it is (car: a parked car, labelled Car; "
        "bicycle, bicycle_rack: labelled)"),
    Key("road", "road", _MISSING, "", "", "place it on this road at at_m, offset_m (else at world x, y)"),
    Key("at_m", "number", 0.0, "m", "", "station on the road"),
    Key("offset_m", "number", 0.0, "m", "", "lateral offset from the road's centreline (left +)"),
    Key("x", "number", 0.0, "m", "", "world x (without a road)"),
    Key("y", "number", 0.0, "m", "", "world y (without a road)"),
    Key("yaw_deg", "number", 0.0, "deg", "", "heading (relative to the road's on a road)"),
    Key("count", "integer", 1, "", ">= 1", "a row of this many"),
    Key("spacing_m", "number", 10.0, "m", "> 0", "apart along the road (or along the heading), for a row"),
    Key("length_m", "number", _MISSING, "m", "> 0", "size along its heading (default: the kind's)"),
    Key("width_m", "number", _MISSING, "m", "> 0", "size across (default: the kind's)"),
    Key("height_m", "number", _MISSING, "m", "> 0", "height (default: the kind's)"),
    Key("material", "text", _MISSING, "", " | ".join(Material.NAMES), "surface material (default: the kind's)"),
)
MESH_KEYS = _keys(
    Key("file", "text", _MISSING, "", "", "a mesh file trimesh reads (.obj, .glb, .stl, .ply, ...), relative to "
        "the spec file"),
    Key("sha256", "text", _MISSING, "", "", "the file's SHA-256 (the resolved spec records it; a changed file is "
        "refused)"),
    Key("material", "text", "concrete", "", " | ".join(Material.NAMES), "surface material of every face"),
    Key("class", "text", "", "", "'' | " + " | ".join(VOD_CLASSES), "label class ('': unlabelled environment)"),
    Key("scale", "number", 1.0, "", "> 0", "scale of the file's coordinates to metres"),
    Key("center", "bool", True, "", "", "move the mesh so that its bounds' bottom centre is its origin (the "
        "label box's)"),
    Key("road", "road", _MISSING, "", "", "on this road at at_m, offset_m (else at world x, y, z)"),
    Key("at_m", "number", 0.0, "m", "", "station on the road (a moving mesh starts there)"),
    Key("offset_m", "number", 0.0, "m", "", "lateral offset on the road (left +)"),
    Key("x", "number", 0.0, "m", "", "world x"),
    Key("y", "number", 0.0, "m", "", "world y"),
    Key("z", "number", 0.0, "m", "", "height of its origin"),
    Key("roll_deg", "number", 0.0, "deg", "", "rotation about x (world pose only)"),
    Key("pitch_deg", "number", 0.0, "deg", "", "rotation about y (world pose only)"),
    Key("yaw_deg", "number", 0.0, "deg", "", "heading (relative to the road's on a road)"),
    *_speed(None, _MISSING, doc="moves along the road at this speed"),
    Key("direction", "integer", 1, "", "-1 or 1", "1 along the road, -1 against it"),
)
EGO_KEYS = _keys(
    Key("road", "road", _MISSING, "", "", "the road it drives along (default: the first)"),
    Key("route", "table:route", _MISSING, "", "", "its own route instead (start, heading, segments); expressions "
        "reach it as road 'ego'"),
    Key("values", "values", {}, "", "", "named values drawn when the ego is built (after the streets)"),
    Key("start_m", "number", 60.0, "m", "", "station where it starts"),
    Key("lane", "integer", 0, "", "", "lane: 0 the rightmost... see lane_center (negative: oncoming side)"),
    Key("offset_m", "number", _MISSING, "m", "", "lateral offset instead of a lane (left +)"),
    *_speed("speed_kmh", 30.0, doc="speed at the start"),
    Key("changes", "list:change", [], "", "", "speed changes (start_s, duration_s, speed_kmh|speed_mps, if); those "
        "starting at or after the end are left out"),
    Key("pitch_gain", "number", EGO_PITCH_GAIN, "rad/(m/s^2)", ">= 0", "nose-down pitch per m/s^2 of braking"),
    Key("roll_gain", "number", EGO_ROLL_GAIN, "rad/(m/s^2)", ">= 0", "outward roll per m/s^2 of lateral "
        "acceleration"),
)
_MOTION_KEYS = (
    Key("start_s", "number", _MISSING, "s", ">= 0", "stands still until then, then speeds up over 2 s"),
    Key("changes", "list:change", [], "", "", "speed changes (as the ego's)"),
)
_GROUP_HEAD = (
    Key("behaviour", "text", _MISSING, "", "", "what the group does (below); default: the first"),
    Key("count", "integer", 1, "", ">= 0", "how many (a range draws it); or share:", group="count"),
    Key("share", "number", _MISSING, "", ">= 0", "this group's weight in the mixture of actors.count actors",
        group="count"),
    Key("road", "road", _MISSING, "", "", "the road they move on (default: the first)"),
)
GROUP_KEYS = {
    "cars": _keys(
        *_GROUP_HEAD,
        Key("direction", "integer", 1, "", "-1 or 1", "1 along the road, -1 against it"),
        Key("lane", "integer", "integer(0, lanes - 1)", "", "", "lane index (0 rightmost; negative: the other "
            "side)"),
        Key("offset_m", "number", _MISSING, "m", "", "lateral offset instead of the lane's centre"),
        Key("start_m", "number", "ego_start + choice(-1, 1) * uniform(12, 70)", "m", "", "station at t = 0"),
        Key("lane_changes", "integer", _MISSING, "", ">= 0", "at most this many lane changes in the group"),
        Key("lane_change", "bool", False, "", "", "changes to the next lane (drawn only while the group may, with "
            "more than one lane)"),
        Key("lane_change_after_m", "number", [10.0, 60.0], "m", "", "how far after its start it changes lane"),
        Key("lane_change_length_m", "number", [30.0, 50.0], "m", "> 0", "over how long a stretch"),
        *_speed("speed_mps", "ego_speed * uniform(0.8, 1.25)"),
        *_MOTION_KEYS,
        Key("length_m", "number", [3.9, 4.9], "m", "> 0", "label box and body length"),
        Key("width_m", "number", [1.7, 1.95], "m", "> 0", "width"),
        Key("height_m", "number", [1.4, 1.7], "m", "> 0", "height"),
    ),
    "cyclists": _keys(
        *_GROUP_HEAD,
        Key("direction", "integer", "1 if chance(0.6) else -1", "", "-1 or 1", "1 along the road, -1 against it"),
        Key("start_m", "number", "uniform(ego_start - 20, ego_start + 80)", "m", "", "station at t = 0"),
        Key("offset_m", "number", "-(lanes * lane_width - 0.8) * direction", "m", "", "lateral offset (left +): "
            "by default 0.8 m inside the road edge on its side"),
        *_speed("speed_mps", [3.5, 6.0]),
        *_MOTION_KEYS,
        Key("height_m", "number", [1.65, 1.85], "m", "> 0", "rider's height (the box is 1.76 x 0.6 m)"),
    ),
    "pedestrians": _keys(
        *_GROUP_HEAD,
        Key("crossing", "bool", False, "", "", "crosses the street (waits at the curb, crosses, stops) instead of "
            "walking along it"),
        Key("at_m", "number", "uniform(ego_start + 15, ego_start + 120)", "m", "", "crossing: station"),
        Key("half_width_m", "number", "road_edge + 0.5", "m", "> 0", "crossing: from this far right (or left) of the "
            "centreline to as far on the other side"),
        Key("wait_s", "number", "uniform(0, max(0.1, duration - 4))", "s", "", "crossing: sets off at this time"),
        Key("crossing_speed_mps", "number", [1.1, 1.6], "m/s", "> 0", "crossing: walking speed"),
        Key("from_right", "bool", "chance(0.5)", "", "", "crossing: starts on the right side"),
        Key("side", "integer", "choice(-1, 1)", "", "-1 or 1", "walking: the sidewalk (-1 right, 1 left)"),
        Key("start_m", "number", "uniform(ego_start - 10, ego_start + 100)", "m", "", "walking: station at t = 0"),
        Key("offset_m", "number", "side * (road_edge + sidewalk_width / 2) + uniform(-1, 1)", "m", "",
            "walking: lateral offset (left +)"),
        *_speed("speed_mps", [1.0, 1.6], doc="walking: speed"),
        Key("direction", "integer", "choice(-1, 1)", "", "-1 or 1", "walking: 1 along the road, -1 against it"),
        *_MOTION_KEYS,
        Key("height_m", "number", [1.55, 1.9], "m", "> 0", "height (the box is 0.6 x 0.6 m)"),
    ),
}
#: behaviours: the defaults each one changes (the first is a class's default)
BEHAVIOURS = {
    "cars": {"follow": {}, "lane_change": {"lane_change": True},
             "oncoming": {"direction": -1, "lane": "-integer(1, lanes)", "speed_kmh": [20.0, 40.0],
                          "start_m": "uniform(ego_start + 30, ego_start + 100 + ego_speed * duration)"}},
    "cyclists": {"follow": {}, "oncoming": {"direction": -1}},
    "pedestrians": {"walking": {}, "crossing": {"crossing": True},
                    "waiting": {"speed_mps": 0.0, "offset_m": "side * (road_edge + 0.4)"}},
}
ACTORS_KEYS = _keys(
    Key("count", "integer", 0, "", ">= 0", "the actors of the share groups' mixture; expressions read it as "
        "`actors`"),
    Key("values", "values", {}, "", "", "named values drawn after the count (e.g. the groups' counts)"),
    Key("cars", "group:cars", {}, "", "", "car groups"),
    Key("cyclists", "group:cyclists", {}, "", "", "cyclist groups"),
    Key("pedestrians", "group:pedestrians", {}, "", "", "pedestrian groups"),
)
SCENARIO_KEYS = _keys(
    Key("preset", "text", _MISSING, "", " | ".join(PRESET_NAMES), "start from this preset's spec: the keys given "
        "replace its keys, tables merge"),
    Key("name", "text", "custom", "", "", "the scenario's name"),
    Key("duration", "number", 20.0, "s", "> 0", "length of the drive (frames are delivered while t <= duration; a "
        "number)"),
    Key("values", "values", {}, "", "", "named values, drawn first, in this order: every expression may read them"),
    Key("street", "config:StreetLayout", {}, "", "", "the cross-section of every street"),
    Key("streetscape", "config:Streetscape", {}, "", "", "what stands along the streets"),
    Key("roads", "named:road", {"street": {}}, "", "", "the roads, each a route with a street along it"),
    Key("objects", "named:object", {}, "", "", "street furniture at explicit places"),
    Key("meshes", "named:mesh", {}, "", "", "imported meshes, standing or moving"),
    Key("ego", "table:ego", {}, "", "", "the ego vehicle's drive"),
    Key("actors", "table:actors", {}, "", "", "the moving actors"),
)
TABLES = {"segment": SEGMENT_KEYS, "change": CHANGE_KEYS, "square": SQUARE_KEYS, "route": ROUTE_KEYS,
          "road": ROAD_KEYS, "object": OBJECT_KEYS, "mesh": MESH_KEYS, "ego": EGO_KEYS, "actors": ACTORS_KEYS,
          "scenario": SCENARIO_KEYS, **{f"group:{c}": keys for c, keys in GROUP_KEYS.items()}}
CONFIGS = {"StreetLayout": StreetLayout, "Streetscape": Streetscape}
GROUPS = {"speed": ("speed_kmh", "speed_mps"), "turn": ("turn_deg", "turn_rad"),
          "heading": ("heading_deg", "heading_rad"), "count": ("count", "share")}


# --- allowed ranges as text (docs) and as checks ----------------------------------------------
def allowed_ok(allowed: str, value) -> bool:
    """Whether ``value`` satisfies the range text of a key (``>= 0``, ``> 0``, ``[0, 1]``, ``-1 or 1``,
    ``a | b`` for text)."""
    if not allowed:
        return True
    if "|" in allowed:
        return value in [a.strip().strip("'") for a in allowed.split("|")]
    if isinstance(value, bool) or not isinstance(value, (int, float)) or not math.isfinite(value):
        return False
    if " or " in allowed:
        return value in [float(a) for a in allowed.split(" or ")]
    m = re.fullmatch(r"(>=|>|<=|<) (-?[\d.]+)", allowed)
    if m:
        op, x = m.group(1), float(m.group(2))
        return {">=": value >= x, ">": value > x, "<=": value <= x, "<": value < x}[op]
    m = re.fullmatch(r"([\[(])(-?[\d.]+), (-?[\d.]+)([\])])", allowed)
    if m:
        lo, hi = float(m.group(2)), float(m.group(3))
        return (value >= lo if m.group(1) == "[" else value > lo) and (value <= hi if m.group(4) == "]" else value < hi)
    raise ValueError(f"unknown range text {allowed!r}")  # a bug in the tables above


def must(allowed: str) -> str:
    """The problem text of a value outside ``allowed``: ``must be >= 0``, ``must be in [0, 1]``."""
    if allowed[:1] in "[(":
        return f"must be in {allowed}"
    if "|" in allowed:
        return f"must be one of {allowed.replace(' | ', ', ')}"
    return f"must be {allowed}"


def _join(path: str, key) -> str:
    return f"{path}.{key}" if path else str(key)


# =============================================================================================
# merging presets and options
# =============================================================================================
def merge(base: dict, over: dict) -> dict:
    """``over`` laid over ``base``: tables merge key by key, anything else is replaced; a key of a
    group (``speed_kmh`` / ``speed_mps``, ``count`` / ``share``, ...) replaces its siblings."""
    out = copy.deepcopy(base)
    for key, value in over.items():
        for members in GROUPS.values():
            if key in members:
                for other in members:
                    if other != key:
                        out.pop(other, None)
        if isinstance(value, dict) and isinstance(out.get(key), dict):
            out[key] = merge(out[key], value)
        else:
            out[key] = copy.deepcopy(value)
    return out


@lru_cache(maxsize=None)
def _preset_text(name: str) -> str:
    return (SPEC_DIR / f"{name}.toml").read_text()


def preset_table(name: str) -> dict:
    """The ``[scenario]`` table of preset ``name`` as its file writes it (a fresh copy)."""
    if name not in PRESET_NAMES:
        raise ConfigError("scenario.preset", f"unknown preset {name!r}; choose from {', '.join(PRESET_NAMES)}")
    data = tomllib.loads(_preset_text(name))
    return data["scenario"]


def preset_text(name: str) -> str:
    """The preset's spec file, as shipped (with its comments)."""
    preset_table(name)  # the name check
    return _preset_text(name)


def _expand(data: dict, path: str, seen=()) -> dict:
    """``data`` with its ``preset`` (if any, recursively) merged under it."""
    if not isinstance(data, dict) or "preset" not in data:
        return data
    name = data["preset"]
    if not isinstance(name, str) or name not in PRESET_NAMES:
        raise SpecError([ConfigError(_join(path, "preset"), f"unknown preset {name!r}; choose from "
                                                             f"{', '.join(PRESET_NAMES)}")])
    if name in seen:
        raise SpecError([ConfigError(_join(path, "preset"), f"presets refer to each other in a loop: "
                                                             f"{' -> '.join(seen + (name,))}")])
    base = _expand(preset_table(name), path, seen + (name,))
    base.setdefault("name", name)
    return merge(base, {k: v for k, v in data.items() if k != "preset"})


def _class_groups(table) -> list[tuple[str | None, dict]]:
    """The groups of a class table: its own (keys that are not tables; None when it has none) and
    its named ones (the tables in it), in order."""
    if not isinstance(table, dict):
        return []
    own = {k: v for k, v in table.items() if not isinstance(v, dict)}
    named = [(k, v) for k, v in table.items() if isinstance(v, dict)]
    return ([(None, own)] if own else []) + named


def apply_options(data: dict, options: dict, where: str = "") -> dict:
    """A preset's ``[scenario]`` table with preset options applied (``urban(pedestrians=10)``):

    * ``duration``, ``name`` and every table of ``[scenario]`` (``street={...}``, ``actors={...}``:
      tables merge);
    * ``actors``: the count (``actors.count``); ``cars`` / ``cyclists`` / ``pedestrians``: that
      class's count (a list: one per group, for a class with several groups);
    * any name of the preset's ``values`` (``straight(speed_kmh=30)``).
    """
    data = copy.deepcopy(data)
    values = data.get("values", {})
    for name, value in options.items():
        if value is None:  # a keyword left at None: the preset's own
            continue
        path = _join(where, name)
        if name == "actors" and not isinstance(value, dict):
            data.setdefault("actors", {})["count"] = value
        elif name in CLASSES and not isinstance(value, dict):
            actors = data.setdefault("actors", {})
            groups = _class_groups(actors.get(name, {}))
            counts = list(value) if isinstance(value, (list, tuple)) else [value]
            if not groups:
                actors[name] = {"count": counts[0]} if len(counts) == 1 else None
            if len(counts) != max(1, len(groups)) or actors.get(name) is None:
                names = ", ".join("(own)" if g is None else g for g, _ in groups)
                raise ConfigError(path, f"this scenario has {len(groups)} {name} groups ({names}): give one count "
                                        f"per group as a list, or set scenario.actors.{name} in a spec")
            table = actors[name]
            for (group, _), count in zip(groups, counts):
                target = table if group is None else table[group]
                target.pop("share", None)
                target["count"] = count
        elif name in SCENARIO_KEYS and name != "preset":
            data = merge(data, {name: value})
        elif isinstance(values, dict) and name in values:
            values[name] = value
        else:
            known = ["duration", "actors", *CLASSES, *(k for k in SCENARIO_KEYS if k not in ("preset", "duration")),
                     *(values if isinstance(values, dict) else ())]
            raise ConfigError(path, f"unknown option; the options are {', '.join(dict.fromkeys(known))}")
    return data


# =============================================================================================
# validation: every problem, each with its key path
# =============================================================================================
def _base_names(layout: StreetLayout | None = None) -> dict:
    """The names every expression can read: the cross-section (and ``duration``, set by the build)."""
    lay = layout or StreetLayout()
    return {"lanes": int(lay.lanes_per_direction), "lane_width": lay.lane_width, "parking_width": lay.parking_width,
            "sidewalk_width": lay.sidewalk_width, "sidewalk_height": lay.sidewalk_height,
            "road_edge": lay.road_edge, "facade_offset": lay.facade_offset, "parking_center": lay.parking_center}


class _Checker:
    """Collects the problems of a ``[scenario]`` table (static: without drawing anything)."""

    def __init__(self, data: dict):
        self.errors: list[ConfigError] = []
        self.names = set(_base_names()) | {"duration", "actors", "ego_start", "ego_speed"}
        # every named value and every actor key may be read by a later expression: the names known
        # are collected first (an expression reading a name too early fails at build, with its key)
        for table in (data.get("values"), _get(data, "ego", "values"), _get(data, "actors", "values")):
            if isinstance(table, dict):
                self.names |= set(table)
        for keys in GROUP_KEYS.values():
            self.names |= set(keys)
        roads = data.get("roads", SCENARIO_KEYS["roads"].default)  # none given: the default street
        self.roads = set(roads) if isinstance(roads, dict) else set()
        if isinstance(_get(data, "ego", "route"), dict):
            self.roads.add("ego")

    def fail(self, key, problem):
        self.errors.append(ConfigError(key, problem))

    def table(self, data, keys: dict[str, Key], path: str, defaults: dict | None = None):
        if not isinstance(data, dict):
            self.fail(path, f"must be a table, got {type(data).__name__} {data!r}")
            return
        for name in data:
            if name not in keys:
                self.fail(_join(path, name), unknown_key(name, keys))
        for group, members in GROUPS.items():
            given = [m for m in members if m in data and m in keys]
            if len(given) > 1:
                self.fail(_join(path, given[1]), f"give one of {' or '.join(given)}, not both")
        for name, value in data.items():
            if name in keys:
                self.value(value, keys[name], _join(path, name))

    def value(self, value, key: Key, path: str):
        kind = key.kind
        if kind == "bool":
            if isinstance(value, str):
                self.errors += check_value(value, path, self.names, (bool, str))
            elif not isinstance(value, bool):
                self.fail(path, f"must be true, false or an expression, got {value!r}")
        elif kind in ("number", "integer"):
            self.errors += check_value(value, path, self.names, (int, float))
            if isinstance(value, (int, float)) and not isinstance(value, bool):  # a constant: check it now
                if kind == "integer" and not float(value).is_integer():
                    self.fail(path, f"must be a whole number, got {value!r}")
                elif key.allowed and not allowed_ok(key.allowed, value):
                    self.fail(path, f"{must(key.allowed)}, got {value!r}")
        elif kind == "road":
            if not isinstance(value, str):
                self.fail(path, f"must be a road's name ({', '.join(sorted(self.roads))}) or an expression, got "
                                f"{value!r}")
            elif value.isidentifier() and value not in self.roads and value not in self.names:
                self.fail(path, f"no road {value!r}; the roads are {', '.join(sorted(self.roads)) or 'none'}")
            elif not value.isidentifier():
                for e in check_value(value, path, self.names | self.roads, (str,)):
                    self.errors.append(e)
        elif kind == "word":
            if not isinstance(value, str):
                self.fail(path, f"{must(key.allowed)} (or an expression giving one), got {value!r}")
            elif not allowed_ok(key.allowed, value):
                self.errors += check_value(value, path, self.names, (str,))
        elif kind == "text":
            if not isinstance(value, str):
                self.fail(path, f"must be a string, got {type(value).__name__} {value!r}")
            elif key.allowed and not allowed_ok(key.allowed, value):
                self.fail(path, f"{must(key.allowed)}, got {value!r}")
        elif kind == "point":
            if not (isinstance(value, list) and len(value) == 2):
                self.fail(path, f"must be [x, y], got {value!r}")
            else:
                for i, v in enumerate(value):
                    self.value(v, Key(key.name, "number"), f"{path}[{i}]")
        elif kind == "intervals":
            if not isinstance(value, list) or not all(isinstance(g, list) and len(g) == 2 for g in value):
                self.fail(path, f"must be a list of [from, to] station pairs, got {value!r}")
            else:
                for i, g in enumerate(value):
                    for j, v in enumerate(g):
                        self.value(v, Key(key.name, "number"), f"{path}[{i}][{j}]")
        elif kind.startswith("list:"):
            sub = TABLES[kind[5:]]
            if not isinstance(value, list):
                self.fail(path, f"must be a list of tables, got {type(value).__name__} {value!r}")
                return
            if kind == "list:segment" and not value:
                self.fail(path, "must list at least one segment")
            for i, item in enumerate(value):
                p = f"{path}[{i}]"
                self.table(item, sub, p)
                self.required(item, kind[5:], p)
        elif kind == "values":
            if not isinstance(value, dict):
                self.fail(path, f"must be a table of name = value, got {value!r}")
                return
            for name, v in value.items():
                if not name.isidentifier():
                    self.fail(_join(path, name), "a value's name must be a Python identifier (letters, digits, _)")
                self.value(v, Key(name, "number"), _join(path, name)) if not isinstance(v, bool) else None
        elif kind.startswith("config:"):
            self.errors += config_problems(CONFIGS[kind[7:]], value, path)
        elif kind.startswith("named:"):
            if not isinstance(value, dict):
                self.fail(path, f"must be a table of named tables, got {value!r}")
                return
            sub = TABLES[kind[6:]]
            if kind == "named:road" and not value:
                self.fail(path, "needs at least one road")
            for name, item in value.items():
                self.table(item, sub, _join(path, name))
                self.required(item, kind[6:], _join(path, name))
        elif kind.startswith("table:"):
            self.table(value, TABLES[kind[6:]], path)
        elif kind.startswith("group:"):
            cls = kind[6:]
            if not isinstance(value, dict):
                self.fail(path, f"must be a table (a group, and/or named groups), got {value!r}")
                return
            for group, table in _class_groups(value):
                p = path if group is None else _join(path, group)
                behaviour = table.get("behaviour", next(iter(BEHAVIOURS[cls])))
                if behaviour not in BEHAVIOURS[cls]:
                    self.fail(_join(p, "behaviour"), f"must be one of {', '.join(BEHAVIOURS[cls])}, got {behaviour!r}")
                self.table(table, GROUP_KEYS[cls], p)
        else:
            raise AssertionError(f"unknown key kind {kind}")  # a bug in the tables

    def required(self, data, table: str, path: str):
        if not isinstance(data, dict):
            return
        for need in REQUIRED.get(table, ()):
            names = need if isinstance(need, tuple) else (need,)
            if not any(n in data for n in names):
                self.fail(_join(path, names[0]), f"missing ({' or '.join(names)})")


#: keys a table must have (the others have defaults or are optional)
REQUIRED = {"segment": ("length_m",), "change": ("start_s", "duration_s", ("speed_kmh", "speed_mps")),
            "square": ("from_m", "to_m"), "object": ("kind",), "mesh": ("file",)}


def _get(data, *keys):
    for k in keys:
        if not isinstance(data, dict):
            return None
        data = data.get(k)
    return data


def config_problems(cls, data, path: str) -> list[ConfigError]:
    """Every problem of a Config's table (``from_dict`` stops at the first): each field alone, then
    the fields that pass together (a check between fields)."""
    if not isinstance(data, dict):
        return [ConfigError(path, f"must be a table of {cls.__name__} fields, got {type(data).__name__}")]
    base = {k: v for k, v in data.items() if k == "preset"}
    fields = {k: none_values(v) for k, v in data.items() if k != "preset"}

    def attempt(values, field: str | None = None) -> ConfigError | None:
        try:
            cls.from_dict({**base, **values}, path)
        except ConfigError as e:
            return e
        except (TypeError, ValueError):  # a value of the wrong type reaching a check
            if field is None:
                return ConfigError(path, "has a value of the wrong type")
            return ConfigError(_join(path, field), f"has the wrong type: {values[field]!r}")
        return None

    if attempt(fields) is None:
        return []
    errors = {}
    if base:
        e = attempt({})
        if e is not None:
            return [e]
    for name, value in fields.items():
        e = attempt({name: value}, name)
        if e is not None:
            errors[name] = e
    good = {k: v for k, v in fields.items() if k not in errors}
    for name in list(errors):  # a field refused beside the defaults may be right beside the others
        if attempt({**good, name: fields[name]}) is None:
            good[name] = fields[name]
            del errors[name]
    out = list(errors.values())
    e = attempt(good)
    if e is not None and all(str(e) != str(x) for x in out):
        out.append(e)
    return out


def none_values(value):
    """TOML has no null: the string ``"none"`` stands for None (``max_reports = "none"``)."""
    if isinstance(value, str) and value.lower() == "none":
        return None
    if isinstance(value, dict):  # a preset named "none" (odometry) stays a name
        return {k: v if k == "preset" else none_values(v) for k, v in value.items()}
    return value


def _resolve_table(data: dict, keys: dict[str, Key], overrides: dict | None = None) -> dict:
    """``data`` with every key that has a default filled in (the key order of ``keys``)."""
    defaults = {k.name: k.default for k in keys.values() if k.default is not _MISSING}
    defaults.update(overrides or {})
    out = {}
    for name in keys:
        if name in data:
            out[name] = copy.deepcopy(data[name])
        elif name in defaults:
            group = keys[name].group
            if group and any(m in data or m in out for m in GROUPS[group]):
                continue
            out[name] = copy.deepcopy(defaults[name])
    return out


# =============================================================================================
# the spec
# =============================================================================================
class ScenarioSpec:
    """A validated ``[scenario]`` table (its preset merged in, every default filled in).

    Build it with :meth:`from_dict` (a spec file's table), :meth:`preset` (``ScenarioSpec.preset(
    "urban", pedestrians=10)``); :meth:`build` makes the :class:`Scenario` of a seed and sequence;
    :meth:`to_dict` is the resolved table (what ``radsim.json`` records: from it the same scenes).
    Picklable (the engines ship it to their workers).
    """

    def __init__(self, data: dict, base_dir: Path | None = None, source: str = "", path: str = "scenario"):
        self.data = data  # resolved
        self.base_dir = Path(base_dir) if base_dir is not None else None
        self.source, self.path = source, path
        self.layout = StreetLayout.from_dict(none_values(data["street"]), _join(path, "street"))
        self.streetscape = Streetscape.from_dict(none_values(data["streetscape"]), _join(path, "streetscape"))

    # --- making one ---------------------------------------------------------------------------
    @classmethod
    def from_dict(cls, data: dict, base_dir=None, source: str = "", path: str = "scenario",
                  options: dict | None = None) -> "ScenarioSpec":
        """Validate a ``[scenario]`` table (raises :class:`SpecError` with every problem)."""
        if not isinstance(data, dict):
            raise SpecError([ConfigError(path, f"must be a table, got {type(data).__name__}")], source)
        try:
            data = _expand(copy.deepcopy(data), path)
            if options:
                data = apply_options(data, options)
        except SpecError as e:
            raise SpecError(e.problems, source) from None
        except ConfigError as e:
            raise SpecError([e], source) from None
        problems = scenario_problems(data, path)
        if problems:
            raise SpecError(problems, source)
        spec = cls(resolve(data), base_dir, source, path)
        spec._check_meshes(path)
        return spec

    @classmethod
    def preset(cls, name: str, **options) -> "ScenarioSpec":
        """Preset ``name`` with preset options (:func:`apply_options`)."""
        if name not in PRESET_NAMES:
            raise ConfigError("scenario", f"unknown scenario preset {name!r}; choose one of: {', '.join(PRESET_NAMES)}")
        return cls.from_dict({"preset": name}, path="", options=options)  # problems named as the options

    def replace(self, **options) -> "ScenarioSpec":
        """The same spec with preset options applied (``duration=40``, ``actors=12``)."""
        return ScenarioSpec.from_dict(self.data, self.base_dir, self.source, self.path, options=options)

    @property
    def name(self) -> str:
        return self.data["name"]

    @property
    def duration(self) -> float:
        return float(self.data["duration"])

    def to_dict(self) -> dict:
        """The resolved ``[scenario]`` table (plain data; mesh files as absolute paths with their SHA-256)."""
        out = copy.deepcopy(self.data)
        for name, mesh in out.get("meshes", {}).items():
            path = self._mesh_path(mesh)
            mesh["file"] = str(path)
            mesh.setdefault("sha256", _sha256(path))
        return plain(out)

    def __eq__(self, other):
        return isinstance(other, ScenarioSpec) and self.to_dict() == other.to_dict()

    __hash__ = None

    def __repr__(self) -> str:
        return f"ScenarioSpec({self.name!r}, duration={self.duration})"

    # --- building -------------------------------------------------------------------------------
    def build(self, seed: int, sequence: int = 0) -> Scenario:
        """The scenario of ``(seed, sequence)`` (see the module docstring for the order of the draws)."""
        return _Build(self, int(seed), int(sequence)).run()

    # --- meshes -----------------------------------------------------------------------------------
    def _mesh_path(self, mesh: dict) -> Path:
        p = Path(mesh["file"]).expanduser()
        if not p.is_absolute() and self.base_dir is not None:
            p = self.base_dir / p
        return p.resolve()

    def _check_meshes(self, path: str) -> None:
        problems = []
        for name, mesh in self.data.get("meshes", {}).items():
            key = _join(path, f"meshes.{name}")
            p = self._mesh_path(mesh)
            if not p.is_file():
                problems.append(ConfigError(f"{key}.file", f"no such file: {p}"))
                continue
            if "sha256" in mesh and _sha256(p) != mesh["sha256"]:
                problems.append(ConfigError(f"{key}.sha256", f"{p} has changed since the spec was resolved "
                                                             f"(SHA-256 {_sha256(p)[:12]}..., recorded "
                                                             f"{mesh['sha256'][:12]}...)"))
            moving = "speed_kmh" in mesh or "speed_mps" in mesh
            if moving and "road" not in mesh:
                problems.append(ConfigError(f"{key}.road", "a moving mesh (with a speed) needs the road it moves on"))
            if moving and not mesh.get("class"):
                problems.append(ConfigError(f"{key}.class", "a moving mesh needs a label class (it is an actor)"))
        if problems:
            raise SpecError(problems, self.source)


def _sha256(path: Path) -> str:
    return hashlib.sha256(Path(path).read_bytes()).hexdigest()


def scenario_problems(data: dict, path: str = "scenario") -> list[ConfigError]:
    """Every static problem of an expanded ``[scenario]`` table."""
    checker = _Checker(data)
    checker.table(data, SCENARIO_KEYS, path)
    return checker.errors


def resolve(data: dict) -> dict:
    """Every default filled in (an expanded, valid table): the form :meth:`ScenarioSpec.to_dict` gives."""
    out = _resolve_table(data, SCENARIO_KEYS)
    out.pop("preset", None)
    out["street"] = StreetLayout.from_dict(none_values(out["street"]), "scenario.street").to_dict()
    out["streetscape"] = Streetscape.from_dict(none_values(out["streetscape"]), "scenario.streetscape").to_dict()
    out["roads"] = {name: _resolve_road(road) for name, road in out["roads"].items()}
    out["objects"] = {name: _resolve_table(o, OBJECT_KEYS) for name, o in out["objects"].items()}
    out["meshes"] = {name: _resolve_table(m, MESH_KEYS) for name, m in out["meshes"].items()}
    ego = _resolve_table(out["ego"], EGO_KEYS)
    if "route" in ego:
        ego["route"] = _resolve_route(ego["route"])
    ego["changes"] = [_resolve_table(c, CHANGE_KEYS) for c in ego["changes"]]
    out["ego"] = ego
    actors = _resolve_table(out["actors"], ACTORS_KEYS)
    for cls in CLASSES:
        table = {}
        for group, g in _class_groups(actors[cls]):
            behaviour = g.get("behaviour", next(iter(BEHAVIOURS[cls])))
            r = _resolve_table({**g, "behaviour": behaviour}, GROUP_KEYS[cls], BEHAVIOURS[cls][behaviour])
            r["changes"] = [_resolve_table(c, CHANGE_KEYS) for c in r["changes"]]
            if group is None:
                table = {**r, **table}
            else:
                table[group] = r
        actors[cls] = table
    out["actors"] = actors
    return out


def _resolve_route(route: dict) -> dict:
    r = _resolve_table(route, ROUTE_KEYS)
    r["segments"] = [_resolve_table(s, SEGMENT_KEYS) for s in r["segments"]]
    return r


def _resolve_road(road: dict) -> dict:
    r = _resolve_table(road, ROAD_KEYS)
    r["segments"] = [_resolve_table(s, SEGMENT_KEYS) for s in r["segments"]]
    r["squares"] = [_resolve_table(s, SQUARE_KEYS) for s in r["squares"]]
    return r


# =============================================================================================
# the build
# =============================================================================================
_SIDES = {"both": (-1, 1), "left": (1,), "right": (-1,), "none": ()}


class _Build:
    """One build of a spec for one seed and sequence (the order: the module docstring)."""

    def __init__(self, spec: ScenarioSpec, seed: int, sequence: int):
        self.spec, self.d = spec, spec.data
        self.seed, self.sequence = seed, sequence
        self.rng = scenario_rng(seed, sequence)
        self.extra = streetscape_rng(seed, sequence)
        self.layout, self.scape = spec.layout, spec.streetscape
        self.duration = spec.duration
        self.ctx = Context(self.rng, {**_base_names(self.layout), "duration": self.duration}, self.layout)
        self.b = SceneBuilder()
        self.left_out: dict[str, int] = {}
        self.root = spec.path  # key paths of build-time problems: "scenario.actors.count", or relative to options

    # --- values ---------------------------------------------------------------------------------
    def ev(self, value, path: str, key: Key | None = None, ctx: Context | None = None):
        """Evaluate ``value``; check it against ``key``'s kind and range; numbers as floats."""
        ctx = ctx or self.ctx
        v = evaluate(value, ctx, path, integer=bool(key and key.integer))
        if key is None:
            return v
        if key.kind == "bool":
            if not isinstance(v, (bool, np.bool_)):
                raise ConfigError(path, f"must be true or false, got {v!r}")
            return bool(v)
        if key.kind in ("number", "integer"):
            if isinstance(v, bool) or not isinstance(v, (int, float)) or not math.isfinite(v):
                raise ConfigError(path, f"must be a finite number, got {v!r}")
            if key.integer and not float(v).is_integer():
                raise ConfigError(path, f"must be a whole number, got {v!r}")
            if key.allowed and not allowed_ok(key.allowed, v):
                raise ConfigError(path, f"{must(key.allowed)}, got {v!r}")
            return int(v) if key.integer else float(v)
        return v

    def values(self, table: dict, path: str, ctx: Context) -> None:
        for name, value in table.items():
            ctx.names[name] = evaluate(value, ctx, _join(path, name))

    def speed(self, table: dict, path: str, keys, ctx: Context) -> float:
        """A table's speed in m/s (km/h values are drawn in km/h, then converted)."""
        if "speed_kmh" in table:
            return self.ev(table["speed_kmh"], _join(path, "speed_kmh"), keys["speed_kmh"], ctx) * KMH
        return self.ev(table["speed_mps"], _join(path, "speed_mps"), keys["speed_mps"], ctx)

    def changes(self, items: list, path: str, ctx: Context) -> list[tuple]:
        out = []
        for i, c in enumerate(items):
            p = f"{path}[{i}]"
            if not self.ev(c["if"], _join(p, "if"), CHANGE_KEYS["if"], ctx):
                continue
            start = self.ev(c["start_s"], _join(p, "start_s"), CHANGE_KEYS["start_s"], ctx)
            dur = self.ev(c["duration_s"], _join(p, "duration_s"), CHANGE_KEYS["duration_s"], ctx)
            out.append((start, dur, self.speed(c, p, CHANGE_KEYS, ctx)))
        return [c for c in out if c[0] < self.duration]  # a change after the end changes nothing

    def profile(self, v0: float, changes: list[tuple], path: str) -> SpeedProfile:
        try:
            return SpeedProfile(v0, changes)
        except ValueError as e:
            raise ConfigError(path, str(e).replace("SpeedProfile: ", "")) from None

    def route(self, r: dict, path: str) -> Route:
        start = [self.ev(v, f"{path}.start[{i}]", Key("start", "number")) for i, v in enumerate(r["start"])]
        if "heading_rad" in r:
            heading = self.ev(r["heading_rad"], f"{path}.heading_rad", ROUTE_KEYS["heading_rad"])
        else:
            heading = self._radians(r["heading_deg"], f"{path}.heading_deg")
        segments = []
        for i, seg in enumerate(r["segments"]):
            p = f"{path}.segments[{i}]"
            length = self.ev(seg["length_m"], f"{p}.length_m", SEGMENT_KEYS["length_m"])
            if "turn_rad" in seg:
                turn = self.ev(seg["turn_rad"], f"{p}.turn_rad", SEGMENT_KEYS["turn_rad"])
            else:
                turn = self._radians(seg["turn_deg"], f"{p}.turn_deg")
            segments.append((length, turn))
        return Route((start[0], start[1]), heading, segments)

    def _radians(self, value, path: str) -> float:
        """An angle given in degrees, in radians: a range is drawn between its ends in radians (a
        uniform draw either way; in radians the presets' draws stay what they were)."""
        if is_range(value):
            lo, hi = (math.radians(self.ev(v, path, Key("a", "number"))) for v in value)
            return float(self.rng.uniform(lo, hi))
        if is_choice(value):
            options = [math.radians(self.ev(v, path, Key("a", "number"))) for v in value["choice"]]
            return float(self.ctx.call("choice", options, path, repr(value)))
        return math.radians(self.ev(value, path, Key("a", "number")))

    def word(self, value, path: str, key: Key) -> str:
        """A ``word`` key: one of its allowed values, or an expression giving one."""
        v = value if allowed_ok(key.allowed, value) else evaluate(value, self.ctx, path)
        if not allowed_ok(key.allowed, v):
            raise ConfigError(path, f"{must(key.allowed)}, got {v!r}")
        return v

    def road_of(self, value, path: str, ctx: Context) -> str:
        name = value if value in self.ctx.routes else evaluate(value, ctx, path)
        if name not in self.ctx.routes:
            raise ConfigError(path, f"no road {name!r}; the roads are {', '.join(self.ctx.routes)}")
        return name

    # --- the stages -----------------------------------------------------------------------------
    def run(self) -> Scenario:
        d = self.d
        R = f"{self.root}." if self.root else ""
        self.values(d["values"], _join(self.root, "values"), self.ctx)
        routes = self.ctx.routes
        if "route" in d["ego"]:
            routes["ego"] = self.route(d["ego"]["route"], _join(self.root, "ego.route"))
        for name, road in d["roads"].items():
            routes[name] = self.route(road, f"{R}roads.{name}")
        self.first_road = next(iter(d["roads"]))
        for name, road in d["roads"].items():
            if self.ev(road["street"], f"{R}roads.{name}.street", ROAD_KEYS["street"]):
                self.street(name, road, f"{R}roads.{name}")
        add_ground_reflection(self.b, self.scape)
        for name, obj in d["objects"].items():
            self.object(obj, f"{R}objects.{name}")
        moving = []
        for name, mesh in d["meshes"].items():
            if "speed_kmh" in mesh or "speed_mps" in mesh:
                moving.append((name, mesh))
            else:
                self.mesh(mesh, f"{R}meshes.{name}")
        ego = self.ego(d["ego"], _join(self.root, "ego"))
        self.b.avoid(ego, self.duration)
        for name, mesh in moving:  # before the actors, which make way for them
            self.mesh(mesh, f"{R}meshes.{name}")
        self.actors(d["actors"], _join(self.root, "actors"))
        scenario = self.b.build(d["name"], self.seed, self.duration, ego)
        scenario.left_out = dict(self.left_out)
        return scenario

    def street(self, name: str, road: dict, path: str) -> None:
        route = self.ctx.routes[name]
        s0 = self.ev(road["from_m"], f"{path}.from_m", ROAD_KEYS["from_m"])
        s1 = self.ev(road["to_m"], f"{path}.to_m", ROAD_KEYS["to_m"]) if "to_m" in road else route.length
        if not s1 > s0:
            raise ConfigError(f"{path}.to_m", f"must be after from_m ({s0:g} m), got {s1:g} m")
        gaps = [tuple(self.ev(v, f"{path}.gaps[{i}][{j}]", Key("gap", "number")) for j, v in enumerate(g))
                for i, g in enumerate(road["gaps"])]
        parked = self.ev(road["parked"], f"{path}.parked", ROAD_KEYS["parked"])
        guard = self.ev(road["guard_rail"], f"{path}.guard_rail", ROAD_KEYS["guard_rail"])
        squares = []
        for i, sq in enumerate(road["squares"]):
            p = f"{path}.squares[{i}]"
            squares.append((self.ev(sq["from_m"], f"{p}.from_m", SQUARE_KEYS["from_m"]),
                            self.ev(sq["to_m"], f"{p}.to_m", SQUARE_KEYS["to_m"]),
                            _SIDES[self.word(sq["side"], f"{p}.side", SQUARE_KEYS["side"])],
                            self.ev(sq["depth_m"], f"{p}.depth_m", SQUARE_KEYS["depth_m"])))
        buildings = _SIDES[self.word(road["buildings"], f"{path}.buildings", ROAD_KEYS["buildings"])]
        canal = None
        side = self.word(road["canal"], f"{path}.canal", ROAD_KEYS["canal"])
        if side != "none":
            canal = (_SIDES[side][0], self.ev(road["canal_width_m"], f"{path}.canal_width_m",
                                              ROAD_KEYS["canal_width_m"]))
        build_street(self.b, self.rng, route, s0, s1, self.layout, gaps=gaps, parked_density=parked, guard_rail=guard,
                     scape=self.scape, extra_rng=self.extra, buildings=buildings, canal=canal, squares=squares)

    def pose(self, item: dict, path: str, keys) -> np.ndarray:
        """World pose of an object or mesh: on a road (station, offset, yaw relative to the road) or
        at world x, y (, z, roll, pitch) and yaw."""
        ev = lambda k: self.ev(item[k], f"{path}.{k}", keys[k]) if k in item else 0.0  # noqa: E731
        if "road" in item:
            road = self.road_of(item["road"], f"{path}.road", self.ctx)
            at, off, yaw = ev("at_m"), ev("offset_m"), math.radians(ev("yaw_deg"))
            return _pose(self.ctx.routes[road], at, off, yaw_offset=yaw, z=ev("z"))
        x, y, z = ev("x"), ev("y"), ev("z")
        rpy = [math.radians(ev(k)) for k in ("roll_deg", "pitch_deg", "yaw_deg")]
        return T_from_xyz_rpy([x, y, z], rpy)

    def object(self, obj: dict, path: str) -> None:
        kind = obj["kind"]
        size = {k: self.ev(obj[k], f"{path}.{k}", OBJECT_KEYS[k]) for k in ("length_m", "width_m", "height_m")
                if k in obj}
        count = self.ev(obj["count"], f"{path}.count", OBJECT_KEYS["count"])
        spacing = self.ev(obj["spacing_m"], f"{path}.spacing_m", OBJECT_KEYS["spacing_m"])
        h = self.layout.sidewalk_height if "road" in obj else 0.0
        mat = Material.NAMES.index(obj["material"]) if "material" in obj else None
        for i in range(count):
            item = dict(obj)
            if "road" in obj:
                item["at_m"] = self.ev(obj["at_m"], f"{path}.at_m", OBJECT_KEYS["at_m"]) + i * spacing
            else:
                yaw = math.radians(self.ev(obj["yaw_deg"], f"{path}.yaw_deg", OBJECT_KEYS["yaw_deg"]))
                item["x"] = self.ev(obj["x"], f"{path}.x", OBJECT_KEYS["x"]) + i * spacing * math.cos(yaw)
                item["y"] = self.ev(obj["y"], f"{path}.y", OBJECT_KEYS["y"]) + i * spacing * math.sin(yaw)
            T = self.pose(item, path, OBJECT_KEYS)
            _add_object(self.b, kind, T, size, h, mat)

    def mesh(self, mesh: dict, path: str) -> None:
        part = _load_mesh(self.spec._mesh_path(mesh), mesh, path)
        size = tuple(float(x) for x in part.vertices.max(0) - part.vertices.min(0))
        cls = mesh["class"]
        if "speed_kmh" in mesh or "speed_mps" in mesh:
            road = self.road_of(mesh["road"], f"{path}.road", self.ctx)
            at = self.ev(mesh["at_m"], f"{path}.at_m", MESH_KEYS["at_m"])
            off = self.ev(mesh["offset_m"], f"{path}.offset_m", MESH_KEYS["offset_m"])
            v = self.speed(mesh, path, MESH_KEYS, self.ctx)
            direction = self.ev(mesh["direction"], f"{path}.direction", MESH_KEYS["direction"])
            traj = Trajectory(self.ctx.routes[road], SpeedProfile(v), at, LateralProfile(off), direction)
            if self.b.add_actor(cls, size, traj, part) is None:
                self.left_out[path] = self.left_out.get(path, 0) + 1
            return
        T = self.pose(mesh, path, MESH_KEYS)
        self.b.add_static(part, T, "mesh", cls=cls, size=size if cls else (0.0, 0.0, 0.0), labelled=bool(cls))

    def ego(self, e: dict, path: str) -> Trajectory:
        ctx = self.ctx
        self.values(e["values"], f"{path}.values", ctx)
        if "route" in e:
            route = ctx.routes["ego"]
        else:
            route = ctx.routes[self.road_of(e.get("road", self.first_road), f"{path}.road", ctx)]
        start = self.ev(e["start_m"], f"{path}.start_m", EGO_KEYS["start_m"])
        lane = self.ev(e["lane"], f"{path}.lane", EGO_KEYS["lane"])
        d = (self.ev(e["offset_m"], f"{path}.offset_m", EGO_KEYS["offset_m"]) if "offset_m" in e
             else self.layout.lane_center(lane))
        v0 = self.speed(e, path, EGO_KEYS, ctx)
        changes = self.changes(e["changes"], f"{path}.changes", ctx)
        pitch = self.ev(e["pitch_gain"], f"{path}.pitch_gain", EGO_KEYS["pitch_gain"])
        roll = self.ev(e["roll_gain"], f"{path}.roll_gain", EGO_KEYS["roll_gain"])
        profile = self.profile(v0, changes, f"{path}.changes")
        ctx.names["ego_start"] = start
        ctx.names["ego_speed"] = max([v0] + [c[2] for c in changes])
        return Trajectory(route, profile, start, LateralProfile(d), 1, pitch, roll)

    # --- actors ---------------------------------------------------------------------------------
    def actors(self, a: dict, path: str) -> None:
        ctx = self.ctx
        n = self.ev(a["count"], f"{path}.count", ACTORS_KEYS["count"])
        ctx.names["actors"] = n
        self.values(a["values"], f"{path}.values", ctx)
        groups = []  # (class, path, group table), in the order of the build
        for cls in CLASSES:
            for name, g in _class_groups(a[cls]):
                groups.append((cls, f"{path}.{cls}" if name is None else f"{path}.{cls}.{name}", g))
        self.budgets = {}  # lane changes a car group may still make (a group-level key, drawn once)
        for cls, p, g in groups:
            if "lane_changes" in g:
                self.budgets[p] = self.ev(g["lane_changes"], f"{p}.lane_changes", GROUP_KEYS["cars"]["lane_changes"])
        share_groups = [g for g in groups if "share" in g[2]]
        mixed = False
        for g in groups:
            if "share" in g[2]:
                if not mixed:
                    self.mixture(share_groups, n, path)
                    mixed = True
                continue
            count = self.ev(g[2]["count"], f"{g[1]}.count", GROUP_KEYS[g[0]]["count"])
            for _ in range(count):
                if not place(lambda g=g: self.actor(*g)):
                    self.left_out[g[1]] = self.left_out.get(g[1], 0) + 1

    def mixture(self, groups: list, n: int, path: str) -> None:
        weights = [self.ev(g[2]["share"], f"{g[1]}.share", GROUP_KEYS[g[0]]["share"]) for g in groups]
        total = decimal_sum(weights)[-1]
        if total <= 0:
            raise ConfigError(f"{groups[0][1]}.share", "the shares of the mixture must not all be 0")
        bounds = [c / total for c in decimal_sum(weights)]

        def draw():
            r = self.rng.random()
            k = next((i for i, c in enumerate(bounds[:-1]) if r < c), len(groups) - 1)
            return self.actor(*groups[k])

        for _ in range(n):
            if not place(draw):
                self.left_out[f"{path} (mixture)"] = self.left_out.get(f"{path} (mixture)", 0) + 1

    def actor(self, cls: str, path: str, g: dict):
        """Draw one actor of group ``g`` (its keys in the order of its class's table) and offer it to
        the scene builder: the actor, or None when refused."""
        keys = GROUP_KEYS[cls]
        ctx = self.ctx.child()
        ev = lambda k: self.ev(g[k], f"{path}.{k}", keys[k], ctx)  # noqa: E731

        def put(name, value):
            ctx.names[name] = value
            return value

        road = put("road", self.road_of(g.get("road", self.first_road), f"{path}.road", ctx))
        route = self.ctx.routes[road]
        if cls == "cars":
            direction = put("direction", ev("direction"))
            lane = put("lane", ev("lane"))
            d = put("offset_m", ev("offset_m")) if "offset_m" in g else self.layout.lane_center(lane)
            s = put("start_m", ev("start_m"))
            shifts, change = [], False
            lanes = int(self.layout.lanes_per_direction)
            if self.budgets.get(path, 1) > 0 and lanes > 1:  # a lane to change to, and the group may
                change = put("lane_change", ev("lane_change"))
            if change:
                s_lc = s + ev("lane_change_after_m")
                if lane >= 0:  # the next lane of its side: outwards, from the outermost inwards
                    target = lane + 1 if lane + 1 < lanes else lane - 1
                else:
                    target = lane - 1 if 1 - lane <= lanes else lane + 1
                shifts = [(s_lc, ev("lane_change_length_m"), self.layout.lane_center(target))]
            v = put("speed", self.speed(g, path, keys, ctx))
            profile = self.motion(g, path, v, ctx)
            size = (ev("length_m"), ev("width_m"), ev("height_m"))
            car = add_car(self.b, route, s, d, profile, direction, shifts, size)
            if car is not None and change and path in self.budgets:
                self.budgets[path] -= 1
            return car
        if cls == "cyclists":
            direction = put("direction", ev("direction"))
            s = put("start_m", ev("start_m"))
            d = put("offset_m", ev("offset_m"))
            v = put("speed", self.speed(g, path, keys, ctx))
            profile = self.motion(g, path, v, ctx)
            return add_cyclist(self.b, route, s, d, profile, direction, ev("height_m"))
        # pedestrians
        if put("crossing", ev("crossing")):
            at = put("at_m", ev("at_m"))
            half = put("half_width_m", ev("half_width_m"))
            wait = put("wait_s", ev("wait_s"))
            v = put("crossing_speed_mps", ev("crossing_speed_mps"))
            from_right = ev("from_right")
            return add_crossing_pedestrian(self.b, route, at, half, wait, v, from_right, ev("height_m"))
        put("side", ev("side"))
        s = put("start_m", ev("start_m"))
        d = put("offset_m", ev("offset_m"))
        v = put("speed", self.speed(g, path, keys, ctx))
        direction = put("direction", ev("direction"))
        profile = self.motion(g, path, v, ctx)
        return add_pedestrian(self.b, route, s, d, profile, direction, ev("height_m"))

    def motion(self, g: dict, path: str, v: float, ctx: Context) -> SpeedProfile:
        """An actor's speed profile: constant ``v``, or standing until ``start_s``, then its changes."""
        keys = GROUP_KEYS["cars"]
        changes = []
        v0 = v
        if "start_s" in g:
            t0 = self.ev(g["start_s"], f"{path}.start_s", keys["start_s"], ctx)
            v0, changes = 0.0, [(t0, 2.0, v)]
        changes += self.changes(g["changes"], f"{path}.changes", ctx)
        return self.profile(v0, changes, f"{path}.changes")


# =============================================================================================
# objects and meshes
# =============================================================================================
def _add_object(b: SceneBuilder, kind: str, T: np.ndarray, size: dict, h: float, mat: int | None) -> None:
    """One piece of explicit street furniture at ``T`` (``h``: the sidewalk's height under it)."""
    L, W, H = size.get("length_m"), size.get("width_m"), size.get("height_m")
    T = T.copy()
    if kind == "pole":
        hgt = H or 5.5
        mesh = M.PartMesh.build([(M.cylinder(max(W or 0.16, 0.02) / 2, hgt, (0, 0, hgt / 2 + h), segments=10),
                                  mat if mat is not None else Material.METAL, M.PART_BODY)])
        b.add_static(mesh, T, "pole")
    elif kind == "bollard":
        hgt = H or 1.0
        mesh = M.PartMesh.build([(M.cylinder(max(W or 0.12, 0.02) / 2, hgt, (0, 0, hgt / 2 + h), segments=8),
                                  mat if mat is not None else Material.METAL, M.PART_BODY)])
        b.add_static(mesh, T, "bollard")
    elif kind == "tree":
        trunk = (H or 6.0) * 0.45
        crown = W or 3.0
        mat = mat if mat is not None else Material.VEGETATION
        mesh = M.PartMesh.build([(M.cylinder(0.15, trunk, (0, 0, trunk / 2 + h), segments=8), mat, M.PART_BODY),
                                 (M.box((crown, crown, (H or 6.0) - trunk), (0, 0, trunk + h + ((H or 6.0) - trunk) / 2)),
                                  mat, M.PART_BODY)])
        b.add_static(mesh, T, "tree")
    elif kind == "hedge":
        L, W, H = L or 5.0, W or 0.8, H or 1.2
        mesh = M.PartMesh.build([(M.box((L, W, H), (0, 0, H / 2 + h)), mat if mat is not None else Material.VEGETATION,
                                  M.PART_BODY)])
        b.add_static(mesh, T, "hedge")
    elif kind == "building":
        L, W, H = L or 15.0, W or 10.0, H or 10.0
        mesh = M.PartMesh.build([(M.box((L, W, H), (0, 0, H / 2)), mat if mat is not None else Material.CONCRETE,
                                  M.PART_BODY)])
        b.add_static(mesh, T, "facade")
    elif kind == "bicycle_rack":
        L = L or 3.0
        T[2, 3] += h
        b.add_static(M.bicycle_rack_mesh(L, H or 0.8), T, "bicycle_rack", cls="bicycle_rack", size=(L, 0.6, H or 0.8),
                     labelled=True)
    elif kind == "bicycle":
        T[2, 3] += h
        b.add_static(M.bicycle_mesh(L or 1.76), T, "bicycle", cls="bicycle", size=(L or 1.76, 0.6, 1.1), labelled=True)
    elif kind == "car":
        L, W, H = L or 4.4, W or 1.8, H or 1.5
        b.add_static(M.car_mesh(L, W, H), T, "car", cls="Car", size=(L, W, H), labelled=True)


def _load_mesh(path: Path, mesh: dict, key: str) -> M.PartMesh:
    """A mesh file as a PartMesh of one material (scaled, and centred on its bounds' bottom centre)."""
    import trimesh

    try:
        loaded = trimesh.load(str(path), force="mesh")
    except Exception as e:  # noqa: BLE001 - trimesh raises many kinds for a file it cannot read
        raise ConfigError(f"{key}.file", f"{path}: trimesh cannot read it ({type(e).__name__}: {e})") from None
    v = np.asarray(loaded.vertices, dtype=np.float64) * float(mesh["scale"])
    f = np.asarray(loaded.faces, dtype=np.int64)
    if len(f) == 0:
        raise ConfigError(f"{key}.file", f"{path}: no triangles in it")
    if mesh["center"]:
        lo, hi = v.min(0), v.max(0)
        v = v - np.array([(lo[0] + hi[0]) / 2, (lo[1] + hi[1]) / 2, lo[2]])
    return M.PartMesh.build([((v, f), Material.NAMES.index(mesh["material"]), M.PART_BODY)])


def preset_duration(name: str) -> float:
    """The ``duration`` a preset's file gives (the default length of its drive)."""
    return float(tomllib.loads(_preset_text(name))["scenario"].get("duration", SCENARIO_KEYS["duration"].default))


__all__ = ["ACTORS_KEYS", "BEHAVIOURS", "EGO_KEYS", "GROUP_KEYS", "Key", "MESH_KEYS", "OBJECT_KEYS", "PRESET_NAMES",
           "ROAD_KEYS", "SCENARIO_KEYS", "ScenarioSpec", "apply_options", "merge", "preset_table", "preset_text"]
