"""``radsim score-accumulation``: every (ego-motion estimator x dynamic corrector x horizon), scored against exact truth.

::

    radsim score-accumulation --scenario urban --frames 40 --seed 0 --ego all --dyn all --scans 5 --out DIR
    radsim score-accumulation --data DIR_WITH_TRUTH --ego em-p em-oracle --dyn none dyn-gt --scans 1 3 5 --out DIR

Writes ``DIR/accumulation_results.csv`` (one row per ego x dyn x scans) and
``DIR/accumulation_results.md``, and prints the table. The library call behind it, for scripts
(the demo, the paper tables)::

    rows = score_accumulation(frames_by_sequence, egos=["em-p", "em-oracle"], dyns="all", scans=[1, 5])

Each estimator runs once per sequence (its cost is ``ego_ms_per_frame``); ``ms_per_frame`` is the
accumulation with correction alone (estimator excluded), wall clock. Errors are those of
:mod:`accumulate.accumulation_metrics` over past-scan points. ``no-correction`` (identity ego-motion)
is the baseline ego row. Needs frames with truth (simulated data, or a ``radsim generate`` tree).
"""
from __future__ import annotations

import sys
import time
from pathlib import Path

from .accumulation_metrics import PointErrors, point_errors, summarize
from .accumulator import Accumulator
from .dynamic import CORRECTORS
from .ego import ESTIMATORS
from .ego.score import (BASELINE, add_source_arguments, available_methods, describe_source, markdown_table,
                         run_method, simulate, write_csv)

COLUMNS = ("ego", "dyn", "scans", "frames", "static_points", "dynamic_points", "static_err_median_m",
           "static_err_p90_m", "dynamic_err_median_m", "dynamic_err_p90_m", "dynamic_err_mean_m",
           "static_total_median_m", "dynamic_total_median_m", "current_total_median_m", "tail_fraction",
           "ms_per_frame", "ego_ms_per_frame")
TABLE_COLUMNS = ("ego", "dyn", "scans", "static_err_median_m", "dynamic_err_median_m", "dynamic_err_p90_m",
                 "tail_fraction", "ms_per_frame")


def _names(value, universe) -> list[str]:
    if value in (None, "all") or list(value) == ["all"]:
        return list(universe)
    names = [value] if isinstance(value, str) else list(value)
    unknown = [n for n in names if n not in universe]
    if unknown:
        raise ValueError(f"unknown names {unknown}; choose from {', '.join(universe)}")
    return list(dict.fromkeys(names))  # each name once, in the given order


def score_accumulation(frames_by_sequence, egos="all", dyns="all", scans=5, progress=None,
                       dyn_options: dict | None = None, estimates: dict | None = None) -> list[dict]:
    """Score accumulation on simulated sequences; one row (dict of :data:`COLUMNS`) per ego x dyn x scans.

    ``frames_by_sequence``: a list of sequences, each a list of Frames with truth, in order.
    ``egos``/``dyns``: names or ``"all"`` (estimators that need lidar are left out when the frames
    have none; ``no-correction`` is added). ``scans``: an int or a list of horizons.
    ``progress``: optional callable ``(done, total, label)``.
    ``estimates``: optional ``{ego name: [per sequence: list of EgoEstimate]}`` already computed
    (e.g. by :func:`accumulate.ego.score.score_methods`), so an estimator is not run twice; its
    ``ego_ms_per_frame`` is then NaN (not measured here).
    """
    seqs = [list(s) for s in frames_by_sequence if len(s)]
    all_frames = [f for s in seqs for f in s]
    if not all_frames or any(f.truth is None for f in all_frames):
        raise ValueError("score_accumulation needs frames with truth (simulated data)")
    usable = available_methods(all_frames, "all")  # those the data allows, and the baseline
    ego_names = usable if egos in (None, "all") or list(egos) == ["all"] else _names(egos, list(ESTIMATORS) + [BASELINE])
    missing = [n for n in ego_names if n not in usable]
    if missing:
        raise ValueError(f"estimators {missing} cannot run on these frames (no lidar, or no truth for em-oracle)")
    dyn_names = _names(dyns, CORRECTORS)
    horizons = [int(scans)] if isinstance(scans, int) else [int(n) for n in scans]
    lookup = {(f.sequence, f.index): f for f in all_frames}
    total, done = len(ego_names) * len(dyn_names) * len(horizons), 0
    rows = []
    for ego in ego_names:
        motions, ego_ms = [], 0.0
        given = (estimates or {}).get(ego)
        if given is not None and len(given) != len(seqs):
            raise ValueError(f"estimates[{ego!r}] has {len(given)} sequences, the frames {len(seqs)}")
        for k, s in enumerate(seqs):
            ests, ms = (given[k], float("nan")) if given is not None else run_method(ego, s)
            if len(ests) != len(s):
                raise ValueError(f"{ego}: {len(ests)} estimates for the {len(s)} frames of sequence {k}")
            motions.append([e.T_cur_prev for e in ests])
            ego_ms += ms * len(s)
        ego_ms /= len(all_frames)
        for dyn in dyn_names:
            for n in horizons:
                errs, elapsed = [], 0.0
                for s, mot in zip(seqs, motions):
                    acc = Accumulator(n, dyn, **(dyn_options or {}).get(dyn, {}))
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


