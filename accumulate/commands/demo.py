"""``radsim demo``: the main job on built-in defaults.

Simulates a short drive (``urban``, seed 0, 5 s: radar, lidar, odometry, labels, exact truth),
runs every ego-motion estimator and every dynamic corrector, scores them against the exact
truth, and writes a report::

    OUT/report.md                 what was run, how to read the numbers, the tables, the figures
    OUT/ego_results.csv           one row per ego-motion estimator (RPE against truth, sCD)
    OUT/accumulation_results.csv  one row per (ego, dyn) at N scans (per-point error, tails)
    OUT/translation.png           per-frame forward translation of every estimator beside the truth
    OUT/bev_Nscans.png            an N-scan accumulation: no correction / ego only / ego + dynamic

and prints a short summary. Runs in about a minute on 2 cores (``--frames`` trades time for
statistics). ``--ego`` and ``--dyn`` choose the methods (default ``all``: every registered one,
plug-ins included); they take registered names or ``package.module:Class[?key=value&...]``, as
every scoring command does. Every option is checked before the drive is simulated, and the files
are written only once everything is computed.
"""
from __future__ import annotations

import io
import time
from pathlib import Path

import numpy as np

from radsim.cli import at_least, note, progress, report_to
from radsim.datasets.vod_files import atomic_write
from radsim.errors import OptionError
from radsim.geometry import inv_T
from radsim.outputs import claim_report, record_report

from ..accumulator import Accumulator
from ..ego.oracle import exact_motion
from ..evaluation.accumulation import COLUMNS, TABLE_COLUMNS, score_accumulation
from ..evaluation.ego import BASELINE, SUMMARY_COLUMNS, run_method, score_methods
from ..evaluation.point_errors import point_errors, summarize
from ..reporting import csv_text, informative_columns, markdown_table, sorted_by
from .sources import Source, check_spec, choose_correctors, choose_estimators

EGO_FOR_DYN = ("em-p", "em-vrr", "em-oracle")  # ego rows crossed with every corrector (with --ego all)
BOTH = ("none", "dyn-oracle")  # correctors crossed with every ego row
BEV_PANELS = (("no correction", BASELINE, "none"), ("ego-motion em-p", "em-p", "none"),
              ("em-p + dyn-vkf", "em-p", "dyn-vkf"))
V_MAX = 8.0  # m/s: the colour scale of v_r_compensated in the bird's-eye view

HOW_TO_READ = """\
- **RPE** (relative pose error): for each pair of consecutive radar scans, how far an estimator's motion
  `T_cur_prev` is from the exact radar motion between the two capture times, as translation (m) and
  rotation (deg); the tables give the median over frames. It needs exact truth, so only a simulation has it.
- **sCD** (the paper's symmetric Chamfer distance, m): the previous lidar sweep's static points moved by
  the estimate, against the current sweep's. It needs no truth (so it also scores real data), but the sweeps
  are taken at the 10 Hz ticks: it rewards the tick-to-tick motion, not the radar's 13 Hz one.
- **static / dynamic error** (m): in an N-scan accumulation, the distance of each past-scan point from
  where the same measurement belongs at the newest scan (exact ego and object motion), over static-world
  points and over moving-object points; median (and 90th percentile) over points.
- **tail fraction**: the share of moving-object points from past scans that fall outside their object's
  true box grown by 0.2 m: the "tails" that stacked scans of a mover leave without correction."""


def add_arguments(parser) -> None:
    parser.add_argument("--out", type=Path, default=Path("radsim_demo"), help="report folder")
    what = parser.add_mutually_exclusive_group()
    what.add_argument("--scenario", default=None,
                      help="scenario preset: straight, urban (the default), intersection, campus, old_town")
    what.add_argument("--spec", default=None, metavar="FILE",
                      help="a spec file (.toml or .json): your own scene and sensors (docs/specs.md)")
    parser.add_argument("--seed", type=at_least(0), default=0)
    parser.add_argument("--frames", type=at_least(2), default=50, help="delivered frames (10 Hz) to simulate")
    parser.add_argument("--scans", type=at_least(1), default=5, help="accumulation horizon N")
    parser.add_argument("--ego", nargs="+", default=["all"],
                        help="'all', ego-motion estimator names or package.module:Class[?key=value]")
    parser.add_argument("--dyn", nargs="+", default=["all"],
                        help="'all', dynamic corrector names or package.module:Class[?key=value]")
    parser.add_argument("--no-progress", dest="quiet", action="store_true", help="same as --quiet")


