"""Scenario presets: ``straight``, ``urban`` (the default), ``intersection``, ``campus`` and ``old_town``.

Each preset is a spec file ``radsim/scenario/specs/NAME.toml`` (its ``[scenario]`` table), built by
:class:`radsim.scenario.builder.ScenarioSpec` like any spec a user writes; ``radsim spec show
NAME`` prints it as an editable file. :data:`PRESETS` maps each name to a function
``(seed, sequence=0, **options) -> Scenario`` whose options are the preset options
(:func:`radsim.scenario.builder.apply_options`: ``duration``, ``actors``, ``cars`` /
``cyclists`` / ``pedestrians``, the preset's named values, any ``[scenario]`` table)::

    make_scenario("urban", seed=0, pedestrians=10)
    PRESETS["straight"](1, speed_kmh=30)

The seed varies the placements, the street furniture and the actors; the layout follows the preset.
"""
from __future__ import annotations

from collections.abc import Mapping

from .builder import PRESET_NAMES, ScenarioSpec, preset_duration
from .streets import StreetLayout, Streetscape  # noqa: F401 (where they always were)
from .world import Scenario


class Preset:
    """A preset as a function ``(seed, sequence=0, **options) -> Scenario``."""

    def __init__(self, name: str):
        self.name = name
        self.__doc__ = f"Scenario preset {name!r} (radsim/scenario/specs/{name}.toml)."

    @property
    def duration(self) -> float:
        """The preset's default duration (s)."""
        return preset_duration(self.name)

    def spec(self, **options) -> ScenarioSpec:
        return ScenarioSpec.preset(self.name, **options)

    def __call__(self, seed: int, sequence: int = 0, **options) -> Scenario:
        return self.spec(**options).build(seed, sequence)

    def __repr__(self) -> str:
        return f"<scenario preset {self.name}>"


class _Presets(Mapping):
    def __init__(self):
        self._presets = {name: Preset(name) for name in PRESET_NAMES}

    def __getitem__(self, name: str) -> Preset:
        return self._presets[name]

    def __iter__(self):
        return iter(self._presets)

    def __len__(self) -> int:
        return len(self._presets)


PRESETS = _Presets()


def make_scenario(name: str = "urban", seed: int = 0, sequence: int = 0, **options) -> Scenario:
    """Build a preset scenario by name for (seed, sequence); options are preset options (``duration``, ...)."""
    if name not in PRESETS:
        raise ValueError(f"unknown scenario preset {name!r}; choose one of: {', '.join(PRESETS)}")
    return PRESETS[name](seed, sequence=sequence, **options)


__all__ = ["PRESETS", "Preset", "StreetLayout", "Streetscape", "make_scenario"]
