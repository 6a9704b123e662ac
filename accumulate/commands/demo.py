"""``radsim demo``: the main job on built-in defaults.

Simulates a short drive (``urban``, seed 0, 5 s: radar, lidar, odometry, labels, exact truth),
runs every ego-motion estimator and every dynamic corrector, scores them against the exact
truth, and writes a report::

    OUT/report.md                 the tables below, the figures, what they show
    OUT/ego_results.csv           one row per ego-motion estimator (RPE against truth, sCD)
    OUT/accumulation_results.csv  one row per (ego, dyn) at 5 scans (per-point error, tails)
    OUT/translation.png           per-frame forward translation of every estimator beside the truth
    OUT/bev_5scans.png            a 5-scan accumulation: no correction / ego only / ego + dynamic

Runs in about a minute on 2 cores (``--frames`` trades time for statistics). ``--ego`` and
``--dyn`` choose the methods (default ``all``: every registered one, plug-ins included); they take
registered names or ``package.module:Class[?key=value&...]``, as every scoring command does.
"""
from __future__ import annotations

import argparse
import sys
import time
from pathlib import Path

import numpy as np
from tqdm import tqdm

from radsim.geometry import inv_T

from ..accumulator import Accumulator
from ..ego.oracle import exact_motion
from ..evaluation.accumulation import COLUMNS, TABLE_COLUMNS, score_accumulation
from ..evaluation.ego import BASELINE, SUMMARY_COLUMNS, data_allows, run_method, score_methods, select_estimators
from ..registry import CORRECTORS
from ..reporting import markdown_table, write_csv

EGO_FOR_DYN = ("em-p", "em-vrr", "em-oracle")  # ego rows crossed with every corrector (with --ego all)
BOTH = ("none", "dyn-oracle")  # correctors crossed with every ego row