def run(args) -> int:
    from radsim import Simulator
    from radsim.scenario.presets import PRESETS

    t_start = time.perf_counter()
    out = Path(args.out)
    if args.spec is not None:
        check_spec(args.spec)
    else:
        args.scenario = args.scenario or "urban"
        if args.scenario not in PRESETS:
            raise OptionError(f"--scenario {args.scenario}: unknown preset; choose from {', '.join(PRESETS)}")
    if args.frames < args.scans:
        raise OptionError(f"--frames {args.frames} is fewer than --scans {args.scans}: an accumulation of "
                          f"{args.scans} scans needs at least {args.scans} frames")
    bev_name = f"bev_{args.scans}scans.png"
    names = ["ego_results.csv", "accumulation_results.csv", "translation.png", bev_name, "report.md"]
    claim_report(out, names)
    simulated = Source(data=None, lidar=True, truth=True, why_no_lidar="")
    egos, notes = choose_estimators(args.ego, simulated)
    dyns, dyn_notes = choose_correctors(args.dyn, simulated)
    for line in notes + dyn_notes:
        note(args, line)

    sim = Simulator(args.spec or args.scenario, seed=args.seed, frames=args.frames, lidar=True)
    frames = [sim.frame(j) for j in progress(range(len(sim)), desc="simulate", unit="frame", quiet=args.quiet)]
    truth_readers = {m.name for m in egos if getattr(m, "reads_truth", False)}
    # every ego row with `none` and `dyn-oracle`; the other correctors with a few ego rows
    # (every chosen one when they were named)
    crossed = [m for m in egos if getattr(m, "name", m) in EGO_FOR_DYN] if args.ego == ["all"] else egos
    both = [d for d in dyns if d.name in BOTH]
    others = [d for d in dyns if d.name not in BOTH]

    with progress(desc="score ego-motion", unit="frame", quiet=args.quiet) as bar:
        ego_rows, per_frame, estimates = score_methods(frames, egos, progress=report_to(bar))
    estimates = {name: [ests] for name, ests in estimates.items()}  # one sequence
    with progress(desc="score accumulation", unit="row", quiet=args.quiet) as bar:
        rows = score_accumulation([frames], egos=egos, dyns=both, scans=args.scans, estimates=estimates,
                                  progress=report_to(bar)) if both else []
        rows += score_accumulation([frames], egos=crossed, dyns=others, scans=args.scans, estimates=estimates,
                                   progress=report_to(bar)) if others and crossed else []
    rows.sort(key=lambda r: (r["ego"], r["dyn"]))

    ref = _busiest_frame(frames, args.scans)
    files = {
        "ego_results.csv": csv_text(ego_rows, SUMMARY_COLUMNS),
        "accumulation_results.csv": csv_text(rows, COLUMNS),
        "translation.png": translation_plot(frames, per_frame, hide=truth_readers),
        bev_name: bev_panels(frames, ref, args.scans),
    }
    elapsed = time.perf_counter() - t_start
    summary = Summary.of(ego_rows, rows, truth_readers)
    files["report.md"] = _report(sim, frames, ego_rows, rows, args, ref, elapsed, summary, bev_name)
    record_report(out, files)
    for name, data in files.items():  # everything computed: now the files, each atomically
        atomic_write(out / name, data)
    print(summary.text(args, len(frames), elapsed))
    print(f"wrote {out / 'report.md'} (the full tables, how to read them, the figures) and "
          f"{', '.join(n for n in files if n != 'report.md')} in {out}")
    return 0


# --- what the tables say ---------------------------------------------------------------------

