"""3+1D automotive radar detection model: exact ray returns in, sparse noisy detections out.

The scene side (:class:`~radsim.sensors.returns.RadarReturns`) gives exact ray hits with their
radial velocity, material and incidence. :class:`RadarModel` turns them into what a 3+1D radar
reports, following the statistics of MATLAB's ``radarDataGenerator`` (the anchors are in
``shared/reference/radar-model.md``; every parameter, default and source is in ``docs/radar.md``):

1. **Field of view**: returns outside the azimuth / elevation FoV or the range limits are dropped.
2. **RCS per ray**: an RCS *density* (m^2 of RCS per m^2 of cross-section seen by the beam) from
   the material, the incidence angle and an optional class gain, times the ray's footprint
   ``R^2 * dOmega`` (``dOmega = ray_az_step * ray_el_step * cos(el)``). An object's RCS is then
   the sum over its rays and does not depend on how finely the scene was ray cast.
3. **Resolution cells** in range, azimuth, elevation and Doppler. Angles are binned in direction
   cosine (``sin az``, ``sin el``), as a planar array resolves them, so the azimuth cell widens
   as ``1 / cos(az)`` off boresight (ARS548: 1.2 deg at boresight, 1.68 deg at 45 deg). All
   returns in one cell add their power and become one detection at the power-weighted position;
   the detection belongs to the object (instance) that brings most power to the cell.
4. **SNR** from the radar equation ``SNR_dB = LoopGain + RCS_dBsm - 40 log10(R) + G_ant``, with
   ``LoopGain`` set so that a reference RCS at a reference range is detected with the reference
   probability, and a two-way antenna pattern ``G_ant = cos^n(az) cos^n(el)``.
5. **Detection**: the cell's echo is simulated as a complex amplitude (Swerling 1: complex Gaussian,
   i.e. an exponentially distributed power; Swerling 0: constant) plus unit complex Gaussian noise,
   square-law detected against the threshold ``-ln(Pfa)``. For Swerling 1 this gives exactly
   ``Pd = Pfa ** (1 / (1 + SNR))``. The reported RCS and SNR are the *measured* ones.
6. **Multipath ghosts**: every cell is mirrored across each :class:`ReflectingPlane` (image
   source of the radar -> wall -> target -> wall -> radar path) where that path is geometrically
   valid (radar and target in front of the plane, specular point inside the reflecting patch),
   with the RCS attenuated by ``ghost_loss_db`` and the Doppler of the mirror path; the ghost is
   then detected like any cell (instance ``GHOST``).
7. **Measurement noise** per dimension ``sigma^2 = (Delta / sqrt(2 SNR))^2 + (bias * Delta)^2``
   with the cell's expected SNR (as MATLAB), ``Delta`` the local resolution.
8. **Doppler aliasing** of the measured radial velocity into ``[-v_max, v_max)``; micro-Doppler
   (``RadarReturns.micro_v_r``) added before Doppler binning.
9. **False alarms**: a Poisson number ``Pfa * n_cells`` of noise detections, uniform over the
   resolution-cell grid, with the power of noise that crossed the threshold (instance ``FALSE_ALARM``).
10. **Report cap**: at most ``max_reports`` detections, the strongest by measured SNR.

Everything is vectorised; cells are grouped with ``np.unique`` on integer cell keys.
"""
from __future__ import annotations

import math
from dataclasses import dataclass, fields

import numpy as np

from ..frame import FALSE_ALARM, GHOST, STATIC
from ..geometry import inv_T, xyz_from_spherical
from .radar_config import PRESETS, MaterialRCS, RadarConfig, default_materials, radar_preset  # noqa: F401
from .returns import Material, RadarReturns, ReflectingPlane

_DEG = math.pi / 180.0


