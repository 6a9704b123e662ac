"""Methods by name: the estimator and corrector registries, plug-ins, and the one resolver.

::

    register_estimator("em-cv", "my_pkg.methods:ConstVelEgo", speed=5.0)  # a class, callable or "module:Class"
    make_estimator("em-cv")                                   # a registered name
    make_estimator("em-cv?speed=8")                           # ... with options (values as JSON, else strings)
    make_estimator("my_pkg.methods:ConstVelEgo?speed=8")      # any importable class, unregistered
    make_estimator(ConstVelEgo(speed=8))                      # an instance, used as it is

Every place that takes a method (``radsim score-ego --methods``, ``score-accumulation --ego/--dyn``,
``accumulate --ego/--dyn``, ``demo``; ``score_methods``, ``score_accumulation``, ``Accumulator``,
``accumulate_sequence``) resolves it here, so all these forms work everywhere. A table shows the
method's ``name``: the registered name (with its ``?options`` as written), else the class's own
``name`` attribute, else its ``module:Class`` string.

Installed packages add methods without code changes through entry points, in their
``pyproject.toml``::

    [project.entry-points."radsim.estimators"]
    em-cv = "my_pkg.methods:ConstVelEgo"
    [project.entry-points."radsim.correctors"]
    dyn-cv = "my_pkg.methods:ConstVelCorrector"

The groups are read when a name is first looked up or listed (not on import), the classes
imported when first built. A name registered twice is an error that names both sources.
``ESTIMATORS.refresh()`` re-reads the entry points (after a ``pip install`` in a running session).

``registry.select(methods, lidar=..., truth=...)`` expands ``"all"`` to the registered methods the
data can feed (capabilities ``needs_lidar``, ``reads_truth``; see
:class:`accumulate.ego.base.EgoEstimator`) and returns one line per left-out group saying why.
"""
from __future__ import annotations

import importlib
import json
from collections.abc import Mapping
from dataclasses import dataclass, field
from importlib import metadata
from urllib.parse import parse_qsl

ESTIMATOR_GROUP = "radsim.estimators"
CORRECTOR_GROUP = "radsim.correctors"


class Capabilities:
    """What a method reads and how it runs: class attributes of estimators and correctors alike
    (instance attributes where an option decides, e.g. GICP on lidar or radar). The scoring, the
    accumulator and the commands read them before a method runs.

    - ``name``: the name tables show (``None``: the registered name, else ``module:Class``);
    - ``needs_lidar``: reads ``Observation.lidar``; left out of ``"all"`` on radar-only data (one
      line says so), an error there when named;
    - ``reads_truth``: handed whole :class:`radsim.frame.Frame` objects with ``.truth`` instead of
      observations (an oracle); refused on data without truth;
    - ``causal``: its result for frame k uses frames <= k only; streaming (``update``,
      ``Accumulator``) needs it.
    """

    name: str | None = None
    needs_lidar: bool = False
    reads_truth: bool = False
    causal: bool = True


def import_target(target: str):
    """The object named by ``"package.module:attr"`` (``attr`` may be dotted: ``Outer.Inner``)."""
    module, sep, attr = target.partition(":")
    if not sep or not module or not attr:
        raise ValueError(f"{target!r} is not of the form 'package.module:Class'")
    try:
        obj = importlib.import_module(module)
    except ImportError as e:
        raise ValueError(f"cannot import {target!r}: {type(e).__name__}: {e}") from e
    for part in attr.split("."):
        try:
            obj = getattr(obj, part)
        except AttributeError:
            raise ValueError(f"cannot import {target!r}: module {module!r} has no {attr!r}") from None
    return obj


def parse_spec(spec: str) -> tuple[str, dict]:
    """Split ``"name?key=value&key2=value2"`` into the name and its options.

    Values are parsed as JSON where they parse (``0.3``, ``true``, ``[1, 2]``, ``null``), else kept
    as strings (``kernel=huber``); a key given twice is an error.
    """
    base, _, query = spec.partition("?")
    options: dict = {}
    if not query:
        return base, options
    try:
        pairs = parse_qsl(query, keep_blank_values=True, strict_parsing=True)
    except ValueError:
        raise ValueError(f"{spec!r}: options must read ?key=value&key2=value2") from None
    for key, text in pairs:
        if key in options:
            raise ValueError(f"{spec!r}: option {key!r} given twice")
        try:
            options[key] = json.loads(text)
        except ValueError:
            options[key] = text
    return base, options


