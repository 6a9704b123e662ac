"""Ego-motion estimators, one interface, looked up by name.

>>> est = make_estimator("em-vrr")                # options as keywords, or "em-vrr?threshold=0.2"
>>> results = est.estimate_sequence(observations)  # one EgoEstimate per frame
>>> est.update(obs)                                # streaming, causal methods only

Every estimator returns, per frame, the radar's motion ``T_cur_prev`` (points of the previous
radar scan's frame -> the current one's) or None with a reason; the contract is
:class:`~accumulate.ego.base.EgoEstimator`. Methods read observations only; ``em-oracle``
(``reads_truth = True``) is the exception by construction: it is built from frames with truth
(``OracleEgo().estimate_sequence(frames)``) and is the upper bound of every table. The names are
registered in :mod:`accumulate.registry` (plug-ins add theirs, ``docs/plugins.md``).

=============  ==========================================================================
name           method
=============  ==========================================================================
em-p           odometry poses, VoD pose chain (:mod:`.pose`)
em-g-lidar     GICP on consecutive lidar sweeps, mapped to the radar frame (:mod:`.gicp`)
em-g-radar     GICP on consecutive radar scans (:mod:`.gicp`)
em-dicp        Doppler-ICP on consecutive radar scans, em-vrr init, interval fitted (:mod:`.doppler_icp`)
em-mg-lidar    6-frame moving average of em-g-lidar, Markley rotation mean (:mod:`.average`)
em-vrr         Doppler: RANSAC + LSQ, full 3D velocity, lever-arm yaw (:mod:`.doppler`)
em-vrr-angle   the paper's 1D observation-angle Doppler variant (:mod:`.doppler`)
em-so          Kabsch fit of matched static labelled objects (:mod:`.objects`)
em-kf          Kalman filter: em-vrr velocity + odometry, const. turn rate (:mod:`.kalman`)
em-oracle      exact truth (:mod:`.oracle`)
=============  ==========================================================================
"""
from __future__ import annotations

import importlib

from ..registry import ESTIMATORS, make_estimator
from .base import EgoEstimate, EgoEstimator, PairwiseEstimator

# the estimator classes, imported on first use (GICP and the Kalman filter pull in their libraries)
_LAZY = {"DopplerEgo": "doppler", "fit_radar_velocity": "doppler", "DopplerIcpEgo": "doppler_icp",
         "GicpEgo": "gicp", "KalmanEgo": "kalman", "MovingAverageEgo": "average", "OracleEgo": "oracle",
         "PoseEgo": "pose", "StaticObjectEgo": "objects"}


def __getattr__(name: str):
    if name in _LAZY:
        return getattr(importlib.import_module(f".{_LAZY[name]}", __name__), name)
    raise AttributeError(f"module {__name__!r} has no attribute {name!r}")


__all__ = ["ESTIMATORS", "EgoEstimate", "EgoEstimator", "PairwiseEstimator", "make_estimator", *_LAZY]
