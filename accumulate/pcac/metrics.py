"""Metrics of the learned accumulator against exact truth, beside the accumulation metrics.

Per window (test-time pipeline, :class:`~accumulate.pcac.inference.WindowResult`) against its
:class:`~accumulate.pcac.targets.WindowTargets`:

- segmentation IoU of the static and the dynamic class (all points of the window; clutter is
  its own class, so a ghost called static lowers the static IoU);
- instance precision and recall: a predicted instance matches a true one when their point sets
  (points of every scan of the window) overlap with IoU >= ``iou`` (0.5), one to one, greedily by
  IoU; precision = matched / predicted, recall = matched / true;
- per-point motion error: |x_corr - target| of the truly dynamic points of the past scans (m),
  whatever they were assigned to (a missed point keeps its ego-compensated position);
- ego error: relative pose error of the model's ``T_ref_scan`` of scan 1 (the previous frame)
  against the exact one (m, deg), i.e. what ``em-pcac`` returns.

The accumulation error and tails of ``em-pcac`` / ``dyn-pcac`` come from ``score-accumulation``
(:mod:`accumulate.accumulation_metrics`), like every other method's.
"""
from __future__ import annotations

import numpy as np

from ..evaluation.rpe import rpe
from .targets import CLUTTER_CLASS, DYNAMIC_CLASS, STATIC_CLASS


def iou(pred: np.ndarray, true: np.ndarray, cls: int) -> tuple[int, int]:
    """(intersection, union) point counts of class ``cls``."""
    p, t = pred == cls, true == cls
    return int((p & t).sum()), int((p | t).sum())


def match_instances(pred: np.ndarray, true: np.ndarray, min_iou: float = 0.5) -> tuple[int, int, int]:
    """(matched, predicted, true) instance counts; ``pred``/``true`` per-point ids, -1 = none."""
    pid, tid = np.unique(pred[pred >= 0]), np.unique(true[true >= 0])
    if len(pid) == 0 or len(tid) == 0:
        return 0, len(pid), len(tid)
    P = (pred[:, None] == pid[None, :])
    T = (true[:, None] == tid[None, :])
    inter = P.T.astype(np.int64) @ T.astype(np.int64)  # (np, nt)
    union = P.sum(0)[:, None] + T.sum(0)[None, :] - inter
    m = inter / np.maximum(union, 1)
    matched = 0
    used_p, used_t = set(), set()
    for flat in np.argsort(-m, axis=None):
        i, j = np.unravel_index(flat, m.shape)
        if m[i, j] < min_iou:
            break
        if i in used_p or j in used_t:
            continue
        used_p.add(i), used_t.add(j)
        matched += 1
    return matched, len(pid), len(tid)


class PcacMetrics:
    """Accumulates the metrics over windows; :meth:`summary` gives one row (a dict)."""

    def __init__(self, min_iou: float = 0.5):
        self.min_iou = min_iou
        self.counts = {"static": [0, 0], "dynamic": [0, 0], "clutter": [0, 0]}
        self.inst = [0, 0, 0]
        self.motion, self.motion_none, self.ego_t, self.ego_r, self.tau_err = [], [], [], [], []

    def add(self, result, targets, scan: np.ndarray) -> None:
        """One window: its :class:`WindowResult`, :class:`WindowTargets` and per-point scan index."""
        pred = result.cls
        for name, c in (("static", STATIC_CLASS), ("dynamic", DYNAMIC_CLASS), ("clutter", CLUTTER_CLASS)):
            i, u = iou(pred, targets.cls, c)
            self.counts[name][0] += i
            self.counts[name][1] += u
        m = match_instances(result.instance, targets.instance, self.min_iou)
        self.inst = [a + b for a, b in zip(self.inst, m)]
        dyn = (targets.cls == DYNAMIC_CLASS) & (scan >= 1) & np.all(np.isfinite(targets.target), axis=1)
        self.motion += np.linalg.norm(result.x_corr[dyn] - targets.target[dyn], axis=1).tolist()
        self.motion_none += np.linalg.norm(result.x_ref[dyn] - targets.target[dyn], axis=1).tolist()
        if len(result.T_ref_scan) > 1:
            t, r = rpe(result.T_ref_scan[1], targets.T_ref_scan[1])
            self.ego_t.append(t)
            self.ego_r.append(r)
            self.tau_err.append(abs(result.tau[1] - targets.tau[1]))

    def summary(self) -> dict:
        med = lambda x: float(np.median(x)) if len(x) else float("nan")  # noqa: E731
        matched, n_pred, n_true = self.inst
        out = {f"iou_{k}": v[0] / v[1] if v[1] else float("nan") for k, v in self.counts.items()}
        out.update(instance_precision=matched / n_pred if n_pred else float("nan"),
                   instance_recall=matched / n_true if n_true else float("nan"),
                   motion_err_median_m=med(self.motion),
                   motion_err_p90_m=float(np.percentile(self.motion, 90)) if self.motion else float("nan"),
                   uncorrected_err_median_m=med(self.motion_none),
                   ego_trans_median_m=med(self.ego_t), ego_rot_median_deg=med(self.ego_r),
                   tau_err_median_s=med(self.tau_err), windows=len(self.ego_t))
        return out


def evaluate_windows(runner, windows, compensate: str = "model") -> dict:
    """:class:`PcacMetrics` of ``runner`` (a :class:`~accumulate.pcac.inference.PcacRunner`) over
    ``windows`` (a :class:`~accumulate.pcac.dataset.PcacWindows`)."""
    m = PcacMetrics()
    for inputs, targets in windows:
        m.add(runner.run(inputs, compensate=compensate), targets, inputs.scan)
    return m.summary()


__all__ = ["PcacMetrics", "evaluate_windows", "iou", "match_instances"]
