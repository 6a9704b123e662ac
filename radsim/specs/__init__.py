"""Specs: your own scenes and sensors as files (TOML or JSON; a dict in Python).

::

    from radsim import Simulator
    sim = Simulator.from_spec("drive.toml", seed=0)        # or Simulator("drive.toml", seed=0)
    from radsim.specs import Spec
    Spec.load("drive.toml").to_dict()                      # every value resolved (radsim.json records it)

``radsim spec show PRESET`` prints a preset as an editable file; ``radsim spec check FILE`` lists
every problem of a file, one line each with its key path. The tables and every key:
``docs/specs.md``; the modules: :mod:`radsim.specs.spec` (loading, validation, resolving),
:mod:`radsim.scenario.builder` (the ``[scenario]`` table), :mod:`radsim.specs.toml` (writing TOML).
"""
from __future__ import annotations

from .errors import SpecError

__all__ = ["Spec", "SpecError", "dumps", "problems"]


def __getattr__(name):  # lazily: radsim.scenario imports SpecError from here while it initialises
    if name in ("Spec", "problems", "read", "is_spec_path"):
        from . import spec

        return getattr(spec, name)
    if name == "dumps":
        from .toml import dumps

        return dumps
    raise AttributeError(f"module 'radsim.specs' has no attribute {name!r}")
