"""Assertions on a method's accuracy, with failure messages a person can act on.

::

    assert_ego_accuracy("em-vrr", scenes.reflectors(), trans_m=1e-6, rot_deg=1e-6, stat="max")
    assert_accumulation_accuracy("em-p", "dyn-gt", "urban", scans=5, static_m=0.05, dynamic_m=0.5)

On failure an ``AssertionError`` says which bound failed and by how much, lists the frames over
it (worst first) with the estimate and the exact answer side by side (translation and yaw),
and ends with the command that reproduces the numbers: a ``radsim score-ego`` /
``score-accumulation`` line where the command line can express the source and the method, and
always the Python call. On success the errors object is returned for further checks.
"""
from __future__ import annotations

import shlex

import numpy as np

from .accuracy import STATS, accumulation_errors, ego_errors

SHOW = 5  #: frames listed in a failure message


def method_spec(method) -> tuple[str | None, str, str | None]:
    """How to name ``method`` again: (the spec the command line takes, or None; a Python
    expression; a note where that expression is approximate, else None)."""
    if isinstance(method, str):
        return method, repr(method), None
    cls = method if isinstance(method, type) else type(method)
    module, qual = cls.__module__, cls.__qualname__
    spec = f"{module}:{qual}" if module != "__main__" and "<locals>" not in qual else None
    if isinstance(method, type):
        return spec, f"{module}.{qual}", None
    return spec, f"{module}.{qual}(...)", f"{module}.{qual}(...) stands for your instance, with its options"


def _frames_text(frames: np.ndarray) -> str:
    """``"3, 5, 7-9"``: frame indices, runs collapsed."""
    frames = sorted(int(f) for f in frames)
    parts, i = [], 0
    while i < len(frames):
        j = i
        while j + 1 < len(frames) and frames[j + 1] == frames[j] + 1:
            j += 1
        parts.append(str(frames[i]) if i == j else f"{frames[i]}-{frames[j]}")
        i = j + 1
    return ", ".join(parts)


def _reproduce(command: str, methods: list, spec, call: str, cli_args, py_extra: str = "") -> list[str]:
    """The ``radsim <command>`` line (where the command line can express source and methods) and
    the Python call that give the same numbers. ``cli_args(specs)``: the method options."""
    lines = []
    cli = spec.cli(command)
    specs = [method_spec(m) for m in methods]
    if cli is not None and all(s[0] is not None for s in specs):
        extra = ["--no-scd"] if command == "score-ego" else []
        lines.append("reproduce: " + shlex.join(["radsim", command] + cli + cli_args([s[0] for s in specs]) + extra
                                                + ["--out", "radsim-repro"]))
    source = spec.python() or f"<{spec.describe()}>"
    code = (f"import radsim.testing; print(radsim.testing.{call}({', '.join(s[1] for s in specs)}, "
            f"{source}{py_extra}).report())")
    shell = f'python -c "{code}"' if not any(c in code for c in '"$`\\!') else "python -c " + shlex.quote(code)
    lines.append(("   or" if lines else "reproduce") + ": " + shell)
    notes = [s[2] for s in specs if s[2]]
    if notes and cli is not None and all(s[0] is not None for s in specs):
        notes.append("the command line builds it with its default options")
    if spec.kind in ("simulator", "frames"):
        notes.append(f"the frames: {spec.describe()}; pass a preset name or a Scene for a line that runs as it is")
    lines += [f"   ({n})" for n in notes]
    return lines


def _worst_first(pairs) -> list[int]:
    """Positions where some value exceeds its bound, by the largest value / bound, worst first
    (ties in order). ``pairs``: (values, bound or None); NaN values exceed nothing."""
    excess = None
    for values, bound in pairs:
        if bound is None:
            continue
        over = np.where(np.isfinite(values) & (values > bound), values / bound if bound > 0 else np.inf, -np.inf)
        excess = over if excess is None else np.maximum(excess, over)
    # ratios rounded to 9 digits: frames off by the same amount stay in frame order
    return [int(k) for k in np.argsort(-np.round(excess, 9), kind="stable") if excess[k] > -np.inf]


def _check_stat(stat: str) -> None:
    if stat not in STATS:
        raise ValueError(f"stat must be one of {', '.join(STATS)}, got {stat!r}")


def assert_ego_accuracy(estimator, source, trans_m: float | None = None, rot_deg: float | None = None,
                        stat: str = "median", allow_missing: bool = False, **options):
    """Assert that ``estimator``'s ``stat`` error on ``source`` is within ``trans_m`` (m) and
    ``rot_deg`` (deg); returns the :class:`~radsim.testing.accuracy.EgoErrors`.

    ``stat``: ``"median"``, ``"p90"`` or ``"max"`` over the scored frames. A frame with an exact
    motion but no estimate fails the assertion unless ``allow_missing``. ``source`` and
    ``options``: as :func:`radsim.testing.ego_errors`.
    """
    if trans_m is None and rot_deg is None:
        raise ValueError("assert_ego_accuracy: give trans_m, rot_deg or both")
    _check_stat(stat)
    errs = ego_errors(estimator, source, **options)
    value = errs.statistic(stat)
    problems = []
    for what, got, bound, unit in (("translation", value.translation, trans_m, "m"),
                                   ("rotation", value.rotation, rot_deg, "deg")):
        if bound is not None and not got <= bound:
            problems.append(f"{stat} {what} error {got:.6g} {unit} > {bound:g} {unit}" if np.isfinite(got)
                            else f"no frame scored for the {what} bound")
    missing = errs.missing
    if len(missing) and not allow_missing:
        reasons = sorted({errs.reason[int(np.flatnonzero(errs.frame == f)[0])] for f in missing})
        problems.append(f"no estimate on {len(missing)} frame{'s' if len(missing) > 1 else ''} "
                        f"({_frames_text(missing)}: {'; '.join(reasons)})")
    if problems:
        raise AssertionError(_ego_message(errs, problems, trans_m, rot_deg))
    return errs


