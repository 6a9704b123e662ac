"""N-scan accumulation: the last N radar scans of a sequence, in the newest scan's radar frame.

::

    acc = Accumulator(scans=5, dyn="dyn-gt")          # or "dyn-gt?margin=0.3", "pkg.mod:Class", a Corrector
    for frame, est in zip(frames, make_estimator("em-p").estimate_sequence(observations)):
        out = acc.push(frame, est.T_cur_prev)                     # -> Accumulated
    out.points      # (M, 7) float32 VoD columns, newest scan's radar frame, time = 0, -1, ...
    out.frame, out.point                                          # where each point came from

    clouds = accumulate_sequence(frames, ego="em-p", dyn="dyn-gt", scans=5)   # the same in one call

Conventions:

- Frames: every point ends in the radar frame of the newest (reference) scan at its capture.
  A past scan ``i`` is moved by ``T_ref_i = T_ref_ref-1 @ ... @ T_i+1_i``, the product of the
  estimator's relative motions ``T_cur_prev`` (``EgoEstimate.T_cur_prev``), then by the corrector.
- Columns: x, y, z corrected; RCS, ``v_r`` and ``v_r_compensated`` kept as measured (as VoD does in
  its ``radar_5frames``); ``time = -age`` with age the number of delivered frames back (0 = newest).
  Newest scan first, each scan's points in their original order.
- Provenance: ``Accumulated.frame`` (``Observation.index`` of the source scan, within the
  sequence ``Accumulated.sequence``) and ``Accumulated.point`` (its row in that scan's radar array).
- Horizon: at most ``scans`` scans, never across a sequence (clip) boundary: a new
  ``Observation.sequence`` empties the stack, so the first frames of a sequence carry fewer scans.
- A missing ego-motion (``T_cur_prev is None`` for a frame that is not a sequence start) cannot
  be bridged: the stack is emptied and restarts at that frame (the older scans are dropped, never
  guessed); ``Accumulated.dropped`` says why the stack is shorter than the horizon. The corrector is
  reset then too.
"""
from __future__ import annotations

from collections import deque
from dataclasses import dataclass, field

import numpy as np

from .dynamic import Corrector
from .registry import make_corrector, make_estimator
from .timing import scan_time


@dataclass
class Scan:
    """One scan of the stack. ``T_ref``: this scan's radar frame -> the newest scan's (composed ego)."""

    obs: object  # radsim.frame.Observation
    truth: object | None  # radsim.frame.Truth, kept only for correctors that read it (reads_truth)
    state: object  # the corrector's per-scan state
    time: float  # scan_time(obs)
    xyz: np.ndarray  # (n, 3) float64 radar-frame points of this scan
    T_ref: np.ndarray = field(default_factory=lambda: np.eye(4))


@dataclass
class Accumulated:
    """The accumulated cloud of one reference frame and where its points came from."""

    points: np.ndarray  # (M, 7) float32, VoD columns, reference radar frame
    sequence: int
    frame: np.ndarray  # (M,) int64 Observation.index of the source scan
    point: np.ndarray  # (M,) int64 row in the source scan's radar array
    frames: list[int]  # source frame indices, newest first
    T_ref_scan: np.ndarray  # (S, 4, 4) ego-motion used for each scan (same order as frames)
    xyz: np.ndarray | None = None  # (M, 3) float64 the same positions before rounding to float32
    dropped: str | None = None  # why fewer than `scans` scans (None when the horizon is full)

    @property
    def age(self) -> np.ndarray:
        """(M,) int: 0 for the newest scan, 1 for the one before, ..."""
        return -self.points[:, 6].astype(np.int64)

    def __len__(self) -> int:
        return len(self.points)


