"""A spec: a scenario and the sensors, as a TOML file, a JSON file or a dict, validated as a whole.

::

    spec = Spec.load("drive.toml")              # or a dict, or a JSON file
    spec.problems                               # [] (a bad spec raises SpecError with all of them)
    sim = spec.simulator(seed=0, frames=100)    # == Simulator.from_spec("drive.toml", seed=0, frames=100)
    spec.to_dict()                              # every value resolved: what radsim.json records

Tables (every key with its unit, default and range: ``docs/specs.md``):

* ``[scenario]``: the scene and the drive (:mod:`radsim.scenario.builder`); default the ``urban`` preset;
* ``[rig]``: where the sensors sit (``[rig.radar]``, ``[rig.lidar]``, ``[rig.camera]``: x, y, z,
  roll_deg, pitch_deg, yaw_deg in the ego frame; VoD's rig by default; :class:`SensorRig` fields);
* ``[radar]``: a preset (``preset = "vod"``) and any :class:`RadarConfig` field, ``[radar.materials]`` too;
* ``[lidar]``: ``enabled`` and any :class:`LidarConfig` field; ``[timing]``, ``[odometry]``
  (a preset and fields), ``[labels]``, ``[radar_rays]``; ``raycaster = "embree"``.

A table may also be a preset's name (``radar = "ideal"``, ``odometry = "none"``). TOML has no
null: ``"none"`` stands for None (``max_reports = "none"``). Seeds, sequences and the number of
frames are not part of a spec: they say which realisations of it to simulate
(``Simulator.from_spec(path, seed=3, frames=100)``, ``radsim generate --spec path --seed 3``).
"""
from __future__ import annotations

import copy
import dataclasses
import json
import tomllib
from pathlib import Path

from ..config import ConfigError, plain
from ..scenario.builder import ScenarioSpec, config_problems, none_values
from .errors import SpecError

TABLES = ("scenario", "rig", "radar", "lidar", "timing", "odometry", "labels", "radar_rays", "raycaster")
#: Simulator keywords and the table each one is written to
OPTION_TABLES = {"radar": "radar", "rig": "rig", "lidar_config": "lidar", "timing": "timing",
                 "odometry": "odometry", "labels": "labels", "radar_rays": "radar_rays", "raycaster": "raycaster"}


def _configs():
    from ..sensing import RadarRays
    from ..sensors.labels import LabelConfig
    from ..sensors.lidar import LidarConfig
    from ..sensors.odometry import OdometryConfig
    from ..sensors.radar import RadarConfig
    from ..sensors.timing import TimingConfig

    return {"radar": RadarConfig, "lidar": LidarConfig, "timing": TimingConfig, "odometry": OdometryConfig,
            "labels": LabelConfig, "radar_rays": RadarRays}


def read(source) -> tuple[dict, Path | None, str]:
    """``(data, folder, name)`` of a spec source: a ``.toml`` or ``.json`` file, or a dict (its
    relative mesh paths are then relative to the current folder). OSError for a missing file,
    SpecError for one that is not TOML / JSON."""
    if isinstance(source, dict):
        return copy.deepcopy(source), None, "<dict>"
    path = Path(source)
    if path.is_dir():
        raise SpecError([ConfigError("", "is a folder, not a spec file (.toml or .json)")], str(path))
    text = path.read_text()  # OSError names the file
    try:
        data = json.loads(text) if path.suffix.lower() == ".json" else tomllib.loads(text)
    except (tomllib.TOMLDecodeError, json.JSONDecodeError, UnicodeDecodeError) as e:
        kind = "JSON" if path.suffix.lower() == ".json" else "TOML"
        raise SpecError([ConfigError("", f"not valid {kind} ({e})")], str(path)) from None
    if isinstance(data, dict) and data.get("format") == "radsim-vod" and isinstance(data.get("spec"), dict):
        data = data["spec"]  # a dataset's radsim.json: the spec it was generated from
    if not isinstance(data, dict):
        raise SpecError([ConfigError("", f"must hold a table of the spec's tables, got {type(data).__name__}")],
                        str(path))
    return data, path.parent.resolve(), str(path)


def is_spec_path(value) -> bool:
    """Whether ``value`` names a spec file (a str or Path ending in .toml or .json)."""
    return isinstance(value, (str, Path)) and str(value).lower().endswith((".toml", ".json"))


