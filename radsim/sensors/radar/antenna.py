"""The antenna pattern: two-way power gain of the transmit and receive antennas over direction.

A 3+1D radar of this class (ZF FRGen21, Continental ARS548) uses columns of series-fed patches as
transmit and receive elements: wide in azimuth, narrow in elevation (the column's length focuses
it). Each element's main lobe is modelled as a Gaussian beam with separate one-way -3 dB full
widths in azimuth and elevation,

    G_one_way(az, el) = exp(-4 ln 2 [(az / bw_az)^2 + (el / bw_el)^2]),

i.e. -3 dB at half a beamwidth off boresight, -12 (theta / bw)^2 dB in general. Transmit and
receive elements have the same pattern, so the two-way gain is its square (-6 dB at half a
beamwidth). Coherent processing over the virtual array adds the same array gain in every
direction and is part of the loop gain, so only the element pattern shapes the sensitivity
over the field of view.
"""
from __future__ import annotations

import math

import numpy as np

from .config import RadarConfig

_DEG = math.pi / 180.0
_FOUR_LN2 = 4.0 * math.log(2.0)


class AntennaPattern:
    """Two-way power gain (linear, 1 at boresight; 1 everywhere when the pattern is off)."""

    def __init__(self, config: RadarConfig):
        self.on = config.has_antenna_pattern
        # two-way gain exp(-(ka az^2 + ke el^2)): twice the one-way exponent
        self.ka = 2.0 * _FOUR_LN2 / (config.az_beamwidth_deg * _DEG) ** 2
        self.ke = 2.0 * _FOUR_LN2 / (config.el_beamwidth_deg * _DEG) ** 2

    def gain(self, az, el) -> np.ndarray:
        """Two-way gain at azimuth ``az`` and elevation ``el`` (rad, radar frame)."""
        az, el = np.asarray(az, dtype=np.float64), np.asarray(el, dtype=np.float64)
        if not self.on:
            return np.ones(np.broadcast(az, el).shape)
        return np.exp(-(self.ka * az * az + self.ke * el * el))

    def gain_db(self, az, el) -> np.ndarray:
        """Two-way gain in dB (exact: no log of an underflowed exponential)."""
        az, el = np.asarray(az, dtype=np.float64), np.asarray(el, dtype=np.float64)
        if not self.on:
            return np.zeros(np.broadcast(az, el).shape)
        return -(10.0 / math.log(10.0)) * (self.ka * az * az + self.ke * el * el)

    def gain_at(self, x, y, z, r) -> np.ndarray:
        """Two-way gain in the direction of radar-frame points (``r`` their range)."""
        if not self.on:
            return np.ones(np.shape(x))
        az = np.arctan2(y, x)
        el = np.arcsin(np.clip(z / np.maximum(r, 1e-12), -1.0, 1.0))
        return self.gain(az, el)


__all__ = ["AntennaPattern"]