def write_results(out, rows, title: str = "Accumulation scores") -> str:
    """``out/accumulation_results.csv`` and ``.md``; returns the markdown table."""
    out = Path(out)
    out.mkdir(parents=True, exist_ok=True)
    write_csv(out / "accumulation_results.csv", rows, COLUMNS)
    table = markdown_table(rows, TABLE_COLUMNS)
    (out / "accumulation_results.md").write_text(
        f"# {title}\n\nErrors (m) over past-scan points against exact truth; `ms_per_frame`: accumulation "
        f"with correction, estimator excluded.\n\n{table}\n")
    return table


def load_sequences(args) -> list[list]:
    """Frames per sequence from ``--data`` (a tree with truth) or ``--scenario`` (simulated here)."""
    if args.data:
        from radsim.datasets.vod import VodDataset

        ds = VodDataset(args.data, lidar=args.lidar)
        return [[ds[i] for i in clip.indices[: args.frames]] for clip in ds.sequences()]
    return [simulate(args, sequence=k, lidar=args.lidar) for k in range(args.sequences)]


def add_arguments(parser) -> None:
    add_source_arguments(parser, "a VoD-layout tree with truth (written by radsim generate)",
                         "frames per sequence (simulation) or first N per clip")
    parser.add_argument("--sequences", type=int, default=1, help="simulated sequences (seed fixed, sequence 0..K-1)")
    parser.add_argument("--lidar", action="store_true", help="simulate/read the lidar (needed by em-g-lidar, em-mg-lidar)")
    parser.add_argument("--ego", nargs="+", default=["all"], help="'all' or ego-motion estimator names")
    parser.add_argument("--dyn", nargs="+", default=["all"], help=f"'all' or names from: {', '.join(CORRECTORS)}")
    parser.add_argument("--scans", nargs="+", type=int, default=[5], help="horizon(s) N")
    parser.add_argument("--out", required=True, help="output directory")


def run(args) -> int:
    try:
        seqs = load_sequences(args)
        egos = "all" if args.ego == ["all"] else args.ego
        dyns = "all" if args.dyn == ["all"] else args.dyn

        def progress(done, total, label):
            print(f"\r[{done}/{total}] {label:<40}", end="", file=sys.stderr, flush=True)

        rows = score_accumulation(seqs, egos, dyns, args.scans, progress=progress)
        print(file=sys.stderr)
    except (ValueError, TypeError) as e:
        print(f"radsim score-accumulation: {e}", file=sys.stderr)
        return 2
    n = sum(len(s) for s in seqs)
    title = f"Accumulation scores: {describe_source(args)}, {n} frames in {len(seqs)} sequences"
    print(write_results(args.out, rows, title))
    return 0