class Summary:
    """The few numbers the report and the stdout summary lead with."""

    def __init__(self, best_ego, oracle_ego, none_row, best_dyn, oracle_dyn):
        self.best_ego, self.oracle_ego = best_ego, oracle_ego
        self.none_row, self.best_dyn, self.oracle_dyn = none_row, best_dyn, oracle_dyn

    @classmethod
    def of(cls, ego_rows, acc_rows, truth_readers):
        ranked = sorted_by(ego_rows, "rpe_trans_median_m")
        best_ego = next((r for r in ranked if r["method"] not in {*truth_readers, BASELINE}), None)
        oracle_ego = next((r for r in ranked if r["method"] in truth_readers), None)
        with_emp = [r for r in acc_rows if r["ego"] == "em-p"]
        none_row = next((r for r in with_emp if r["dyn"] == "none"), None)
        estimated = [r for r in with_emp if r["dyn"] not in ("none", "dyn-oracle")]
        best_dyn = (sorted_by(estimated, "dynamic_err_median_m") or [None])[0]
        oracle_dyn = next((r for r in with_emp if r["dyn"] == "dyn-oracle"), None)
        return cls(best_ego, oracle_ego, none_row, best_dyn, oracle_dyn)

    @staticmethod
    def _acc(r) -> str:
        return f"{r['dynamic_err_median_m']:.2f} m, {r['tail_fraction'] * 100:.0f} % outside their box"

    def ego_sentence(self) -> str:
        parts = []
        if self.best_ego is not None:
            parts.append(f"best estimator **{self.best_ego['method']}**, "
                         f"{self.best_ego['rpe_trans_median_m'] * 100:.1f} cm per frame (median RPE)")
        if self.oracle_ego is not None:
            parts.append(f"the oracle **{self.oracle_ego['method']}** (reads the truth, the upper bound) "
                         f"{self.oracle_ego['rpe_trans_median_m'] * 100:.1f} cm")
        return "; ".join(parts)

    def accumulation_sentence(self) -> str:
        if self.none_row is None:
            return ""
        text = f"moving-object points with em-p and no correction: {self._acc(self.none_row)}"
        if self.best_dyn is not None:
            text += f"; best estimated corrector **{self.best_dyn['dyn']}**: {self._acc(self.best_dyn)}"
        if self.oracle_dyn is not None:
            text += f"; the oracle **dyn-oracle** (exact object motion): {self._acc(self.oracle_dyn)}"
        return text

    def text(self, args, n_frames: int, elapsed: float) -> str:
        lines = [f"radsim demo: {args.spec or args.scenario}, seed {args.seed}, {n_frames} frames, {args.scans}-scan "
                 f"accumulation ({elapsed:.0f} s)"]
        if self.ego_sentence():
            lines.append("  ego-motion: " + self.ego_sentence().replace("**", ""))
        if self.accumulation_sentence():
            lines.append("  accumulation: " + self.accumulation_sentence().replace("**", ""))
        return "\n".join(lines)


def _table(rows, columns) -> str:
    kept, constant = informative_columns(rows, columns)
    text = markdown_table(rows, kept)
    if constant:
        text += "\n\nEvery row: " + ", ".join(f"`{c}` = {v}" for c, v in constant.items()) + "."
    return text


def _report(sim, frames, ego_rows, acc_rows, args, ref, elapsed, summary: Summary, bev_name: str) -> str:
    intervals = np.diff([f.truth.radar_capture_time for f in frames]) * 1e3
    ego_sorted = sorted_by(ego_rows, "rpe_trans_median_m", "scd_mean_m")
    acc_sorted = sorted_by(acc_rows, "dynamic_err_median_m", "static_err_median_m")
    what = f"Spec `{args.spec}` (scenario `{sim.scenario.name}`)" if args.spec else f"Scenario `{args.scenario}`"
    radar = "the spec's" if args.spec else "default `vod`"
    lines = [
        "# radsim demo report",
        "",
        f"{what}, seed {args.seed}: {len(frames)} delivered frames (10 Hz), "
        f"{len(sim.scenario.actors)} moving actors, {radar} radar "
        f"({np.mean([len(f.radar) for f in frames]):.0f} points a scan), 64-beam lidar, noisy odometry. "
        f"Radar captured at ~13 Hz: intervals between delivered scans {sorted({int(x) for x in np.round(intervals)})} ms. "
        f"Wall time {elapsed:.0f} s.",
        "",
        "## How to read the numbers",
        "",
        HOW_TO_READ,
        "",
        "## Ego-motion, against the exact radar motion between capture times",
        "",
        f"Sorted by median translation error; {summary.ego_sentence()}. Without exposed radar capture times "
        "every estimator that assumes 0.1 s between scans inherits the 13.33/10 Hz timing error "
        "(`translation.png`). `no-correction` (identity motion) is the baseline.",
        "",
        _table(ego_sorted, SUMMARY_COLUMNS),
        "",
        "![translation](translation.png)",
        "",
        f"## {args.scans}-scan accumulation: per-point error against exact truth",
        "",
        "Sorted by the moving-object error. "
        + (summary.accumulation_sentence()[0].upper() + summary.accumulation_sentence()[1:] + "."
           if summary.accumulation_sentence() else ""),
        "",
        _table(acc_sorted, TABLE_COLUMNS),
        "",
        f"![bev]({bev_name})",
        "",
        f"Bird's-eye view of frame {ref} ({args.scans} scans stacked in the newest scan's radar frame, x forward "
        "up): the frame with the most moving-object points. Points are coloured by `v_r_compensated` (the radial "
        "velocity with the ego's removed: the static world is grey, movers blue when approaching, red when "
        "receding); boxes are the labels at the newest scan, by class. Without correction the static world "
        "smears along the drive; with the ego-motion it is sharp but movers leave tails behind their boxes; the "
        "dynamic correction pulls them in.",
        "",
    ]
    return "\n".join(lines)


