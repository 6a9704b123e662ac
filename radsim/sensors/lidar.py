"""A 64-beam spinning lidar (HDL-64E S3-like), deskewed to one capture instant per sweep.

Output is VoD's lidar columns (x, y, z, reflectance) in the lidar frame, float32. Reflectance is
on VoD's 0-255 scale: a Lambertian model ``255 * albedo(material) * cos(incidence)`` with a
multiplicative noise, clipped to [1, 255]. Range noise is Gaussian.
"""
from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from ..config import Config, finite, require
from ..geometry import xyz_from_spherical

# HDL-64E S3: upper block +2.0 .. -8.33 deg (1/3 deg apart), lower block -8.83 .. -24.33 deg (1/2 deg)
HDL64_ELEVATIONS_DEG = tuple(np.concatenate([np.linspace(2.0, -8.33, 32), np.linspace(-8.83, -24.33, 32)]).round(4))

# Diffuse albedo per Material code (road, sidewalk, concrete, glass, metal, vegetation, human, bicycle):
# typical 905 nm reflectivities (asphalt ~0.1, concrete ~0.3, painted metal ~0.5, glass low).
LIDAR_ALBEDO = np.array([0.12, 0.2, 0.35, 0.08, 0.5, 0.3, 0.25, 0.4])


@dataclass
class LidarConfig(Config):
    """HDL-64-like defaults; every field may be overridden.

    A :class:`radsim.config.Config`: validated on construction (``ConfigError`` naming the field),
    ``to_dict`` / ``from_dict`` (``elevations_deg`` comes back as a tuple); one preset, ``"default"``.
    """

    elevations_deg: tuple[float, ...] = field(default_factory=lambda: HDL64_ELEVATIONS_DEG)
    azimuth_step_deg: float = 0.35  # 1029 columns -> ~65.9k rays
    min_range_m: float = 1.0
    max_range_m: float = 120.0
    range_noise_m: float = 0.02  # HDL-64E S3 spec: < 2 cm (1 sigma)
    reflectance_noise: float = 0.05  # relative (1 sigma)
    # "deskewed": the whole sweep at one instant (VoD delivers motion-compensated sweeps);
    # "rolling": the head spins once per sweep period, fired in ``rolling_sectors`` azimuth
    # sectors at their own times, each point in the lidar frame of its firing time (raw skew)
    sweep: str = "deskewed"
    rolling_sectors: int = 36
    rate_hz: float = 10.0

    def validate(self) -> None:
        """Raise :class:`~radsim.config.ConfigError` naming the field and what is allowed."""
        require(finite(self.azimuth_step_deg) and 0 < self.azimuth_step_deg <= 10, "azimuth_step_deg",
                f"must be in (0, 10] deg, got {self.azimuth_step_deg!r}")
        el = self.elevations_deg
        require(isinstance(el, (tuple, list, np.ndarray)) and len(el) > 0, "elevations_deg",
                f"must be a non-empty sequence of beam angles in deg, got {el!r}")
        bad = [e for e in el if not (finite(e) and abs(e) < 90)]
        require(not bad, "elevations_deg", f"beam angles must lie in (-90, 90) deg, got {', '.join(map(repr, bad))}")
        require(finite(self.min_range_m) and self.min_range_m >= 0, "min_range_m",
                f"must be >= 0 m, got {self.min_range_m!r}")
        require(finite(self.max_range_m) and self.max_range_m > self.min_range_m, "max_range_m",
                f"must be > min_range_m ({self.min_range_m} m), got {self.max_range_m!r}")
        for name in ("range_noise_m", "reflectance_noise"):
            v = getattr(self, name)
            require(finite(v) and v >= 0, name, f"must be >= 0, got {v!r}")
        require(self.sweep in ("deskewed", "rolling"), "sweep", f"must be 'deskewed' or 'rolling', got {self.sweep!r}")
        require(finite(self.rolling_sectors) and float(self.rolling_sectors).is_integer() and self.rolling_sectors >= 1,
                "rolling_sectors", f"must be a whole number >= 1, got {self.rolling_sectors!r}")
        require(finite(self.rate_hz) and self.rate_hz > 0, "rate_hz", f"must be > 0 Hz, got {self.rate_hz!r}")


class LidarModel:
    """Ray directions of one sweep (lidar frame) and the measurement model."""

    def __init__(self, config: LidarConfig | None = None):
        self.config = config or LidarConfig()
        self.config.validate()  # again: a field may have been assigned since construction
        el = np.deg2rad(np.asarray(self.config.elevations_deg, dtype=np.float64))
        n_az = int(round(360.0 / self.config.azimuth_step_deg))
        az = np.arange(n_az) * (2 * np.pi / n_az) - np.pi
        A, E = np.meshgrid(az, el, indexing="ij")  # column-major like a spinning sensor
        self.directions = xyz_from_spherical(np.ones(A.size), A.ravel(), E.ravel())  # (R, 3)
        # rolling sweep: sector of each ray and the firing time of each sector relative to the
        # sweep's stamp (the head turns from -pi to pi over one period, centred on the stamp)
        S = self.config.rolling_sectors if self.config.sweep == "rolling" else 1
        self.ray_sector = np.minimum((A.ravel() + np.pi) / (2 * np.pi) * S, S - 1).astype(np.int64)
        self.sector_offsets = ((np.arange(S) + 0.5) / S - 0.5) / self.config.rate_hz if S > 1 else np.zeros(1)

    def __len__(self) -> int:
        return len(self.directions)

    def measure(self, ray, distance, cos_incidence, material, rng: np.random.Generator):
        """Noisy points (M, 4) float32 in the lidar frame from the rays that hit (indices ``ray``
        into :attr:`directions`), and the mask of those hits kept (inside the range limits)."""
        c = self.config
        valid = (distance >= c.min_range_m) & (distance <= c.max_range_m)
        if not valid.all():  # (usually every hit is in range: no copies then)
            ray, distance, cos_incidence, material = ray[valid], distance[valid], cos_incidence[valid], material[valid]
        d = distance
        n = len(d)
        if c.range_noise_m:
            d = d + c.range_noise_m * rng.standard_normal(n, dtype=np.float32)
        refl = (255.0 * LIDAR_ALBEDO[material] * cos_incidence).astype(np.float32)
        if c.reflectance_noise:
            refl *= 1.0 + c.reflectance_noise * rng.standard_normal(n, dtype=np.float32)
        out = np.empty((n, 4), dtype=np.float32)
        out[:, :3] = self.directions[ray] * d[:, None]
        out[:, 3] = np.clip(refl, 1.0, 255.0)
        return out, valid
