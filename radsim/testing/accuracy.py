"""A method's errors against exact truth, per frame and in summary: what a test asserts on.

::

    errs = ego_errors("em-vrr", scenes.reflectors())          # or a preset name, a Simulator, frames
    errs.translation, errs.rotation                            # (N,) m and deg per frame, NaN where unscored
    errs.median.translation, errs.max.rotation                 # summaries over the scored frames
    print(errs.report())                                       # estimate and truth side by side

    acc = accumulation_errors("em-oracle", "dyn-oracle", scenes.target(), scans=5)
    acc.static.max, acc.dynamic.median, acc.tail_fraction      # past-scan points, as score-accumulation
    acc.points[k].motion, acc.points[k].outside                # per point of reference frame k

The numbers are those of ``radsim score-ego`` / ``score-accumulation``: :func:`ego_errors` runs
:func:`accumulate.evaluation.ego.score_ego` (the relative pose error of
:mod:`accumulate.evaluation.rpe` against :func:`accumulate.ego.oracle.exact_motion`), and
:func:`accumulation_errors` pushes the estimates through :class:`accumulate.Accumulator` and
scores each cloud with :func:`accumulate.evaluation.point_errors.point_errors`, summarised by its
``summarize`` (the loop of :func:`accumulate.evaluation.accumulation.score_accumulation`, kept
per cloud). ``accumulate`` is imported inside the functions, not with this module.
"""
from __future__ import annotations

from dataclasses import dataclass, field
from typing import NamedTuple

import numpy as np

from ..geometry import inv_T
from .sources import _is_scene, load_frames

STATS = ("median", "p90", "max")


class Stats(NamedTuple):
    """One summary statistic of the translation (m) and rotation (deg) errors."""

    translation: float
    rotation: float


class PointStats(NamedTuple):
    """Median, 90th percentile and maximum of per-point errors (m)."""

    median: float
    p90: float
    max: float
    points: int


def _stat(x: np.ndarray, stat: str) -> float:
    x = x[np.isfinite(x)]
    if not len(x):
        return float("nan")
    if stat == "median":
        return float(np.median(x))
    if stat == "p90":
        return float(np.percentile(x, 90))
    if stat == "max":
        return float(np.max(x))
    raise ValueError(f"stat must be one of {', '.join(STATS)}, got {stat!r}")


def yaw_deg(T: np.ndarray) -> np.ndarray:
    """Yaw (deg) of the rotation part of transforms (..., 4, 4): ``atan2(R10, R00)``."""
    return np.rad2deg(np.arctan2(T[..., 1, 0], T[..., 0, 0]))


