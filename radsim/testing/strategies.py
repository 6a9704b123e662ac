"""Hypothesis strategies that draw valid exact-answer micro-scenes, for property tests.

::

    from hypothesis import given, settings
    from radsim.testing import ego_errors, strategies

    @settings(max_examples=10, deadline=None)
    @given(strategies.scenes(layouts=["reflectors"]))
    def test_recovers_any_constant_twist(scene):
        errs = ego_errors(MyEgo(T_ego_radar=scene.T_ego_radar), scene)
        assert errs.max.translation < 1e-6

Every scene drawn is valid by construction: the ranges below keep the ego clear of every
reflector and the target, and the reflectors (and the target) in the radar's view in every
frame, so :class:`~radsim.testing.scenes.Scene` never refuses one (a test of this module checks
it, and that each frame has detections on them). The ranges (a city drive of up to one second):
speed 0-15 m/s, yaw rate +-0.5 rad/s (the ``wall`` layout up to +0.2 towards the wall), 3-10
frames, a radar anywhere on the front half of the car (x 0.5-4 m, |y| <= 1 m, z 0.3-1.5 m)
yawed up to +-60 deg (pole field), -10..45 deg (wall, on the left) or +-20 deg (target), and a
target 3-8 m/s faster than the ego in the next lane. Needs ``hypothesis`` (in radsim's ``test``
extra).
"""
from __future__ import annotations

try:
    from hypothesis import strategies as st
except ImportError:
    raise ImportError("radsim.testing.strategies needs hypothesis: pip install hypothesis "
                      "(or pip install 'radsim[test]')") from None

from .scenes import LAYOUTS, Scene

SPEED_MAX = 15.0  # m/s
YAW_RATE_MAX = 0.5  # rad/s
WALL_YAW_RATE_MAX = 0.2  # rad/s towards the wall (left)
FRAMES = (3, 10)
RADAR_X, RADAR_Y, RADAR_Z = (0.5, 4.0), (-1.0, 1.0), (0.3, 1.5)  # m, ego frame
MOUNT_YAW_DEG = {"reflectors": (-60.0, 60.0), "wall": (-10.0, 45.0), "target": (-20.0, 20.0)}
TARGET_FASTER = (3.0, 8.0)  # m/s faster than the ego
TARGET_YAW_RATE_MAX = 0.1  # rad/s: the ego keeps its lane behind the target


def _floats(lo: float, hi: float):
    return st.floats(lo, hi, allow_nan=False, allow_infinity=False)


def speeds(max_value: float = SPEED_MAX):
    """Forward speeds of the ego (m/s), 0..``max_value``."""
    return _floats(0.0, min(max_value, SPEED_MAX))


def yaw_rates(max_abs: float = YAW_RATE_MAX):
    """Yaw rates (rad/s), -``max_abs``..``max_abs``."""
    m = min(max_abs, YAW_RATE_MAX)
    return _floats(-m, m)


def mountings(yaw_deg: tuple[float, float] = MOUNT_YAW_DEG["reflectors"]):
    """``(radar_xyz, radar_yaw_deg)``: a level radar on the front half of the car, or
    ``(None, None)`` (VoD's mounting) one time in four."""
    custom = st.tuples(st.tuples(_floats(*RADAR_X), _floats(*RADAR_Y), _floats(*RADAR_Z)), _floats(*yaw_deg))
    return st.one_of(st.just((None, None)), custom, custom, custom)


@st.composite
def scenes(draw, layouts=LAYOUTS, radars=("ideal",), timings=("synchronous", "vod-stamps"), frames=FRAMES,
           odometry=("none",)):
    """Valid :class:`~radsim.testing.scenes.Scene` objects: a layout from ``layouts``, then its
    speed, yaw rate, radar mounting (and target velocity) from the ranges of the module
    docstring; ``radars`` / ``timings`` / ``odometry``: the values to draw from; ``frames``:
    (min, max) frame count within 3..10."""
    bad = [x for x in layouts if x not in LAYOUTS]
    if bad or not layouts:
        raise ValueError(f"layouts: choose from {', '.join(LAYOUTS)}, got {list(layouts)}")
    lo, hi = max(FRAMES[0], frames[0]), min(FRAMES[1], frames[1])
    if lo > hi:
        raise ValueError(f"frames: a (min, max) range within {FRAMES}, got {frames}")
    layout = draw(st.sampled_from(list(layouts)))
    speed = draw(speeds())
    if layout == "wall":
        yaw_rate = draw(_floats(-YAW_RATE_MAX, WALL_YAW_RATE_MAX))
    elif layout == "target":
        yaw_rate = draw(yaw_rates(TARGET_YAW_RATE_MAX))
    else:
        yaw_rate = draw(yaw_rates())
    xyz, yaw = draw(mountings(MOUNT_YAW_DEG[layout]))
    fields = dict(layout=layout, speed=speed, yaw_rate=yaw_rate, frames=draw(st.integers(lo, hi)),
                  radar=draw(st.sampled_from(list(radars))), seed=draw(st.integers(0, 2 ** 16)),
                  radar_xyz=xyz, radar_yaw_deg=yaw, timing=draw(st.sampled_from(list(timings))),
                  odometry=draw(st.sampled_from(list(odometry))))
    if layout == "target":
        fields["target_velocity"] = (speed + draw(_floats(*TARGET_FASTER)), 0.0)
    return Scene(**fields)


__all__ = ["mountings", "scenes", "speeds", "yaw_rates"]
