"""``radsim score-accumulation``: every (ego-motion estimator x dynamic corrector x horizon), scored against exact truth.

::

    radsim score-accumulation --scenario urban --frames 40 --seed 0 --ego all --dyn all --scans 5 --out DIR
    radsim score-accumulation --data DIR_WITH_TRUTH --ego em-p em-oracle --dyn none "dyn-gt?margin=0.3" --scans 1 3 5 --out DIR

Methods: ``all`` (every registered one the data can feed; a line says which were left out and
why), registered names, or any ``package.module:Class[?key=value&...]``. Writes
``DIR/accumulation_results.csv`` (one row per ego x dyn x scans) and
``DIR/accumulation_results.md``, and prints the table. Each estimator runs once per sequence (its
cost is ``ego_ms_per_frame``); ``ms_per_frame`` is the accumulation with correction alone,
wall clock. ``no-correction`` (identity ego-motion) is the baseline ego row. Needs frames with
truth (simulated data, or a ``radsim generate`` tree).
"""
from __future__ import annotations

import sys

from ..evaluation.accumulation import score_accumulation
from ..evaluation.ego import data_allows, select_estimators
from ..registry import CORRECTORS
from ..reporting import write_accumulation_results
from .sources import add_source_arguments, describe_source, load_sequences


def add_arguments(parser) -> None:
    add_source_arguments(parser, "a VoD-layout tree with truth (written by radsim generate)",
                         "frames per sequence (simulation) or first N per clip")
    parser.add_argument("--sequences", type=int, default=1, help="simulated sequences (seed fixed, sequence 0..K-1)")
    parser.add_argument("--lidar", action="store_true", help="simulate/read the lidar (needed by em-g-lidar, em-mg-lidar)")
    parser.add_argument("--ego", nargs="+", default=["all"],
                        help="'all', ego-motion estimator names or package.module:Class[?key=value]")
    parser.add_argument("--dyn", nargs="+", default=["all"],
                        help=f"'all', names ({', '.join(CORRECTORS)}) or package.module:Class[?key=value]")
    parser.add_argument("--scans", nargs="+", type=int, default=[5], help="horizon(s) N")
    parser.add_argument("--out", required=True, help="output directory")


def run(args) -> int:
    try:
        seqs = load_sequences(args)
        frames = [f for s in seqs for f in s]
        egos, notes = select_estimators(frames, args.ego)
        dyns, dyn_notes = CORRECTORS.select(args.dyn, **data_allows(frames))
        for note in notes + dyn_notes:
            print(f"radsim score-accumulation: {note}", file=sys.stderr)

        def progress(done, total, label):
            print(f"\r[{done}/{total}] {label:<40}", end="", file=sys.stderr, flush=True)

        rows = score_accumulation(seqs, egos, dyns, args.scans, progress=progress)
        print(file=sys.stderr)
    except (ValueError, TypeError) as e:
        print(f"radsim score-accumulation: {e}", file=sys.stderr)
        return 2
    title = f"Accumulation scores: {describe_source(args)}, {len(frames)} frames in {len(seqs)} sequences"
    print(write_accumulation_results(args.out, rows, title))
    return 0