# ---------------------------------------------------------------------------------------------
# Output
# ---------------------------------------------------------------------------------------------
@dataclass
class RadarDetections:
    """One radar scan's detections, radar frame. One row per detection.

    Attributes:
        xyz: (N, 3) measured position.
        rcs_dbsm: (N,) measured RCS (dBsm), from the measured power and the radar equation.
        v_r: (N,) measured radial velocity (VoD sign: negative approaching), aliased if enabled.
        instance: (N,) int64: track id >= 0, ``STATIC``, ``FALSE_ALARM`` or ``GHOST``.
        true_xyz: (N, 3) noise-free position: the power-weighted centre of the returns of the
            detection's own object in its cell (the mirror position for ghosts; NaN for false alarms).
        body_xyz: (N, 3) the same point in its object's frame (world frame for STATIC; NaN for
            false alarms and ghosts).
        snr_db: (N,) measured SNR (dB).
        true_v_r: (N,) noise-free, unaliased radial velocity of the detection's own returns
            (micro-Doppler included when on; mirror-path value for ghosts; NaN for false alarms).
        object_index: (N,) int64 row in the world's object table of the dominant return (-1 for
            false alarms and ghosts).
        n_returns: (N,) int64 number of returns merged into the detection (0 for false alarms,
            the source cell's count for ghosts).
    """

    xyz: np.ndarray
    rcs_dbsm: np.ndarray
    v_r: np.ndarray
    instance: np.ndarray
    true_xyz: np.ndarray
    body_xyz: np.ndarray
    snr_db: np.ndarray
    true_v_r: np.ndarray
    object_index: np.ndarray
    n_returns: np.ndarray

    def __len__(self) -> int:
        return len(self.v_r)

    @classmethod
    def empty(cls) -> "RadarDetections":
        z3, z = np.zeros((0, 3)), np.zeros(0)
        zi = np.zeros(0, np.int64)
        return cls(z3, z, z, zi, z3, z3, z, z, zi, zi)

    def subset(self, index: np.ndarray) -> "RadarDetections":
        """Rows selected by a boolean mask or an index array."""
        return RadarDetections(**{f.name: getattr(self, f.name)[index] for f in fields(self)})

    @staticmethod
    def concatenate(parts: list["RadarDetections"]) -> "RadarDetections":
        return RadarDetections(**{f.name: np.concatenate([getattr(p, f.name) for p in parts])
                                  for f in fields(RadarDetections)})


# ---------------------------------------------------------------------------------------------
# Model
# ---------------------------------------------------------------------------------------------
@dataclass
class _Cells:
    """Candidate detections before the detection draw (one row per resolution cell or ghost)."""

    xyz: np.ndarray  # power-weighted position of everything in the cell
    v: np.ndarray  # power-weighted (aliased when enabled) radial velocity of the cell
    snr: np.ndarray  # expected SNR, linear
    rcs: np.ndarray  # summed RCS (m^2)
    instance: np.ndarray
    true_xyz: np.ndarray
    body_xyz: np.ndarray
    true_v: np.ndarray
    object_index: np.ndarray
    n_returns: np.ndarray
    v_point: np.ndarray | None = None  # (C, 3) mean point velocity, radar frame (for ghosts)
    v_sensor: np.ndarray | None = None  # (3,) radar velocity, radar frame (for ghosts)


def swerling1_pd(snr_linear, pfa: float):
    """Swerling-1 single-look detection probability ``Pfa ** (1 / (1 + SNR))``."""
    return np.power(pfa, 1.0 / (1.0 + np.asarray(snr_linear, dtype=np.float64)))


def swerling0_pd(snr_linear, pfa: float):
    """Steady-target (Swerling 0) detection probability, Marcum Q: ``Q1(sqrt(2 SNR), sqrt(-2 ln Pfa))``."""
    from scipy.stats import ncx2

    snr = np.asarray(snr_linear, dtype=np.float64)
    return ncx2.sf(-2.0 * math.log(pfa), 2, 2.0 * snr)


def required_snr_db(pd: float, pfa: float, swerling: int = 1) -> float:
    """SNR (dB) at which a single look reaches detection probability ``pd`` at false-alarm rate ``pfa``."""
    if swerling == 1:
        return 10.0 * math.log10(math.log(pfa) / math.log(pd) - 1.0)
    from scipy.optimize import brentq

    s = brentq(lambda x: float(swerling0_pd(x, pfa)) - pd, 1e-6, 1e6, xtol=1e-12)
    return 10.0 * math.log10(s)


def _alias(v: np.ndarray, v_max: float) -> np.ndarray:
    """Fold velocities into ``[-v_max, v_max)``: ``v - 2 v_max floor((v + v_max) / (2 v_max))``."""
    span = 2.0 * v_max
    return v - span * np.floor((v + v_max) * (1.0 / span))


