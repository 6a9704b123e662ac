"""Every key of a spec with its unit, default, range and meaning, made from the code itself.

The ``[scenario]`` keys come from the builder's tables (:mod:`radsim.scenario.builder`: the same
``allowed`` text drives its checks); the sensor tables from their :class:`radsim.config.Config`
classes: the default is the field's, the unit its name's suffix (``_m``, ``_deg``, ...), the
meaning its comment in the class, and the range what the class's own check says when handed
values outside it. ``python -m radsim.specs.keys`` prints the tables of ``docs/specs.md``
(a test checks that the document lists exactly these keys).
"""
from __future__ import annotations

import dataclasses
import inspect
import math
import re

import numpy as np

from ..config import ConfigError

UNITS = (("_m_per_sqrt_s", "m/sqrt(s)"), ("_deg_per_sqrt_s", "deg/sqrt(s)"), ("_dbsm", "dBsm"), ("_db", "dB"),
         ("_deg", "deg"), ("_rad", "rad"), ("_hz", "Hz"), ("_mps", "m/s"), ("_kmh", "km/h"), ("_m", "m"),
         ("_s", "s"))


def unit_of(name: str) -> str:
    for suffix, unit in UNITS:
        if name.endswith(suffix):
            return unit
    return ""


def field_comments(cls) -> dict[str, str]:
    """``{field: comment}`` from the class's source (``name: type = default  #: comment`` or ``# ...``)
    and from an ``Attributes:`` section of its docstring."""
    out = {}
    try:
        source = inspect.getsource(cls)
    except (OSError, TypeError):
        source = ""
    for m in re.finditer(r"^\s{4}(\w+): [^\n]*?#:?\s*([^\n]+)$", source, re.M):
        out[m.group(1)] = m.group(2).strip()
    doc = inspect.getdoc(cls) or ""
    if "Attributes:" in doc:
        block = doc.split("Attributes:", 1)[1]
        for m in re.finditer(r"^\s{4}(\w+): (.+?)(?=^\s{4}\w+: |\Z)", block, re.M | re.S):
            out.setdefault(m.group(1), " ".join(m.group(2).split()))
    return out


def _fmt(v) -> str:
    if isinstance(v, float) and math.isinf(v):
        return "inf" if v > 0 else "-inf"
    if isinstance(v, np.ndarray):
        return f"{v.shape[0]}x{v.shape[1]} matrix" if v.ndim == 2 else f"{len(v)} values"
    if isinstance(v, (tuple, list)) and len(v) > 6:
        return f"{len(v)} values"
    if isinstance(v, tuple):
        return "[" + ", ".join(_fmt(x) for x in v) + "]"
    if v is None:
        return "none"
    if isinstance(v, bool):
        return "true" if v else "false"
    if isinstance(v, str):
        return f'"{v}"'
    if isinstance(v, dict):
        return "(table)" if v else "{}"
    return repr(v)


def probe_range(cls, name: str, default, base: dict | None = None) -> str:
    """What the class's check says about values of ``name`` outside its range ("" if it takes any):
    the ``must be ...`` of its ConfigErrors for a few probes."""
    base = base or {}
    if isinstance(default, bool):
        return "true / false"
    if isinstance(default, str):
        probes = ["no such value"]
    elif isinstance(default, (int, float)) or default is None:
        probes = [-1e9, -1.0, 0.0, 0.5, 1.0, 2.0, 1e9, float("nan")]
    elif isinstance(default, tuple) and len(default) == 2 and all(isinstance(x, (int, float)) for x in default):
        probes = [(3.0, 1.0), (-1.0, 1.0)]
    else:
        return ""
    found = []
    for p in probes:
        try:
            cls.from_dict({**base, name: p})
        except ConfigError as e:
            text = re.split(r",? got |, got$", e.problem)[0].strip()
            if e.key.split(".")[-1] == name and text not in found:
                found.append(text)
        except (TypeError, ValueError):
            pass
    return "; ".join(found)


def config_rows(cls, prefix: str, skip=(), base: dict | None = None) -> list[tuple]:
    """``(key, default, unit, range, meaning)`` of every field of a Config class."""
    comments = field_comments(cls)
    rows = []
    defaults = cls.from_dict(dict(base or {}))
    for f in dataclasses.fields(cls):
        if f.name in skip or not f.init:
            continue
        value = getattr(defaults, f.name)
        rows.append((f"{prefix}.{f.name}", _fmt(value), unit_of(f.name), probe_range(cls, f.name, value, base),
                     comments.get(f.name, "")))
    return rows


def scenario_rows() -> list[tuple]:
    from ..scenario import builder as B

    rows = []

    def default_of(k) -> str:
        d = k.default
        if d is B._MISSING:
            return ""
        if isinstance(d, list) and any(isinstance(x, dict) for x in d):
            return "(below)"
        if isinstance(d, dict):
            return "{}" if not d else "(below)"
        if isinstance(d, list):
            return "[" + ", ".join(_fmt(x) for x in d) + "]"
        return _fmt(d)

    def walk(keys: dict, prefix: str, cls: str | None = None):
        for k in keys.values():
            path = f"{prefix}.{k.name}"
            kind = k.kind
            default = default_of(k)
            if k.name == "behaviour" and cls is not None:
                rows.append((path, f'"{next(iter(B.BEHAVIOURS[cls]))}"', "", " | ".join(B.BEHAVIOURS[cls]), k.doc))
                continue
            if kind.startswith("config:"):
                rows.append((path, "(table)", "", "", k.doc))
                continue
            if kind.startswith(("named:", "list:", "table:", "group:")):
                sub = kind.split(":", 1)[1]
                rows.append((path, default, k.unit, k.allowed, k.doc))
                child = {"named": f"{path}.NAME", "list": f"{path}[]", "table": path, "group": path}[kind.split(":")[0]]
                if kind.startswith("group:"):
                    walk(B.GROUP_KEYS[sub], path, sub)
                    rows.append((f"{path}.NAME", "", "", "", f"a named {sub[:-1]} group: the keys of {path} again"))
                    continue
                walk(B.TABLES[sub], child)
                continue
            rows.append((path, default, k.unit, k.allowed, k.doc))

    walk(B.SCENARIO_KEYS, "scenario")
    return rows


