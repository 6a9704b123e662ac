"""The radar model: exact ray returns of one scan in, the detections a 3+1D radar reports out.

:meth:`RadarModel.detect` is the pipeline, one stage per line; each stage lives in its own
module of this package and every parameter is a field of :class:`RadarConfig` (defaults, sources
and reasons in ``docs/radar.md``). The statistics follow MATLAB's ``radarDataGenerator``:

1. **Field of view**: returns outside the azimuth / elevation FoV or the range limits are dropped.
2. **Received power** (:mod:`.rcs`, :mod:`.antenna`): each ray's RCS (material density at its
   incidence times its footprint ``R^2 dOmega``) through the radar equation ``sigma G / R^4`` with
   the two-way antenna gain ``G(az, el)`` of Gaussian element beams; Doppler (plus micro-Doppler)
   per return. A ray hitting a surface obliquely has a footprint spanning the range interval
   :func:`footprint_extent`: its own range cell holds ``range_res / L`` of its power.
3. **Resolution cells** (:mod:`.cells`): returns in one range x Doppler x sin(az) x sin(el) cell
   add their power and become one candidate at the power-weighted position, owned by the object
   bringing most power; angle finding keeps a few angle cells per range-Doppler cell.
4. **Multipath ghosts** (:mod:`.ghosts`): image-source mirror images of the cells across the
   reflecting planes (facades, the road) where the bounce path is geometrically valid.
5. **Detection** (:mod:`.statistics`, :mod:`.cfar`): the cell's echo (Swerling 1 or 0) plus the
   local noise (thermal, raised near the radar by the transmitter's phase noise), square-law
   detected against a cell-averaging CFAR threshold, ``-ln(Pfa)`` times the noise plus the mean
   echo of the cell's training cells; ``LoopGain`` is set so that a reference RCS at a reference
   range is detected with the reference probability in noise. Reported RCS and SNR are the
   *measured* ones.
6. **Measurement noise and aliasing** (:mod:`.measurement`) of the detected cells.
7. **False alarms**: a Poisson number ``Pfa * n_cells`` of noise detections, uniform over the
   resolution-cell grid, with the power of noise that crossed the threshold.
8. **Report cap**: at most ``max_reports`` detections, the strongest by measured SNR.

Everything is vectorised; all randomness of a scan comes from the generator passed to ``detect``.
"""
from __future__ import annotations

import math

import numpy as np

from ...frame import FALSE_ALARM, STATIC
from ...geometry import xyz_from_spherical
from ..returns import RadarReturns, ReflectingPlane
from .antenna import AntennaPattern
from .cells import Cells, CellGrid, SeenReturns
from .config import RadarConfig
from .detections import RadarDetections
from .ghosts import GhostModel
from .measurement import MeasurementNoise, alias
from .rcs import RcsModel, footprint_extent
from .statistics import detection_probability, loop_gain_db, min_snr_for_pd, square_law_power

_DEG = math.pi / 180.0


