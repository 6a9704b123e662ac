"""Radar fidelity against the three real VoD example scans, before and after the calibration.

    python benchmarks/fidelity_vod.py [--real ../shared/vod_example] [--record-before]

Runs ``radsim fidelity`` (``radsim.fidelity.fidelity``) on the example frames against ``urban`` +
``intersection``, seeds 0-2, 10 scans per sequence spread over its 20 s drive (60 scans), default
``vod`` radar, and writes ``benchmarks/results/fidelity_vod.{md,png}``. The markdown holds the
tool's report and a before / after table against ``benchmarks/results/fidelity_vod.before.json``,
which ``--record-before`` writes from the current model (done once, on the uncalibrated model).
Targets (issue 11): KS <= 0.10 for range, azimuth, elevation and RCS; median points per scan in
242-352; static share within 0.05 of the real one.
"""
from __future__ import annotations

import argparse
import json
import subprocess
import sys
import tempfile
import time
from pathlib import Path

from radsim.fidelity import fidelity

ROOT = Path(__file__).resolve().parents[1]
RESULTS = ROOT / "benchmarks" / "results"
BEFORE = RESULTS / "fidelity_vod.before.json"
SCENARIOS, SEEDS, FRAMES = ("urban", "intersection"), 3, 10
KS_TARGET = 0.10
SHAPE = ("range", "azimuth", "elevation", "rcs")


def _commit() -> str:
    try:
        return subprocess.run(["git", "-C", str(ROOT), "rev-parse", "--short", "HEAD"], capture_output=True,
                              text=True, check=True).stdout.strip()
    except (OSError, subprocess.CalledProcessError):
        return "unknown"


def summary(report) -> dict:
    rows = {r["attribute"]: r for r in report.rows}
    return {"rows": rows, "static_share": {"real": report.real.static_share, "synthetic": report.synthetic.static_share},
            "commit": _commit()}


def before_after(before: dict | None, after: dict) -> list[str]:
    a = after["rows"]
    out = ["## Before and after the calibration", ""]
    if before is None:
        return out + ["(no `fidelity_vod.before.json`: run with `--record-before` on the uncalibrated model)", ""]
    b = before["rows"]
    out += [f"Before: commit {before['commit']} (the uncalibrated `vod` preset and scenes); after: commit "
            f"{after['commit']}. Same real scans, same synthetic sequences and frames.", "",
            "| quantity | real | before | after | target |", "|---|---|---|---|---|"]
    for key in SHAPE + ("v_r_compensated", "points_per_scan"):
        target = f"<= {KS_TARGET:.2f}" if key in SHAPE else ""
        out.append(f"| KS {key} | | {b[key]['ks']:.3f} | {a[key]['ks']:.3f} | {target} |")
    for key, unit in (("range", "m"), ("azimuth", "deg"), ("elevation", "deg"), ("rcs", "dBsm")):
        out.append(f"| median {key} ({unit}) | {a[key]['real_median']:.4g} | {b[key]['synthetic_median']:.4g} | "
                   f"{a[key]['synthetic_median']:.4g} | |")
        out.append(f"| 5-95 % {key} ({unit}) | {a[key]['real_p05']:.4g} .. {a[key]['real_p95']:.4g} | "
                   f"{b[key]['synthetic_p05']:.4g} .. {b[key]['synthetic_p95']:.4g} | "
                   f"{a[key]['synthetic_p05']:.4g} .. {a[key]['synthetic_p95']:.4g} | |")
    p = "points_per_scan"
    out.append(f"| median points per scan (5-95 %) | {a[p]['real_median']:.0f} ({a[p]['real_p05']:.0f}-{a[p]['real_p95']:.0f}) | "
               f"{b[p]['synthetic_median']:.0f} | {a[p]['synthetic_median']:.0f} | 242-352 |")
    sb, sa = before["static_share"], after["static_share"]
    out.append(f"| static share (abs v_r_comp < 0.3 m/s) | {sa['real']:.3f} | {sb['synthetic']:.3f} | "
               f"{sa['synthetic']:.3f} | within 0.05 of real |")
    ok_ks = all(a[k]["ks"] <= KS_TARGET for k in SHAPE)
    ok_n = 242 <= a[p]["synthetic_median"] <= 352
    ok_s = abs(sa["synthetic"] - sa["real"]) <= 0.05
    out += ["", f"Targets met: KS {'yes' if ok_ks else 'no'}, points per scan {'yes' if ok_n else 'no'}, "
            f"static share {'yes' if ok_s else 'no'}.", ""]
    return out


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--real", type=Path, default=ROOT.parent / "shared" / "vod_example")
    ap.add_argument("--record-before", action="store_true", help="write fidelity_vod.before.json from this model")
    args = ap.parse_args(argv)
    t0 = time.perf_counter()
    with tempfile.TemporaryDirectory() as tmp:
        report = fidelity(args.real, tmp, SCENARIOS, SEEDS, FRAMES, "vod", progress=False,
                          title="Radar fidelity against the VoD example scans")
        RESULTS.mkdir(parents=True, exist_ok=True)
        (RESULTS / "fidelity_vod.png").write_bytes((Path(tmp) / "fidelity.png").read_bytes())
    seconds = time.perf_counter() - t0
    after = summary(report)
    if args.record_before:
        BEFORE.write_text(json.dumps(after, indent=1) + "\n")
    before = json.loads(BEFORE.read_text()) if BEFORE.exists() else None
    md = report.markdown.replace("![fidelity](fidelity.png)", "![fidelity](fidelity_vod.png)")
    lines = [md, *before_after(before, after),
             f"`python benchmarks/fidelity_vod.py`: {seconds:.0f} s (2-core Intel Xeon VM). What three scans can and "
             "cannot pin down: `docs/radar.md`.", ""]
    (RESULTS / "fidelity_vod.md").write_text("\n".join(lines))
    print("\n".join(lines))
    return 0


if __name__ == "__main__":
    sys.exit(main())
