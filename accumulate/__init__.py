"""Method side: ego-motion estimators, dynamic correction, accumulation, scoring, detection.

The public API, in one place (plug in your own methods: ``docs/plugins.md``)::

    import accumulate

    accumulate.register_estimator("em-cv", "my_pkg.methods:ConstVelEgo", speed=5.0)
    est = accumulate.make_estimator("em-cv")              # or "pkg.mod:Class?speed=8", or an instance
    summary, per_frame, estimates = accumulate.score_ego(frames, ["em-p", "em-cv", est])
    rows = accumulate.score_accumulation([frames], egos="all", dyns=["none", "dyn-gt"], scans=5)
    clouds = accumulate.accumulate_sequence(frames, ego="em-cv", dyn="dyn-vkf", scans=5)

- registries: :data:`ESTIMATORS`, :data:`CORRECTORS` (names -> entries; plug-ins via the
  ``radsim.estimators`` / ``radsim.correctors`` entry points), :func:`register_estimator`,
  :func:`register_corrector`, and the resolver :func:`make_estimator` / :func:`make_corrector`;
- contracts: :class:`EgoEstimator` (:class:`PairwiseEstimator` the usual shape),
  :class:`EgoEstimate`, :class:`Corrector`;
- running: :class:`Accumulator`, :class:`Accumulated`, :func:`accumulate_sequence`;
- scoring against exact truth: :func:`score_ego` (also ``score_methods``), :func:`score_accumulation`,
  :func:`select_estimators` (what ``"all"`` means on some data, and what it leaves out).

Layout: ``ego/`` (estimators), ``dynamic.py`` (correctors), ``accumulator.py``, ``timing.py``
(scan times), ``registry.py``, ``evaluation/`` (runners and metrics), ``reporting.py`` (CSV and
markdown), ``export.py`` (accumulated VoD trees), ``commands/`` (the ``radsim`` sub-commands),
``detection/`` (PointPillars, AP). Importing ``accumulate`` does not import torch.
"""
from .accumulator import Accumulated, Accumulator, accumulate_sequence
from .dynamic import Corrector
from .ego.base import EgoEstimate, EgoEstimator, PairwiseEstimator
from .evaluation.accumulation import score_accumulation
from .evaluation.ego import score_ego, score_methods, select_estimators
from .registry import (CORRECTORS, ESTIMATORS, make_corrector, make_estimator, register_corrector,
                       register_estimator)

__all__ = ["CORRECTORS", "ESTIMATORS", "Accumulated", "Accumulator", "Corrector", "EgoEstimate", "EgoEstimator",
           "PairwiseEstimator", "accumulate_sequence", "make_corrector", "make_estimator", "register_corrector",
           "register_estimator", "score_accumulation", "score_ego", "score_methods", "select_estimators"]