class RadarModel:
    """Statistical 3+1D radar: :meth:`detect` turns one scan's returns into detections.

    Args:
        config: a :class:`RadarConfig` or a preset name (``"vod"``, ``"ideal"``).

    Example::

        model = RadarModel("vod")
        det = model.detect(returns, rng, planes, T_world_radar, radar_velocity=v_radar)
    """

    def __init__(self, config: RadarConfig | str = "vod"):
        self.config = radar_preset(config) if isinstance(config, str) else config
        self.config.validate()
        c = self.config
        self.threshold = -math.log(c.false_alarm_rate)  # square-law threshold, noise power units
        self.loop_gain_db = (required_snr_db(c.pd_ref, c.false_alarm_rate, c.swerling) - c.rcs_ref_dbsm
                             + 40.0 * math.log10(c.range_ref_m))
        self._loop_gain = 10.0 ** (self.loop_gain_db / 10.0)
        self._du = c.az_res_deg * _DEG  # cell width in sin(az) (= az resolution at boresight)
        self._dv_el = c.el_res_deg * _DEG  # cell width in sin(el)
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
        # FoV edges widened by 1e-9 rad: rays cast exactly along an edge stay in despite round-off
        self._cos_az_fov = math.cos(c.az_fov_deg * _DEG + 1e-9)
        # expected SNR below which Pd < 1e-6 (ghost candidates below it are skipped)
        self._ghost_min_snr = self._min_snr_for_pd(1e-6)
        self._sin_el_fov = math.sin(c.el_fov_deg * _DEG + 1e-9)

    def _min_snr_for_pd(self, pd: float) -> float:
        c = self.config
        if pd <= c.false_alarm_rate:
            return 0.0
        return 10.0 ** (required_snr_db(pd, c.false_alarm_rate, c.swerling) / 10.0)

    # --- public helpers (also used by the tests) ----------------------------------------------
    @property
    def n_resolution_cells(self) -> float:
        """Number of range x azimuth x elevation x Doppler cells inside the FoV and range limits."""
        c = self.config
        n_r = (c.range_max_m - c.range_min_m) / c.range_res_m
        n_a = 2.0 * math.sin(c.az_fov_deg * _DEG) / self._du
        n_e = 2.0 * math.sin(c.el_fov_deg * _DEG) / self._dv_el
        n_d = 2.0 * c.v_max_mps / c.v_res_mps
        return n_r * n_a * n_e * n_d

    @property
    def expected_false_alarms(self) -> float:
        """Mean number of false alarms per scan, ``Pfa * n_resolution_cells`` (0 when switched off)."""
        return self.config.false_alarm_rate * self.n_resolution_cells if self.config.has_false_alarms else 0.0

    def antenna_gain(self, az: np.ndarray, el: np.ndarray) -> np.ndarray:
        """Two-way antenna power gain (linear, 1 at boresight)."""
        c = self.config
        if not c.has_antenna_pattern:
            return np.ones(np.broadcast(az, el).shape)
        g = np.abs(np.cos(az) * np.cos(el))
        return np.power(g, c.antenna_pattern_exponent)

    def detection_probability(self, snr_linear) -> np.ndarray:
        """Single-look Pd of a cell with expected SNR ``snr_linear`` under this configuration."""
        c = self.config
        if not c.has_detection_loss:
            return np.ones(np.shape(snr_linear))
        f = swerling1_pd if c.swerling == 1 else swerling0_pd
        return f(snr_linear, c.false_alarm_rate)

    def expected_snr_db(self, rcs_dbsm, range_m, az=0.0, el=0.0) -> np.ndarray:
        """``LoopGain + RCS - 40 log10 R + G_ant(az, el)`` in dB."""
        g = self.antenna_gain(np.asarray(az, dtype=float), np.asarray(el, dtype=float))
        return self.loop_gain_db + np.asarray(rcs_dbsm) - 40.0 * np.log10(range_m) + 10.0 * np.log10(g)

    def ray_rcs(self, returns: RadarReturns) -> np.ndarray:
        """RCS (m^2, linear) of every return: density(material, incidence, class) x ray footprint."""
        xyz = returns.xyz
        r2 = np.einsum("ij,ij->i", xyz, xyz)
        cos_el = np.sqrt(np.maximum(1.0 - xyz[:, 2] ** 2 / np.maximum(r2, 1e-300), 0.0))
        solid_angle = returns.ray_az_step * returns.ray_el_step * cos_el
        return self._density(returns.material, returns.cos_incidence, returns.cls) * r2 * solid_angle

    def _density(self, material: np.ndarray, cos_inc: np.ndarray, cls: np.ndarray | None) -> np.ndarray:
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

    # --- the scan -----------------------------------------------------------------------------
    def detect(self, returns: RadarReturns, rng: np.random.Generator,
               planes: list[ReflectingPlane] | None = None, T_world_radar: np.ndarray | None = None,
               radar_velocity: np.ndarray | None = None,
               point_velocity: np.ndarray | None = None) -> RadarDetections:
        """Detections of one scan.

        Args:
            returns: the exact ray returns of the scan (radar frame).
            rng: the scan's generator (all randomness of the scan comes from it).
            planes: reflecting planes (world frame) for multipath ghosts.
            T_world_radar: radar pose at capture, to bring ``planes`` into the radar frame
                (identity when None: the planes are then taken to be in the radar frame).
            radar_velocity: (3,) the radar's velocity over ground, radar frame, for the Doppler of
                ghosts. When None it is fitted from the STATIC returns (``v_r = -u . v``, exact for
                noise-free returns).
            point_velocity: (R, 3) each return's velocity over ground, radar frame, for exact ghost
                Doppler of moving objects. When None, a moving point's velocity is taken along its
                line of sight, ``u (v_r + u . v_radar)`` (exact for static points and for motion
                along the line of sight).
        """
        c = self.config
        cells = self._cells(returns, point_velocity, radar_velocity,
                            need_v_point=bool(c.has_ghosts and planes))
        if c.has_ghosts and planes:
            ghosts = self._ghosts(cells, planes, T_world_radar)
            if ghosts is not None:
                cells = _concat_cells(cells, ghosts)
        det = self._draw(cells, rng)
        if c.has_false_alarms:
            det = RadarDetections.concatenate([det, self._false_alarms(rng)])
        if c.max_reports is not None and len(det) > c.max_reports:
            keep = np.argpartition(-det.snr_db, c.max_reports - 1)[:c.max_reports] if c.max_reports else []
            det = det.subset(np.sort(np.asarray(keep, dtype=np.int64)))
        return det

    # --- stages ---------------------------------------------------------------------------------
    def _cells(self, returns: RadarReturns, point_velocity, radar_velocity, need_v_point: bool) -> _Cells:
        """FoV cut, RCS, Doppler and the grouping of returns into resolution cells.

        Returns are grouped by (cell, object) with one sort of integer keys: STATIC returns share
        one object (their body_xyz is the world frame). A cell's power is the sum of its groups'
        and it belongs to its strongest group; after the angle-peak limit, the power-weighted
        centroid and truth are summed over the returns of the kept cells only.
        """
        c = self.config
        xyz = np.asarray(returns.xyz, dtype=np.float64).reshape(-1, 3)
        x, y, z = np.ascontiguousarray(xyz.T)  # contiguous columns are much faster to work on
        rho = np.sqrt(x * x + y * y)
        rng_m = np.sqrt(rho * rho + z * z)
        keep = rng_m > 0
        if c.has_fov_limits:
            keep &= ((rng_m >= c.range_min_m) & (rng_m <= c.range_max_m) & (x >= self._cos_az_fov * rho)
                     & (np.abs(z) <= self._sin_el_fov * rng_m))
        idx = None if keep.all() else np.flatnonzero(keep)

        def sel(a, dtype=None):
            a = np.asarray(a) if dtype is None else np.asarray(a, dtype=dtype)
            return a if idx is None else a[idx]

        if idx is not None:
            x, y, z, rho, rng_m = x[idx], y[idx], z[idx], rho[idx], rng_m[idx]
        n = len(rng_m)
        instance = sel(returns.instance, np.int64)
        object_index = sel(returns.object_index, np.int64)
        v_true = sel(returns.v_r, np.float64)
        if c.has_micro_doppler:
            v_true = v_true + sel(returns.micro_v_r, np.float64)
        v_meas = _alias(v_true, c.v_max_mps) if c.has_aliasing else v_true
        inv_r = 1.0 / np.maximum(rng_m, 1e-12)
        cls = sel(returns.cls) if c.class_gain_db else None
        # ray RCS = density x footprint R^2 dOmega, dOmega = d_az d_el cos(el)
        sigma = self._density(sel(returns.material), sel(returns.cos_incidence), cls) \
            * (rng_m * rho) * (returns.ray_az_step * returns.ray_el_step)
        w = sigma * inv_r ** 4  # received power / loop gain
        if c.has_antenna_pattern:  # cos(az) cos(el) = x / R
            g = np.abs(x) * inv_r
            w *= g * g if c.antenna_pattern_exponent == 2.0 else np.power(g, c.antenna_pattern_exponent)

        v_point = v_sensor = None  # v_point: every return's velocity (not FoV-cut), when given
        if need_v_point:
            if radar_velocity is not None:
                v_sensor = np.asarray(radar_velocity, dtype=np.float64).reshape(3)
            else:
                v_sensor = self._fit_radar_velocity(np.column_stack([x, y, z]) * inv_r[:, None], v_true, instance)
            if point_velocity is not None:
                v_point = np.asarray(point_velocity, dtype=np.float64).reshape(-1, 3)

        if n == 0:
            z3, z0, zi = np.zeros((0, 3)), np.zeros(0), np.zeros(0, np.int64)
            return _Cells(z3, z0, z0, z0, zi, z3, z3, z0, zi, zi, z3 if need_v_point else None, v_sensor)
        if not c.has_merging:
            xyz = np.column_stack([x, y, z])
            if v_point is not None:
                v_point = sel(v_point)
            elif need_v_point:  # velocity along the line of sight: exact for static points
                u = xyz * inv_r[:, None]
                v_point = u * (v_true + u @ v_sensor)[:, None]
            return _Cells(xyz, v_meas, self._loop_gain * w, sigma, instance, xyz.copy(),
                          sel(returns.body_xyz, np.float64).copy(), v_true, object_index, np.ones(n, np.int64),
                          v_point, v_sensor)

        # Integer cell key per return: range x Doppler x sin(az) x sin(el) bins (spans of this
        # scan), range and Doppler leading so that each range-Doppler pair is one run of cells.
        sin_az = y / np.maximum(rho, 1e-300)
        if c.has_aliasing:
            n_d = int(math.ceil(2.0 * c.v_max_mps / c.v_res_mps))
            d_bin = np.minimum(np.floor((v_meas + c.v_max_mps) / c.v_res_mps).astype(np.int64), n_d - 1)
        else:
            d_bin = np.floor(v_meas / c.v_res_mps).astype(np.int64)
        bins = [np.floor(rng_m * (1.0 / c.range_res_m)).astype(np.int64), d_bin,
                np.floor(sin_az * (1.0 / self._du)).astype(np.int64),
                np.floor(z * inv_r * (1.0 / self._dv_el)).astype(np.int64),
                np.where(instance == STATIC, -1, object_index)]  # the object: STATIC returns share one
        key = np.zeros(n, np.int64)
        span = []
        for b in bins:
            lo = b.min()
            span.append(int(b.max() - lo) + 1)
            key = key * span[-1] + (b - lo)
        n_obj, n_angle = span[4], span[2] * span[3]
        # groups = (cell, object) runs of the sorted keys; cells = runs of groups
        order = np.argsort(key)
        sk = key[order]
        gstart = _run_starts(sk)
        ginv = np.empty(n, np.int64)
        ginv[order] = _run_ids(gstart, n)  # group of each return
        gw = np.bincount(ginv, weights=w, minlength=len(gstart))  # power per group
        gcell = sk[gstart] // n_obj
        cstart = _run_starts(gcell)
        cell_of_group = _run_ids(cstart, len(gstart))
        cell_power = np.bincount(cell_of_group, weights=gw, minlength=len(cstart))
        # the dominant (strongest) group of each cell, the first one on a tie
        dom = _first_max_per_run(gw, cstart)
        if c.max_angles_per_rd_cell is not None:
            # Angle finding resolves only a few peaks per range-Doppler cell: keep the strongest
            # angle cells of each (range, Doppler) pair, and none masked by the strongest one's sidelobes.
            kept = np.flatnonzero(_top_k_per_group(gcell[cstart] // n_angle, cell_power, c.max_angles_per_rd_cell,
                                                   10.0 ** (-c.angle_sidelobe_db / 10.0)))
        else:
            kept = np.arange(len(cstart))
        # Power-weighted sums over the returns of the kept cells, and over those of their dominant
        # groups (bincount is numpy's fastest grouped sum).
        n_k = len(kept)
        cell_id = np.full(len(cstart), -1)
        cell_id[kept] = np.arange(n_k)
        rc = cell_id[cell_of_group[ginv]]
        in_cell = np.flatnonzero(rc >= 0)
        group_id = np.full(len(gstart), -1)
        group_id[dom[kept]] = np.arange(n_k)
        rg = group_id[ginv]
        in_dom = np.flatnonzero(rg >= 0)
        src_cell, src_dom = (in_cell, in_dom) if idx is None else (idx[in_cell], idx[in_dom])
        rc, rg = rc[in_cell], rg[in_dom]

        def csum(v):
            return np.bincount(rc, weights=v, minlength=n_k)

        def dsum(v):
            return np.bincount(rg, weights=v, minlength=n_k)

        wc, wd = w[in_cell], w[in_dom]
        cw, dw = csum(wc), dsum(wd)
        cxyz = np.column_stack([csum(wc * x[in_cell]), csum(wc * y[in_cell]), csum(wc * z[in_cell])]) / cw[:, None]
        if v_point is not None:
            vp = v_point[src_cell]
            cell_v_point = np.column_stack([csum(wc * vp[:, i]) for i in range(3)]) / cw[:, None]
        elif need_v_point:  # the cell's velocity along its line of sight: exact for static cells
            u = cxyz / np.linalg.norm(cxyz, axis=1, keepdims=True)
            cell_v_point = u * (csum(wc * v_true[in_cell]) / cw + u @ v_sensor)[:, None]
        else:
            cell_v_point = None
        body = np.asarray(returns.body_xyz, dtype=np.float64)[src_dom]
        true_xyz = np.column_stack([dsum(wd * x[in_dom]), dsum(wd * y[in_dom]), dsum(wd * z[in_dom])]) / dw[:, None]
        body_xyz = np.column_stack([dsum(wd * body[:, i]) for i in range(3)]) / dw[:, None]
        # the first return of each dominant group (instance and object are shared; STATIC cells
        # take the object of their first return), whatever order the sort left equal keys in
        rep = np.minimum.reduceat(order, gstart)[dom[kept]]
        return _Cells(
            xyz=cxyz, v=csum(wc * v_meas[in_cell]) / cw, snr=self._loop_gain * cw, rcs=csum(sigma[in_cell]),
            instance=instance[rep], true_xyz=true_xyz, body_xyz=body_xyz, true_v=dsum(wd * v_true[in_dom]) / dw,
            object_index=object_index[rep], n_returns=np.bincount(rc, minlength=n_k),
            v_point=cell_v_point, v_sensor=v_sensor)

    @staticmethod
    def _fit_radar_velocity(u, v_r, instance) -> np.ndarray:
        """Least-squares radar velocity from STATIC returns (``v_r = -u . v``); zeros if unobservable.

        Solved by the 3 x 3 normal equations (exact for noise-free returns, far cheaper than an SVD).
        """
        st = instance == STATIC
        if st.sum() < 3:
            return np.zeros(3)
        A = u[st]
        N = A.T @ A
        if np.linalg.cond(N) > 1e8:
            return np.zeros(3)
        return -np.linalg.solve(N, A.T @ v_r[st])

    def _ghosts(self, cells: _Cells, planes: list[ReflectingPlane], T_world_radar) -> _Cells | None:
        """Image-source ghosts of the cells across every reflecting plane (radar frame).

        For a plane with unit normal ``n`` at signed distance ``s0`` from the radar, a cell at ``P``
        (signed distance ``sP``, same side as the radar) has the image ``P' = P - 2 sP n``; the
        radar -> wall -> target -> wall -> radar path appears at ``P'`` with range ``|P'|``
        (longer than ``|P|``). The path is valid when the specular point, where the line from the
        radar to ``P'`` crosses the plane, lies inside the reflecting patch. Its Doppler is
        ``d . v_P - u' . v_radar`` with ``u'`` the unit vector to ``P'`` and ``d`` the unit vector
        from the radar's mirror image to ``P`` (the time derivative of ``|P'|``).
        Occlusion of the bounce paths is not modelled.
        """
        c = self.config
        if len(cells.snr) == 0:
            return None
        T_rw = np.eye(4) if T_world_radar is None else inv_T(np.asarray(T_world_radar, dtype=np.float64))
        R, t = T_rw[:3, :3], T_rw[:3, 3]
        loss = 10.0 ** (-c.ghost_loss_db / 10.0)
        dmin = c.ghost_min_plane_distance_m
        # A ghost's expected SNR is at most LoopGain * rcs * loss / |P'|^4 (antenna gain <= 1):
        # candidates below the SNR of Pd = 1e-6 are skipped (~1e-6 ghosts lost per candidate).
        min_snr = self._ghost_min_snr if c.has_detection_loss else 0.0
        strength = self._loop_gain * cells.rcs * loss  # = bound * R'^4
        r_cell = np.linalg.norm(cells.xyz, axis=1)
        src = np.flatnonzero(strength >= min_snr * np.maximum(r_cell, 1e-9) ** 4)
        if len(src) == 0:
            return None
        P_all = cells.xyz[src]
        v_s = cells.v_sensor if cells.v_sensor is not None else np.zeros(3)
        # planes in the radar frame, stacked: (L, 3) normals etc.
        n_w, p0_w, ctr_w, along_w, up_w, half = self._plane_stack(planes)
        n = n_w @ R.T
        p0 = p0_w @ R.T + t
        ctr = ctr_w @ R.T + t
        along = along_w @ R.T
        up = up_w @ R.T
        s0 = -np.einsum("lk,lk->l", p0, n)  # signed distance of the radar from each plane
        live = np.abs(s0) >= dmin
        if c.has_fov_limits:
            # The ghost is seen in the direction of its specular point, which lies on the patch and
            # nearer than the ghost: skip patches beyond the range limit or wholly outside one of the
            # two half-spaces whose intersection is the azimuth FoV (max over the patch of a linear
            # function g: g.ctr + |g.along| half_0 + |g.up| half_1).
            on_plane = ctr - (np.einsum("lk,lk->l", ctr, n) + s0)[:, None] * n  # patch centre on its plane
            live &= np.linalg.norm(on_plane, axis=1) - np.hypot(half[:, 0], half[:, 1]) <= c.range_max_m
            sa, ca = math.sin(c.az_fov_deg * _DEG), math.cos(c.az_fov_deg * _DEG)
            for g in (np.array([sa, -ca, 0.0]), np.array([sa, ca, 0.0])):
                live &= on_plane @ g + np.abs(along @ g) * half[:, 0] + np.abs(up @ g) * half[:, 1] >= 0.0
        if not live.any():
            return None
        n, ctr, along, up, half, s0 = n[live], ctr[live], along[live], up[live], half[live], s0[live]
        S = P_all @ n.T + s0  # (C', L) signed distance of each cell from each plane
        # |P'|^2 = |P - S'|^2 = |P|^2 + 4 s0 sP, with S' = -2 s0 n the radar's mirror image
        r2 = np.einsum("ik,ik->i", P_all, P_all)
        R2g = r2[:, None] + 4.0 * s0 * S
        ok = (S * np.sign(s0) >= dmin) & (strength[src][:, None] >= min_snr * R2g ** 2)
        # specular point lam * P' with lam = s0 / (s0 + sP), inside the patch; in-plane coordinates
        # of P' are those of P (P' - P is along n)
        lam = s0 / (s0 + S)
        ok &= np.abs(lam * (P_all @ along.T) - np.einsum("lk,lk->l", ctr, along)) <= half[:, 0]
        ok &= np.abs(lam * (P_all @ up.T) - np.einsum("lk,lk->l", ctr, up)) <= half[:, 1]
        ci, li = np.nonzero(ok)
        if len(ci) == 0:
            return None
        nl = n[li]
        P = P_all[ci]
        img = P - 2.0 * S[ci, li][:, None] * nl
        keep = np.ones(len(ci), bool)
        if c.has_fov_limits:
            rg = np.sqrt(R2g[ci, li])
            keep &= ((rg >= c.range_min_m) & (rg <= c.range_max_m) & (img[:, 0] >= self._cos_az_fov *
                     np.hypot(img[:, 0], img[:, 1])) & (np.abs(img[:, 2]) <= self._sin_el_fov * rg))
        k = np.flatnonzero(keep)
        if len(k) == 0:
            return None
        rows, img, P, nl, s0k = src[ci[k]], img[k], P[k], nl[k], s0[li[k]]
        rg = np.linalg.norm(img, axis=1)
        d = P + 2.0 * s0k[:, None] * nl  # from the radar's mirror image (-2 s0 n) to P
        d /= np.linalg.norm(d, axis=1, keepdims=True)
        v_true = np.einsum("ik,ik->i", d, cells.v_point[rows]) - (img / rg[:, None]) @ v_s
        rcs = cells.rcs[rows] * loss
        snr = self._loop_gain * rcs / rg ** 4
        if c.has_antenna_pattern:
            snr *= np.power(np.abs(img[:, 0]) / rg, c.antenna_pattern_exponent)
        v_meas = _alias(v_true, c.v_max_mps) if c.has_aliasing else v_true
        k = len(rows)
        return _Cells(xyz=img, v=v_meas, snr=snr, rcs=rcs, instance=np.full(k, GHOST, np.int64),
                      true_xyz=img.copy(), body_xyz=np.full((k, 3), np.nan), true_v=v_true,
                      object_index=np.full(k, -1, np.int64), n_returns=cells.n_returns[rows],
                      v_point=None, v_sensor=cells.v_sensor)

    def _plane_stack(self, planes: list[ReflectingPlane]):
        """World-frame (L, 3) unit normals, points, centres, unit along vectors (made exactly
        orthogonal to the normals), up vectors (normal x along) and (L, 2) half extents.

        Stacked once per planes list: a scenario's planes are the same every scan, and stacking
        tens of them cost ~0.1 ms a scan. Keyed on the plane objects' identities (the key holds
        the planes, so an id cannot be reused); planes edited in place are not noticed.
        """
        key = tuple(planes)
        cached = getattr(self, "_plane_cache", None)
        if cached is None or len(cached[0]) != len(key) or any(a is not b for a, b in zip(cached[0], key)):
            stack = [np.stack([np.asarray(getattr(pl, name), dtype=np.float64) for pl in planes])
                     for name in ("normal", "point", "center", "along", "half_extent")]
            n, along = stack[0], stack[3]
            n /= np.linalg.norm(n, axis=1, keepdims=True)
            along -= np.einsum("lk,lk->l", along, n)[:, None] * n  # exactly in the plane
            along /= np.linalg.norm(along, axis=1, keepdims=True)
            stack.insert(4, np.cross(n, along))  # up: the patch's second in-plane axis
            self._plane_cache = cached = (key, stack)
        return cached[1]

    def _draw(self, cells: _Cells, rng: np.random.Generator) -> RadarDetections:
        """Detection draw, measured power, measurement noise and aliasing of the candidate cells."""
        c = self.config
        m = len(cells.snr)
        snr = cells.snr
        if c.has_detection_loss:
            # complex echo amplitude + unit complex noise, square-law detected
            if c.swerling == 1:
                power = (1.0 + snr) * rng.standard_exponential(m)
            else:
                a = rng.standard_normal((m, 2)) * math.sqrt(0.5)
                power = (np.sqrt(snr) + a[:, 0]) ** 2 + a[:, 1] ** 2
            hit = power > self.threshold
            snr_meas = np.maximum(power - 1.0, 1e-3)
        else:
            hit = np.ones(m, bool)
            snr_meas = snr.copy()
        idx = np.flatnonzero(hit)
        xyz, v, snr_mean, snr_meas = cells.xyz[idx], cells.v[idx], snr[idx], snr_meas[idx]
        rg = np.linalg.norm(xyz, axis=1)
        az = np.arctan2(xyz[:, 1], xyz[:, 0])
        el = np.arcsin(np.clip(xyz[:, 2] / np.maximum(rg, 1e-12), -1.0, 1.0))
        if c.has_noise and len(idx):
            inv = 1.0 / np.sqrt(2.0 * np.maximum(snr_mean, 1e-12))
            d_az = self._du / np.maximum(np.cos(az), 1e-3)  # local azimuth resolution
            d_el = self._dv_el / np.maximum(np.cos(el), 1e-3)
            noise = rng.standard_normal((len(idx), 4))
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
                v = _alias(v, c.v_max_mps)
        g = self.antenna_gain(az, el)
        snr_db = 10.0 * np.log10(snr_meas)
        rcs_db = snr_db - self.loop_gain_db + 40.0 * np.log10(np.maximum(rg, 1e-9)) - 10.0 * np.log10(g)
        return RadarDetections(
            xyz=xyz, rcs_dbsm=rcs_db, v_r=v, instance=cells.instance[idx], true_xyz=cells.true_xyz[idx],
            body_xyz=cells.body_xyz[idx], snr_db=snr_db, true_v_r=cells.true_v[idx],
            object_index=cells.object_index[idx], n_returns=cells.n_returns[idx])

    def _false_alarms(self, rng: np.random.Generator) -> RadarDetections:
        """Noise detections: Poisson count, uniform over the cell grid, power of noise above threshold."""
        c = self.config
        k = int(rng.poisson(self.expected_false_alarms))
        if k == 0:
            return RadarDetections.empty()
        u = rng.random((k, 4))
        rg = c.range_min_m + (c.range_max_m - c.range_min_m) * u[:, 0]
        az = np.arcsin((2.0 * u[:, 1] - 1.0) * math.sin(c.az_fov_deg * _DEG))
        el = np.arcsin((2.0 * u[:, 2] - 1.0) * math.sin(c.el_fov_deg * _DEG))
        v = (2.0 * u[:, 3] - 1.0) * c.v_max_mps
        power = self.threshold + rng.standard_exponential(k)  # exponential noise power given > threshold
        snr_db = 10.0 * np.log10(power - 1.0)
        xyz = xyz_from_spherical(rg, az, el)
        rcs = snr_db - self.loop_gain_db + 40.0 * np.log10(rg) - 10.0 * np.log10(self.antenna_gain(az, el))
        nan3 = np.full((k, 3), np.nan)
        return RadarDetections(xyz=xyz, rcs_dbsm=rcs, v_r=v, instance=np.full(k, FALSE_ALARM, np.int64),
                               true_xyz=nan3, body_xyz=nan3.copy(), snr_db=snr_db, true_v_r=np.full(k, np.nan),
                               object_index=np.full(k, -1, np.int64), n_returns=np.zeros(k, np.int64))


