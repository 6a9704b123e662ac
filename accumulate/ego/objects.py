"""EM-SO: rigid fit (Kabsch) of the centres of static labelled objects matched by track id.

Which labelled objects are static is decided without truth, in two steps:

1. class: only classes that are usually parked or fixed (``STATIC_CLASSES``: bicycle racks,
   unused bicycles, human depictions, parked cars, trucks, vehicles, mopeds, motors);
   pedestrians, cyclists and riders never count;
2. consistency: where odometry poses exist, an object counts only if its centre, moved by the
   EM-P prediction, lands within ``gate`` (default 0.5 m, about a label's placement noise plus
   EM-P's timing error at city speed) of its new centre. Moving cars fail this.
   A second pass refits on the kept objects and re-gates with the fit itself (``gate``), which
   also works without odometry.
3. trimming: an object that moves slowly (a car creeping along, a pedestrian about to cross)
   passes the gate, so the fit is repeated without its worst object while that object's residual
   exceeds ``trim_factor`` times the median residual and ``trim_floor`` (default 3x and 5 cm:
   static objects' residuals are their label noise, a mover's is its own displacement).

The fit solves ``R c_prev + t = c_cur`` (``Rotation.align_vectors`` on centred points,
``t = mean_cur - R mean_prev``); None when fewer than three objects remain or when they are
(nearly) collinear (second singular value of the centred points under ``min_spread`` m).
Labels are boxed at the delivery tick (the lidar sweep), so the fit is the radar's motion between
ticks; with exposed capture stamps (``retime=True``) it is rescaled to the capture interval.
"""
from __future__ import annotations

import numpy as np
from scipy.spatial.transform import Rotation

from radsim.geometry import apply_T, make_T, scale_motion

from ..timing import retime_factor
from .base import EgoEstimate, PairwiseEstimator
from .pose import PoseEgo

STATIC_CLASSES = ("bicycle_rack", "bicycle", "human_depiction", "Car", "truck", "vehicle_other",
                  "moped_scooter", "motor")


def kabsch(prev: np.ndarray, cur: np.ndarray) -> np.ndarray:
    """``T`` with ``T @ prev ~ cur`` in least squares (needs >= 3 non-collinear points)."""
    cp, cc = prev.mean(axis=0), cur.mean(axis=0)
    R, _ = Rotation.align_vectors(cur - cc, prev - cp)
    R = R.as_matrix()
    return make_T(R, cc - R @ cp)


def spread(points: np.ndarray) -> float:
    """Second singular value of the centred points / sqrt(n): ~0 for collinear sets (m)."""
    if len(points) < 3:
        return 0.0
    s = np.linalg.svd(points - points.mean(axis=0), compute_uv=False)
    return float(s[1] / np.sqrt(len(points)))


class StaticObjectEgo(PairwiseEstimator):
    """``em-so``. Options: ``classes``, ``gate`` (m), ``min_spread`` (m), ``use_odometry``, ``retime``,
    ``trim_factor``, ``trim_floor`` (m)."""

    name = "em-so"

    def __init__(self, classes=STATIC_CLASSES, gate: float = 0.5, min_spread: float = 0.5,
                 use_odometry: bool = True, retime: bool = True, trim_factor: float = 3.0,
                 trim_floor: float = 0.05) -> None:
        self.classes = tuple(classes)
        self.trim_factor, self.trim_floor = trim_factor, trim_floor
        self.retime = retime
        self.gate = gate
        self.min_spread = min_spread
        self.predictor = PoseEgo(retime=False) if use_odometry else None  # tick-timed, as the labels
        super().__init__()

    def estimate(self, prev, cur, prev_state, cur_state) -> EgoEstimate:
        a, b = prev.labels, cur.labels
        keep_a = np.isin(a.cls, self.classes)
        keep_b = np.isin(b.cls, self.classes)
        common, ia, ib = np.intersect1d(a.track_id[keep_a], b.track_id[keep_b], return_indices=True)
        pa = a.center[np.flatnonzero(keep_a)[ia]]
        pb = b.center[np.flatnonzero(keep_b)[ib]]
        info = {"n_matched": len(common)}
        if self.predictor is not None and len(common):
            pred = self.predictor.estimate(prev, cur, None, None)
            if pred.ok:
                near = np.linalg.norm(apply_T(pred.T_cur_prev, pa) - pb, axis=1) < self.gate
                pa, pb, common = pa[near], pb[near], common[near]
        if len(common) < 3:
            return EgoEstimate(None, f"fewer than three static objects ({len(common)})", info=info)
        if spread(pa) < self.min_spread:
            return EgoEstimate(None, "static objects (nearly) collinear", info=info)
        T = kabsch(pa, pb)
        near = np.linalg.norm(apply_T(T, pa) - pb, axis=1) < self.gate
        if 3 <= near.sum() < len(common) and spread(pa[near]) >= self.min_spread:
            pa, pb, common = pa[near], pb[near], common[near]
            T = kabsch(pa, pb)
        while len(common) > 3:  # a handful of objects: drop the worst while it stands out
            r = np.linalg.norm(apply_T(T, pa) - pb, axis=1)
            worst = int(np.argmax(r))
            if r[worst] <= max(self.trim_factor * np.median(r), self.trim_floor):
                break
            keep = np.arange(len(common)) != worst
            if spread(pa[keep]) < self.min_spread:
                break
            pa, pb, common = pa[keep], pb[keep], common[keep]
            T = kabsch(pa, pb)
        factor = retime_factor(prev, cur) if self.retime else None
        if factor is not None:
            T = scale_motion(T, factor)
        info.update(n_used=len(common), track_ids=common, retime_factor=factor)
        return EgoEstimate(T, info=info)
