"""Configuration of the radar detection model: every parameter with its default and its source.

:class:`RadarConfig` holds the switches and numbers of :class:`~radsim.sensors.radar.RadarModel`;
:func:`radar_preset` gives the named presets (``vod``, ``ideal``). Sources of the defaults are in
``docs/radar.md``.
"""
from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from .returns import Material

# ---------------------------------------------------------------------------------------------
# Configuration
# ---------------------------------------------------------------------------------------------
@dataclass(frozen=True)
class MaterialRCS:
    """RCS density of one material as a function of the incidence angle ``theta`` (from the normal).

    ``density(theta) = 10^(diffuse_db/10) * cos(theta)^diffuse_exponent
    + 10^(specular_db/10) * exp(-(theta / specular_width)^2 / 2)``, in m^2 of RCS per m^2 of
    beam cross-section (so a ray's RCS is ``density * R^2 * dOmega``). ``diffuse_exponent = 1``
    is Lambert's law (``sigma0 = gamma cos^2 theta`` per unit surface area); 0 is a volume
    scatterer (vegetation) or thin cylinders that scatter at any incidence.
    """

    diffuse_db: float
    diffuse_exponent: float = 1.0
    specular_db: float = -np.inf
    specular_width_deg: float = 10.0


def default_materials() -> dict[int, MaterialRCS]:
    """The RCS-density table of the ``vod`` preset (see ``docs/radar.md`` for the reasoning)."""
    return {
        Material.ROAD: MaterialRCS(-26.0, 1.0),  # asphalt: sigma0 = gamma cos^2: -47..-55 dB at 2-5 deg grazing
        Material.SIDEWALK: MaterialRCS(-17.0, 1.0),  # paving stones, rougher than asphalt
        Material.CONCRETE: MaterialRCS(-11.0, 1.0, 8.0, 6.0),  # facades, curbs: specular at normal
        Material.GLASS: MaterialRCS(-18.0, 1.0, 10.0, 4.0),  # smooth: weak diffuse, sharp specular
        Material.METAL: MaterialRCS(-8.0, 1.0, 9.0, 10.0),  # car bodies (curved), poles, rails
        Material.VEGETATION: MaterialRCS(-14.0, 0.0),  # volume scattering, no angular trend
        Material.HUMAN: MaterialRCS(-7.0, 1.0, -3.0, 15.0),  # water-rich body: pedestrian ~ -8 dBsm
        Material.BICYCLE: MaterialRCS(-2.0, 0.0),  # thin tubes and spokes scatter at any angle
    }


