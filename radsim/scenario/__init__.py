"""Scenarios: exact continuous-time motion of the ego and actors, and the static scene, built from specs."""
from .builder import ScenarioSpec  # noqa: F401
from .motion import LateralProfile, MotionState, Route, SpeedProfile, Trajectory  # noqa: F401
from .presets import PRESETS, make_scenario  # noqa: F401
from .world import Actor, ObjectTable, Scenario, SceneBuilder  # noqa: F401
