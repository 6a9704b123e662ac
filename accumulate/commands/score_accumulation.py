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

from pathlib import Path

from radsim.cli import at_least, note, progress, report_to
from radsim.errors import OptionError
from radsim.outputs import check_separate, claim_report, record_report

from ..evaluation.accumulation import score_accumulation
from ..registry import CORRECTORS
from ..reporting import ACCUMULATION_FILES, write_accumulation_results
from .sources import add_source_arguments, choose_correctors, choose_estimators, load_sequences, needs_lidar, resolve_source


def add_arguments(parser) -> None:
    add_source_arguments(parser, "a VoD-layout tree with truth (written by radsim generate)",
                         "frames per sequence (simulation) or first N per clip", sequences=True)
    parser.add_argument("--ego", nargs="+", default=["all"],
                        help="'all', ego-motion estimator names or package.module:Class[?key=value]")
    parser.add_argument("--dyn", nargs="+", default=["all"],
                        help=f"'all', names ({', '.join(CORRECTORS)}) or package.module:Class[?key=value]")
    parser.add_argument("--scans", nargs="+", type=at_least(1), default=[5], help="horizon(s) N")
    parser.add_argument("--out", required=True, help="output folder for the tables")


def run(args) -> int:
    source = resolve_source(args)
    if not source.truth:
        raise OptionError(f"--data {args.data} has no exact truth (no ground_truth/NNNNN.npz: real data); "
                          "accumulation is scored against it: use a radsim generate tree or --scenario")
    claim_report(args.out, ACCUMULATION_FILES)
    if source.data is not None:
        check_separate(args.out, source.data)
    egos, notes = choose_estimators(args.ego, source)
    dyns, dyn_notes = choose_correctors(args.dyn, source)
    for line in notes + dyn_notes:
        note(args, line)
    seqs = load_sequences(args, source, lidar=needs_lidar(egos, dyns))
    frames = [f for s in seqs for f in s]
    with progress(desc="score", unit="row", quiet=args.quiet) as bar:
        rows = score_accumulation(seqs, egos, dyns, args.scans, progress=report_to(bar))
    title = f"Accumulation scores: {source.describe(args)}, {len(frames)} frames in {len(seqs)} sequences"
    record_report(args.out, ACCUMULATION_FILES)
    print(write_accumulation_results(args.out, rows, title))
    out = Path(args.out)
    print(f"wrote {out / 'accumulation_results.csv'} and {out / 'accumulation_results.md'}")
    return 0
