"""Score the example plug-in's methods (examples/plugin) beside the built-in ones, without installing it.

    python examples/score_plugin.py [--out DIR] [--frames 30]

Registers ``em-cv`` and ``dyn-shift`` by hand (what the package's entry points do once it is
installed with ``pip install -e examples/plugin``), then scores ``em-cv`` against ``em-p``, the
Doppler ``em-vrr`` and the oracle on a simulated urban drive, and ``dyn-shift`` against ``dyn-gt``.
Writes DIR/ego_results.{csv,md}, DIR/ego_frames.csv and DIR/accumulation_results.{csv,md}.
"""
from __future__ import annotations

import argparse
import sys
import tempfile
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parent / "plugin"))  # the package's folder, as an install would

import accumulate  # noqa: E402
from accumulate.reporting import write_accumulation_results, write_ego_results  # noqa: E402
from radsim import Simulator  # noqa: E402


def main(argv=None) -> int:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--out", default=None, help="output folder (default: a temporary one)")
    p.add_argument("--frames", type=int, default=30)
    args = p.parse_args(argv)
    out = Path(args.out or tempfile.mkdtemp(prefix="radsim-plugin-"))

    if "em-cv" not in accumulate.ESTIMATORS:  # installed, the entry point already did this
        accumulate.register_estimator("em-cv", "radsim_cv.methods:ConstVelEgo")
    if "dyn-shift" not in accumulate.CORRECTORS:
        accumulate.register_corrector("dyn-shift", "radsim_cv.methods:BoxShiftCorrector")

    sim = Simulator("urban", seed=0, frames=args.frames, lidar=False)
    frames = [sim.frame(i) for i in range(len(sim))]
    summary, per_frame, _ = accumulate.score_ego(frames, ["em-cv", "em-cv?speed=8", "em-p", "em-vrr", "em-oracle"])
    print(write_ego_results(out, summary, per_frame, f"urban, {len(frames)} frames"))
    rows = accumulate.score_accumulation([frames], egos=["em-p", "em-oracle"], dyns=["none", "dyn-gt", "dyn-shift"],
                                         scans=5)
    print(write_accumulation_results(out, rows, f"urban, {len(frames)} frames"))
    print(f"\nresults in {out}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
