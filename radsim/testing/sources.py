"""Where a test's frames come from, how to say so, and a cache that simulates each source once.

A *source* is one of:

- a scenario preset name (``"straight"``, ``"urban"``, ``"intersection"``), simulated with
  ``frames=20, seed=0, radar="vod", lidar=False`` unless told otherwise (any other
  :class:`radsim.Simulator` keyword is passed on);
- an exact-answer scene (:class:`radsim.testing.scenes.Scene`); keywords replace its fields
  (``seed=3``, ``radar="vod"``);
- a :class:`radsim.Simulator` (all its frames);
- a list of :class:`radsim.frame.Frame` objects with truth (used as they are).

:func:`load_frames` turns any of them into :class:`Frames`, a list that remembers its
:class:`Spec` so that a failure message can say where the frames came from and how to make
them again. :class:`FrameCache` (the ``radsim_frames`` fixture of the pytest plugin) simulates a
preset or scene once per distinct spec and hands out the same frames afterwards.
"""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np

PRESET_DEFAULTS = {"frames": 20, "seed": 0, "radar": "vod", "lidar": False}
#: radsim score-ego / score-accumulation can rebuild a preset source with these keywords only
_CLI_RADARS = ("vod", "ideal")


@dataclass(frozen=True)
class Spec:
    """How a list of frames was made: ``kind`` is ``"preset"``, ``"scene"``, ``"simulator"`` or
    ``"frames"``; ``value`` the preset name, the Scene, or a description; ``options`` the
    keywords of a preset, as sorted ``(key, value)`` pairs."""

    kind: str
    value: object
    options: tuple = ()

    def describe(self) -> str:
        """One line for messages: ``preset 'urban' (seed 0, 20 frames, vod radar)``."""
        if self.kind == "preset":
            o = dict(self.options)
            extra = [f"{k}={v!r}" for k, v in self.options if k not in PRESET_DEFAULTS]
            return (f"preset {self.value!r} (seed {o['seed']}, {o['frames']} frames, {o['radar']} radar"
                    + (", lidar" if o["lidar"] else "") + "".join(f", {e}" for e in extra) + ")")
        if self.kind == "scene":
            return self.value.describe()
        return str(self.value)

    def python(self) -> str | None:
        """Python arguments that rebuild the source (``"'urban', frames=20, seed=0"``), or None."""
        if self.kind == "preset":
            return ", ".join([repr(self.value)] + [f"{k}={v!r}" for k, v in self.options])
        if self.kind == "scene":
            return f"radsim.testing.scenes.{self.value.python()}"
        return None

    def cli(self, command: str = "score-ego") -> list[str] | None:
        """The ``--scenario ...`` options of ``radsim score-ego`` or ``score-accumulation`` that
        simulate the same radar frames, or None when the command line cannot express the source
        (score-ego always simulates the lidar; score-accumulation with ``--lidar``)."""
        if self.kind != "preset":
            return None
        o = dict(self.options)
        rest = {k: v for k, v in o.items() if k not in PRESET_DEFAULTS}
        stamps = rest.get("timing") == {"expose_radar_timestamp": True}  # --expose-radar-timestamp
        if stamps:
            del rest["timing"]
        if rest or o["radar"] not in _CLI_RADARS:
            return None
        return (["--scenario", str(self.value), "--seed", str(o["seed"]), "--frames", str(o["frames"]),
                 "--radar", o["radar"]] + (["--expose-radar-timestamp"] if stamps else [])
                + (["--lidar"] if o["lidar"] and command == "score-accumulation" else []))


class Frames(list):
    """A list of :class:`radsim.frame.Frame` that remembers its source (``.spec``, a :class:`Spec`)."""

    def __init__(self, frames, spec: Spec):
        super().__init__(frames)
        self.spec = spec


def _preset_names() -> tuple[str, ...]:
    from ..scenario.presets import PRESETS

    return tuple(PRESETS)


def _is_scene(source) -> bool:
    from .scenes import Scene

    return isinstance(source, Scene)


def resolve(source, **options) -> Spec:
    """The :class:`Spec` of a preset name or a Scene with ``options`` applied (None otherwise)."""
    if isinstance(source, str):
        if source not in _preset_names():
            raise ValueError(f"source: unknown preset {source!r}; give one of {', '.join(_preset_names())}, "
                             "a radsim.testing.scenes.Scene, a Simulator or a list of Frames with truth")
        merged = {**PRESET_DEFAULTS, **options}
        return Spec("preset", source, tuple(sorted(merged.items())))
    if _is_scene(source):
        import dataclasses

        fields = [f.name for f in dataclasses.fields(source)]
        unknown = sorted(set(options) - set(fields))
        if unknown:
            raise ValueError(f"source: {unknown[0]!r} is not a Scene field; a Scene takes {', '.join(fields)}")
        return Spec("scene", source.replace(**options) if options else source)
    return None