def _run_starts(sorted_keys: np.ndarray) -> np.ndarray:
    """Start index of each run of equal values in a sorted, non-empty array."""
    brk = np.empty(len(sorted_keys), bool)
    brk[0] = True
    np.not_equal(sorted_keys[1:], sorted_keys[:-1], out=brk[1:])
    return np.flatnonzero(brk)


def _run_ids(starts: np.ndarray, n: int) -> np.ndarray:
    """(n,) the run number of every element, for runs beginning at ``starts`` (ascending, from 0)."""
    return np.repeat(np.arange(len(starts)), np.diff(np.append(starts, n)))


def _first_max_per_run(values: np.ndarray, starts: np.ndarray) -> np.ndarray:
    """Index of the first maximum of ``values`` within each run ``starts[i]:starts[i + 1]``."""
    run = _run_ids(starts, len(values))
    cand = np.flatnonzero(values >= np.maximum.reduceat(values, starts)[run])
    return cand[_run_starts(run[cand])]


def _top_k_per_group(group: np.ndarray, power: np.ndarray, k: int, rel_floor: float) -> np.ndarray:
    """Mask of the ``k`` strongest rows of each group, dropping rows below ``rel_floor`` x the
    group's max (the first row on a tie of powers)."""
    if k == 1 and len(group) and (group[1:] >= group[:-1]).all():  # sorted groups: one pass
        keep = np.zeros(len(group), bool)
        keep[_first_max_per_run(power, _run_starts(group))] = True
        return keep
    order = np.lexsort((-power, group))
    g = group[order]
    start = np.empty(len(g), bool)
    start[:1] = True
    np.not_equal(g[1:], g[:-1], out=start[1:])
    pos = np.arange(len(g))
    first = np.maximum.accumulate(np.where(start, pos, 0))
    rank = pos - first
    p = power[order]
    ok = (rank < k) & (p >= rel_floor * p[first])
    keep = np.zeros(len(g), bool)
    keep[order[ok]] = True
    return keep


def _concat_cells(a: _Cells, b: _Cells) -> _Cells:
    out = {}
    for f in fields(_Cells):
        x, y = getattr(a, f.name), getattr(b, f.name)
        if f.name == "v_sensor":
            out[f.name] = x
        else:
            out[f.name] = None if (x is None or y is None) else np.concatenate([x, y])
    return _Cells(**out)


__all__ = ["MaterialRCS", "RadarConfig", "RadarDetections", "RadarModel", "radar_preset", "PRESETS",
           "default_materials", "swerling1_pd", "swerling0_pd", "required_snr_db"]
