"""Load a VoD tree (real View-of-Delft or a `radsim generate` one) and write an accumulated copy,
then read it back like VoD's own radar_5frames.

    python examples/accumulate_vod.py [--data ../shared/vod_example] [--out DIR] [--ego em-p] [--dyn dyn-gt]
"""
from __future__ import annotations

import argparse
import tempfile
from pathlib import Path

import numpy as np

from accumulate.export import accumulate_tree
from radsim.datasets.vod import VodDataset

HERE = Path(__file__).resolve().parent


def main(argv=None) -> int:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--data", default=str(HERE.parent.parent / "shared" / "vod_example"), help="VoD root")
    p.add_argument("--out", default=None, help="output root (default: a temporary folder)")
    p.add_argument("--ego", default="em-p")
    p.add_argument("--dyn", default="dyn-gt")
    p.add_argument("--scans", type=int, default=5)
    args = p.parse_args(argv)
    out = Path(args.out or tempfile.mkdtemp(prefix="radsim-acc-"))

    manifest = accumulate_tree(args.data, out, ego=args.ego, dyn=args.dyn, scans=args.scans)
    folder = f"radar_{args.scans}frames"
    if args.scans in (3, 5):  # VodDataset reads VoD's own folder names
        ds = VodDataset(out, radar=folder, lidar=False)
        for i in range(len(ds)):
            f = ds[i]
            ages = np.unique(-f.radar[:, 6]).astype(int).tolist()
            print(f"{f.observation.frame_id}: {len(f.radar)} points from scans {ages} "
                  f"({manifest['frames'][f.observation.frame_id]['dropped'] or 'full horizon'})")
    print(f"wrote {out / folder}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