def load_frames(source, **options) -> Frames:
    """The frames of ``source`` (see the module docstring), simulated now; no caching.

    ``options``: for a preset, :class:`radsim.Simulator` keywords (``frames``, ``seed``,
    ``radar``, ``lidar``, ``timing``, ...); for a Scene, fields to replace. Raises ValueError
    (one line) on an unknown source or frames without truth.
    """
    spec = resolve(source, **options)
    if spec is not None:
        return simulate(spec)
    if options:
        raise ValueError(f"source: options {sorted(options)} only apply to a preset name or a Scene, "
                         f"not to a {type(source).__name__}")
    from ..simulator import Simulator

    if isinstance(source, Simulator):
        sc = source.config
        what = f"a Simulator ({sc['scenario']}, seed {sc['seed']}, {len(source)} frames)"
        return Frames([source.frame(i) for i in range(len(source))], Spec("simulator", what))
    if isinstance(source, Frames):
        return source
    if isinstance(source, (list, tuple)):
        frames = list(source)
        check_truth(frames)
        seqs = sorted({f.observation.sequence for f in frames})
        idx = [f.observation.index for f in frames]
        what = (f"the {len(frames)} frames given (sequence{'s' if len(seqs) > 1 else ''} "
                f"{', '.join(map(str, seqs))}, frames {min(idx)}-{max(idx)})") if frames else "no frames"
        return Frames(frames, Spec("frames", what))
    raise ValueError(f"source: give a preset name ({', '.join(_preset_names())}), a radsim.testing.scenes.Scene, "
                     f"a Simulator or a list of Frames with truth; got {type(source).__name__}")


def check_truth(frames) -> None:
    """Raise ValueError unless every item is a Frame with truth (what scoring needs)."""
    for k, f in enumerate(frames):
        if getattr(f, "truth", None) is None or getattr(f, "observation", None) is None:
            raise ValueError(f"source: item {k} is not a radsim Frame with truth (got {type(f).__name__}): "
                             "exact scoring needs simulated frames")


def simulate(spec: Spec) -> Frames:
    """Simulate the frames of a preset or scene :class:`Spec`."""
    if spec.kind == "scene":
        return spec.value.simulate()
    from ..simulator import Simulator

    sim = Simulator(spec.value, **dict(spec.options))
    return Frames([sim.frame(i) for i in range(len(sim))], spec)


def _freeze(value):
    """A hashable, order-independent form of keyword values (dicts, lists, arrays, configs)."""
    if isinstance(value, dict):
        return ("dict",) + tuple(sorted((k, _freeze(v)) for k, v in value.items()))
    if isinstance(value, (list, tuple)):
        return ("seq",) + tuple(_freeze(v) for v in value)
    if isinstance(value, np.ndarray):
        return ("array", value.shape, value.dtype.str, value.tobytes())
    to_dict = getattr(value, "to_dict", None)
    if callable(to_dict):
        return ("config", type(value).__qualname__, _freeze(to_dict()))
    try:
        hash(value)
    except TypeError:
        return ("repr", repr(value))
    return value


class FrameCache:
    """Frames by source spec: each preset or scene (with its options) is simulated once.

    ``cache(source, **options)`` returns :class:`Frames` (a new list of the same, shared Frame
    objects each call: do not modify the frames). A Simulator or a list of frames is passed
    through uncached. ``simulations`` counts the sources simulated, ``hits`` the calls served
    from the cache.
    """

    def __init__(self):
        self._store: dict = {}
        self.simulations = 0
        self.hits = 0

    def key(self, source, **options):
        spec = resolve(source, **options)
        if spec is None:
            return None, None
        if spec.kind == "scene":
            return spec, ("scene", spec.value)
        return spec, ("preset", spec.value, _freeze(dict(spec.options)))

    def __call__(self, source, **options) -> Frames:
        spec, key = self.key(source, **options)
        if key is None:
            return load_frames(source, **options)
        if key in self._store:
            self.hits += 1
        else:
            self._store[key] = simulate(spec)
            self.simulations += 1
        return Frames(self._store[key], spec)

    def __len__(self) -> int:
        return len(self._store)

    def __contains__(self, source) -> bool:
        return self.key(source)[1] in self._store

    def clear(self) -> None:
        self._store.clear()


__all__ = ["FrameCache", "Frames", "PRESET_DEFAULTS", "Spec", "check_truth", "load_frames", "resolve", "simulate"]
