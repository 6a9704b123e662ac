"""RCS of a ray: the material's RCS density at the ray's incidence times the ray's footprint.

A ray's RCS is ``density(material, incidence, class) * R^2 dOmega`` with
``dOmega = ray_az_step * ray_el_step * cos(el)`` the solid angle of its cell of the ray grid, so
an object's RCS (the sum over its rays) does not depend on how finely the scene was ray cast.
The density of a material is ``g_d cos(theta)^m + g_s exp(-theta^2 / (2 w^2))`` (diffuse plus
specular lobe, :class:`~radsim.sensors.radar.config.MaterialRCS`) in m^2 of RCS per m^2 of beam
cross-section, times an optional gain per VoD class.

A ray that hits a surface obliquely has a footprint spanning a range interval
(:func:`footprint_extent`): the road ahead, a wall seen along the street. The radar resolves range
in ``range_res`` cells, so only ``range_res / L`` of such a ray's power lies in its own cell; the
rest lies in the neighbouring range cells of its beam, where the CFAR (:mod:`.cfar`) sees it.
"""
from __future__ import annotations

import math

import numpy as np

from ..returns import Material, RadarReturns
from .config import RadarConfig

_DEG = math.pi / 180.0


class RcsModel:
    """The material table of a configuration, as lookup arrays over material codes."""

    def __init__(self, config: RadarConfig):
        self.config = c = config
        mats = dict(c.materials)
        n_mat = max(len(Material.NAMES), max(mats, default=0) + 1)
        table = [mats.get(m, c.default_material) for m in range(n_mat)]
        table.append(c.default_material)  # last row: any unknown material code
        self._n_mat = n_mat  # number of known material codes
        self._diff_t = np.array([10.0 ** (t.diffuse_db / 10.0) for t in table])
        self._exp_t = np.array([float(t.diffuse_exponent) for t in table])
        self._spec_t = np.array([10.0 ** (t.specular_db / 10.0) if np.isfinite(t.specular_db) else 0.0
                                 for t in table])
        self._width_t = np.array([max(t.specular_width_deg, 1e-6) * _DEG for t in table])
        self._spec_cos_t = np.cos(np.minimum(6.0 * self._width_t, np.pi / 2))

    def ray_rcs(self, returns: RadarReturns) -> np.ndarray:
        """RCS (m^2, linear) of every return: density(material, incidence, class) x ray footprint."""
        xyz = returns.xyz
        r2 = np.einsum("ij,ij->i", xyz, xyz)
        cos_el = np.sqrt(np.maximum(1.0 - xyz[:, 2] ** 2 / np.maximum(r2, 1e-300), 0.0))
        solid_angle = returns.ray_az_step * returns.ray_el_step * cos_el
        return self.density(returns.material, returns.cos_incidence, returns.cls) * r2 * solid_angle

    def density(self, material: np.ndarray, cos_inc: np.ndarray, cls: np.ndarray | None) -> np.ndarray:
        """RCS density (m^2 per m^2 of beam cross-section) per return, see :class:`MaterialRCS`."""
        m = np.asarray(material, dtype=np.int64)
        known = (m >= 0) & (m < self._n_mat)
        mi = m if known.all() else np.where(known, m, self._n_mat)  # last row = default
        cos_inc = np.clip(np.abs(np.asarray(cos_inc, dtype=np.float64)), 0.0, 1.0)
        e = self._exp_t[mi]
        dens = self._diff_t[mi] * np.where(e == 1.0, cos_inc, 1.0)
        odd = np.flatnonzero((e != 1.0) & (e != 0.0))
        if len(odd):
            dens[odd] = self._diff_t[mi[odd]] * np.power(cos_inc[odd], e[odd])
        # specular lobe: only rays within 6 lobe widths of the normal contribute (exp(-18) beyond)
        lobe = np.flatnonzero((self._spec_t[mi] > 0) & (cos_inc >= self._spec_cos_t[mi]))
        if len(lobe):
            ml = mi[lobe]
            theta = np.arccos(cos_inc[lobe])
            dens[lobe] += self._spec_t[ml] * np.exp(-0.5 * (theta / self._width_t[ml]) ** 2)
        if self.config.class_gain_db and cls is not None and len(cls):
            gain = np.ones(len(dens))
            for name, g_db in self.config.class_gain_db.items():  # loop over classes, not points
                gain[np.asarray(cls) == name] = 10.0 ** (g_db / 10.0)
            dens *= gain
        return dens


def footprint_extent(normal, x, y, z, rho, r, d_az: float, d_el: float) -> np.ndarray:
    """Range interval (m) covered by the footprint of rays of ``d_az`` x ``d_el`` (rad) hitting
    surfaces of unit ``normal`` at radar-frame points ``(x, y, z)``.

    Across the ray's angular cell the hit range changes at ``R tan(theta)`` per radian along the
    surface's slope (theta the incidence from the normal), so the footprint spans
    ``L = (|n . e_az| d_az rho + |n . e_el| d_el R) / |n . u|`` with ``e_az``, ``e_el`` the unit
    azimuth and elevation directions at the hit and ``rho = R cos(el)``: 0 for a surface facing the
    radar, ``R d_el / sin(grazing)`` for the road ahead. Capped at ``R`` (a grazing ray).
    """
    inv_r = 1.0 / np.maximum(r, 1e-12)
    inv_rho = 1.0 / np.maximum(rho, 1e-12)
    nx, ny, nz = normal[:, 0], normal[:, 1], normal[:, 2]
    n_u = np.abs(nx * x + ny * y + nz * z) * inv_r
    n_az = np.abs(ny * x - nx * y) * inv_rho
    n_el = np.abs(nz * rho - (nx * x + ny * y) * z * inv_rho) * inv_r
    span = n_az * d_az * rho + n_el * d_el * r
    return np.minimum(span, r * np.maximum(n_u, 1e-12)) / np.maximum(n_u, 1e-12)


__all__ = ["RcsModel", "footprint_extent"]
