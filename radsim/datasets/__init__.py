"""View-of-Delft (VoD) dataset IO: per-file formats, the truth sidecar, the loader and the generator.

- :mod:`radsim.datasets.vod_files`: readers/writers of single VoD files (``.bin``, calib, pose,
  ``label_2``), label conversions, :func:`~radsim.datasets.vod_files.atomic_write`.
- :mod:`radsim.datasets.truth_io`: the ``ground_truth/NNNNN.npz`` sidecar of simulated data.
- :mod:`radsim.datasets.vod`: :class:`~radsim.datasets.vod.VodDataset`, real VoD or exported
  synthetic trees read into :class:`radsim.frame.Frame` objects.
- :mod:`radsim.datasets.generate`: ``radsim generate``, the simulator written in the VoD layout.

See ``docs/datasets.md``.
"""
from .vod_files import VodFormatError  # noqa: F401
