"""3+1D automotive radar detection model: exact ray returns in, sparse noisy detections out.

The scene side (:class:`~radsim.sensors.returns.RadarReturns`) gives exact ray hits with their
radial velocity, material and incidence; :class:`RadarModel` turns them into what a 3+1D radar
reports. The package, one stage per module:

- :mod:`.model`: :class:`RadarModel`, whose ``detect`` reads as the pipeline;
- :mod:`.config`: :class:`RadarConfig` (every parameter; presets ``vod`` and ``ideal``) and
  :class:`MaterialRCS`;
- :mod:`.rcs`: the RCS of a ray from its material, incidence and footprint, and the range
  interval an oblique footprint spans;
- :mod:`.antenna`: the two-way gain of the element beams;
- :mod:`.cells`: resolution cells and angle finding;
- :mod:`.ghosts`: multipath ghosts (image sources);
- :mod:`.cfar`: the cell-averaging CFAR threshold and the interference it trains on;
- :mod:`.statistics`: loop gain, Swerling detection probabilities, the square-law draw;
- :mod:`.measurement`: measurement noise and Doppler aliasing;
- :mod:`.detections`: :class:`RadarDetections`, what a scan reports.

Parameters, defaults, sources and what is measured against real VoD: ``docs/radar.md``.
"""
from .config import MaterialRCS, RadarConfig, default_materials
from .detections import RadarDetections
from .model import RadarModel
from .statistics import required_snr_db, swerling0_pd, swerling1_pd

__all__ = ["MaterialRCS", "RadarConfig", "RadarDetections", "RadarModel", "default_materials",
           "required_snr_db", "swerling0_pd", "swerling1_pd"]