@dataclass
class RadarConfig:
    """Every parameter of the detection model. Defaults = the ``vod`` preset (ZF FRGen21 in VoD).

    Sources: [M] MATLAB ``radarDataGenerator`` driving defaults; [V] VoD data and maintainers
    (``shared/reference/vod-format.md``); [A] Continental ARS548 data sheet (the nearest published
    3+1D radar; the FRGen21's resolutions are not published); [T] tuned in this project so that
    ``urban`` scans look like VoD's. The full table with reasons is in ``docs/radar.md``.
    """

    # --- field of view and range limits -------------------------------------------------------
    has_fov_limits: bool = True
    az_fov_deg: float = 60.0  #: half FoV in azimuth [V: +-60 deg, maintainer, issue #40]
    el_fov_deg: float = 15.0  #: half FoV in elevation [V: +-15 deg]
    range_min_m: float = 1.0  #: [M: 1 m; VoD's nearest example point is 1.6 m]
    range_max_m: float = 100.0  #: [V: example scans reach ~100 m]

    # --- detection (radar equation and threshold) ---------------------------------------------
    has_detection_loss: bool = True  #: False: every cell is detected (Pd = 1)
    swerling: int = 1  #: 1: fluctuating (exponential power, scan to scan); 0: steady
    pd_ref: float = 0.9  #: detection probability of the reference target [M]
    rcs_ref_dbsm: float = 0.0  #: reference RCS [M]
    range_ref_m: float = 50.0  #: reference range [T: ~300 points/scan on urban; M uses 100 m]
    false_alarm_rate: float = 1e-7  #: Pfa per resolution cell [M range 1e-7..1e-3; T]
    has_antenna_pattern: bool = True  #: two-way gain cos^n(az) cos^n(el)
    antenna_pattern_exponent: float = 2.0  #: n (one cos per way, patch elements)

    # --- resolution cells -----------------------------------------------------------------------
    has_merging: bool = True  #: False: every return is its own detection
    max_angles_per_rd_cell: int | None = 1  #: angle peaks resolved per range-Doppler cell [T]; None = any
    angle_sidelobe_db: float = 25.0  #: weaker angle cells of the same range-Doppler cell are masked [T]
    range_res_m: float = 0.22  #: [A]
    az_res_deg: float = 1.2  #: at boresight, widens as 1/cos(az) [A: 1.2 deg, 1.68 deg at 45 deg]
    el_res_deg: float = 2.3  #: [A]
    v_res_mps: float = 0.234  #: Doppler resolution 2 v_max / 256 chirps

    # --- measurement noise ----------------------------------------------------------------------
    has_noise: bool = True
    range_bias_fraction: float = 0.05  #: [M]
    az_bias_fraction: float = 0.1  #: [M]
    el_bias_fraction: float = 0.1  #: [M]
    v_bias_fraction: float = 0.05  #: [M]

    # --- Doppler --------------------------------------------------------------------------------
    has_aliasing: bool = True
    v_max_mps: float = 30.0  #: unambiguous interval [-v_max, v_max) [V: |v_r| up to 25.8 m/s seen]
    has_micro_doppler: bool = True  #: add RadarReturns.micro_v_r (wheels, limbs)

    # --- clutter --------------------------------------------------------------------------------
    has_false_alarms: bool = True
    has_ghosts: bool = True
    ghost_loss_db: float = 10.0  #: two wall bounces, ~5 dB each at 77 GHz
    ghost_min_plane_distance_m: float = 0.5  #: radar and target must be this far in front of the plane

    # --- reporting ------------------------------------------------------------------------------
    max_reports: int | None = 800  #: cap per scan by SNR [A: ARS548 reports up to 800]; None = no cap

    # --- RCS model ------------------------------------------------------------------------------
    materials: dict[int, MaterialRCS] = field(default_factory=default_materials)
    class_gain_db: dict[str, float] = field(default_factory=dict)  #: extra RCS per VoD class
    default_material: MaterialRCS = field(default_factory=lambda: MaterialRCS(-10.0, 1.0))

    def validate(self) -> None:
        """Raise ``ValueError`` naming the parameter and what is allowed."""
        positive = ("az_fov_deg", "el_fov_deg", "range_max_m", "range_res_m", "az_res_deg", "el_res_deg",
                    "v_res_mps", "v_max_mps", "range_ref_m")
        for name in positive:
            v = getattr(self, name)
            if not (np.isfinite(v) and v > 0):
                raise ValueError(f"RadarConfig.{name} must be > 0, got {v!r}")
        if not (0 <= self.range_min_m < self.range_max_m):
            raise ValueError(f"RadarConfig needs 0 <= range_min_m < range_max_m, got {self.range_min_m}, "
                             f"{self.range_max_m}")
        if not (self.az_fov_deg <= 90 and self.el_fov_deg < 90):
            raise ValueError("RadarConfig.az_fov_deg must be <= 90 and el_fov_deg < 90 (half angles)")
        if not (0 < self.false_alarm_rate < 1):
            raise ValueError(f"RadarConfig.false_alarm_rate must be in (0, 1), got {self.false_alarm_rate}")
        if not (self.false_alarm_rate < self.pd_ref < 1):
            raise ValueError(f"RadarConfig.pd_ref must be in (false_alarm_rate, 1), got {self.pd_ref}")
        if self.swerling not in (0, 1):
            raise ValueError(f"RadarConfig.swerling must be 0 or 1, got {self.swerling}")
        if self.max_reports is not None and self.max_reports < 0:
            raise ValueError(f"RadarConfig.max_reports must be >= 0 or None, got {self.max_reports}")
        for name in ("range_bias_fraction", "az_bias_fraction", "el_bias_fraction", "v_bias_fraction",
                     "ghost_min_plane_distance_m", "antenna_pattern_exponent"):
            if not getattr(self, name) >= 0:
                raise ValueError(f"RadarConfig.{name} must be >= 0, got {getattr(self, name)!r}")


def _ideal() -> RadarConfig:
    return RadarConfig(has_fov_limits=False, has_detection_loss=False, has_antenna_pattern=False,
                       has_merging=False, max_angles_per_rd_cell=None, has_noise=False, has_aliasing=False, has_micro_doppler=False,
                       has_false_alarms=False, has_ghosts=False, max_reports=None)


_PRESETS = {
    "vod": RadarConfig,
    "ideal": _ideal,
}
PRESETS = tuple(_PRESETS)


def radar_preset(name: str) -> RadarConfig:
    """A fresh :class:`RadarConfig` for a named preset.

    ``"vod"`` (default): tuned toward VoD's ZF FRGen21 scans. ``"ideal"``: no noise, no clutter,
    no merging, no limits: every return becomes exactly one detection with its exact position,
    radial velocity and instance.
    """
    try:
        return _PRESETS[name]()
    except KeyError:
        raise ValueError(f"unknown radar preset {name!r}; presets: {', '.join(PRESETS)}") from None
