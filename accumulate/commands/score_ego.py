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

import sys

from ..evaluation.ego import score_methods, select_estimators
from ..registry import ESTIMATORS
from ..reporting import write_ego_results
from .sources import add_source_arguments, describe_source, load_frames


def add_arguments(parser) -> None:
    add_source_arguments(parser, "a VoD-layout directory (real data: sCD only)",
                         "number of frames (simulation) or first N (data)")
    parser.add_argument("--methods", nargs="+", default=["all"],
                        help=f"'all', registered names ({', '.join(ESTIMATORS)}) or package.module:Class[?key=value]")
    parser.add_argument("--no-scd", action="store_true", help="skip the lidar Chamfer distance")
    parser.add_argument("--out", required=True, help="output directory")


def run(args) -> int:
    frames = load_frames(args)
    if len(frames) < 2:
        print("radsim score-ego: need at least two frames", file=sys.stderr)
        return 2
    try:
        methods, notes = select_estimators(frames, args.methods)
        for note in notes:
            print(f"radsim score-ego: {note}", file=sys.stderr)
        summary, per_frame, _ = score_methods(frames, methods, chamfer=not args.no_scd)
    except ValueError as e:
        print(f"radsim score-ego: {e}", file=sys.stderr)
        return 2
    title = f"Ego-motion scores: {describe_source(args)}, {len(frames)} frames"
    print(write_ego_results(args.out, summary, per_frame, title))
    return 0
