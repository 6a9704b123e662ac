"""Ego-motion estimators, one interface, looked up by name.

>>> est = make_estimator("em-vrr")                # options as keyword arguments
>>> results = est.estimate_sequence(observations)  # one EgoEstimate per frame
>>> est.update(obs)                                # streaming, causal methods only

Every estimator returns, per frame, the radar's motion ``T_cur_prev`` (points of the previous
radar scan's frame -> the current one's) or None with a reason. Methods read observations only;
``em-oracle`` is the exception by construction: it is built from frames with truth
(``OracleEgo().estimate_sequence(frames)``) and is the upper bound of every table.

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

from functools import partial

from ..registry import build

from .average import MovingAverageEgo
from .base import EgoEstimate, EgoEstimator
from .doppler import DopplerEgo, fit_radar_velocity
from .doppler_icp import DopplerIcpEgo
from .gicp import GicpEgo
from .kalman import KalmanEgo
from .objects import StaticObjectEgo
from .oracle import OracleEgo
from .pose import PoseEgo

ESTIMATORS = {
    "em-p": PoseEgo,
    "em-g-lidar": partial(GicpEgo, sensor="lidar"),
    "em-g-radar": partial(GicpEgo, sensor="radar"),
    "em-dicp": DopplerIcpEgo,
    "em-mg-lidar": partial(MovingAverageEgo, base="em-g-lidar"),
    "em-vrr": partial(DopplerEgo, model="3d"),
    "em-vrr-angle": partial(DopplerEgo, model="angle"),
    "em-so": StaticObjectEgo,
    "em-kf": KalmanEgo,
    "em-oracle": OracleEgo,
    "em-pcac": __import__("accumulate.pcac", fromlist=["em_pcac"]).em_pcac,  # lazy: torch loads when built
}

NEEDS_LIDAR = ("em-g-lidar", "em-mg-lidar")


def make_estimator(name: str, **options) -> EgoEstimator:
    """Build the estimator registered as ``name`` with keyword ``options``."""
    return build(ESTIMATORS, name, "ego-motion estimator", **options)


__all__ = ["ESTIMATORS", "EgoEstimate", "EgoEstimator", "make_estimator", "fit_radar_velocity",
           "DopplerEgo", "DopplerIcpEgo", "GicpEgo", "KalmanEgo", "MovingAverageEgo", "OracleEgo", "PoseEgo", "StaticObjectEgo"]