class Accumulator:
    """A horizon of ``scans`` scans with a dynamic corrector; one :meth:`push` per frame, in order.

    Args:
        scans: horizon N >= 1 (1 = the newest scan alone).
        dyn: the corrector: a registered name (:data:`accumulate.CORRECTORS`), ``"package.module:Class"``
            (either with ``?key=value`` options) or a :class:`~accumulate.dynamic.Corrector` instance.
        ego: optional estimator in the same forms (:data:`accumulate.ESTIMATORS`,
            :class:`~accumulate.ego.base.EgoEstimator`): when given, :meth:`push` without
            ``T_cur_prev`` runs it on the frame (streaming use; causal estimators only).
        **dyn_options: keyword options of the named corrector (e.g. ``margin=0.3``).
    """

    def __init__(self, scans: int = 5, dyn: str | Corrector = "none", ego=None, **dyn_options):
        if int(scans) != scans or scans < 1:
            raise ValueError(f"scans must be an integer >= 1, got {scans!r}")
        self.scans = int(scans)
        self.corrector = make_corrector(dyn, **dyn_options)
        if not getattr(self.corrector, "causal", True):
            raise ValueError(f"corrector {self.corrector.name} is not causal: the accumulator streams scans in "
                             "order and cannot give it later ones")
        self.ego = None if ego is None else make_estimator(ego)
        if self.ego is not None and not getattr(self.ego, "causal", True):
            raise ValueError(f"{self.ego.name} is not causal (it needs future frames): compute its motions with "
                             "estimate_sequence() and pass them to push(), or use accumulate_sequence()")
        self.reset()

    def reset(self) -> None:
        self._stack: deque[Scan] = deque()
        self._sequence = None
        self._dropped: str | None = None
        self.corrector.reset()
        if self.ego is not None:
            self.ego.reset()

    _AUTO = object()

    def push(self, item, T_cur_prev=_AUTO) -> Accumulated:
        """Add the next frame (an Observation, or a Frame) and return its accumulated cloud.

        ``T_cur_prev``: the ego-motion from the previous frame to this one (4 x 4), or None. It is
        ignored at a sequence start. Omitted, the accumulator's own ``ego`` estimator gives it.
        """
        obs = getattr(item, "observation", item)
        truth = getattr(item, "truth", None)
        if T_cur_prev is Accumulator._AUTO:
            if self.ego is None:
                raise TypeError("push() needs T_cur_prev unless the Accumulator was built with ego=")
            est = self.ego.update(item if getattr(self.ego, "reads_truth", False) else obs)
            T_cur_prev = est.T_cur_prev
        new_sequence = self._sequence is None or obs.sequence != self._sequence
        if new_sequence:
            self._stack.clear()
            self.corrector.reset()
            self._sequence, self._dropped, T_cur_prev = obs.sequence, "sequence start", None
        elif T_cur_prev is None:
            self._stack.clear()
            self.corrector.reset()
            self._dropped = f"no ego-motion estimate at frame {obs.index}: older scans dropped"
        else:
            T_cur_prev = np.asarray(T_cur_prev, np.float64)
            for s in self._stack:
                s.T_ref = T_cur_prev @ s.T_ref
        t = scan_time(obs)
        dt = t - self._stack[-1].time if self._stack else None
        reads_truth = getattr(self.corrector, "reads_truth", False)
        state = self.corrector.prepare(item if reads_truth else obs, T_cur_prev, dt)
        self._stack.append(Scan(obs, truth if reads_truth else None, state, t,
                                np.asarray(obs.radar[:, :3], np.float64)))
        while len(self._stack) > self.scans:
            self._stack.popleft()
        if len(self._stack) == self.scans:
            self._dropped = None
        return self._assemble()

    def _assemble(self) -> Accumulated:
        ref = self._stack[-1]
        scans = list(reversed(self._stack))  # newest first
        sizes = [len(s.xyz) for s in scans]
        total = sum(sizes)
        points = np.empty((total, 7), np.float32)
        xyz = np.empty((total, 3), np.float64)
        frame = np.empty(total, np.int64)
        point = np.empty(total, np.int64)
        at = 0
        for age, (s, n) in enumerate(zip(scans, sizes)):
            sl = slice(at, at + n)
            points[sl] = s.obs.radar
            if age:
                moved = s.xyz @ s.T_ref[:3, :3].T + s.T_ref[:3, 3]
                xyz[sl] = self.corrector.correct(moved, s, ref)
            else:
                xyz[sl] = s.xyz
            points[sl, 6] = -age
            frame[sl] = s.obs.index
            point[sl] = np.arange(n)
            at += n
        points[:, :3] = xyz
        return Accumulated(points, ref.obs.sequence, frame, point, [s.obs.index for s in scans],
                           np.stack([s.T_ref for s in scans]), xyz, self._dropped)


def ego_motions(frames, ego) -> list[np.ndarray | None]:
    """``T_cur_prev`` per frame from an estimator (any form :func:`accumulate.make_estimator` takes).

    Estimators that read the truth get the Frames, every other one their observations.
    """
    est = make_estimator(ego)
    inputs = frames if getattr(est, "reads_truth", False) else [getattr(f, "observation", f) for f in frames]
    return [e.T_cur_prev for e in est.estimate_sequence(inputs)]


def accumulate_sequence(frames, ego="em-p", dyn="none", scans: int = 5, motions=None,
                        **dyn_options) -> list[Accumulated]:
    """Accumulate every frame of one or more sequences (in order).

    ``ego``: the estimator (a name, ``module:Class[?options]`` or an instance; non-causal ones
    too, they see the whole sequence), or ``motions``: precomputed ``T_cur_prev`` per frame (then
    ``ego`` is ignored). ``dyn``: the corrector in the same forms. Returns one
    :class:`Accumulated` per frame.
    """
    frames = list(frames)
    if motions is None:
        motions = ego_motions(frames, ego)
    if len(motions) != len(frames):
        raise ValueError(f"{len(motions)} motions for {len(frames)} frames")
    acc = Accumulator(scans, dyn, **dyn_options)
    return [acc.push(f, T) for f, T in zip(frames, motions)]


__all__ = ["Accumulator", "Accumulated", "Scan", "accumulate_sequence", "ego_motions"]