# --------------------------------------------------------------------------------------------
# ego-motion
# --------------------------------------------------------------------------------------------
@dataclass
class EgoErrors:
    """Errors of one ego-motion estimator on one source, frame by frame (arrays of length N).

    ``translation`` (m) and ``rotation`` (deg) are the relative pose error of each frame's
    ``T_cur_prev`` against the exact radar motion, NaN where a frame is not scored (a sequence
    start, or no estimate: ``reason`` says why). ``T_est`` / ``T_true`` hold the 4 x 4 motions
    (NaN where absent). ``missing`` lists the frames with an exact motion but no estimate.
    """

    method: str
    spec: object  # radsim.testing.sources.Spec
    estimator: object  # what was asked for (a name, a spec, a class or an instance), for reproduce lines
    frame: np.ndarray  # (N,) Observation.index
    sequence: np.ndarray  # (N,) Observation.sequence
    translation: np.ndarray  # (N,) m
    rotation: np.ndarray  # (N,) deg
    T_est: np.ndarray  # (N, 4, 4)
    T_true: np.ndarray  # (N, 4, 4)
    reason: list  # (N,) str: '' where estimated
    estimates: list  # (N,) accumulate.EgoEstimate
    ms_per_frame: float

    @property
    def scored(self) -> np.ndarray:
        """(N,) bool: an estimate and an exact motion to score it against."""
        return np.isfinite(self.translation)

    @property
    def missing(self) -> np.ndarray:
        """Frame indices (``frame``) with an exact motion but no estimate."""
        has_truth = np.isfinite(self.T_true[:, 0, 0])
        return self.frame[has_truth & ~np.isfinite(self.T_est[:, 0, 0])]

    def statistic(self, stat: str) -> Stats:
        """``"median"``, ``"p90"`` or ``"max"`` of the translation and rotation errors over the scored frames."""
        return Stats(_stat(self.translation, stat), _stat(self.rotation, stat))

    @property
    def median(self) -> Stats:
        return self.statistic("median")

    @property
    def p90(self) -> Stats:
        return self.statistic("p90")

    @property
    def max(self) -> Stats:
        return self.statistic("max")

    def summary(self) -> dict:
        """Plain numbers: frames, scored, and every statistic of both errors."""
        out = {"method": self.method, "frames": len(self.frame), "scored": int(self.scored.sum()),
               "missing": len(self.missing)}
        for stat in STATS:
            s = self.statistic(stat)
            out[f"trans_{stat}_m"], out[f"rot_{stat}_deg"] = s.translation, s.rotation
        return out

    def table(self, rows=None) -> str:
        """Estimate and truth side by side, one line per frame (``rows``: positions in the arrays)."""
        rows = range(len(self.frame)) if rows is None else rows
        head = (f"{'frame':>6} {'trans err m':>12} {'rot err deg':>12} | {'estimated T_cur_prev: tx, ty, tz m':>36} "
                f"{'yaw deg':>9} | {'exact T_cur_prev: tx, ty, tz m':>32} {'yaw deg':>9}")
        lines = [head]
        for k in rows:
            def motion(T):
                if not np.isfinite(T[0, 0]):
                    return f"{'-':>36} {'-':>9}"
                t = T[:3, 3]
                return f"{t[0]:>+12.5f}{t[1]:>+12.5f}{t[2]:>+12.5f} {yaw_deg(T):>+9.4f}"
            if np.isfinite(self.translation[k]):
                err = f"{self.translation[k]:>12.6f} {self.rotation[k]:>12.6f}"
            else:
                err = f"{'(' + (self.reason[k] or 'no truth') + ')':>25}"
            lines.append(f"{self.frame[k]:>6} {err} | {motion(self.T_est[k])} | {motion(self.T_true[k]).rjust(42)}")
        return "\n".join(lines)

    def report(self) -> str:
        """The table of every frame and the summary, for a person."""
        s = self.summary()
        return (f"{self.method} on {self.spec.describe()}: {s['scored']} of {s['frames']} frames scored\n"
                + self.table() + "\n"
                + "  ".join(f"{stat}: {s[f'trans_{stat}_m']:.4g} m / {s[f'rot_{stat}_deg']:.4g} deg" for stat in STATS))


def _resolve_lidar(method, options: dict, source) -> dict:
    """Simulate the lidar for a method that needs it, unless the caller said otherwise."""
    simulated = isinstance(source, str) or _is_scene(source)
    if getattr(method, "needs_lidar", False) and "lidar" not in options and simulated:
        return {**options, "lidar": True}
    return options


def ego_errors(estimator, source, **options) -> EgoErrors:
    """Run ``estimator`` on ``source`` and score every frame against the exact radar motion.

    ``estimator``: a registered name, ``"package.module:Class[?key=value]"``, a class or an
    instance (:func:`accumulate.make_estimator`). ``source``: a preset name, a
    :class:`radsim.testing.scenes.Scene`, a :class:`radsim.Simulator` or a list of Frames with
    truth (:mod:`radsim.testing.sources`); ``options`` go to the source (a preset's Simulator
    keywords, a scene's fields). Methods that need lidar get it simulated unless ``lidar=`` is given.
    """
    from accumulate.ego.oracle import exact_motion
    from accumulate.evaluation.ego import score_ego
    from accumulate.registry import ESTIMATORS

    method = ESTIMATORS.make(estimator)
    frames = load_frames(source, **_resolve_lidar(method, options, source))
    if len(frames) < 2:
        raise ValueError(f"source: ego-motion needs at least two frames, {frames.spec.describe()} has {len(frames)}")
    summary, per_frame, estimates = score_ego(frames, [method], chamfer=False)
    name = method.name
    rows = [r for r in per_frame if r["method"] == name]
    nan44 = np.full((4, 4), np.nan)
    T_true = np.stack([nan44] + [exact_motion(a.truth, b.truth) if a.sequence == b.sequence else nan44
                                 for a, b in zip(frames, frames[1:])])
    ests = estimates[name]
    T_est = np.stack([e.T_cur_prev if e.ok else nan44 for e in ests])
    number = lambda v: float(v) if v != "" else float("nan")  # noqa: E731  score_ego leaves '' where unscored
    return EgoErrors(
        method=name, spec=frames.spec, estimator=estimator,
        frame=np.array([f.observation.index for f in frames]),
        sequence=np.array([f.observation.sequence for f in frames]),
        translation=np.array([number(r["rpe_trans_m"]) for r in rows]),
        rotation=np.array([number(r["rpe_rot_deg"]) for r in rows]),
        T_est=T_est, T_true=T_true, reason=[r["reason"] for r in rows], estimates=list(ests),
        ms_per_frame=float(next(s["ms_per_frame"] for s in summary if s["method"] == name)))


