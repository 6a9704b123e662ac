"""KITTI / View-of-Delft style 3D and BEV average precision, in numpy.

This re-implements the VoD devkit's evaluation (``vod.evaluation``: the OpenPCDet flavour of the
KITTI python evaluation) without numba and vectorises it over frames and score thresholds:

* Boxes are compared in the **camera frame** (KITTI label convention: bottom-centre location,
  ``h, w, l``, ``rotation_y``); BEV IoU is the rotated overlap in the camera x-z plane, 3D IoU
  multiplies it by the overlap along camera y (:mod:`.iou`). A match needs IoU *greater* than the
  class threshold.
* One difficulty level: ground truth (GT) whose projected 2D box is at most 40 px high, and
  detections under 40 px, are *ignored* (neither counted nor penalised); so are GT and detections
  outside the evaluated area. Classes other than the evaluated one are ignored, except that the
  KITTI "neighbour" classes (``Van`` for ``Car``, ``Person_sitting`` for ``Pedestrian``) mark GT
  as ignored.
* Per class, a first greedy pass (GT in file order, each taking the highest-scoring unassigned
  detection that overlaps it) gives the true-positive scores; 41 score thresholds are sampled
  from them at evenly spaced recall (``get_thresholds``); a second pass at every threshold
  (each GT taking the unassigned detection of largest overlap, preferring non-ignored ones) counts
  TP / FP / FN; precision is made monotone from the right and averaged over 11 recall points
  (``0, 0.1, ..., 1``: indices 0, 4, ..., 40) or 40 (indices 1..40), times 100.

Areas: ``entire`` (the annotated area), ``corridor`` (the devkit's ``roi``: camera x in [-4, 4] m
and z <= 25 m), and our ranges ``SR`` (0 <= z < 30 m, |x| <= 25.6 m) and ``LR``
(30 <= z <= 51.2 m, |x| <= 25.6 m). An object is inside an area by its bottom-centre location;
outside ones are ignored, as the devkit does for the corridor.

Protocols: ``vod`` (IoU Car 0.5, Pedestrian 0.25, Cyclist 0.25, BEV and 3D, the devkit's numbers)
and ``paper`` (0.5 for every class in BEV and 3D, the seed paper's reading).

As the devkit, every detection's ``rotation_y`` is increased by 0.01 rad before the IoU
(``DT_HEADING_OFFSET``). Checked against the devkit on the same files
(benchmarks/devkit_agreement.py): equal to 1e-13 but for matches whose IoU lies within the
devkit's float32 error (~1e-4) of a threshold. Differences from the devkit are listed in
docs/detection.md: float64 instead of float32 IoU, a class without any valid GT reports AP 0 as
the devkit does but its ``num_gt`` is shown, no ``DontCare`` handling (VoD has none and it only
affects 2D image-box AP, which is not computed).
"""
from __future__ import annotations

import json
from dataclasses import dataclass

import numpy as np

from .iou import camera_iou

CLASSES = ("Car", "Pedestrian", "Cyclist")
NEIGHBOUR = {"car": "van", "pedestrian": "person_sitting"}  # KITTI: these make GT "ignored"
PROTOCOLS = {
    "vod": {"Car": 0.5, "Pedestrian": 0.25, "Cyclist": 0.25},
    "paper": {"Car": 0.5, "Pedestrian": 0.5, "Cyclist": 0.5},
}
# (x_min, x_max, z_min, z_max, z_max_inclusive) in camera coordinates; None = no limit
AREAS = {
    "entire": None,
    "corridor": (-4.0, 4.0, -np.inf, 25.0, True),
    "SR": (-25.6, 25.6, 0.0, 30.0, False),
    "LR": (-25.6, 25.6, 30.0, 51.2, True),
}
METRICS = ("3d", "bev")
MIN_HEIGHT_PX = 40.0
MAX_OCCLUSION = 4
N_SAMPLE_PTS = 41
# The devkit turns every detection by 0.01 rad before its BEV / 3D IoU (see `evaluate`); kept so
# that our numbers equal the devkit's (without it, matches with IoU within ~1e-2 of a threshold flip).
DT_HEADING_OFFSET = 0.01
_FRAMES_PER_CHUNK = 64


