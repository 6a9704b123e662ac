"""What the radar measures of a detected cell: measurement noise per dimension and Doppler aliasing.

Noise (as MATLAB's ``radarDataGenerator``): ``sigma^2 = (Delta / sqrt(2 SNR))^2 + (bias * Delta)^2``
per dimension with the cell's expected SNR and its local resolution ``Delta`` (range, azimuth
``az_res / cos az``, elevation ``el_res / cos el``, Doppler).
"""
from __future__ import annotations

import math

import numpy as np

from ...geometry import xyz_from_spherical
from .config import RadarConfig

_DEG = math.pi / 180.0


def alias(v: np.ndarray, v_max: float) -> np.ndarray:
    """Fold velocities into ``[-v_max, v_max)``: ``v - 2 v_max floor((v + v_max) / (2 v_max))``."""
    span = 2.0 * v_max
    return v - span * np.floor((v + v_max) * (1.0 / span))


def spherical(xyz: np.ndarray):
    """Range, azimuth and elevation (rad) of radar-frame points."""
    rg = np.linalg.norm(xyz, axis=1)
    az = np.arctan2(xyz[:, 1], xyz[:, 0])
    el = np.arcsin(np.clip(xyz[:, 2] / np.maximum(rg, 1e-12), -1.0, 1.0))
    return rg, az, el


class MeasurementNoise:
    """Gaussian range, azimuth, elevation and Doppler errors of detected cells."""

    def __init__(self, config: RadarConfig):
        self.config = c = config
        self.du = c.az_res_deg * _DEG  # azimuth resolution at boresight (rad)
        self.dv = c.el_res_deg * _DEG

    def __call__(self, xyz: np.ndarray, v: np.ndarray, snr_mean: np.ndarray, rng: np.random.Generator):
        """Measured ``(xyz, range, az, el, v)`` of cells at ``xyz`` with radial velocity ``v`` and
        expected SNR ``snr_mean`` (linear); unchanged without noise."""
        c = self.config
        rg, az, el = spherical(xyz)
        if c.has_noise and len(xyz):
            inv = 1.0 / np.sqrt(2.0 * np.maximum(snr_mean, 1e-12))
            d_az = self.du / np.maximum(np.cos(az), 1e-3)  # local azimuth resolution
            d_el = self.dv / np.maximum(np.cos(el), 1e-3)
            noise = rng.standard_normal((len(xyz), 4))
            s_r = c.range_res_m * np.hypot(inv, c.range_bias_fraction)
            s_a = d_az * np.hypot(inv, c.az_bias_fraction)
            s_e = d_el * np.hypot(inv, c.el_bias_fraction)
            s_v = c.v_res_mps * np.hypot(inv, c.v_bias_fraction)
            rg = rg + s_r * noise[:, 0]
            az = az + s_a * noise[:, 1]
            el = el + s_e * noise[:, 2]
            v = v + s_v * noise[:, 3]
            rg = np.abs(rg)
            xyz = xyz_from_spherical(rg, az, el)
            if c.has_aliasing:
                v = alias(v, c.v_max_mps)
        return xyz, rg, az, el, v


__all__ = ["MeasurementNoise", "alias", "spherical"]