def _ego_message(errs, problems, trans_m, rot_deg) -> str:
    # frames over a bound, worst first (by the larger error relative to its bound)
    order = _worst_first([(errs.translation, trans_m), (errs.rotation, rot_deg)])
    bounds = ", ".join(b for b in (f"trans_m={trans_m:g}" if trans_m is not None else "",
                                   f"rot_deg={rot_deg:g}" if rot_deg is not None else "") if b)
    lines = [f"{errs.method} on {errs.spec.describe()}: {'; '.join(problems)}"]
    if order:
        lines.append(f"{len(order)} of {int(errs.scored.sum())} scored frames over the bounds ({bounds}): "
                     f"frames {_frames_text(errs.frame[order])}; the worst {min(SHOW, len(order))}:")
        lines.append(errs.table(order[:SHOW]))
    s = errs.summary()
    lines.append("all scored frames: " + "; ".join(
        f"{stat} {s[f'trans_{stat}_m']:.4g} m, {s[f'rot_{stat}_deg']:.4g} deg" for stat in STATS))
    lines += _reproduce("score-ego", [errs.estimator], errs.spec, "ego_errors", lambda specs: ["--methods", specs[0]])
    return "\n".join(lines)


def assert_accumulation_accuracy(ego, dyn, source, scans: int = 5, static_m: float | None = None,
                                 dynamic_m: float | None = None, tail_fraction: float | None = None,
                                 stat: str = "median", **options):
    """Assert that accumulating ``scans`` scans with ``ego`` and ``dyn`` on ``source`` keeps the
    ``stat`` motion error of static past-scan points within ``static_m`` (m), of moving-object
    points within ``dynamic_m`` (m), and the share of tails within ``tail_fraction``; returns
    the :class:`~radsim.testing.accuracy.AccumulationErrors`.

    A bound on a kind of point the source has none of (no moving objects) fails: the test would
    not test anything. ``source`` and ``options``: as :func:`radsim.testing.ego_errors`.
    """
    if static_m is None and dynamic_m is None and tail_fraction is None:
        raise ValueError("assert_accumulation_accuracy: give static_m, dynamic_m, tail_fraction or several")
    _check_stat(stat)
    acc = accumulation_errors(ego, dyn, source, scans=scans, **options)
    problems = []
    for what, stats, bound in (("static", acc.static, static_m), ("dynamic", acc.dynamic, dynamic_m)):
        if bound is None:
            continue
        got = getattr(stats, stat)
        if not stats.points:
            problems.append(f"no {what} past-scan points to check {what}_m against")
        elif not got <= bound:
            problems.append(f"{stat} {what} motion error {got:.6g} m > {bound:g} m ({stats.points} points)")
    if tail_fraction is not None:
        if not acc.dynamic.points:
            problems.append("no moving-object points to check tail_fraction against")
        elif not acc.tail_fraction <= tail_fraction:
            problems.append(f"tail fraction {acc.tail_fraction:.4g} > {tail_fraction:g} "
                            f"({int(acc.tail_count.sum())} of {acc.dynamic.points} moving-object points)")
    if problems:
        raise AssertionError(_accumulation_message(acc, problems, static_m, dynamic_m, tail_fraction))
    return acc


def _accumulation_message(acc, problems, static_m, dynamic_m, tail_fraction) -> str:
    order = _worst_first([(acc.static_max, static_m), (acc.dynamic_max, dynamic_m),
                          (acc.tail_fraction_per_frame, tail_fraction)])
    bounds = ", ".join(f"{n}={v:g}" for n, v in (("static_m", static_m), ("dynamic_m", dynamic_m),
                                                 ("tail_fraction", tail_fraction)) if v is not None)
    lines = [f"{acc.ego} + {acc.dyn}, {acc.scans} scans, on {acc.spec.describe()}: {'; '.join(problems)}"]
    if order:
        lines.append(f"{len(order)} of {len(acc.frame)} reference frames have points over the bounds ({bounds}): "
                     f"frames {_frames_text(acc.frame[order])}; the worst {min(SHOW, len(order))}:")
        lines.append(acc.table(order[:SHOW]))
        k = order[0]
        e, c = acc.points[k], acc.clouds[k]
        sel = (e.age >= 1) & np.isfinite(e.motion)
        if sel.any():
            p = int(np.flatnonzero(sel)[np.argmax(e.motion[sel])])
            inst = int(acc.instance[k][p])
            what = f"track {inst}" if inst >= 0 else "static environment"
            lines.append(f"worst point of frame {acc.frame[k]}: from frame {int(c.frame[p])} (row {int(c.point[p])}), "
                         f"{what}{', moving' if e.dynamic[p] else ''}, motion error {e.motion[p]:.4g} m"
                         f"{', outside its box' if e.outside[p] else ''}")
    s, d = acc.static, acc.dynamic
    lines.append(f"all frames: static median {s.median:.4g} m, p90 {s.p90:.4g} m, max {s.max:.4g} m; dynamic median "
                 f"{d.median:.4g} m, p90 {d.p90:.4g} m, max {d.max:.4g} m; tails {acc.tail_fraction:.4g}")

    lines += _reproduce("score-accumulation", list(acc.methods), acc.spec, "accumulation_errors",
                        lambda specs: ["--ego", specs[0], "--dyn", specs[1], "--scans", str(acc.scans)],
                        f", scans={acc.scans}")
    return "\n".join(lines)


__all__ = ["assert_accumulation_accuracy", "assert_ego_accuracy", "method_spec"]