def target_of(obj) -> str:
    """``"module:QualName"`` of a class, function or instance (how messages and tables name it)."""
    named = obj if isinstance(obj, type) or (callable(obj) and hasattr(obj, "__qualname__")) else type(obj)
    return f"{named.__module__}:{named.__qualname__}"


@dataclass
class Entry:
    """One registered method: its factory (callable or ``"module:attr"``), defaults and origin."""

    name: str
    target: object
    defaults: dict = field(default_factory=dict)
    source: str = ""  # "my_pkg.methods:ConstVel (entry point of my-pkg 0.1)", ...

    def load(self):
        """The factory, imported on first use when registered as a string."""
        if isinstance(self.target, str):
            self.target = import_target(self.target)
        return self.target


class Registry(Mapping):
    """Names -> :class:`Entry` for one kind of method; a read-only mapping plus :meth:`register`.

    ``kind`` names the kind in messages, ``group`` is the entry-point group, ``interface`` the
    methods an object must have to count as one (an instance given in Python is checked by them).
    """

    def __init__(self, kind: str, group: str, interface: tuple[str, ...]):
        self.kind, self.group, self.interface = kind, group, interface
        self._entries: dict[str, Entry] = {}
        self._plugins: list[str] | None = None  # names from entry points, None until read

    # --- the mapping (reads the entry points first) ------------------------------------------
    def __getitem__(self, name: str) -> Entry:
        self._load_plugins()
        return self._entries[name]

    def __iter__(self):
        self._load_plugins()
        return iter(list(self._entries))

    def __len__(self) -> int:
        self._load_plugins()
        return len(self._entries)

    def __repr__(self) -> str:
        return f"<{self.kind} registry: {', '.join(self)}>"

    # --- registration -------------------------------------------------------------------------
    def register(self, name: str, factory, source: str | None = None, **defaults) -> None:
        """Register ``factory`` (a class, a callable or ``"module:Class"``) as ``name``.

        ``defaults``: keyword options the factory gets unless the caller overrides them.
        """
        if not isinstance(name, str) or not name or any(c in name for c in ":?&= \t"):
            raise ValueError(f"{self.kind} name must be a non-empty string without ':', '?', '&', '=' or "
                             f"spaces, got {name!r}")
        if not (isinstance(factory, str) or callable(factory)):
            raise ValueError(f"{self.kind} {name!r}: the factory must be a class, a callable or "
                             f"'module:Class', got {factory!r}")
        if isinstance(factory, str):  # checked for its form now, imported when first built
            if factory.count(":") != 1:
                raise ValueError(f"{self.kind} {name!r}: {factory!r} is not of the form 'package.module:Class'")
        source = source or (factory if isinstance(factory, str) else target_of(factory))
        if name in self._entries:
            raise ValueError(f'"{name}" registered twice: by {source} and by {self._entries[name].source}')
        self._entries[name] = Entry(name, factory, dict(defaults), source)

    def unregister(self, name: str) -> None:
        """Remove ``name`` (a notebook re-running its registration, a test cleaning up)."""
        self._load_plugins()
        if name not in self._entries:
            raise ValueError(f"no {self.kind} {name!r} is registered")
        del self._entries[name]
        if self._plugins and name in self._plugins:
            self._plugins.remove(name)

    def refresh(self) -> None:
        """Forget the methods read from entry points; they are read again at the next lookup."""
        for name in self._plugins or ():
            self._entries.pop(name, None)
        self._plugins = None

    def _load_plugins(self) -> None:
        if self._plugins is not None:
            return
        added = []
        try:
            for ep in sorted(metadata.entry_points(group=self.group), key=lambda e: e.name):
                dist = getattr(ep, "dist", None)
                origin = f"{dist.name} {dist.version}" if dist is not None else "an unknown distribution"
                self.register(ep.name, ep.value, source=f"{ep.value} (entry point of {origin})")
                added.append(ep.name)
        except ValueError:  # a clash: undo, so that every lookup reports it until it is fixed
            for name in added:
                del self._entries[name]
            raise
        self._plugins = added

    def source(self, name: str) -> str:
        """Where ``name`` was registered (for messages)."""
        return self[name].source

    # --- the resolver ---------------------------------------------------------------------------
    def make(self, spec, **options):
        """Build the method ``spec`` names: a registered name or ``module:Class``, either with
        ``?key=value`` options, a class, a callable, or an instance (returned as it is).

        Keyword ``options`` override the registered defaults and the ``?options``. The result
        has a ``name`` (see the module docstring). Bad input raises ValueError in one line.
        """
        if isinstance(spec, str):
            base, query = parse_spec(spec)
            options = {**query, **options}
            if ":" in base:
                obj = self._call(import_target(base), options, spec)
                label = getattr(obj, "name", None) or base
                name = label + spec[len(base):] if query else label
            else:
                if base not in self:
                    raise ValueError(f"unknown {self.kind} {base!r}; choose from {', '.join(self)} "
                                     "(or give 'package.module:Class')")
                entry = self[base]
                obj = self._call(entry.load(), {**entry.defaults, **options}, spec)
                name = spec  # the registered name, with its options as written
            _set_name(obj, name)
        elif self.is_method(spec) and not isinstance(spec, type):
            if options:
                raise ValueError(f"options {sorted(options)} given with a ready {self.kind} instance")
            obj = spec
            if getattr(obj, "name", None) is None:
                _set_name(obj, target_of(obj))
        elif callable(spec):
            obj = self._call(spec, options, target_of(spec))
            if getattr(obj, "name", None) is None:
                _set_name(obj, target_of(spec))
        else:
            raise ValueError(f"{spec!r} is not a {self.kind}: give a registered name, 'package.module:Class' "
                             "or an instance")
        return obj

    def is_method(self, obj) -> bool:
        return all(callable(getattr(obj, m, None)) for m in self.interface)

    def _call(self, factory, options: dict, label: str):
        try:
            obj = factory(**options)
        except TypeError as e:  # unknown or missing options: say which method
            raise ValueError(f"{self.kind} {label!r}: {e}") from e
        if not self.is_method(obj):
            raise ValueError(f"{label!r} built a {type(obj).__name__}, which is not a {self.kind} "
                             f"(it needs {', '.join(self.interface)})")
        return obj

    def select(self, methods="all", *, lidar: bool = True, truth: bool = True, options: dict | None = None,
               keep: tuple[str, ...] = ()) -> tuple[list, list[str]]:
        """Build the methods to run on data with or without lidar and truth.

        ``methods``: ``"all"``, one spec or a list of specs (``"all"`` inside a list expands in
        place); ``options``: ``{spec: keyword options}``; ``keep``: strings passed through as they
        are, in place (a caller's own pseudo-methods, like a baseline). ``"all"`` keeps the registered methods
        the data can feed and says in one line per reason which it left out; a method named
        explicitly that the data cannot feed raises ValueError. Returns (methods, notes).
        """
        items = [methods] if isinstance(methods, str) or not isinstance(methods, (list, tuple)) else list(methods)
        if methods is None:
            items = ["all"]
        chosen, notes, seen = [], [], set()
        no_lidar, no_truth = [], []
        for item in items:
            if isinstance(item, str) and item == "all":
                for name in self:
                    if name in seen:
                        continue
                    seen.add(name)
                    obj = self.make(name, **(options or {}).get(name, {}))
                    if getattr(obj, "needs_lidar", False) and not lidar:
                        no_lidar.append(obj.name)
                    elif getattr(obj, "reads_truth", False) and not truth:
                        no_truth.append(obj.name)
                    else:
                        chosen.append(obj)
                continue
            if isinstance(item, str):
                if item in seen:
                    continue  # each name once, in the order given
                seen.add(item)
                if item in keep:
                    chosen.append(item)
                    continue
            obj = self.make(item, **((options or {}).get(item, {}) if isinstance(item, str) else {}))
            if getattr(obj, "needs_lidar", False) and not lidar:
                raise ValueError(f"{obj.name} needs lidar and these frames have none")
            if getattr(obj, "reads_truth", False) and not truth:
                raise ValueError(f"{obj.name} reads the truth and these frames have none (real data): "
                                 "it runs on simulated data and radsim generate trees only")
            chosen.append(obj)
        if no_lidar:
            notes.append(f"left out {', '.join(no_lidar)}: {'it needs' if len(no_lidar) == 1 else 'they need'} "
                         "lidar and the frames have none")
        if no_truth:
            notes.append(f"left out {', '.join(no_truth)}: {'it reads' if len(no_truth) == 1 else 'they read'} "
                         "the truth and the frames have none (real data)")
        names = [m if isinstance(m, str) else m.name for m in chosen]
        twice = sorted({n for n in names if names.count(n) > 1})
        if twice:
            raise ValueError(f"two {self.kind}s are named {', '.join(twice)}: register one under another name")
        return chosen, notes


