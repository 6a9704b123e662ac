"""Score ego-motion estimators on one sequence: relative pose error against exact truth, and sCD.

::

    summary, per_frame, estimates = score_ego(frames, methods="all")   # or names, "module:Class", instances

Simulated frames (with truth) are scored against the exact radar motion between the capture
times (:mod:`.rpe`) and with the paper's sCD on static lidar points (:mod:`.chamfer`); real data
(no truth) with sCD alone. ``no-correction`` (identity motion) is the sCD baseline, as in the
paper's Table 1, and always comes last. ``ms_per_frame`` is the estimator's wall clock.
"""
from __future__ import annotations

import time

import numpy as np

from ..ego.base import EgoEstimate
from ..ego.oracle import exact_motion
from ..registry import ESTIMATORS
from .chamfer import LidarChamfer
from .rpe import rpe

BASELINE = "no-correction"
SUMMARY_COLUMNS = ("method", "frames", "estimated", "rpe_trans_median_m", "rpe_trans_mean_m",
                   "rpe_rot_median_deg", "scd_mean_m", "ms_per_frame")
FRAME_COLUMNS = ("method", "frame", "reason", "tx_m", "ty_m", "tz_m", "yaw_deg", "rpe_trans_m",
                 "rpe_rot_deg", "scd_m")


def data_allows(frames) -> dict:
    """What the frames can feed: ``{"lidar": every frame has a sweep, "truth": every frame has truth}``."""
    frames = list(frames)
    return {"lidar": all(getattr(f, "observation", f).lidar is not None for f in frames),
            "truth": all(getattr(f, "truth", None) is not None for f in frames)}


def select_estimators(frames, methods="all", options: dict | None = None) -> tuple[list, list[str]]:
    """The estimators to run on ``frames`` and one line per group ``"all"`` left out (and why).

    ``methods``: ``"all"``, a spec or a list of specs (names, ``module:Class[?k=v]``, instances;
    :func:`accumulate.make_estimator`) and ``no-correction`` anywhere; ``"all"`` adds
    ``no-correction`` at the end. ``options``: ``{spec: keyword options}``. Returns
    (estimators, notes); the baseline comes back as the string ``"no-correction"``.
    """
    chosen, notes = ESTIMATORS.select(methods, options=options, keep=(BASELINE,), **data_allows(frames))
    if _mentions_all(methods) and BASELINE not in map(method_name, chosen):
        chosen.append(BASELINE)
    return chosen, notes


def _mentions_all(value) -> bool:
    return value is None or (isinstance(value, str) and value == "all") or (
        isinstance(value, (list, tuple)) and any(isinstance(v, str) and v == "all" for v in value))


def _is_baseline(method) -> bool:
    return isinstance(method, str) and method == BASELINE


def method_name(method) -> str:
    return method if isinstance(method, str) else method.name


def run_method(method, frames, **options) -> tuple[list[EgoEstimate], float]:
    """Estimates of one method on the frames and its cost (ms per frame, wall clock).

    ``method``: ``"no-correction"`` or anything :func:`accumulate.make_estimator` takes. A method
    that reads the truth is handed the Frames, every other one their observations.
    """
    if _is_baseline(method):
        seq = [f.observation.sequence for f in frames]
        return [EgoEstimate(np.eye(4)) if k and seq[k] == seq[k - 1] else EgoEstimate(None, "first frame")
                for k in range(len(frames))], 0.0
    est = ESTIMATORS.make(method, **options)
    inputs = frames if getattr(est, "reads_truth", False) else [f.observation for f in frames]
    t0 = time.perf_counter()
    out = est.estimate_sequence(inputs)
    return out, 1e3 * (time.perf_counter() - t0) / max(len(frames), 1)


def score_ego(frames, methods="all", chamfer: bool = True, options: dict | None = None, progress=None):
    """Score methods on one sequence of Frames. Returns (summary rows, per-frame rows, estimates).

    ``methods``: ``"all"`` (every registered estimator the frames can feed) or a list of names,
    ``module:Class[?key=value]`` strings and instances; the baseline ``no-correction`` is added
    last. :func:`select_estimators` makes the choice (and returns the lines saying what ``"all"``
    left out).
    ``options``: ``{name: keyword options}``. ``estimates``: ``{name: list of EgoEstimate}``.
    ``progress``: optional callable ``(done, total, label)``, called per method and frame.
    """
    frames = list(frames)
    chosen, _ = select_estimators(frames, methods, options)
    chosen = [m for m in chosen if not _is_baseline(m)] + [BASELINE]  # the sCD baseline, always last
    has_truth = all(f.truth is not None for f in frames)
    gt = [None] + [exact_motion(a.truth, b.truth) if has_truth and a.sequence == b.sequence else None
                   for a, b in zip(frames, frames[1:])]
    has_lidar = all(f.observation.lidar is not None for f in frames)
    cd = LidarChamfer(frames) if (chamfer and has_lidar) else None
    summary, per_frame, estimates = [], [], {}
    done, total = 0, len(chosen) * len(frames)
    for method in chosen:
        name = method_name(method)
        if progress is not None:
            progress(done, total, f"{name}: estimating")
        ests, ms = run_method(method, frames)
        estimates[name] = ests
        t_err, r_err, scds = [], [], []
        for k, e in enumerate(ests):
            row = dict.fromkeys(FRAME_COLUMNS, "")
            row.update(method=name, frame=k, reason=e.reason or "")
            if e.ok:
                T = e.T_cur_prev
                row.update(tx_m=-T[0, 3], ty_m=-T[1, 3], tz_m=-T[2, 3],
                           yaw_deg=-np.rad2deg(np.arctan2(T[1, 0], T[0, 0])))
                if gt[k] is not None:
                    t, r = rpe(T, gt[k])
                    t_err.append(t), r_err.append(r)
                    row.update(rpe_trans_m=t, rpe_rot_deg=r)
                if cd is not None:
                    s = cd.scd(k, T)
                    scds.append(s)
                    row["scd_m"] = s
            per_frame.append(row)
            done += 1
            if progress is not None:
                progress(done, total, f"{name}: scoring")
        n_est = sum(e.ok for e in ests)
        summary.append({
            "method": name, "frames": len(frames), "estimated": n_est,
            "rpe_trans_median_m": float(np.median(t_err)) if t_err else float("nan"),
            "rpe_trans_mean_m": float(np.mean(t_err)) if t_err else float("nan"),
            "rpe_rot_median_deg": float(np.median(r_err)) if r_err else float("nan"),
            "scd_mean_m": float(np.nanmean(scds)) if scds and np.isfinite(scds).any() else float("nan"),
            "ms_per_frame": ms,
        })
    return summary, per_frame, estimates


score_methods = score_ego  #: the same function under the name tools/fingerprint.py and older scripts use


__all__ = ["BASELINE", "FRAME_COLUMNS", "SUMMARY_COLUMNS", "data_allows", "run_method", "score_ego", "score_methods",
           "select_estimators"]
