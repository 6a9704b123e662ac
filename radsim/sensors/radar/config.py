"""Configuration of the radar detection model: every parameter with its default and its source.

:class:`RadarConfig` holds the switches and numbers of :class:`~radsim.sensors.radar.RadarModel`
and follows :mod:`radsim.config` (validated on construction, ``RadarConfig.preset("vod")``,
``RadarConfig.presets()``, ``to_dict`` / ``from_dict``). Sources of the defaults are in
``docs/radar.md``.
"""
from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from ...config import Config, ConfigError, plain, require
from ..returns import Material


# ---------------------------------------------------------------------------------------------
# RCS density of a material
# ---------------------------------------------------------------------------------------------
@dataclass(frozen=True)
class MaterialRCS(Config):
    """RCS density of one material as a function of the incidence angle ``theta`` (from the normal).

    ``density(theta) = 10^(diffuse_db/10) * cos(theta)^diffuse_exponent
    + 10^(specular_db/10) * exp(-(theta / specular_width)^2 / 2)``, in m^2 of RCS per m^2 of
    beam cross-section (so a ray's RCS is ``density * R^2 * dOmega``). ``diffuse_exponent = 1``
    is Lambert's law (``sigma0 = gamma cos^2 theta`` per unit surface area); 0 is a volume
    scatterer (vegetation) or thin cylinders that scatter at any incidence. ``specular_db = -inf``:
    no specular lobe.
    """

    diffuse_db: float
    diffuse_exponent: float = 1.0
    specular_db: float = -np.inf
    specular_width_deg: float = 10.0

    def validate(self) -> None:
        require(bool(np.isfinite(self.diffuse_db)), "diffuse_db", f"must be finite, got {self.diffuse_db!r}")
        require(self.diffuse_exponent >= 0, "diffuse_exponent", f"must be >= 0, got {self.diffuse_exponent!r}")
        require(not np.isnan(self.specular_db) and self.specular_db < np.inf, "specular_db",
                f"must be finite or -inf (no lobe), got {self.specular_db!r}")
        require(self.specular_width_deg > 0, "specular_width_deg", f"must be > 0, got {self.specular_width_deg!r}")

    @classmethod
    def _build(cls, values: dict, path: str):
        require("diffuse_db" in values, f"{path}.diffuse_db" if path else "diffuse_db", "required (dB)")
        return super()._build(values, path)


def default_materials() -> dict[int, MaterialRCS]:
    """The RCS-density table of the ``vod`` preset (see ``docs/radar.md`` for the reasoning).

    The levels put a car at 7-27 dBsm over its aspects (10-20 dBsm measured at 77 GHz), a lamp post
    near 10 dBsm and a pedestrian at -4..-10 dBsm; the overall level (all but ``human``) is
    11 dB above this project's first table, which made cars -5 dBsm at oblique aspects and VoD's
    reported RCS 9 dB brighter than ours.
    """
    return {
        Material.ROAD: MaterialRCS(-15.0, 1.0),  # asphalt / brick pavers: sigma0 = g cos^2, -45 dB at 3 deg grazing
        Material.SIDEWALK: MaterialRCS(-6.0, 1.0),  # paving stones, rougher than asphalt
        Material.CONCRETE: MaterialRCS(0.0, 1.0, 19.0, 6.0),  # facades (brick), curbs: specular at normal
        Material.GLASS: MaterialRCS(-7.0, 1.0, 21.0, 4.0),  # smooth: weak diffuse, sharp specular
        Material.METAL: MaterialRCS(3.0, 1.0, 20.0, 10.0),  # car bodies (curved), poles, rails
        Material.VEGETATION: MaterialRCS(-3.0, 0.0),  # volume scattering, no angular trend
        Material.HUMAN: MaterialRCS(-7.0, 1.0, -3.0, 15.0),  # water-rich body: pedestrian ~ -8 dBsm
        Material.BICYCLE: MaterialRCS(9.0, 0.0),  # thin tubes and spokes scatter at any angle: ~0-5 dBsm
    }


def material_code(key, path: str) -> int:
    """A material table key as its code: a name of ``Material.NAMES``, an int, or digits (JSON keys)."""
    if isinstance(key, (bool, np.bool_)):
        raise ConfigError(path, f"material key must be a name ({', '.join(Material.NAMES)}) or a code, got {key!r}")
    if isinstance(key, (int, np.integer)) and key >= 0:
        return int(key)
    if isinstance(key, str):
        if key in Material.NAMES:
            return Material.NAMES.index(key)
        if key.isdigit():
            return int(key)
    raise ConfigError(path, f"unknown material {key!r}; use a name ({', '.join(Material.NAMES)}) or a code >= 0")


def material_key(code: int):
    """The key a material code is written under by ``to_dict``: its name when it has one."""
    return Material.NAMES[code] if 0 <= code < len(Material.NAMES) else int(code)


