"""``radsim accumulate``: write an accumulated ``radar_Nframes`` copy of a VoD-layout tree.

::

    radsim accumulate --data VOD_ROOT --ego em-p --dyn dyn-gt --scans 5 --out OUT
    radsim accumulate --data VOD_ROOT --ego my_pkg.methods:ConstVelEgo --dyn "dyn-gt?margin=0.3" --out OUT

reads the single scans of ``VOD_ROOT`` (real VoD, or a ``radsim generate`` tree), accumulates each
frame's last N scans of its clip (fewer at a clip start, and at a break in the ego-motion) and
writes ``OUT/radar_{N}frames`` (clouds, calib, provenance, ``accumulation.json``) beside links to
the rest of the source tree, so ``OUT`` is a VoD root (:func:`accumulate.export.accumulate_tree`).
``--ego`` and ``--dyn`` take registered names or ``package.module:Class[?key=value&...]``;
methods that read the truth run on generated trees only.
"""
from __future__ import annotations

import sys
from pathlib import Path

from ..export import accumulate_tree
from ..registry import CORRECTORS


def add_arguments(parser) -> None:
    parser.add_argument("--data", required=True, help="source VoD-layout root (real VoD or radsim generate)")
    parser.add_argument("--ego", default="em-p", help="ego-motion estimator: a name or package.module:Class[?key=value] "
                        "(truth readers such as em-oracle need a tree with truth)")
    parser.add_argument("--dyn", default="none",
                        help=f"dynamic corrector: {', '.join(CORRECTORS)} or package.module:Class[?key=value]")
    parser.add_argument("--scans", type=int, default=5, help="horizon N (writes radar_{N}frames)")
    parser.add_argument("--margin", type=float, default=None, help="box margin (m) of dyn-gt / dyn-vkf (default 0.2)")
    parser.add_argument("--copy", action="store_true", help="copy the rest of the tree instead of linking it")
    parser.add_argument("--out", required=True, help="output root")


def run(args) -> int:
    options = {} if args.margin is None else {"margin": args.margin}
    try:
        man = accumulate_tree(args.data, args.out, args.ego, args.dyn, args.scans, copy=args.copy, progress=True,
                              **options)
    except (ValueError, TypeError, OSError) as e:
        print(f"radsim accumulate: {e}", file=sys.stderr)
        return 2
    full = sum(len(v["scans"]) == args.scans for v in man["frames"].values())
    print(f"wrote {len(man['frames'])} frames ({full} with all {args.scans} scans) to "
          f"{Path(args.out) / f'radar_{args.scans}frames'}")
    return 0
