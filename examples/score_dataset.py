"""Generate a small simulated dataset in the VoD layout, then score every ego-motion estimator and
dynamic corrector on it against the exact truth stored beside it.

    python examples/score_dataset.py [--out DIR] [--frames 20] [--sequences 2]

Writes DIR/data (the VoD tree) and DIR/scores/accumulation_results.{csv,md}; prints the table.
"""
from __future__ import annotations

import argparse
import tempfile
from pathlib import Path

from accumulate import score_accumulation
from accumulate.reporting import write_accumulation_results
from radsim.datasets.generate import generate
from radsim.datasets.vod import VodDataset


def main(argv=None) -> int:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--out", default=None, help="output folder (default: a temporary one)")
    p.add_argument("--scenario", default="urban")
    p.add_argument("--frames", type=int, default=20, help="frames per sequence")
    p.add_argument("--sequences", type=int, default=2)
    p.add_argument("--scans", type=int, nargs="+", default=[5])
    args = p.parse_args(argv)
    out = Path(args.out or tempfile.mkdtemp(prefix="radsim-score-"))

    # 1. a dataset: VoD layout + truth sidecars (no lidar: the lidar estimators are left out)
    generate(out / "data", scenario=args.scenario, sequences=args.sequences, frames=args.frames, seed=0,
             lidar=False, progress=False)
    # 2. frames per clip, with truth
    ds = VodDataset(out / "data", lidar=False)
    sequences = [[ds[i] for i in clip.indices] for clip in ds.sequences()]
    # 3. every estimator x every corrector, scored against exact truth
    rows = score_accumulation(sequences, egos="all", dyns="all", scans=args.scans)
    print(write_accumulation_results(out / "scores", rows, f"{args.scenario}: {len(ds)} frames"))
    print(f"\nresults in {out / 'scores'}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
