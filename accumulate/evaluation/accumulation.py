"""Score N-scan accumulation: every (ego-motion estimator x dynamic corrector x horizon) against exact truth.

::

    rows = score_accumulation(frames_by_sequence, egos=["em-p", "em-oracle"], dyns="all", scans=[1, 5])

Each estimator runs once per sequence (its cost is ``ego_ms_per_frame``); ``ms_per_frame`` is the
accumulation with correction alone (estimator excluded), wall clock. Errors are those of
:mod:`.point_errors` over past-scan points. ``no-correction`` (identity ego-motion) is the
baseline ego row. Needs frames with truth (simulated data, or a ``radsim generate`` tree).
"""
from __future__ import annotations

import time

from ..accumulator import Accumulator
from ..registry import CORRECTORS
from .ego import data_allows, method_name, run_method, select_estimators
from .point_errors import PointErrors, point_errors, summarize

COLUMNS = ("ego", "dyn", "scans", "frames", "static_points", "dynamic_points", "static_err_median_m",
           "static_err_p90_m", "dynamic_err_median_m", "dynamic_err_p90_m", "dynamic_err_mean_m",
           "static_total_median_m", "dynamic_total_median_m", "current_total_median_m", "tail_fraction",
           "ms_per_frame", "ego_ms_per_frame")
TABLE_COLUMNS = ("ego", "dyn", "scans", "static_err_median_m", "dynamic_err_median_m", "dynamic_err_p90_m",
                 "tail_fraction", "ms_per_frame")


def score_accumulation(frames_by_sequence, egos="all", dyns="all", scans=5, progress=None,
                       dyn_options: dict | None = None, estimates: dict | None = None) -> list[dict]:
    """Score accumulation on simulated sequences; one row (dict of :data:`COLUMNS`) per ego x dyn x scans.

    ``frames_by_sequence``: a list of sequences, each a list of Frames with truth, in order.
    ``egos``/``dyns``: ``"all"`` or lists of registered names, ``module:Class[?key=value]``
    strings and instances (methods that need lidar are left out of ``"all"`` when the frames have
    none, and ``"all"`` adds ``no-correction``; :func:`accumulate.evaluation.ego.select_estimators`
    says what it left out). ``scans``: an int or a list of horizons.
    ``progress``: optional callable ``(done, total, label)``.
    ``dyn_options``: ``{corrector name: keyword options}``.
    ``estimates``: optional ``{ego name: [per sequence: list of EgoEstimate]}`` already computed
    (e.g. by :func:`accumulate.evaluation.ego.score_methods`), so an estimator is not run twice; its
    ``ego_ms_per_frame`` is then NaN (not measured here).
    """
    seqs = [list(s) for s in frames_by_sequence if len(s)]
    all_frames = [f for s in seqs for f in s]
    if not all_frames or any(f.truth is None for f in all_frames):
        raise ValueError("score_accumulation needs frames with truth (simulated data)")
    ego_methods, _ = select_estimators(all_frames, egos)
    dyn_methods, _ = CORRECTORS.select(dyns, options=dyn_options, **data_allows(all_frames))
    horizons = [int(scans)] if isinstance(scans, int) else [int(n) for n in scans]
    lookup = {(f.sequence, f.index): f for f in all_frames}
    total, done = len(ego_methods) * len(dyn_methods) * len(horizons), 0
    rows = []
    for method in ego_methods:
        ego = method_name(method)
        motions, ego_ms = [], 0.0
        given = (estimates or {}).get(ego)
        if given is not None and len(given) != len(seqs):
            raise ValueError(f"estimates[{ego!r}] has {len(given)} sequences, the frames {len(seqs)}")
        for k, s in enumerate(seqs):
            ests, ms = (given[k], float("nan")) if given is not None else run_method(method, s)
            if len(ests) != len(s):
                raise ValueError(f"{ego}: {len(ests)} estimates for the {len(s)} frames of sequence {k}")
            motions.append([e.T_cur_prev for e in ests])
            ego_ms += ms * len(s)
        ego_ms /= len(all_frames)
        for corrector in dyn_methods:
            dyn = corrector.name
            for n in horizons:
                errs, elapsed = [], 0.0
                for s, mot in zip(seqs, motions):
                    acc = Accumulator(n, corrector)
                    t0 = time.perf_counter()
                    clouds = [acc.push(f, T) for f, T in zip(s, mot)]
                    elapsed += time.perf_counter() - t0
                    errs += [point_errors(c, lookup) for c in clouds]
                row = {"ego": ego, "dyn": dyn, "scans": n, "frames": len(all_frames)}
                row.update(summarize(PointErrors.concatenate(errs)))
                row.update(ms_per_frame=1e3 * elapsed / len(all_frames), ego_ms_per_frame=ego_ms)
                rows.append(row)
                done += 1
                if progress is not None:
                    progress(done, total, f"{ego} {dyn} {n}")
    return rows


__all__ = ["COLUMNS", "TABLE_COLUMNS", "score_accumulation"]
