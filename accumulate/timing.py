"""Scan times as the methods read them from observations.

A scan's time is the radar's own capture stamp when the observation exposes it
(``Observation.radar_timestamp``), else its delivery time (``Observation.timestamp``). VoD exposes
no capture stamps, so on VoD-like data the scans look 0.1 s apart although the radar captures
them 75 or 150 ms apart (13.33 Hz capture, 10 Hz delivery): the timing error every method that
trusts the delivery clock inherits. Each function takes Observations or Frames.
"""
from __future__ import annotations

import numpy as np

NOMINAL_INTERVAL = 0.1  #: VoD's delivery period (s): frames follow the 10 Hz lidar


def scan_time(obs) -> float:
    """The scan's capture time (s): the radar's own stamp when exposed, else the delivery time."""
    obs = getattr(obs, "observation", obs)
    return float(obs.radar_timestamp) if obs.radar_timestamp is not None else float(obs.timestamp)


def scan_interval(prev, cur, nominal: float = NOMINAL_INTERVAL) -> tuple[float, str]:
    """Time between two radar scans (s) and where it came from.

    The capture stamps when both observations expose them (``"radar capture"``), else the nominal
    delivery interval (``"nominal"``: not the difference of delivery stamps, which on real data
    carries the logger's jitter).
    """
    prev, cur = getattr(prev, "observation", prev), getattr(cur, "observation", cur)
    if prev.radar_timestamp is not None and cur.radar_timestamp is not None:
        dt = scan_time(cur) - scan_time(prev)
        if np.isfinite(dt) and dt > 0:
            return dt, "radar capture"
    return float(nominal), "nominal"


def retime_factor(prev, cur) -> float | None:
    """Ratio (radar capture interval) / (delivery interval), or None when capture stamps are hidden.

    Motion measured between delivery ticks (odometry poses, lidar sweeps, labels) becomes radar
    motion by scaling its twist with this factor (:func:`radsim.geometry.scale_motion`; exact for
    a constant twist over the two intervals).
    """
    prev, cur = getattr(prev, "observation", prev), getattr(cur, "observation", cur)
    if prev.radar_timestamp is None or cur.radar_timestamp is None:
        return None
    d_tick = float(cur.timestamp) - float(prev.timestamp)
    d_radar = scan_time(cur) - scan_time(prev)
    if not (np.isfinite(d_tick) and np.isfinite(d_radar)) or d_tick <= 0 or d_radar <= 0:
        return None
    return d_radar / d_tick


__all__ = ["NOMINAL_INTERVAL", "retime_factor", "scan_interval", "scan_time"]