# ---------------------------------------------------------------------------------------------
# The radar
# ---------------------------------------------------------------------------------------------
@dataclass
class RadarConfig(Config):
    """Every parameter of the detection model. Defaults = the ``vod`` preset (ZF FRGen21 in VoD).

    Sources: [M] MATLAB ``radarDataGenerator`` driving defaults; [V] VoD data and maintainers
    (``docs/datasets.md``); [A] Continental ARS548 data sheet (the nearest published
    3+1D radar; the FRGen21's resolutions are not published); [P] physics; [F] calibrated against
    the real VoD scans with ``radsim fidelity`` (``benchmarks/results/fidelity_vod.md``). The full
    table with reasons, and what three real scans can and cannot pin down, is in ``docs/radar.md``.

    Presets: ``vod`` (the defaults) and ``ideal`` (no noise, no clutter, no merging, no limits:
    every return becomes exactly one detection with its exact position, radial velocity and
    instance). In ``from_dict`` the ``materials`` table is keyed by material name (``"road"``) or
    code and *updates* :func:`default_materials` (materials not named keep their densities; a
    named one is replaced whole); ``to_dict`` writes every material under its name.
    """

    # --- field of view and range limits -------------------------------------------------------
    has_fov_limits: bool = True  #: False: returns are not cut (the ray fan still covers the FoV)
    az_fov_deg: float = 60.0  #: half FoV in azimuth, deg [V: +-60 deg, maintainer, issue #40]
    el_fov_deg: float = 15.0  #: half FoV in elevation, deg [V: +-15 deg]
    range_min_m: float = 1.0  #: m [M: 1 m; VoD's nearest example point is 1.6 m]
    range_max_m: float = 100.0  #: m [V: example scans reach ~100 m]

    # --- detection (radar equation and threshold) ---------------------------------------------
    has_detection_loss: bool = True  #: False: every cell is detected (Pd = 1)
    swerling: int = 1  #: 1: fluctuating (exponential power, scan to scan); 0: steady
    pd_ref: float = 0.9  #: detection probability of the reference target [M]
    rcs_ref_dbsm: float = 0.0  #: reference RCS, dBsm [M]
    range_ref_m: float = 150.0  #: reference range, m [F: a 10 dBsm car at Pd 0.9 to ~270 m; M uses 100 m]
    false_alarm_rate: float = 1e-7  #: Pfa per resolution cell [M range 1e-7..1e-3; T]
    has_antenna_pattern: bool = True  #: two-way gain of Gaussian element beams (antenna.py)
    az_beamwidth_deg: float = 30.0  #: one-way -3 dB full width of the Tx / Rx beams in azimuth, deg [F]
    el_beamwidth_deg: float = 15.0  #: the same in elevation, deg [F]
    has_near_range_noise: bool = True  #: phase noise of the Tx leakage raises the noise floor near range
    near_noise_corner_m: float = 20.0  #: m; range where it equals the thermal noise
    near_noise_exponent: float = 1.5  #: its fall-off with range (10 m dB per decade)
    has_range_spread: bool = True  #: a ray's footprint on an oblique surface spans several range cells
    has_cfar: bool = True  #: threshold follows the interference of the training cells (cfar.py)
    cfar_training_cells: int = 8  #: range cells averaged on either side of a cell
    cfar_guard_cells: int = 2  #: range cells left out on either side (the target's own spread)

    # --- resolution cells -----------------------------------------------------------------------
    has_merging: bool = True  #: False: every return is its own detection
    max_angles_per_rd_cell: int | None = 2  #: angle peaks resolved per range-Doppler cell [F]; None = any
    angle_sidelobe_db: float = 25.0  #: dB; weaker angle cells of the same range-Doppler cell are masked [T]
    range_res_m: float = 0.22  #: m [A]
    az_res_deg: float = 1.2  #: deg at boresight, widens as 1/cos(az) [A: 1.2 deg, 1.68 deg at 45 deg]
    el_res_deg: float = 2.3  #: deg [A]
    v_res_mps: float = 0.234  #: m/s, Doppler resolution 2 v_max / 256 chirps

    # --- measurement noise ----------------------------------------------------------------------
    has_noise: bool = True
    range_bias_fraction: float = 0.05  #: of the range resolution [M]
    az_bias_fraction: float = 0.1  #: [M]
    el_bias_fraction: float = 0.1  #: [M]
    v_bias_fraction: float = 0.05  #: [M]

    # --- Doppler --------------------------------------------------------------------------------
    has_aliasing: bool = True
    v_max_mps: float = 30.0  #: m/s, unambiguous interval [-v_max, v_max) [V: |v_r| up to 25.8 m/s seen]
    has_micro_doppler: bool = True  #: add RadarReturns.micro_v_r (wheels, limbs)

    # --- clutter --------------------------------------------------------------------------------
    has_false_alarms: bool = True
    has_ghosts: bool = True
    ghost_loss_db: float = 30.0  #: dB, two bounces off a rough wall (a plane's own loss_db overrides it)
    ghost_min_plane_distance_m: float = 0.5  #: m; radar and target must be this far in front of the plane

    # --- reporting ------------------------------------------------------------------------------
    max_reports: int | None = 800  #: cap per scan by SNR [A: ARS548 reports up to 800]; None = no cap

    # --- RCS model ------------------------------------------------------------------------------
    materials: dict[int, MaterialRCS] = field(default_factory=default_materials)
    class_gain_db: dict[str, float] = field(default_factory=dict)  #: extra RCS per VoD class, dB
    default_material: MaterialRCS = field(default_factory=lambda: MaterialRCS(-10.0, 1.0))  #: unknown codes

    @classmethod
    def _preset_table(cls) -> dict[str, dict]:
        return {
            "vod": {},
            "ideal": dict(has_fov_limits=False, has_detection_loss=False, has_antenna_pattern=False, has_cfar=False,
                          has_range_spread=False, has_near_range_noise=False,
                          has_merging=False, max_angles_per_rd_cell=None, has_noise=False, has_aliasing=False,
                          has_micro_doppler=False, has_false_alarms=False, has_ghosts=False, max_reports=None),
        }

    def validate(self) -> None:
        """Raise :class:`~radsim.config.ConfigError` naming the parameter and what is allowed."""
        positive = ("az_fov_deg", "el_fov_deg", "range_max_m", "range_res_m", "az_res_deg", "el_res_deg",
                    "v_res_mps", "v_max_mps", "range_ref_m", "az_beamwidth_deg", "el_beamwidth_deg")
        for name in positive:
            v = getattr(self, name)
            require(bool(np.isfinite(v) and v > 0), name, f"must be > 0, got {v!r}")
        require(0 <= self.range_min_m < self.range_max_m, "range_min_m",
                f"must be in [0, range_max_m = {self.range_max_m}), got {self.range_min_m!r}")
        require(self.az_fov_deg <= 90, "az_fov_deg", f"must be <= 90 (a half angle), got {self.az_fov_deg!r}")
        require(self.el_fov_deg < 90, "el_fov_deg", f"must be < 90 (a half angle), got {self.el_fov_deg!r}")
        require(0 < self.false_alarm_rate < 1, "false_alarm_rate", f"must be in (0, 1), got {self.false_alarm_rate!r}")
        require(self.false_alarm_rate < self.pd_ref < 1, "pd_ref",
                f"must be in (false_alarm_rate, 1), got {self.pd_ref!r}")
        require(self.swerling in (0, 1), "swerling", f"must be 0 or 1, got {self.swerling!r}")
        require(self.max_reports is None or self.max_reports >= 0, "max_reports",
                f"must be >= 0 or None, got {self.max_reports!r}")
        require(int(self.cfar_training_cells) == self.cfar_training_cells and self.cfar_training_cells >= 1,
                "cfar_training_cells", f"must be an integer >= 1, got {self.cfar_training_cells!r}")
        require(int(self.cfar_guard_cells) == self.cfar_guard_cells, "cfar_guard_cells",
                f"must be an integer >= 0, got {self.cfar_guard_cells!r}")
        require(self.max_angles_per_rd_cell is None or self.max_angles_per_rd_cell >= 1, "max_angles_per_rd_cell",
                f"must be >= 1 or None, got {self.max_angles_per_rd_cell!r}")
        for name in ("range_bias_fraction", "az_bias_fraction", "el_bias_fraction", "v_bias_fraction",
                     "ghost_min_plane_distance_m", "cfar_guard_cells", "near_noise_corner_m",
                     "near_noise_exponent"):
            require(getattr(self, name) >= 0, name, f"must be >= 0, got {getattr(self, name)!r}")
        for code, mat in self.materials.items():
            require(isinstance(code, (int, np.integer)) and code >= 0, "materials",
                    f"keys must be material codes >= 0 (RadarConfig.from_dict also takes names), got {code!r}")
            require(isinstance(mat, MaterialRCS), f"materials.{material_key(code)}",
                    f"must be a MaterialRCS, got {type(mat).__name__}")
        require(isinstance(self.default_material, MaterialRCS), "default_material",
                f"must be a MaterialRCS, got {type(self.default_material).__name__}")

    # --- plain data: the materials table by name ------------------------------------------------
    def to_dict(self) -> dict:
        d = plain(self)
        d["materials"] = {material_key(code): plain(m) for code, m in self.materials.items()}
        return d

    @classmethod
    def _field_from_plain(cls, name: str, value, path: str):
        if name == "materials" and isinstance(value, dict):
            return value  # merged over the preset's table in _build
        return super()._field_from_plain(name, value, path)

    @classmethod
    def _build(cls, values: dict, path: str):
        if isinstance(values.get("materials"), dict):
            values = dict(values)
            table = default_materials()
            for key, mat in values["materials"].items():
                where = f"{path}.materials.{key}" if path else f"materials.{key}"
                code = material_code(key, where)
                if isinstance(mat, dict):
                    mat = MaterialRCS.from_dict(mat, where)
                elif not isinstance(mat, MaterialRCS):
                    raise ConfigError(where, f"must be a table of MaterialRCS fields, got {type(mat).__name__}")
                table[code] = mat
            values["materials"] = table
        return super()._build(values, path)


__all__ = ["MaterialRCS", "RadarConfig", "default_materials", "material_code", "material_key"]