def _set_name(obj, name: str) -> None:
    try:
        obj.name = name
    except AttributeError:  # a read-only name (a property, __slots__): keep the method's own
        pass


# --------------------------------------------------------------------------------------------
# the two registries and the built-in methods (imported when first built, so that importing
# accumulate stays light)
# --------------------------------------------------------------------------------------------
ESTIMATORS = Registry("ego-motion estimator", ESTIMATOR_GROUP, ("estimate_sequence",))
CORRECTORS = Registry("dynamic corrector", CORRECTOR_GROUP, ("prepare", "correct", "reset"))

for _name, _target, _defaults in (
    ("em-p", "accumulate.ego.pose:PoseEgo", {}),
    ("em-g-lidar", "accumulate.ego.gicp:GicpEgo", {"sensor": "lidar"}),
    ("em-g-radar", "accumulate.ego.gicp:GicpEgo", {"sensor": "radar"}),
    ("em-dicp", "accumulate.ego.doppler_icp:DopplerIcpEgo", {}),
    ("em-mg-lidar", "accumulate.ego.average:MovingAverageEgo", {"base": "em-g-lidar"}),
    ("em-vrr", "accumulate.ego.doppler:DopplerEgo", {"model": "3d"}),
    ("em-vrr-angle", "accumulate.ego.doppler:DopplerEgo", {"model": "angle"}),
    ("em-so", "accumulate.ego.objects:StaticObjectEgo", {}),
    ("em-kf", "accumulate.ego.kalman:KalmanEgo", {}),
    ("em-oracle", "accumulate.ego.oracle:OracleEgo", {}),
    ("em-pcac", "accumulate.pcac.methods:PcacEgo", {}),  # learned (torch, imported when built)
):
    ESTIMATORS.register(_name, _target, **_defaults)