class Spec:
    """A validated spec: :class:`ScenarioSpec`, :class:`SensorRig`, the radar, lidar, timing,
    odometry, label and ray configs and the ray caster (see the module docstring)."""

    def __init__(self, scenario: ScenarioSpec, rig, radar, lidar: bool, lidar_config, timing, odometry, labels,
                 radar_rays, raycaster: str, source: str = ""):
        self.scenario, self.rig, self.radar = scenario, rig, radar
        self.lidar, self.lidar_config = bool(lidar), lidar_config
        self.timing, self.odometry, self.labels = timing, odometry, labels
        self.radar_rays, self.raycaster = radar_rays, raycaster
        self.source = source

    # --- loading --------------------------------------------------------------------------------
    @classmethod
    def load(cls, source, **options) -> "Spec":
        """A spec from a file or a dict, with Simulator options laid over it (:meth:`with_options`)."""
        data, folder, name = read(source)
        spec = cls.from_dict(data, folder, name)
        return spec.with_options(**options) if options else spec

    @classmethod
    def from_dict(cls, data: dict, base_dir=None, source: str = "<dict>") -> "Spec":
        problems = []
        made = {}
        unknown = [k for k in data if k not in TABLES]
        for k in unknown:
            problems.append(ConfigError(k, f"unknown table; a spec has {', '.join(TABLES)}"))
        try:
            made["scenario"] = ScenarioSpec.from_dict(data.get("scenario", {"preset": "urban"}), base_dir, source)
        except SpecError as e:
            problems += e.problems
        made["rig"] = _rig(data.get("rig"), problems)
        configs = _configs()
        for name, cfg in configs.items():
            value = data.get(name)
            if name == "lidar" and isinstance(value, dict):
                value = dict(value)
                enabled = value.pop("enabled", True)
                if not isinstance(enabled, bool):
                    problems.append(ConfigError("lidar.enabled", f"must be true or false, got {enabled!r}"))
                made["lidar_enabled"] = enabled
            elif name == "lidar" and isinstance(value, bool):
                made["lidar_enabled"], value = value, None
            made[name] = _config(cfg, value, name, problems)
        raycaster = data.get("raycaster", "embree")
        from ..raycast import BACKENDS

        if raycaster not in BACKENDS:
            problems.append(ConfigError("raycaster", f"must be one of {', '.join(BACKENDS)}, got {raycaster!r}"))
        if problems:
            raise SpecError(problems, source)
        return cls(made["scenario"], made["rig"], made["radar"], made.get("lidar_enabled", True), made["lidar"],
                   made["timing"], made["odometry"], made["labels"], made["radar_rays"], raycaster, source)

    @classmethod
    def from_options(cls, scenario="urban", **options) -> "Spec":
        """A spec from Simulator-style arguments: a preset name (or a ScenarioSpec, a spec file, a
        spec dict) and keywords (``radar="ideal"``, ``timing={...}``, ``lidar=False``, preset options)."""
        if isinstance(scenario, ScenarioSpec):
            spec = cls(scenario, *_defaults())
        elif isinstance(scenario, dict) or is_spec_path(scenario):
            spec = cls.load(scenario)
        elif isinstance(scenario, str):
            spec = cls(ScenarioSpec.preset(scenario), *_defaults())
        else:
            raise ConfigError("scenario", f"must be a preset name, a spec file, a spec dict or a ScenarioSpec, got "
                                          f"{type(scenario).__name__}")
        return spec.with_options(**options)

    def with_options(self, **options) -> "Spec":
        """This spec with Simulator keywords laid over it: ``radar``, ``rig``, ``lidar`` (a bool, or a
        table with ``enabled``), ``lidar_config``, ``timing``, ``odometry``, ``labels``,
        ``radar_rays``, ``raycaster`` replace (a dict: merges into) their table; anything else is a
        scenario option (``duration``, ``actors``, ``pedestrians``, ...)."""
        from ..sensors.rig import SensorRig

        spec = copy.copy(self)
        scenario_options = {}
        configs = _configs()
        for name, value in options.items():
            if name in ("radar", "lidar_config", "timing", "odometry", "labels", "radar_rays"):
                table = OPTION_TABLES[name]
                current = getattr(spec, "lidar_config" if table == "lidar" else table)
                setattr(spec, "lidar_config" if table == "lidar" else table,
                        _laid_over(configs[table], current, value, name))
            elif name == "rig":
                spec.rig = SensorRig.coerce(value, "rig") if not isinstance(value, dict) else _rig_over(spec.rig, value)
            elif name == "lidar":
                if isinstance(value, dict):
                    value = dict(value)
                    spec.lidar = bool(value.pop("enabled", spec.lidar))
                    spec.lidar_config = _laid_over(configs["lidar"], spec.lidar_config, value, "lidar")
                else:
                    spec.lidar = bool(value)
            elif name == "raycaster":
                spec.raycaster = value
            else:
                scenario_options[name] = value
        if scenario_options:
            spec.scenario = spec.scenario.replace(**scenario_options)
        return spec

    # --- using it -------------------------------------------------------------------------------
    def simulator_options(self) -> dict:
        """The Simulator keywords of this spec (its configs as objects)."""
        return dict(lidar=self.lidar, radar=self.radar, rig=self.rig, lidar_config=self.lidar_config,
                    timing=self.timing, odometry=self.odometry, labels=self.labels, radar_rays=self.radar_rays,
                    raycaster=self.raycaster)

    def simulator(self, seed: int = 0, sequence: int = 0, frames: int | None = None, **options):
        """The Simulator of one realisation of this spec (``options`` laid over it)."""
        from ..simulator import Simulator

        spec = self.with_options(**options) if options else self
        return Simulator(spec.scenario, seed=seed, sequence=sequence, frames=frames, **spec.simulator_options())

    def for_frames(self, frames: int) -> "Spec":
        """This spec, its scenario lengthened when ``frames`` delivered frames need a longer drive
        (the Simulator's rule: ``(frames - 1) / lidar_rate + 0.5`` s)."""
        need = (frames - 1) / self.timing.lidar_rate_hz
        if need <= self.scenario.duration:
            return self
        spec = copy.copy(self)
        spec.scenario = self.scenario.replace(duration=need + 0.5)
        return spec

    def to_dict(self) -> dict:
        """Every table resolved (plain data): ``Spec.from_dict(spec.to_dict())`` gives the same frames."""
        return plain({
            "scenario": self.scenario.to_dict(),
            "rig": self.rig.to_dict(),
            "radar": self.radar.to_dict(),
            "lidar": {"enabled": self.lidar, **self.lidar_config.to_dict()},
            "timing": self.timing.to_dict(),
            "odometry": self.odometry.to_dict(),
            "labels": self.labels.to_dict(),
            "radar_rays": self.radar_rays.to_dict(),
            "raycaster": self.raycaster,
        })

    def __repr__(self) -> str:
        return f"Spec({self.scenario.name!r}, radar, rig, lidar={self.lidar}, source={self.source!r})"


