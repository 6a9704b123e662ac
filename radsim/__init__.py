"""radsim: a testbed for accumulating sparse 3+1D automotive radar point clouds.

``Simulator`` produces frames (observation + exact truth); ``radsim.datasets`` reads and writes
the View-of-Delft layout; importing the package registers the Gymnasium environments.
"""
from __future__ import annotations

__version__ = "0.1.0"

from .frame import Calibration, Frame, Labels, ObjectStates, Observation, Poses, Truth  # noqa: E402,F401


def __getattr__(name):  # lazy: importing radsim.frame must stay cheap
    if name == "Simulator":
        from .simulator import Simulator

        return Simulator
    raise AttributeError(f"module 'radsim' has no attribute {name!r}")


def _register_envs():
    import gymnasium

    for env_id, scenario in (("radsim/Urban-v0", "urban"), ("radsim/Straight-v0", "straight"),
                             ("radsim/Intersection-v0", "intersection")):
        if env_id not in gymnasium.registry:
            gymnasium.register(id=env_id, entry_point="radsim.env:RadarEgoMotionEnv",
                               kwargs={"scenario": scenario})


_register_envs()