def add_arguments(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("--out", type=Path, default=Path("radsim_demo"), help="report folder (default radsim_demo)")
    parser.add_argument("--scenario", default="urban", help="scenario preset (default urban)")
    parser.add_argument("--seed", type=int, default=0)
    parser.add_argument("--frames", type=int, default=50, help="delivered frames (10 Hz) to simulate")
    parser.add_argument("--scans", type=int, default=5, help="accumulation horizon")
    parser.add_argument("--ego", nargs="+", default=["all"],
                        help="'all', ego-motion estimator names or package.module:Class[?key=value]")
    parser.add_argument("--dyn", nargs="+", default=["all"],
                        help="'all', dynamic corrector names or package.module:Class[?key=value]")
    parser.add_argument("--no-progress", action="store_true", help="no progress bars")


def run(args) -> int:
    from radsim import Simulator

    t_start = time.perf_counter()
    out = Path(args.out)
    out.mkdir(parents=True, exist_ok=True)
    quiet = bool(args.no_progress)

    sim = Simulator(args.scenario, seed=args.seed, frames=args.frames, lidar=True)
    frames = [sim.frame(j) for j in tqdm(range(len(sim)), desc="simulate", unit="frame", disable=quiet)]
    try:
        egos, notes = select_estimators(frames, args.ego)
        dyns, dyn_notes = CORRECTORS.select(args.dyn, **data_allows(frames))
    except ValueError as e:
        print(f"radsim demo: {e}", file=sys.stderr)
        return 2
    for note in notes + dyn_notes:
        print(f"radsim demo: {note}", file=sys.stderr)
    truth_readers = {m.name for m in egos if getattr(m, "reads_truth", False)}
    # every ego row with `none` and `dyn-oracle`; the other correctors with a few ego rows
    # (every chosen one when they were named)
    crossed = [m for m in egos if getattr(m, "name", m) in EGO_FOR_DYN] if args.ego == ["all"] else egos
    both = [d for d in dyns if d.name in BOTH]
    others = [d for d in dyns if d.name not in BOTH]

    with tqdm(total=3, desc="score", unit="step", disable=quiet) as bar:
        bar.set_postfix_str("ego-motion")
        ego_rows, per_frame, estimates = score_methods(frames, egos)
        estimates = {name: [ests] for name, ests in estimates.items()}  # one sequence
        write_csv(out / "ego_results.csv", ego_rows, SUMMARY_COLUMNS)
        bar.update()
        bar.set_postfix_str("accumulation, every estimator")
        rows = score_accumulation([frames], egos=egos, dyns=both, scans=args.scans,
                                  estimates=estimates) if both else []
        bar.update()
        bar.set_postfix_str("accumulation, every corrector")
        rows += score_accumulation([frames], egos=crossed, dyns=others, scans=args.scans,
                                   estimates=estimates) if others and crossed else []
        rows.sort(key=lambda r: (r["ego"], r["dyn"]))
        write_csv(out / "accumulation_results.csv", rows, COLUMNS)
        bar.update()

    translation_plot(frames, per_frame, out / "translation.png", hide=truth_readers)
    ref = _busiest_frame(frames, args.scans)
    bev_panels(frames, ref, args.scans, out / "bev_5scans.png")
    elapsed = time.perf_counter() - t_start
    report = _report(sim, frames, ego_rows, rows, args, ref, elapsed, truth_readers)
    (out / "report.md").write_text(report)
    print(report)
    print(f"report written to {out / 'report.md'}")
    return 0


# --- figures ---------------------------------------------------------------------------------

def translation_plot(frames, per_frame, path: Path, hide=()) -> None:
    """Per-frame forward translation of each estimator beside the exact radar motion (Fig. 2 style).

    ``hide``: methods not drawn (those that read the truth: the exact line is theirs).
    """
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    k = np.arange(1, len(frames))
    exact = [-exact_motion(a.truth, b.truth)[0, 3] for a, b in zip(frames, frames[1:])]
    fig, ax = plt.subplots(figsize=(10, 4))
    methods = sorted({r["method"] for r in per_frame} - set(hide) - {BASELINE})
    for name in methods:
        rows = [r for r in per_frame if r["method"] == name and r["tx_m"] != ""]
        ax.plot([r["frame"] for r in rows], [r["tx_m"] for r in rows], ".-", lw=1, ms=3, label=name)
    ax.plot(k, exact, "k.-", lw=2.5, label="exact (radar captures)")
    ax.set_xlabel("frame")
    ax.set_ylabel("forward translation per frame (m)")
    ax.set_title("Ego-motion between consecutive delivered radar scans (13 Hz capture, 10 Hz delivery)")
    ax.legend(ncol=4, fontsize=8)
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)


def _busiest_frame(frames, scans: int) -> int:
    """The reference frame whose last ``scans`` scans hold the most moving-object points."""
    counts = [sum(int((f.truth.radar_instance >= 0).sum()) for f in frames[max(0, j - scans + 1): j + 1])
              for j in range(len(frames))]
    return int(np.argmax(counts[scans - 1:]) + scans - 1) if len(frames) >= scans else len(frames) - 1


def bev_panels(frames, ref: int, scans: int, path: Path) -> None:
    """Three bird's-eye views of the ``scans``-scan accumulation at frame ``ref``, side by side."""
    from PIL import Image

    from radsim.render import bev_image, ego_footprint_box

    window = frames[max(0, ref - scans + 1): ref + 1]
    f_ref = window[-1]
    panels = []
    for title, ego, dyn in (("no correction", BASELINE, "none"), ("em-p", "em-p", "none"),
                            ("em-p + dyn-vkf", "em-p", "dyn-vkf")):
        motions = [e.T_cur_prev for e in run_method(ego, window)[0]]
        acc = Accumulator(scans, dyn)
        cloud = [acc.push(f, T) for f, T in zip(window, motions)][-1]
        T_radar_ego = inv_T(f_ref.truth.T_world_radar) @ f_ref.truth.T_world_ego
        img = bev_image(cloud.points[:, :3], cloud.points[:, 4], boxes=f_ref.labels,
                        ego=ego_footprint_box(T_radar_ego), extent=(-5.0, 45.0, -25.0, 25.0), size=(420, 420))
        panels.append(_caption(img, title))
    Image.fromarray(np.concatenate(panels, axis=1)).save(path)