# --------------------------------------------------------------------------------------------
# accumulation
# --------------------------------------------------------------------------------------------
@dataclass
class AccumulationErrors:
    """Errors of one (ego-motion estimator, dynamic corrector, horizon) on one source.

    Per reference frame k (arrays of length F): ``static_median`` / ``static_max`` and
    ``dynamic_median`` / ``dynamic_max`` (m, motion error of its past-scan points), ``tail_fraction``
    (moving-object points outside their true box), NaN where there are none. ``points[k]`` is
    the :class:`accumulate.evaluation.point_errors.PointErrors` of cloud k (per point: ``motion``,
    ``total``, ``scored``, ``dynamic``, ``outside`` = tail, ``age``); ``clouds[k]`` the
    :class:`accumulate.Accumulated` cloud; ``T_used[k]`` / ``T_true[k]`` the ego-motion each of
    its scans was moved by and the exact one (S, 4, 4), newest scan first. ``summary`` is the row
    ``radsim score-accumulation`` prints for the same run (its columns without the timings).
    """

    ego: str
    dyn: str
    scans: int
    spec: object
    methods: tuple  # (ego, dyn) as asked for, for reproduce lines
    frame: np.ndarray  # (F,)
    sequence: np.ndarray  # (F,)
    clouds: list
    points: list
    T_used: list
    T_true: list
    instance: list  # per cloud: (M,) radar_instance of each point (track id, STATIC, ...)
    summary: dict = field(default_factory=dict)

    def _per_frame(self, which: str, stat: str) -> np.ndarray:
        out = np.full(len(self.points), np.nan)
        for k, e in enumerate(self.points):  # a loop over clouds
            sel = _select(e, which)
            if sel.any():
                out[k] = _stat(e.motion[sel], stat)
        return out

    @property
    def static_median(self) -> np.ndarray:
        return self._per_frame("static", "median")

    @property
    def static_max(self) -> np.ndarray:
        return self._per_frame("static", "max")

    @property
    def dynamic_median(self) -> np.ndarray:
        return self._per_frame("dynamic", "median")

    @property
    def dynamic_max(self) -> np.ndarray:
        return self._per_frame("dynamic", "max")

    @property
    def tail_count(self) -> np.ndarray:
        """(F,) tails (dynamic past-scan points outside their true box) per reference frame."""
        return np.array([int((_select(e, "dynamic") & e.outside).sum()) for e in self.points])

    @property
    def tail_fraction_per_frame(self) -> np.ndarray:
        n = np.array([int(_select(e, "dynamic").sum()) for e in self.points])
        return np.divide(self.tail_count, n, out=np.full(len(n), np.nan), where=n > 0)

    def _all(self, which: str) -> np.ndarray:
        return np.concatenate([e.motion[_select(e, which)] for e in self.points]) if self.points else np.zeros(0)

    @property
    def static(self) -> PointStats:
        """Motion error of static past-scan points (all frames): median, p90, max (m), count."""
        x = self._all("static")
        return PointStats(_stat(x, "median"), _stat(x, "p90"), _stat(x, "max"), len(x))

    @property
    def dynamic(self) -> PointStats:
        """Motion error of moving-object past-scan points (all frames): median, p90, max (m), count."""
        x = self._all("dynamic")
        return PointStats(_stat(x, "median"), _stat(x, "p90"), _stat(x, "max"), len(x))

    @property
    def tail_fraction(self) -> float:
        """Share of moving-object past-scan points outside their true box (score-accumulation's ``tail_fraction``)."""
        return float(self.summary["tail_fraction"])

    def table(self, rows=None) -> str:
        """Per reference frame: errors, tails, and the oldest scan's ego-motion used vs the exact one."""
        rows = range(len(self.frame)) if rows is None else rows
        lines = [f"{'frame':>6} {'static max m':>13} {'dynamic max m':>14} {'tails':>9} | oldest scan: "
                 f"{'used T_ref_scan: tx, ty, tz m':>36} {'yaw deg':>9} | {'exact: tx, ty, tz m':>36} {'yaw deg':>9}"]
        for k in rows:
            n_dyn = int(_select(self.points[k], "dynamic").sum())
            tails = f"{self.tail_count[k]}/{n_dyn}" if n_dyn else "-"
            used, true = self.T_used[k][-1], self.T_true[k][-1]
            mot = lambda T: f"{T[0, 3]:>+12.5f}{T[1, 3]:>+12.5f}{T[2, 3]:>+12.5f} {yaw_deg(T):>+9.4f}"  # noqa: E731
            age = len(self.T_used[k]) - 1
            lines.append(f"{self.frame[k]:>6} {self.static_max[k]:>13.6f} {self.dynamic_max[k]:>14.6f} {tails:>9} | "
                         f"{'age ' + str(age):>12} {mot(used)} | {mot(true)}")
        return "\n".join(lines)

    def report(self) -> str:
        s, d = self.static, self.dynamic
        return (f"{self.ego} + {self.dyn}, {self.scans} scans, on {self.spec.describe()}\n" + self.table() + "\n"
                f"static: median {s.median:.4g} m, p90 {s.p90:.4g} m, max {s.max:.4g} m ({s.points} points); "
                f"dynamic: median {d.median:.4g} m, p90 {d.p90:.4g} m, max {d.max:.4g} m ({d.points} points); "
                f"tails {self.tail_fraction:.3g}")


