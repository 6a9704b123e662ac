"""Capture and delivery timing: the radar captures at ~13 Hz, frames are delivered at the lidar's 10 Hz.

View-of-Delft builds each frame around a lidar sweep (10 Hz) and attaches the radar scan nearest
in time, within 0.04 s (``docs/radar.md``, section Timing). The radar runs free at ~13 Hz (by default a 75 ms
cycle, 13.33 Hz: the rate whose pattern matches the paper's Fig. 2, ``docs/ego_motion.md``), so
consecutive delivered radar scans are one or two radar periods apart (75 or 150 ms) while the
frames, and the poses attached to them, are exactly 100 ms apart. :class:`Clock` reproduces this
schedule with exact times, so that methods can be scored against the true capture instants.

Time is in seconds from the start of the sequence (float64). Times before 0 can occur: with a
phase, the radar scan attached to frame 0 may have been captured a few ms before ``t = 0``.

Schedule (frame index ``j``, radar scan counter ``k``, an integer of either sign)::

    delivery_time(j)      = j / lidar_rate_hz                           (the lidar stamp)
    lidar_time(j)         = delivery_time(j) + lidar_timestamp_error_s  (true sweep instant)
    capture(k)            = radar_phase_s + k / radar_rate_hz + jitter_k,  jitter_k ~ N(0, radar_jitter_s^2)
    radar_scan(j)         = the k whose capture(k) is nearest to delivery_time(j)
                            (ties go to the earlier capture, the one already complete at delivery)
    pose_time(j)          = see ``TimingConfig.pose_timing``

Randomness: the jitter of capture ``k`` comes from its own generator,
``np.random.default_rng(np.random.SeedSequence(seed, spawn_key=(sequence, 5, k)))`` (5 = the
clock's sensor code; a negative ``k`` uses ``spawn_key=(sequence, 5, 0, -k)``), so any frame is
reproducible alone, whatever order frames are asked for.
"""
from __future__ import annotations

import math
from dataclasses import dataclass
from fractions import Fraction
from functools import lru_cache

import numpy as np

from ..config import Config, finite, require

CLOCK_SENSOR_CODE = 5  #: sensor code of the clock in the per-(sequence, sensor, index) seed split

POSE_TIMINGS = ("delivery", "radar", "lidar", "odometry")
ODOMETRY_REFERENCES = ("delivery", "radar", "lidar")

# Two captures closer than this (s) to being equally near the delivery tick count as a tie.
_TIE_EPS_S = 1e-9


class NoRadarScanError(ValueError):
    """No radar capture lies within the tolerance of a delivery tick (only possible with jitter)."""