def _caption(img: np.ndarray, text: str) -> np.ndarray:
    from PIL import Image, ImageDraw

    im = Image.fromarray(img)
    ImageDraw.Draw(im).text((8, 6), text, fill=(255, 255, 255))
    return np.asarray(im)


# --- report ---------------------------------------------------------------------------------

def _report(sim, frames, ego_rows, acc_rows, args, ref, elapsed, truth_readers=()) -> str:
    ego_sorted = sorted(ego_rows, key=lambda r: (np.nan_to_num(r["rpe_trans_median_m"], nan=np.inf)))
    best = next((r for r in ego_sorted if r["method"] not in {*truth_readers, BASELINE}), None)
    none_rows = [r for r in acc_rows if r["dyn"] == "none" and r["ego"] == "em-p"]
    dyn_rows = [r for r in acc_rows if r["ego"] == "em-p" and r["dyn"] != "none"]
    best_dyn = min(dyn_rows, key=lambda r: np.nan_to_num(r["dynamic_err_median_m"], nan=np.inf)) if dyn_rows else None
    intervals = np.diff([f.truth.radar_capture_time for f in frames]) * 1e3
    lines = [
        "# radsim demo report",
        "",
        f"Scenario `{args.scenario}`, seed {args.seed}: {len(frames)} delivered frames (10 Hz), "
        f"{len(sim.scenario.actors)} moving actors, default `vod` radar "
        f"({np.mean([len(f.radar) for f in frames]):.0f} points a scan), 64-beam lidar, noisy odometry. "
        f"Radar captured at ~13 Hz: intervals between delivered scans {sorted({int(x) for x in np.round(intervals)})} ms. "
        f"Wall time {elapsed:.0f} s.",
        "",
        "## Ego-motion, against the exact radar motion between capture times",
        "",
        markdown_table(ego_rows, SUMMARY_COLUMNS),
        "",
        (f"Best non-oracle estimator by median translation error: **{best['method']}** "
         f"({best['rpe_trans_median_m'] * 100:.1f} cm per frame). " if best is not None else "")
        + "Without exposed radar capture times every estimator that assumes 0.1 s between scans inherits "
        "the 13/10 Hz timing error (see `translation.png`).",
        "",
        "![translation](translation.png)",
        "",
        f"## {args.scans}-scan accumulation: per-point error against exact truth",
        "",
        "`static_err_median_m` / `dynamic_err_median_m`: distance of each past-scan point from where the same "
        "measurement belongs at the reference time (exact ego and object motion); `tail_fraction`: share of "
        "moving-object points outside their true box (+0.2 m).",
        "",
        markdown_table(acc_rows, TABLE_COLUMNS),
        "",
    ]
    if none_rows and best_dyn is not None:
        lines += [
            f"With `em-p` and no dynamic correction, moving-object points are off by "
            f"{none_rows[0]['dynamic_err_median_m']:.2f} m (median) and {none_rows[0]['tail_fraction'] * 100:.0f} % "
            f"fall outside their box; the best corrector here, `{best_dyn['dyn']}`, brings that to "
            f"{best_dyn['dynamic_err_median_m']:.2f} m and {best_dyn['tail_fraction'] * 100:.0f} %.",
            "",
        ]
    lines += [
        "![bev](bev_5scans.png)",
        "",
        f"Bird's-eye view of frame {ref} ({args.scans} scans, radar frame, x up): points coloured by `v_r` "
        "(blue approaching), label boxes, the ego footprint.",
        "",
    ]
    return "\n".join(lines)


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(prog="radsim demo", description=__doc__.splitlines()[0])
    add_arguments(parser)
    return run(parser.parse_args(argv))


if __name__ == "__main__":
    raise SystemExit(main())
