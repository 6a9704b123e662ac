"""The plug-in's two methods, each written against radsim's contract (docs/plugins.md)."""
from __future__ import annotations

import numpy as np

from accumulate import Corrector, EgoEstimate, PairwiseEstimator
from accumulate.timing import scan_interval
from radsim.boxes import assign_to_boxes


class ConstVelEgo(PairwiseEstimator):
    """``em-cv``: the car drives straight ahead at a constant ``speed`` (m/s, along the radar's x axis).

    A prior, not a measurement: the baseline any real estimator has to beat. The scan interval is
    the radar's capture interval where the data exposes it, else the nominal 0.1 s.
    """

    name = "em-cv"

    def __init__(self, speed: float = 5.0):
        self.speed = float(speed)
        super().__init__()

    def estimate(self, prev, cur, prev_state, cur_state) -> EgoEstimate:
        dt, source = scan_interval(prev, cur)
        T_cur_prev = np.eye(4)
        T_cur_prev[0, 3] = -self.speed * dt  # the previous scan's points appear speed * dt further back
        return EgoEstimate(T_cur_prev, info={"dt": dt, "dt_source": source})


class BoxShiftCorrector(Corrector):
    """``dyn-shift``: points inside a labelled box move with the box centre (translation only).

    A point of track k in scan i is shifted by ``c_k(ref) - T_ref_i c_k(i)``: the box centre in the
    reference scan minus the old centre carried by the ego-motion. Rotation of the object is
    ignored; tracks not labelled in the reference scan are left as they are.
    """

    name = "dyn-shift"

    def __init__(self, margin: float = 0.2):  # m per side, the paper's box extension
        self.margin = float(margin)

    def prepare(self, obs, T_cur_prev, dt):
        labels = obs.labels
        return {"box": assign_to_boxes(obs.radar[:, :3], labels, self.margin),
                "track": np.asarray(labels.track_id), "center": np.asarray(labels.center, np.float64)}

    def correct(self, xyz, scan, ref):
        s, r = scan.state, ref.state
        out = xyz.copy()
        for k, track in enumerate(s["track"]):  # a loop over objects, not points
            match = np.flatnonzero(r["track"] == track)
            points = s["box"] == k
            if len(match) and points.any():
                old = scan.T_ref[:3, :3] @ s["center"][k] + scan.T_ref[:3, 3]
                out[points] += r["center"][match[0]] - old
        return out
