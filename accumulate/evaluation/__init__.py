"""Scoring against exact truth: the runners (:mod:`.ego`, :mod:`.accumulation`) and the metrics
(:mod:`.rpe` relative pose error, :mod:`.chamfer` the paper's sCD, :mod:`.point_errors`
per-point accumulation error and tails). Files and tables: :mod:`accumulate.reporting`."""
from .accumulation import score_accumulation
from .ego import BASELINE, run_method, score_methods, select_estimators

__all__ = ["BASELINE", "run_method", "score_accumulation", "score_methods", "select_estimators"]
