"""``radsim score-ego``: run ego-motion estimators on one sequence and score them.

::

    radsim score-ego --scenario urban --frames 40 --methods all --out DIR
    radsim score-ego --data VOD_ROOT --methods em-p "em-vrr?threshold=0.2" my_pkg.methods:ConstVelEgo --out DIR

Simulated data (``--scenario``) is scored against the exact radar motion between the capture
times (relative pose error) and with the paper's sCD on static lidar points; real data
(``--data``, a VoD tree) with sCD alone. Methods: ``all`` (every registered estimator the data
can feed; a line says which were left out and why), registered names, or any
``package.module:Class[?key=value&...]``. Writes ``OUT/ego_results.csv`` (one row per method),
``OUT/ego_frames.csv`` (one row per method and frame), ``OUT/ego_results.md`` and prints the
table. ``no-correction`` (identity motion) is the sCD baseline, as in the paper's Table 1.
"""
from __future__ import annotations

from pathlib import Path

from radsim.cli import note, progress, report_to
from radsim.errors import OptionError
from radsim.outputs import check_separate, claim_report, record_report

from ..evaluation.ego import score_methods
from ..registry import ESTIMATORS
from ..reporting import EGO_FILES, write_ego_results
from .sources import add_source_arguments, choose_estimators, load_frames, needs_lidar, resolve_source


def add_arguments(parser) -> None:
    add_source_arguments(parser, "a VoD-layout tree (real data: sCD only)",
                         "number of frames (simulation) or first N (data)", min_frames=2, lidar_default=True)
    parser.add_argument("--methods", nargs="+", default=["all"],
                        help=f"'all', registered names ({', '.join(ESTIMATORS)}) or package.module:Class[?key=value]")
    parser.add_argument("--no-scd", action="store_true", help="skip the lidar Chamfer distance")
    parser.add_argument("--out", required=True, help="output folder for the tables")


def run(args) -> int:
    source = resolve_source(args, lidar_default=True)
    claim_report(args.out, EGO_FILES)
    if source.data is not None:
        check_separate(args.out, source.data)
    methods, notes = choose_estimators(args.methods, source)
    for line in notes:
        note(args, line)
    scd = not args.no_scd and source.lidar
    frames = load_frames(args, source, lidar=scd or needs_lidar(methods))
    if len(frames) < 2:
        raise OptionError(f"--data {args.data} has {len(frames)} frame: scoring ego-motion needs at least two")
    with progress(desc="score", unit="frame", quiet=args.quiet) as bar:
        summary, per_frame, _ = score_methods(frames, methods, chamfer=scd, progress=report_to(bar))
    title = f"Ego-motion scores: {source.describe(args)}, {len(frames)} frames"
    record_report(args.out, EGO_FILES)
    print(write_ego_results(args.out, summary, per_frame, title))
    out = Path(args.out)
    print(f"wrote {out / 'ego_results.csv'}, {out / 'ego_frames.csv'} and {out / 'ego_results.md'}")
    return 0
