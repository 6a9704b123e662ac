"""``radsim accumulate``: write an accumulated ``radar_Nframes`` copy of a VoD-layout tree.

::

    radsim accumulate --data VOD_ROOT --ego em-p --dyn dyn-gt --scans 5 --out OUT
    radsim accumulate --data VOD_ROOT --ego my_pkg.methods:ConstVelEgo --dyn "dyn-gt?margin=0.3" --out OUT

reads the single scans of ``VOD_ROOT`` (real VoD, or a ``radsim generate`` tree), accumulates each
frame's last N scans of its clip (fewer at a clip start, and at a break in the ego-motion) and
writes ``OUT/radar_{N}frames`` (clouds, calib, provenance, ImageSets, ``accumulation.json``) beside
links to the rest of the source tree, so ``OUT`` is a VoD root (:func:`accumulate.export.accumulate_tree`).
``--ego`` and ``--dyn`` take registered names or ``package.module:Class[?key=value&...]``;
methods that read the truth run on generated trees only.

``OUT/radar_{N}frames`` appears complete or not at all. ``OUT`` must be new, empty or an earlier
``radsim accumulate`` output of the same source (another ``--scans`` adds a folder beside it);
an earlier result of the same horizon is replaced only with ``--force``, an interrupted run is
continued with ``--resume``. Nothing else in ``OUT`` (nor in ``VOD_ROOT``) is ever modified.
"""
from __future__ import annotations

from pathlib import Path

from radsim.cli import above, at_least, existing_folder

from ..export import accumulate_tree
from ..registry import CORRECTORS

INTERRUPTED = "interrupted; run the same command with --resume to continue (the finished clips are kept)"


def add_arguments(parser) -> None:
    parser.add_argument("--data", required=True, help="source VoD-layout root (real VoD or radsim generate)")
    parser.add_argument("--ego", default="em-p", help="ego-motion estimator: a name or package.module:Class[?key=value] "
                        "(truth readers such as em-oracle need a tree with truth)")
    parser.add_argument("--dyn", default="none",
                        help=f"dynamic corrector: {', '.join(CORRECTORS)} or package.module:Class[?key=value]")
    parser.add_argument("--scans", type=at_least(1), default=5, help="horizon N (writes radar_{N}frames)")
    parser.add_argument("--margin", type=above(0), default=None, help="box margin (m) of dyn-gt / dyn-vkf (default 0.2)")
    parser.add_argument("--copy", action="store_true", help="copy the rest of the tree instead of linking it")
    parser.add_argument("--resume", action="store_true", help="continue an interrupted run of the same job in --out")
    parser.add_argument("--force", action="store_true",
                        help="replace an earlier result (or interrupted run) of radar_{N}frames in --out")
    parser.add_argument("--out", required=True, help="output root (new, empty, or an earlier accumulate output)")


def run(args) -> int:
    existing_folder(args.data, "--data")
    options = {} if args.margin is None else {"margin": args.margin}
    man = accumulate_tree(args.data, args.out, args.ego, args.dyn, args.scans, copy=args.copy,
                          progress=not args.quiet, resume=args.resume, force=args.force, **options)
    folder = Path(args.out) / f"radar_{args.scans}frames"
    full = sum(len(v["scans"]) == args.scans for v in man["frames"].values())
    if man.get("status") == "already complete":
        print(f"nothing to do: {folder} already holds this result ({len(man['frames'])} frames)")
        return 0
    linked = ", ".join(man["linked"]) or "nothing"
    how = "copied" if args.copy else "linked"
    print(f"wrote {len(man['frames'])} frames ({full} with all {args.scans} scans) to {folder}; "
          f"{how} from {args.data}: {linked}")
    return 0