@dataclass
class EvalBoxes:
    """The label-file fields the evaluation reads, for one frame (camera frame, KITTI order).

    ``name (K,)`` class strings, ``occluded (K,)``, ``bbox (K, 4)`` left, top, right, bottom px,
    ``location (K, 3)`` bottom centre, ``dims (K, 3)`` h, w, l, ``rotation_y (K,)``, ``score (K,)``.
    """

    name: np.ndarray
    occluded: np.ndarray
    bbox: np.ndarray
    location: np.ndarray
    dims: np.ndarray
    rotation_y: np.ndarray
    score: np.ndarray

    @classmethod
    def from_kitti(cls, k) -> "EvalBoxes":
        """From a :class:`radsim.datasets.vod_files.KittiLabels`-like object."""
        n = len(np.asarray(k.cls))
        score = getattr(k, "score", None)
        return cls(np.asarray(k.cls).astype(str).reshape(n),
                   np.asarray(k.occluded, dtype=np.int64).reshape(n),
                   np.asarray(k.bbox, dtype=np.float64).reshape(n, 4),
                   np.asarray(k.location, dtype=np.float64).reshape(n, 3),
                   np.asarray(k.dims, dtype=np.float64).reshape(n, 3),
                   np.asarray(k.rotation_y, dtype=np.float64).reshape(n),
                   np.zeros(n) if score is None else np.asarray(score, dtype=np.float64).reshape(n))

    def __len__(self) -> int:
        return len(self.name)


def _outside(location: np.ndarray, area) -> np.ndarray:
    if area is None:
        return np.zeros(len(location), dtype=bool)
    x0, x1, z0, z1, inclusive = area
    x, z = location[:, 0], location[:, 2]
    beyond = (z > z1) if inclusive else (z >= z1)
    return (x < x0) | (x > x1) | (z < z0) | beyond


def clean(gt: EvalBoxes, dt: EvalBoxes, cls: str, area=None) -> tuple[np.ndarray, np.ndarray]:
    """The devkit's ``clean_data``: ``ignored_gt (G,)`` and ``ignored_dt (D,)`` in {-1, 0, 1}.

    0 = counts, 1 = ignored (may absorb a match without scoring), -1 = another class (skipped).
    """
    name = cls.lower()
    gname = np.char.lower(gt.name.astype(str)) if len(gt) else np.zeros(0, str)
    valid = np.where(gname == name, 1, np.where(gname == NEIGHBOUR.get(name, "\0"), 0, -1))
    height = gt.bbox[:, 3] - gt.bbox[:, 1]
    ignore = (gt.occluded > MAX_OCCLUSION) | (height <= MIN_HEIGHT_PX) | _outside(gt.location, area)
    ign_gt = np.where((valid == 1) & ~ignore, 0, np.where((valid == 0) | ((valid == 1) & ignore), 1, -1))
    dname = np.char.lower(dt.name.astype(str)) if len(dt) else np.zeros(0, str)
    dheight = np.abs(dt.bbox[:, 3] - dt.bbox[:, 1])
    ign_dt = np.where(dheight < MIN_HEIGHT_PX, 1,
                      np.where(_outside(dt.location, area), 1, np.where(dname == name, 0, -1)))
    return ign_gt.astype(np.int64), ign_dt.astype(np.int64)


def get_thresholds(scores: np.ndarray, num_gt: int, num_sample_pts: int = N_SAMPLE_PTS) -> np.ndarray:
    """Score thresholds at evenly spaced recall, exactly as the KITTI/VoD ``get_thresholds``."""
    scores = np.sort(np.asarray(scores, dtype=np.float64))[::-1]
    out, current = [], 0.0
    n = len(scores)
    for i, s in enumerate(scores):
        l_recall = (i + 1) / num_gt
        r_recall = (i + 2) / num_gt if i < n - 1 else l_recall
        if (r_recall - current) < (current - l_recall) and i < n - 1:
            continue
        out.append(s)
        current += 1.0 / (num_sample_pts - 1.0)
    return np.asarray(out, dtype=np.float64)


def _pad(frames: list[tuple], G: int, D: int):
    """Stack per-frame (overlap (D, G), ign_gt, ign_dt, score) into padded (F, ...) arrays."""
    F = len(frames)
    ov = np.zeros((F, D, G))
    ig = np.full((F, G), -1, np.int64)
    idt = np.full((F, D), -1, np.int64)
    sc = np.full((F, D), -np.inf)
    for f, (o, g, d, s) in enumerate(frames):
        ov[f, :o.shape[0], :o.shape[1]] = o
        ig[f, :len(g)] = g
        idt[f, :len(d)] = d
        sc[f, :len(s)] = s
    return ov, ig, idt, sc