@dataclass
class TimingConfig(Config):
    """Sensor rates and the frame-assembly rule. Defaults reproduce View-of-Delft.

    A :class:`radsim.config.Config`: validated on construction (a bad value raises
    ``ConfigError`` naming the field, e.g. ``radar_rate_hz: must be a positive finite rate in Hz,
    got -1``), ``to_dict`` / ``from_dict``; one preset, ``"default"``.

    Attributes:
        radar_rate_hz: native radar scan rate. Default 40 / 3 = 13.33 Hz, a 75 ms cycle (ZF FRGen21
            in VoD, "~13 Hz"; of 13, 13.33 and 11.67 Hz it alone repeats the delivered scans' spacing
            every 3 frames, the dominant period of the paper's Fig. 2, ``benchmarks/results/fig2.md``).
        lidar_rate_hz: lidar sweep rate = frame delivery rate. Default 10.0 (Velodyne HDL-64, VoD).
        radar_phase_s: capture time of radar scan ``k = 0`` (without jitter). Default 0.0.
        radar_jitter_s: standard deviation of the per-capture timing jitter (s). Default 0.0.
        tolerance_s: the attached radar scan must be captured within this of the delivery tick.
            Default 0.04 (VoD attaches the nearest radar scan within 0.04 s).
        pose_timing: when the odometry poses of a frame are sampled:
            ``"delivery"`` (default, as VoD: poses at the lidar frame time), ``"radar"`` (at the
            exact radar capture time: what an ideal pipeline would attach), ``"lidar"`` (at the
            true lidar sweep instant, which differs from the stamp by the lidar timestamp error
            and jitter: poses attached to the sweeps themselves) or ``"odometry"``
            (the odometry sample, at ``odometry_rate_hz`` with ``odometry_phase_s``, nearest to
            the time named by ``odometry_reference``).
        odometry_rate_hz: odometry output rate for ``pose_timing="odometry"``. Default 100.0
            (RTK-GPS/IMU units report at 30-100 Hz).
        odometry_phase_s: time of odometry sample 0. Default 0.0. With the default rates every
            delivery tick coincides with an odometry sample; a phase makes the quantisation show.
        odometry_reference: which time the odometry sample is taken nearest to:
            ``"delivery"`` (default, the lidar stamp), ``"radar"`` (the radar capture) or
            ``"lidar"`` (the true sweep time).
        lidar_timestamp_error_s: constant offset of the true sweep instant from the lidar stamp,
            ``lidar_time = delivery_time + lidar_timestamp_error_s + jitter_j``. Default 0.0.
        lidar_jitter_s: standard deviation of a per-sweep random error of the true sweep instant
            around its stamp (clock synchronisation noise), drawn per frame. Default 0.0.
        expose_radar_timestamp: put the radar's own capture stamp into the observation
            (``Observation.radar_timestamp``). Default False, like VoD.
    """

    radar_rate_hz: float = 40.0 / 3.0
    lidar_rate_hz: float = 10.0
    radar_phase_s: float = 0.0
    radar_jitter_s: float = 0.0
    tolerance_s: float = 0.04
    pose_timing: str = "delivery"
    odometry_rate_hz: float = 100.0
    odometry_phase_s: float = 0.0
    odometry_reference: str = "delivery"
    lidar_timestamp_error_s: float = 0.0
    lidar_jitter_s: float = 0.0
    expose_radar_timestamp: bool = False

    def validate(self) -> None:
        """Raise :class:`~radsim.config.ConfigError` naming the field and what is allowed."""
        for name in ("radar_rate_hz", "lidar_rate_hz", "odometry_rate_hz"):
            v = getattr(self, name)
            require(finite(v) and v > 0, name, f"must be a positive finite rate in Hz, got {v!r}")
        for name in ("radar_phase_s", "lidar_timestamp_error_s", "odometry_phase_s"):
            v = getattr(self, name)
            require(finite(v), name, f"must be a finite time in s, got {v!r}")
        require(finite(self.radar_jitter_s) and self.radar_jitter_s >= 0, "radar_jitter_s",
                f"must be >= 0 s, got {self.radar_jitter_s!r}")
        require(self.radar_jitter_s <= 0.25 / self.radar_rate_hz, "radar_jitter_s",
                f"{self.radar_jitter_s} s is over a quarter of the radar period "
                f"({0.25 / self.radar_rate_hz:.4f} s): captures would reorder; use a smaller jitter")
        require(finite(self.lidar_jitter_s) and 0 <= self.lidar_jitter_s <= 0.25 / self.lidar_rate_hz,
                "lidar_jitter_s", f"must be in [0, {0.25 / self.lidar_rate_hz:.4f}] s (a quarter of the lidar "
                                  f"period), got {self.lidar_jitter_s!r}")
        require(self.pose_timing in POSE_TIMINGS, "pose_timing",
                f"must be one of {', '.join(POSE_TIMINGS)}, got {self.pose_timing!r}")
        require(self.odometry_reference in ODOMETRY_REFERENCES, "odometry_reference",
                f"must be one of {', '.join(ODOMETRY_REFERENCES)}, got {self.odometry_reference!r}")
        require(isinstance(self.expose_radar_timestamp, (bool, np.bool_)), "expose_radar_timestamp",
                f"must be true or false, got {self.expose_radar_timestamp!r}")
        worst = worst_case_offset(self.radar_rate_hz, self.lidar_rate_hz, self.radar_phase_s)
        require(finite(self.tolerance_s) and self.tolerance_s >= worst - 1e-12, "tolerance_s",
                f"{self.tolerance_s!r} s is impossible for radar {self.radar_rate_hz} Hz, lidar "
                f"{self.lidar_rate_hz} Hz, phase {self.radar_phase_s} s: some delivery ticks are {worst:.6f} s "
                f"from the nearest capture. Allowed: tolerance_s >= {worst:.6f} s (half the radar period, "
                f"{0.5 / self.radar_rate_hz:.6f} s, suffices for any phase), or a higher radar rate")


def worst_case_offset(radar_rate_hz: float, lidar_rate_hz: float, radar_phase_s: float = 0.0) -> float:
    """Largest distance (s) between a delivery tick and its nearest (jitter-free) radar capture.

    The offsets of the ticks ``j / L`` from the capture grid ``p + k / R``, in radar periods, are
    ``(j R / L - p R) mod 1``. When ``R / L = a / b`` in lowest terms they take exactly the values
    ``(m / b - p R) mod 1``, ``m = 0 .. b-1``; for an irrational (or very long) ratio they are dense
    and the worst case is half a period.
    """
    ratio = Fraction(radar_rate_hz / lidar_rate_hz).limit_denominator(10_000)
    if abs(float(ratio) - radar_rate_hz / lidar_rate_hz) > 1e-12 * max(1.0, radar_rate_hz / lidar_rate_hz):
        return 0.5 / radar_rate_hz
    b = ratio.denominator
    frac = np.mod(np.arange(b) / b - radar_phase_s * radar_rate_hz, 1.0)
    return float(np.max(np.minimum(frac, 1.0 - frac))) / radar_rate_hz