def _defaults():
    """The default sensor tables (VoD's rig, radar, lidar, timing, odometry, labels), as Spec arguments."""
    from ..sensors.rig import SensorRig

    configs = _configs()
    return (SensorRig(), configs["radar"].preset("vod"), True, configs["lidar"](), configs["timing"](),
            configs["odometry"].preset("default"), configs["labels"](), configs["radar_rays"](), "embree")


def _config(cls, value, path: str, problems: list):
    """A Config from a table (or a preset name, or None: its default preset); problems collected."""
    if value is None:
        return cls.preset(cls.presets()[0])
    if isinstance(value, str):
        if value not in cls.presets():
            problems.append(ConfigError(path, f"unknown preset {value!r}; choose from {', '.join(cls.presets())}"))
            return None
        return cls.preset(value)
    found = config_problems(cls, value, path)
    if found:
        problems += found
        return None
    return cls.from_dict(none_values(value), path)


def _laid_over(cls, current, value, path: str):
    """A Simulator keyword over a spec's config: an object or a preset name replaces it, a dict merges
    into it (its ``preset``, when given, replaces it first)."""
    if isinstance(value, dict):
        base = {} if "preset" in value else current.to_dict()
        problems = []
        cfg = _config(cls, {**base, **value}, path, problems)
        if problems:
            raise SpecError(problems)
        return cfg
    if isinstance(value, cls):
        return value
    if hasattr(value, "config") and isinstance(getattr(value, "config"), cls):  # a RadarModel
        return value.config
    return cls.coerce(value, path)


def _rig(value, problems: list):
    from ..sensors.rig import SENSORS, Mounting, SensorRig

    if value is None:
        return SensorRig()
    if isinstance(value, str):
        return _config(SensorRig, value, "rig", problems)
    if not isinstance(value, dict):
        problems.append(ConfigError("rig", f"must be a table, got {type(value).__name__}"))
        return None
    known = ("preset",) + tuple(f.name for f in dataclasses.fields(SensorRig))
    for k in value:
        if k not in SENSORS and k not in known:
            problems.append(ConfigError(f"rig.{k}", f"unknown key; allowed: {', '.join(SENSORS)} (mountings), "
                                                    f"{', '.join(known)}"))
    fields = {k: v for k, v in value.items() if k in known}
    mountings = {k: v for k, v in value.items() if k in SENSORS}
    n = len(problems)
    for sensor, m in mountings.items():
        if not isinstance(m, dict):
            problems.append(ConfigError(f"rig.{sensor}", "must be a table of x, y, z (m), roll_deg, pitch_deg, "
                                                         "yaw_deg"))
        else:
            problems += config_problems(Mounting, m, f"rig.{sensor}")
    base = _config(SensorRig, fields, "rig", problems)
    if len(problems) > n or base is None:
        return None
    try:
        return base.mounted("rig", **mountings)
    except ConfigError as e:
        problems.append(e)
        return None


def _rig_over(rig, value: dict):
    from ..sensors.rig import SENSORS

    fields = {k: v for k, v in value.items() if k not in SENSORS}
    mountings = {k: v for k, v in value.items() if k in SENSORS}
    base = rig if not fields else _laid_over(type(rig), rig, fields, "rig")
    return base.mounted("rig", **mountings) if mountings else base


def problems(source) -> list[ConfigError]:
    """Every problem of a spec (file or dict), for ``radsim spec check``: the static checks of
    every table, then, when those pass, a build of the scenario for seed 0 (a problem that depends
    on the draws, as a count drawn negative, names its key too). [] for a good spec."""
    try:
        spec = Spec.load(source)
    except SpecError as e:
        return e.problems
    try:
        spec.scenario.build(0)
    except ConfigError as e:
        return e.problems if isinstance(e, SpecError) else [e]
    return []


__all__ = ["Spec", "TABLES", "is_spec_path", "problems", "read"]