for _name, _target in (
    ("none", "accumulate.dynamic:NoCorrection"),
    ("dyn-gt", "accumulate.dynamic:BoxCorrector"),
    ("dyn-vrr", "accumulate.dynamic:RadialVelocityCorrector"),
    ("dyn-vkf", "accumulate.dynamic:DopplerTrackCorrector"),
    ("dyn-oracle", "accumulate.dynamic:OracleCorrector"),
    ("dyn-pcac", "accumulate.pcac.methods:PcacCorrector"),  # learned (torch, imported when built)
):
    CORRECTORS.register(_name, _target)


def register_estimator(name: str, factory, **defaults) -> None:
    """Register an ego-motion estimator: ``factory`` is a class, a callable or ``"module:Class"``."""
    ESTIMATORS.register(name, factory, **defaults)


def register_corrector(name: str, factory, **defaults) -> None:
    """Register a dynamic corrector: ``factory`` is a class, a callable or ``"module:Class"``."""
    CORRECTORS.register(name, factory, **defaults)


def make_estimator(spec, **options):
    """The ego-motion estimator ``spec`` names (name, ``module:Class[?k=v]``, class or instance)."""
    return ESTIMATORS.make(spec, **options)


def make_corrector(spec, **options):
    """The dynamic corrector ``spec`` names (name, ``module:Class[?k=v]``, class or instance)."""
    return CORRECTORS.make(spec, **options)


__all__ = ["CORRECTORS", "CORRECTOR_GROUP", "Capabilities", "ESTIMATORS", "ESTIMATOR_GROUP", "Entry", "Registry",
           "import_target",
           "make_corrector", "make_estimator", "parse_spec", "register_corrector", "register_estimator"]