def _first_pass(ov, ig, idt, sc, min_overlap) -> np.ndarray:
    """True-positive scores: each GT takes the highest-scoring unassigned overlapping detection."""
    F, D, G = ov.shape
    if D == 0 or G == 0:
        return np.zeros(0)
    rows = np.arange(F)
    assigned = np.zeros((F, D), dtype=bool)
    tp_scores = []
    for g in range(G):
        gi = ig[:, g]
        cand = (idt != -1) & ~assigned & (ov[:, :, g] > min_overlap) & (gi != -1)[:, None]
        has = cand.any(1)
        j = np.argmax(np.where(cand, sc, -np.inf), axis=1)
        tp = has & (gi == 0) & (idt[rows, j] == 0)
        tp_scores.append(sc[rows, j][tp])
        assigned[rows[has], j[has]] = True
    return np.concatenate(tp_scores) if tp_scores else np.zeros(0)


def _second_pass(ov, ig, idt, sc, min_overlap, thresholds):
    """TP, FP, FN ``(T,)`` at each score threshold (each GT takes its largest-overlap detection)."""
    F, D, G = ov.shape
    T = len(thresholds)
    active = sc[:, None, :] >= thresholds[None, :, None]  # (F, T, D)
    usable = active & (idt != -1)[:, None, :]
    is0 = (idt == 0)[:, None, :]
    is1 = (idt == 1)[:, None, :]
    assigned = np.zeros((F, T, D), dtype=bool)
    tp = np.zeros(T, np.int64)
    fn = np.zeros(T, np.int64)
    if D == 0:  # no detections: every counted GT is a miss
        return tp, tp.copy(), fn + int((ig == 0).sum())
    f_idx, t_idx = np.meshgrid(np.arange(F), np.arange(T), indexing="ij")
    for g in range(G):
        gi = ig[:, g]
        if np.all(gi == -1):
            continue
        o = ov[:, :, g][:, None, :]  # (F, 1, D)
        cand = usable & ~assigned & (o > min_overlap) & (gi != -1)[:, None, None]
        c0, c1 = cand & is0, cand & is1
        has0, has1 = c0.any(2), c1.any(2)
        j = np.where(has0, np.argmax(np.where(c0, o, -1.0), axis=2), np.argmax(c1, axis=2))
        has = has0 | has1
        counted = (gi == 0)[:, None]
        fn += (~has & counted).sum(0)
        tp += (has0 & counted).sum(0)
        assigned[f_idx[has], t_idx[has], j[has]] = True
    fp = (active & is0 & ~assigned).sum((0, 2))
    return tp, fp, fn


def average_precision(frames: list[tuple], num_valid_gt: int, min_overlap: float) -> dict:
    """AP of one class from per-frame ``(overlap (D, G), ignored_gt (G,), ignored_dt (D,), score (D,))``.

    Returns ``ap11``, ``ap40`` (percent), the monotone ``precision`` and ``recall`` at the sampled
    thresholds and ``num_gt``.
    """
    # Boxes of other classes (-1) never take part: drop them, keep the order of the rest.
    slim = []
    for o, g, d, s in frames:
        kg, kd = g != -1, d != -1
        slim.append((o[np.ix_(kd, kg)], g[kg], d[kd], s[kd]))
    chunks = [slim[i:i + _FRAMES_PER_CHUNK] for i in range(0, len(slim), _FRAMES_PER_CHUNK)]
    padded = []
    for ch in chunks:
        G = max((len(x[1]) for x in ch), default=0)
        D = max((len(x[2]) for x in ch), default=0)
        padded.append(_pad(ch, G, D))
    tp_scores = np.concatenate([_first_pass(*p, min_overlap) for p in padded] or [np.zeros(0)])
    thresholds = get_thresholds(tp_scores, num_valid_gt)[:N_SAMPLE_PTS] if len(tp_scores) else np.zeros(0)
    tp = np.zeros(len(thresholds), np.int64)
    fp, fn = tp.copy(), tp.copy()
    for p in padded:
        a, b, c = _second_pass(*p, min_overlap, thresholds)
        tp += a
        fp += b
        fn += c
    precision = np.zeros(N_SAMPLE_PTS)
    recall = np.zeros(N_SAMPLE_PTS)
    with np.errstate(invalid="ignore", divide="ignore"):
        precision[:len(thresholds)] = tp / (tp + fp)
        recall[:len(thresholds)] = tp / (tp + fn)
    # monotone from the right, as `precision[i] = max(precision[i:])` (NaN propagates likewise)
    precision = np.maximum.accumulate(precision[::-1])[::-1]
    recall = np.maximum.accumulate(recall[::-1])[::-1]
    return {"ap11": float(precision[0::4].sum() / 11 * 100),
            "ap40": float(precision[1:].sum() / 40 * 100),
            "num_gt": int(num_valid_gt),
            "precision": precision.tolist(), "recall": recall.tolist()}