# --- figures ---------------------------------------------------------------------------------

def _png(fig) -> bytes:
    import matplotlib.pyplot as plt

    buf = io.BytesIO()
    fig.savefig(buf, format="png", dpi=110)
    plt.close(fig)
    return buf.getvalue()


def translation_plot(frames, per_frame, hide=()) -> bytes:
    """PNG: per-frame forward translation of each estimator beside the exact radar motion (Fig. 2 style).

    ``hide``: methods not drawn (those that read the truth: the exact line is theirs).
    """
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    k = np.arange(1, len(frames))
    exact = [-exact_motion(a.truth, b.truth)[0, 3] for a, b in zip(frames, frames[1:])]
    fig, ax = plt.subplots(figsize=(11, 4.2))
    methods = sorted({r["method"] for r in per_frame} - set(hide) - {BASELINE})
    for name in methods:
        rows = [r for r in per_frame if r["method"] == name and r["tx_m"] != ""]
        ax.plot([r["frame"] for r in rows], [r["tx_m"] for r in rows], ".-", lw=1, ms=3, label=name)
    ax.plot(k, exact, "k.-", lw=2.5, label="exact (radar captures)")
    ax.set_xlabel("frame (10 Hz)")
    ax.set_ylabel("forward translation per frame (m)")
    ax.set_title("Ego-motion between consecutive delivered radar scans (13 Hz capture, 10 Hz delivery)")
    ax.grid(alpha=0.3)
    ax.legend(loc="center left", bbox_to_anchor=(1.01, 0.5), fontsize=8, frameon=False)
    fig.tight_layout()
    return _png(fig)


def _busiest_frame(frames, scans: int) -> int:
    """The reference frame whose last ``scans`` scans hold the most moving-object points."""
    counts = [sum(int((f.truth.radar_instance >= 0).sum()) for f in frames[max(0, j - scans + 1): j + 1])
              for j in range(len(frames))]
    return int(np.argmax(counts[scans - 1:]) + scans - 1) if len(frames) >= scans else len(frames) - 1


def bev_panels(frames, ref: int, scans: int) -> bytes:
    """PNG: three bird's-eye views of the ``scans``-scan accumulation at frame ``ref``, side by side."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    from radsim.render import class_legend_handles, ego_footprint_box, plot_bev

    window = frames[max(0, ref - scans + 1): ref + 1]
    lookup = {(f.sequence, f.index): f for f in window}
    f_ref = window[-1]
    T_radar_ego = inv_T(f_ref.truth.T_world_radar) @ f_ref.truth.T_world_ego
    ego = ego_footprint_box(T_radar_ego)
    fig, axes = plt.subplots(1, len(BEV_PANELS), figsize=(5.2 * len(BEV_PANELS) + 1.4, 6.0), sharey=True)
    for ax, (title, est, dyn) in zip(axes, BEV_PANELS):
        motions = [e.T_cur_prev for e in run_method(est, window)[0]]
        acc = Accumulator(scans, dyn)
        cloud = [acc.push(f, T) for f, T in zip(window, motions)][-1]
        dots = plot_bev(ax, cloud.points[:, :3], cloud.points[:, 5], boxes=f_ref.labels, ego=ego,
                        extent=(-5.0, 45.0, -25.0, 25.0), v_max=V_MAX, point_size=6.0)
        err = summarize(point_errors(cloud, lookup))
        ax.set_title(f"{title}\nmoving points: {err['dynamic_err_median_m']:.2f} m median error, "
                     f"{err['tail_fraction'] * 100:.0f} % outside their box", fontsize=10)
    for ax in axes[1:]:
        ax.set_ylabel("")
    bar = fig.colorbar(dots, ax=list(axes), fraction=0.025, pad=0.02, extend="both")
    bar.set_label("v_r_compensated (m/s): 0 static, < 0 approaching, > 0 receding")
    fig.legend(handles=class_legend_handles(), loc="lower center", ncol=5, frameon=False, fontsize=9)
    fig.suptitle(f"{scans}-scan accumulation at frame {ref}, newest scan's radar frame")
    fig.subplots_adjust(left=0.05, right=0.88, bottom=0.16, top=0.86, wspace=0.08)
    return _png(fig)