class Clock:
    """Exact timing of one sequence: delivery ticks, radar captures and pose sampling times.

    Every method takes the frame index ``j`` (>= 0) and is a pure function of
    ``(config, seed, sequence, j)``: frames can be asked for in any order.

    Args:
        config: the timing configuration (default ``TimingConfig()``).
        seed: the dataset seed.
        sequence: the sequence (clip) index; part of the seed split.
    """

    def __init__(self, config: TimingConfig | None = None, seed: int = 0, sequence: int = 0):
        self.config = TimingConfig() if config is None else config
        self.config.validate()  # again: a field may have been assigned since construction
        if int(seed) < 0 or int(sequence) < 0:
            raise ValueError(f"seed and sequence must be >= 0, got seed={seed}, sequence={sequence}")
        self.seed = int(seed)
        self.sequence = int(sequence)
        c = self.config
        # How many neighbouring captures can be nearer than the nominal nearest one.
        self._search = 1 + int(math.ceil(8.0 * c.radar_jitter_s * c.radar_rate_hz))
        self._jitter = lru_cache(maxsize=4096)(self._jitter_uncached)

    # --- primitives -------------------------------------------------------------------------
    def _jitter_uncached(self, k: int) -> float:
        if self.config.radar_jitter_s == 0.0:
            return 0.0
        key = (self.sequence, CLOCK_SENSOR_CODE, k) if k >= 0 else (self.sequence, CLOCK_SENSOR_CODE, 0, -k)
        rng = np.random.default_rng(np.random.SeedSequence(self.seed, spawn_key=key))
        return float(rng.normal(0.0, self.config.radar_jitter_s))

    def capture_time(self, k: int) -> float:
        """Exact capture time of native radar scan ``k`` (phase + k / rate + jitter_k)."""
        k = int(k)
        c = self.config
        return c.radar_phase_s + k / c.radar_rate_hz + self._jitter(k)

    def _check_index(self, j: int) -> int:
        if int(j) != j or j < 0:
            raise ValueError(f"frame index must be a non-negative integer, got {j!r}")
        return int(j)

    # --- per delivered frame ---------------------------------------------------------------
    def delivery_time(self, j: int) -> float:
        """Delivery time (the lidar stamp) of frame ``j``: ``j / lidar_rate_hz``, exactly periodic."""
        return self._check_index(j) / self.config.lidar_rate_hz

    def lidar_time(self, j: int) -> float:
        """True instant of the (deskewed) lidar sweep of frame ``j``: stamp + timestamp error +
        the frame's jitter (its own random stream, so any frame is reproducible alone)."""
        t = self.delivery_time(j) + self.config.lidar_timestamp_error_s
        if self.config.lidar_jitter_s:
            key = (self.sequence, CLOCK_SENSOR_CODE, 2, int(j))  # radar captures use (seq, 5, k) / (seq, 5, 0, -k)
            t += float(np.random.default_rng(np.random.SeedSequence(self.seed, spawn_key=key))
                       .normal(0.0, self.config.lidar_jitter_s))
        return t

    def radar_scan(self, j: int) -> int:
        """Native radar scan counter ``k`` attached to frame ``j``: the capture nearest the tick.

        Raises:
            NoRadarScanError: when jitter moved every capture beyond ``tolerance_s`` (the
                jitter-free schedule is checked at construction and always fits).
        """
        t = self.delivery_time(j)
        c = self.config
        k0 = int(math.floor((t - c.radar_phase_s) * c.radar_rate_hz))
        ks = range(k0 - self._search + 1, k0 + self._search + 1)
        best_k, best_d = None, math.inf
        for k in ks:  # ascending k: a later capture must be nearer by more than _TIE_EPS_S to win
            d = abs(self.capture_time(k) - t)
            if d < best_d - _TIE_EPS_S:
                best_k, best_d = k, d
        if best_d > c.tolerance_s + 1e-12:
            raise NoRadarScanError(
                f"frame {j} (t={t:.6f} s): nearest radar capture (scan {best_k}) is {best_d:.6f} s away, "
                f"beyond tolerance_s={c.tolerance_s} s (radar_jitter_s={c.radar_jitter_s} s). "
                f"Use a larger tolerance_s or a smaller jitter.")
        return best_k

    def radar_capture_time(self, j: int) -> float:
        """Exact capture time of the radar scan attached to frame ``j``."""
        return self.capture_time(self.radar_scan(j))

    def radar_timestamp(self, j: int) -> float | None:
        """The radar's own capture stamp for the observation, or None unless exposed (as VoD)."""
        return self.radar_capture_time(j) if self.config.expose_radar_timestamp else None

    def pose_time(self, j: int) -> float:
        """When the odometry poses of frame ``j`` are sampled (see ``TimingConfig.pose_timing``)."""
        c = self.config
        if c.pose_timing == "delivery":
            return self.delivery_time(j)
        if c.pose_timing == "radar":
            return self.radar_capture_time(j)
        if c.pose_timing == "lidar":
            return self.lidar_time(j)
        ref = {"delivery": self.delivery_time, "radar": self.radar_capture_time,
               "lidar": self.lidar_time}[c.odometry_reference](j)
        # nearest odometry sample, ties to the earlier one
        m = math.ceil((ref - c.odometry_phase_s) * c.odometry_rate_hz - 0.5 - 1e-9)
        return c.odometry_phase_s + m / c.odometry_rate_hz

    def capture_intervals(self, n_frames: int) -> np.ndarray:
        """Time between the radar scans of consecutive delivered frames 0..n_frames-1 (s)."""
        t = np.array([self.radar_capture_time(j) for j in range(n_frames)])
        return np.diff(t)