def sensor_rows() -> dict[str, list[tuple]]:
    from ..sensing import RadarRays
    from ..sensors.labels import LabelConfig
    from ..sensors.lidar import LidarConfig
    from ..sensors.odometry import OdometryConfig
    from ..sensors.radar import RadarConfig
    from ..sensors.radar.config import MaterialRCS
    from ..sensors.rig import Mounting, SensorRig

    rig = [("rig.preset", '"default"', "", "default", "VoD's calibration (the only preset)")]
    for sensor in ("radar", "lidar", "camera"):
        m = SensorRig().mounting(sensor)
        for f in dataclasses.fields(Mounting):
            comment = field_comments(Mounting).get(f.name, "")
            rows_default = f"{getattr(m, f.name):.4g} (VoD)"
            rig.append((f"rig.{sensor}.{f.name}", rows_default, unit_of(f.name) or "m", "finite", comment))
    rig += config_rows(SensorRig, "rig")
    radar = [("radar.preset", '"vod"', "", " | ".join(RadarConfig.presets()), "the preset the fields below change")]
    radar += config_rows(RadarConfig, "radar", skip=("materials", "default_material"))
    materials = config_rows(MaterialRCS, "radar.materials.NAME", base={"diffuse_db": 0.0})
    materials[0] = materials[0][:1] + ("(required)",) + materials[0][2:]
    radar += materials
    radar.append(("radar.materials.NAME", "", "", "road | sidewalk | concrete | glass | metal | vegetation | human | "
                  "bicycle, or a code", "a material's RCS density, replaced whole; the others keep the preset's"))
    radar.append(("radar.default_material", "{diffuse_db = -10.0}", "", "", "the RCS density of unknown material codes"))
    lidar = [("lidar.enabled", "true", "", "true / false", "simulate the lidar (the slow part)")]
    lidar += config_rows(LidarConfig, "lidar")
    odometry = [("odometry.preset", '"default"', "", " | ".join(OdometryConfig.presets()), "noise preset ('none': "
                 "exact poses)")] + config_rows(OdometryConfig, "odometry")
    from ..sensors.timing import TimingConfig

    return {"rig": rig, "radar": radar, "lidar": lidar, "timing": config_rows(TimingConfig, "timing"),
            "odometry": odometry, "labels": config_rows(LabelConfig, "labels"),
            "radar_rays": config_rows(RadarRays, "radar_rays"),
            "raycaster": [("raycaster", '"embree"', "", "embree | pybullet", "the ray caster")]}


def streetscape_rows() -> list[tuple]:
    from ..scenario.streets import StreetLayout, Streetscape

    return config_rows(StreetLayout, "scenario.street") + config_rows(Streetscape, "scenario.streetscape")


def behaviour_rows() -> list[tuple]:
    """``(class, behaviour, the defaults it changes)``."""
    from ..scenario import builder as B

    return [(cls, name, ", ".join(f"`{k} = {_fmt(v) if not isinstance(v, list) else v}`" for k, v in changes.items())
             or "(the defaults above)") for cls, table in B.BEHAVIOURS.items() for name, changes in table.items()]


def all_keys() -> list[str]:
    """Every key path the document lists."""
    rows = scenario_rows() + streetscape_rows() + [r for rs in sensor_rows().values() for r in rs]
    return [r[0] for r in rows]


def _table(rows) -> str:
    def cell(x):
        return str(x).replace("|", "\\|").replace("\n", " ")

    lines = ["| key | default | unit | range | what |", "|---|---|---|---|---|"]
    lines += ["| `" + r[0] + "` | " + " | ".join(cell(x) for x in r[1:]) + " |" for r in rows]
    return "\n".join(lines)


def markdown() -> str:
    """The key tables of ``docs/specs.md`` (between its ``keys`` markers)."""
    behaviours = ["| class | behaviour | changes |", "|---|---|---|"] + \
        [f"| {c} | `{b}` | {w} |" for c, b, w in behaviour_rows()]
    parts = ["### `[scenario]`", "", _table(scenario_rows()), "", "Behaviours (`behaviour`), each a set of "
             "defaults for the keys above; the first of a class is its default:", "", "\n".join(behaviours), "",
             "### `[scenario.street]` and `[scenario.streetscape]`", "", _table(streetscape_rows()), ""]
    for name, rows in sensor_rows().items():
        title = f"`{name}`" if name == "raycaster" else f"`[{name}]`"
        parts += [f"### {title}", "", _table(rows), ""]
    return "\n".join(parts).rstrip() + "\n"


if __name__ == "__main__":
    print(markdown(), end="")