class RadarModel:
    """Statistical 3+1D radar: :meth:`detect` turns one scan's returns into detections.

    Args:
        config: a :class:`RadarConfig`, a preset name (``"vod"``, ``"ideal"``) or a dict of
            fields (``{"preset": "vod", "az_fov_deg": 30}``).

    Example::

        model = RadarModel("vod")
        det = model.detect(returns, rng, planes, T_world_radar, radar_velocity=v_radar)
    """

    def __init__(self, config: RadarConfig | str | dict = "vod"):
        self.config = c = RadarConfig.coerce(config, "radar")
        c.validate()  # again: a config may have been edited in place since it was built
        self.threshold = -math.log(c.false_alarm_rate)  # square-law threshold, noise power units
        self.loop_gain_db = loop_gain_db(c.pd_ref, c.false_alarm_rate, c.swerling, c.rcs_ref_dbsm, c.range_ref_m)
        self.loop_gain = 10.0 ** (self.loop_gain_db / 10.0)
        self.rcs = RcsModel(c)
        self.antenna = AntennaPattern(c)
        self.grid = CellGrid(c)
        self.noise = MeasurementNoise(c)
        # expected SNR below which Pd < 1e-6: ghost candidates below it are skipped
        ghost_min_snr = min_snr_for_pd(1e-6, c.false_alarm_rate, c.swerling) if c.has_detection_loss else 0.0
        self.ghosts = GhostModel(c, self.loop_gain, ghost_min_snr, self.antenna)
        # FoV edges widened by 1e-9 rad: rays cast exactly along an edge stay in despite round-off
        self._cos_az_fov = math.cos(c.az_fov_deg * _DEG + 1e-9)
        self._sin_el_fov = math.sin(c.el_fov_deg * _DEG + 1e-9)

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
        with_ghosts = bool(c.has_ghosts and planes)
        seen = self._seen(returns)  # 1-2: field of view, Doppler, RCS and received power
        v_sensor, v_point = self._velocities(seen, radar_velocity, point_velocity, with_ghosts)
        cells, imap = self.grid.merge(seen, returns.body_xyz, self.loop_gain, v_point, v_sensor, with_ghosts)  # 3
        if with_ghosts:
            ghosts = self.ghosts(cells, planes, T_world_radar)  # 4
            if ghosts is not None:
                if imap is not None:  # a ghost is thresholded against the interference where it appears
                    ghosts.interference = self.grid.cfar.interference(imap, *self.grid.beams_and_ranges(ghosts.xyz, ghosts.v))
                cells = cells.concatenate(ghosts)
        det = self._detect_cells(cells, rng)  # 5-6: CFAR detection, measured power, noise, aliasing
        if c.has_false_alarms:
            det = RadarDetections.concatenate([det, self._false_alarms(rng)])  # 7
        return self._report(det)  # 8

    # --- stages ---------------------------------------------------------------------------------
    def _seen(self, returns: RadarReturns) -> SeenReturns:
        """The returns inside the field of view, with their Doppler, RCS and received power."""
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
        # Doppler: the exact radial velocity, plus the micro-motion of wheels and limbs
        v_true = sel(returns.v_r, np.float64)
        if c.has_micro_doppler:
            v_true = v_true + sel(returns.micro_v_r, np.float64)
        v_meas = alias(v_true, c.v_max_mps) if c.has_aliasing else v_true
        inv_r = 1.0 / np.maximum(rng_m, 1e-12)
        cls = sel(returns.cls) if c.class_gain_db else None
        # ray RCS = density x footprint R^2 dOmega, dOmega = d_az d_el cos(el)
        sigma = self.rcs.density(sel(returns.material), sel(returns.cos_incidence), cls) \
            * (rng_m * rho) * (returns.ray_az_step * returns.ray_el_step)
        echo = sigma * inv_r ** 4  # received power / loop gain
        if c.has_antenna_pattern:
            echo *= self.antenna.gain_at(x, y, z, rng_m)
        extent = np.zeros(len(rng_m))
        share = 1.0
        if c.has_range_spread and len(rng_m):
            extent = footprint_extent(sel(returns.normal, np.float64), x, y, z, rho, rng_m,
                                      returns.ray_az_step, returns.ray_el_step)
            share = np.minimum(1.0, c.range_res_m / np.maximum(extent, 1e-300))
        return SeenReturns(x=x, y=y, z=z, rho=rho, r=rng_m, inv_r=inv_r, index=idx,
                           instance=sel(returns.instance, np.int64), object_index=sel(returns.object_index, np.int64),
                           v_true=v_true, v_meas=v_meas, sigma=sigma * share, power=echo * share, echo=echo,
                           extent=extent)

    def _velocities(self, seen: SeenReturns, radar_velocity, point_velocity, needed: bool):
        """The radar's and the returns' velocities (radar frame) for the Doppler of ghosts, or Nones."""
        if not needed:
            return None, None
        if radar_velocity is not None:
            v_sensor = np.asarray(radar_velocity, dtype=np.float64).reshape(3)
        else:
            u = np.column_stack([seen.x, seen.y, seen.z]) * seen.inv_r[:, None]
            v_sensor = self._fit_radar_velocity(u, seen.v_true, seen.instance)
        v_point = None if point_velocity is None else np.asarray(point_velocity, dtype=np.float64).reshape(-1, 3)
        return v_sensor, v_point

    def _detect_cells(self, cells: Cells, rng: np.random.Generator) -> RadarDetections:
        """Detection draw, measured power, measurement noise and aliasing of the candidate cells."""
        c = self.config
        snr = cells.snr
        if c.has_detection_loss:
            # the square-law draw against the CA-CFAR threshold over the local noise floor (the
            # thermal threshold in thermal noise alone)
            noise = self.noise_floor(np.linalg.norm(cells.xyz, axis=1))
            power = noise * square_law_power(snr / noise, c.swerling, rng)
            hit = power > self.threshold * (noise + cells.interference - 1.0)
            snr_meas = np.maximum(power - noise, 1e-3)
            snr_local = snr / noise  # against the local noise: what the measurement accuracy follows
        else:
            hit = np.ones(len(snr), bool)
            snr_meas = snr_local = snr.copy()
        idx = np.flatnonzero(hit)
        # rows of 2-D arrays with take: the same as a[idx], several times faster in numpy 2
        xyz, rg, az, el, v = self.noise(cells.xyz.take(idx, axis=0), cells.v[idx], snr_local[idx], rng)
        snr_db = 10.0 * np.log10(snr_meas[idx])
        return RadarDetections(
            xyz=xyz, rcs_dbsm=self._measured_rcs_db(snr_db, rg, az, el), v_r=v, instance=cells.instance[idx],
            true_xyz=cells.true_xyz.take(idx, axis=0), body_xyz=cells.body_xyz.take(idx, axis=0), snr_db=snr_db,
            true_v_r=cells.true_v[idx], object_index=cells.object_index[idx], n_returns=cells.n_returns[idx])

    def noise_floor(self, range_m) -> np.ndarray:
        """Receiver noise at range ``range_m`` in thermal-noise units: ``1 + (R_c / R)^m``.

        Near the radar the noise floor of an FMCW radar is raised by the phase noise of its
        transmitter leakage and bumper reflection, which falls off with the beat frequency, i.e.
        with range (corner range ``R_c = near_noise_corner_m``, slope ``10 m`` dB per decade).
        """
        c = self.config
        r = np.asarray(range_m, dtype=np.float64)
        if not c.has_near_range_noise:
            return np.ones(r.shape)
        return 1.0 + (c.near_noise_corner_m / np.maximum(r, 1e-3)) ** c.near_noise_exponent

    def _measured_rcs_db(self, snr_db, rg, az, el) -> np.ndarray:
        """The radar equation inverted at the measured position: the RCS the radar reports (dBsm),
        its measured power compensated for range and for the antenna gain in the measured direction."""
        return snr_db - self.loop_gain_db + 40.0 * np.log10(np.maximum(rg, 1e-9)) - self.antenna.gain_db(az, el)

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
        rcs = self._measured_rcs_db(snr_db, rg, az, el)
        nan3 = np.full((k, 3), np.nan)
        return RadarDetections(xyz=xyz, rcs_dbsm=rcs, v_r=v, instance=np.full(k, FALSE_ALARM, np.int64),
                               true_xyz=nan3, body_xyz=nan3.copy(), snr_db=snr_db, true_v_r=np.full(k, np.nan),
                               object_index=np.full(k, -1, np.int64), n_returns=np.zeros(k, np.int64))

    def _report(self, det: RadarDetections) -> RadarDetections:
        """At most ``max_reports`` detections, the strongest by measured SNR, in their order."""
        cap = self.config.max_reports
        if cap is None or len(det) <= cap:
            return det
        keep = np.argpartition(-det.snr_db, cap - 1)[:cap] if cap else []
        return det.subset(np.sort(np.asarray(keep, dtype=np.int64)))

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

    # --- public helpers (also used by the tests) ----------------------------------------------
    @property
    def n_resolution_cells(self) -> float:
        """Number of range x azimuth x elevation x Doppler cells inside the FoV and range limits."""
        return self.grid.n_cells

    @property
    def expected_false_alarms(self) -> float:
        """Mean number of false alarms per scan, ``Pfa * n_resolution_cells`` (0 when switched off)."""
        return self.config.false_alarm_rate * self.n_resolution_cells if self.config.has_false_alarms else 0.0

    def antenna_gain(self, az: np.ndarray, el: np.ndarray) -> np.ndarray:
        """Two-way antenna power gain (linear, 1 at boresight), :class:`AntennaPattern`."""
        return self.antenna.gain(az, el)

    def detection_probability(self, snr_linear) -> np.ndarray:
        """Single-look Pd of a cell with expected SNR ``snr_linear`` under this configuration."""
        c = self.config
        if not c.has_detection_loss:
            return np.ones(np.shape(snr_linear))
        return detection_probability(snr_linear, c.false_alarm_rate, c.swerling)

    def expected_snr_db(self, rcs_dbsm, range_m, az=0.0, el=0.0) -> np.ndarray:
        """``LoopGain + RCS - 40 log10 R + G_ant(az, el)`` in dB."""
        return self.loop_gain_db + np.asarray(rcs_dbsm) - 40.0 * np.log10(range_m) + self.antenna.gain_db(az, el)

    def ray_rcs(self, returns: RadarReturns) -> np.ndarray:
        """RCS (m^2, linear) of every return: density(material, incidence, class) x ray footprint."""
        return self.rcs.ray_rcs(returns)


__all__ = ["RadarModel"]