def _select(err, which: str) -> np.ndarray:
    """Past-scan points of a kind, as :func:`accumulate.evaluation.point_errors.summarize` counts them."""
    past = err.age >= 1
    if which == "static":
        return past & err.scored & ~err.dynamic
    if which == "dynamic":
        return past & err.dynamic
    raise ValueError(which)


def accumulation_errors(ego, dyn, source, scans: int = 5, **options) -> AccumulationErrors:
    """Accumulate ``scans`` scans with estimator ``ego`` and corrector ``dyn`` on ``source`` and
    score every point against exact truth.

    ``ego`` / ``dyn``: names, ``"package.module:Class[?key=value]"``, classes or instances
    (``"no-correction"`` is the identity ego-motion). ``source`` and ``options`` as
    :func:`ego_errors`. ``summary`` equals the row of
    :func:`accumulate.evaluation.accumulation.score_accumulation` for the same inputs.
    """
    from accumulate.accumulator import Accumulator
    from accumulate.evaluation.ego import data_allows, run_method, select_estimators
    from accumulate.evaluation.point_errors import PointErrors, point_errors, summarize
    from accumulate.registry import CORRECTORS, ESTIMATORS

    if int(scans) != scans or scans < 1:
        raise ValueError(f"scans must be an integer >= 1, got {scans!r}")
    scans = int(scans)
    probe = None if isinstance(ego, str) and ego == "no-correction" else ESTIMATORS.make(ego)
    frames = load_frames(source, **_resolve_lidar(probe, options, source))
    (ego_method,), _ = select_estimators(frames, [ego if probe is None else probe])
    (corrector,), _ = CORRECTORS.select([dyn], **data_allows(frames))
    seqs: dict[int, list] = {}
    for f in frames:
        seqs.setdefault(f.sequence, []).append(f)
    lookup = {(f.sequence, f.index): f for f in frames}
    clouds = []
    for s in seqs.values():  # a loop over sequences, as score_accumulation
        ests, _ = run_method(ego_method, s)
        acc = Accumulator(scans, corrector)
        clouds += [acc.push(f, e.T_cur_prev) for f, e in zip(s, ests)]
    errs = [point_errors(c, lookup) for c in clouds]
    T_true, instance = [], []
    for c in clouds:  # the exact motion of each scan into the reference scan, and each point's instance
        ref = lookup[(c.sequence, c.frames[0])].truth
        T_ref_world = inv_T(ref.T_world_radar)
        T_true.append(np.stack([T_ref_world @ lookup[(c.sequence, i)].truth.T_world_radar for i in c.frames]))
        inst = np.empty(len(c), np.int64)
        for i in c.frames:
            sel = c.frame == i
            inst[sel] = lookup[(c.sequence, i)].truth.radar_instance[c.point[sel]]
        instance.append(inst)
    ego_name = ego_method if isinstance(ego_method, str) else ego_method.name
    return AccumulationErrors(
        ego=ego_name, dyn=corrector.name, scans=scans, spec=frames.spec, methods=(ego, dyn),
        frame=np.array([c.frames[0] for c in clouds]), sequence=np.array([c.sequence for c in clouds]),
        clouds=clouds, points=errs, T_used=[c.T_ref_scan for c in clouds], T_true=T_true, instance=instance,
        summary=summarize(PointErrors.concatenate(errs)))


__all__ = ["AccumulationErrors", "EgoErrors", "PointStats", "STATS", "Stats", "accumulation_errors", "ego_errors",
           "yaw_deg"]
