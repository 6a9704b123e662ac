"""radsim: a testbed for accumulating sparse 3+1D automotive radar point clouds.

``Simulator`` produces frames (observation + exact truth); ``radsim.datasets`` reads and writes
the View-of-Delft layout; the Gymnasium environments ``radsim/Urban-v0``, ``radsim/Straight-v0``
and ``radsim/Intersection-v0`` are registered once both radsim and gymnasium are imported, in
either order (see :func:`_register_envs_with_gymnasium`).
"""
from __future__ import annotations

import importlib.util
import sys

__version__ = "0.1.0"

from .frame import Calibration, Frame, Labels, ObjectStates, Observation, Poses, Truth  # noqa: E402,F401

#: the registered Gymnasium ids and the scenario preset of each
ENV_IDS = {"radsim/Urban-v0": "urban", "radsim/Straight-v0": "straight", "radsim/Intersection-v0": "intersection"}


def __getattr__(name):  # lazy: importing radsim.frame must stay cheap
    if name == "Simulator":
        from .simulator import Simulator

        return Simulator
    raise AttributeError(f"module 'radsim' has no attribute {name!r}")


def register_envs() -> None:
    """Register :data:`ENV_IDS` with Gymnasium (imports it; ids already registered are kept)."""
    import gymnasium

    for env_id, scenario in ENV_IDS.items():
        if env_id not in gymnasium.registry:
            gymnasium.register(id=env_id, entry_point="radsim.env:RadarEgoMotionEnv", kwargs={"scenario": scenario})


# Registration without importing gymnasium here. `import radsim.frame` runs this file, and a
# reader of frames (a VoD loader, a worker process) should not pay for gymnasium (and what it
# imports) nor depend on it. Gymnasium 1.x has no plugin entry points, so registering "when
# gymnasium is there" takes one of two paths:
#   - gymnasium already imported: register now;
#   - otherwise: a finder on sys.meta_path (Python's import-hook protocol) sees the first
#     `import gymnasium` (any submodule import starts with it), lets the normal finders load it,
#     and registers right after gymnasium's own __init__ has run. It then leaves sys.meta_path, so
#     it costs one name comparison per import until then and nothing after.
# Either way `gymnasium.make("radsim/Urban-v0")` works after `import radsim` and `import gymnasium`
# in any order, and `gymnasium.make("radsim:radsim/Urban-v0")` works with gymnasium alone.
class _LoadThenRegister:
    """Gymnasium's own loader, followed by :func:`register_envs` (an importlib loader)."""

    def __init__(self, loader):
        self._loader = loader

    def create_module(self, spec):
        return self._loader.create_module(spec)

    def exec_module(self, module):
        self._loader.exec_module(module)
        register_envs()

    def __getattr__(self, name):  # resource readers etc. of the real loader
        return getattr(self._loader, name)


class _RegisterOnGymnasiumImport:
    """A sys.meta_path finder that only watches for ``gymnasium`` (see the comment above)."""

    def find_spec(self, fullname, path=None, target=None):
        if fullname != "gymnasium":
            return None
        _remove_hook()
        spec = importlib.util.find_spec("gymnasium")  # the normal finders, this one gone
        if spec is not None and spec.loader is not None:
            spec.loader = _LoadThenRegister(spec.loader)
        return spec


def _remove_hook() -> None:
    sys.meta_path[:] = [f for f in sys.meta_path if not isinstance(f, _RegisterOnGymnasiumImport)]


def _register_envs_with_gymnasium() -> None:
    """Register now if gymnasium is imported, else on its first import (see the comment above)."""
    if sys.modules.get("gymnasium") is not None:
        register_envs()
    elif not any(isinstance(f, _RegisterOnGymnasiumImport) for f in sys.meta_path):
        sys.meta_path.insert(0, _RegisterOnGymnasiumImport())


_register_envs_with_gymnasium()