def evaluate(gt: list[EvalBoxes], dt: list[EvalBoxes], protocol: str = "vod",
             areas: tuple[str, ...] = tuple(AREAS), metrics: tuple[str, ...] = METRICS,
             classes: tuple[str, ...] = CLASSES, dt_heading_offset: float = DT_HEADING_OFFSET) -> dict:
    """3D / BEV AP for matched lists of per-frame GT and detections (same frame order).

    ``dt_heading_offset`` (rad) is added to every detection's ``rotation_y`` before the IoU, as
    the devkit does (``calculate_iou_partly`` adds 0.01 to the ``rotation_y`` of its first
    argument, which ``eval_class`` passes the detections); 0 gives the plain geometric IoU.

    Returns ``{"protocol", "iou_thresholds", "num_frames", "areas": {area: {metric: {class:
    {"ap11", "ap40", "num_gt", ...}, "mean": {"ap11", "ap40"}}}}}``.
    """
    if len(gt) != len(dt):
        raise ValueError(f"{len(gt)} GT frames but {len(dt)} prediction frames")
    thresholds = PROTOCOLS[protocol]
    overlaps = {m: [camera_iou(d.location, d.dims, d.rotation_y + dt_heading_offset, g.location, g.dims, g.rotation_y, m)
                    for g, d in zip(gt, dt)] for m in metrics}  # each (D, G)
    out = {"protocol": protocol, "iou_thresholds": {c: thresholds[c] for c in classes},
           "num_frames": len(gt), "areas": {}}
    for area in areas:
        res_area = out["areas"].setdefault(area, {})
        for cls in classes:
            ign = [clean(g, d, cls, AREAS[area]) for g, d in zip(gt, dt)]
            num_valid = int(sum((ig == 0).sum() for ig, _ in ign))
            for m in metrics:
                frames = [(o, ig, idt, d.score) for o, (ig, idt), d in zip(overlaps[m], ign, dt)]
                res_area.setdefault(m, {})[cls] = average_precision(frames, num_valid, thresholds[cls])
        for m in metrics:
            res_area[m]["mean"] = {k: float(np.mean([res_area[m][c][k] for c in classes]))
                                   for k in ("ap11", "ap40")}
    return out


def without_curves(result: dict) -> dict:
    """A deep copy of an :func:`evaluate` result without its precision / recall arrays (for JSON)."""
    out = json.loads(json.dumps(result))
    for by_metric in out["areas"].values():
        for per_class in by_metric.values():
            for ap in per_class.values():
                ap.pop("precision", None)
                ap.pop("recall", None)
    return out


def format_table(result: dict) -> str:
    """Plain-text table of a result from :func:`evaluate` (AP in percent)."""
    classes = [c for c in next(iter(next(iter(result["areas"].values())).values())) if c != "mean"]
    head = f"{'area':<9}{'metric':<7}{'points':<7}" + "".join(f"{c:>12}" for c in classes) + f"{'mean':>9}"
    lines = [f"protocol {result['protocol']}: IoU " +
             ", ".join(f"{c} {t}" for c, t in result["iou_thresholds"].items()) +
             f"; {result['num_frames']} frames", head, "-" * len(head)]
    for area, per_metric in result["areas"].items():
        for m, per_cls in per_metric.items():
            for k, label in (("ap11", "R11"), ("ap40", "R40")):
                # a cell is 12 wide; 1000 GT or more widen it (never cut: that dropped leading digits)
                cells = "".join(f"{per_cls[c][k]:>7.2f} ({per_cls[c]['num_gt']:>2})".rjust(12) for c in classes)
                lines.append(f"{area:<9}{m:<7}{label:<7}{cells}{per_cls['mean'][k]:>9.2f}")
    lines.append("(n) = ground-truth objects counted per class")
    return "\n".join(lines)
