"""Fig. 2 of the paper, explained: per-frame longitudinal translation of every ego-motion method
on ``straight`` at 15 km/h, beside the exact radar motion, for each timing model.

Writes ``benchmarks/results/fig2_<model>.png`` per timing model and ``benchmarks/results/fig2.md``
(amplitude and dominant period of each series, and the rank correlation of sCD with the exact
error over scenarios and seeds).  Usage: ``python benchmarks/fig2_translation.py [--frames 40]``.
"""
from __future__ import annotations

import argparse
import time
from pathlib import Path

import numpy as np
from scipy.stats import spearmanr

from accumulate import make_estimator
from accumulate.evaluation.ego import score_methods
from radsim.simulator import Simulator

RESULTS = Path(__file__).resolve().parent / "results"
METHODS = ["em-p", "em-g-lidar", "em-mg-lidar", "em-g-radar", "em-vrr", "em-kf", "em-oracle"]
TIMING_MODELS = {
    # VoD: poses and lidar at the 10 Hz tick, radar scan = nearest 13 Hz capture (within 40 ms)
    "vod": {},
    # an ideal pipeline: poses sampled at the radar capture instant
    "poses-at-radar": {"pose_timing": "radar"},
    # a 100 Hz odometry unit, sample nearest the radar capture, phase 5 ms
    "odometry-100hz-radar": {"pose_timing": "odometry", "odometry_reference": "radar", "odometry_phase_s": 0.005},
    # the radar's own stamps exposed to the methods (not available in VoD)
    "stamps-exposed": {"expose_radar_timestamp": True},
    # lidar sweeps off their 10 Hz stamps by a random 15 ms (clock sync), poses taken at the sweeps
    "lidar-jitter": {"lidar_jitter_s": 0.015, "pose_timing": "lidar"},
}


def dominant_period(x: np.ndarray) -> float:
    """Period (frames) of the strongest non-zero frequency of a series (inf for a flat one)."""
    x = np.asarray(x, float) - np.mean(x)
    if np.std(x) < 1e-4:
        return float("inf")
    spec = np.abs(np.fft.rfft(x))
    k = 1 + int(np.argmax(spec[1:]))
    return len(x) / k


def series(per_frame, method, key="tx_m"):
    return np.array([r[key] for r in per_frame if r["method"] == method and r[key] != ""], float)


def plot(model, per_frame, path):
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, ax = plt.subplots(figsize=(9, 4))
    for m in METHODS:
        frames = [r["frame"] for r in per_frame if r["method"] == m and r["tx_m"] != ""]
        exact = make_estimator(m).reads_truth  # the oracle's line is the exact motion
        style = dict(color="k", lw=2.5, label="exact (radar captures)") if exact else dict(lw=1.2, label=m)
        ax.plot(frames, series(per_frame, m), marker=".", **style)
    ax.set_xlabel("frame")
    ax.set_ylabel("longitudinal translation per frame (m)")
    ax.set_title(f"straight, 15 km/h, timing model '{model}'")
    ax.set_ylim(0.0, 0.9)
    ax.legend(ncol=4, fontsize=8, loc="upper center")
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)


def rank_correlation(scenarios=("straight", "urban"), seeds=(0, 1), frames=10):
    """Spearman correlation between methods' mean sCD and mean exact translation error, per run."""
    rows = []
    for sc in scenarios:
        for seed in seeds:
            sim = Simulator(sc, seed=seed, frames=frames)
            fr = [sim.frame(i) for i in range(len(sim))]
            estimators = [m for m in METHODS if not make_estimator(m).reads_truth] + ["em-so", "em-vrr-angle"]
            summary, _, _ = score_methods(fr, estimators)
            ok = [s for s in summary if np.isfinite(s["scd_mean_m"]) and np.isfinite(s["rpe_trans_mean_m"])]
            rho, _ = spearmanr([s["scd_mean_m"] for s in ok], [s["rpe_trans_mean_m"] for s in ok])
            best_scd = min(ok, key=lambda s: s["scd_mean_m"])["method"]
            best_rpe = min(ok, key=lambda s: s["rpe_trans_mean_m"])["method"]
            rows.append((sc, seed, len(ok), rho, best_scd, best_rpe))
    return rows


def pattern_period(radar_hz: float, lidar_hz: float = 10.0, n: int = 80) -> int:
    """Smallest p (frames) with capture_interval[k + p] == capture_interval[k]: the exact repeat of
    the delivered scans' spacing for a (radar, lidar) rate pair."""
    from radsim.sensors.timing import Clock, TimingConfig

    cfg = TimingConfig(radar_rate_hz=radar_hz, lidar_rate_hz=lidar_hz, tolerance_s=0.5 / radar_hz + 1e-9)
    dt = np.round(Clock(cfg).capture_intervals(n), 6)
    return next(p for p in range(1, n // 2) if np.array_equal(dt[p:], dt[:-p]))


def findings(stats: dict) -> list[str]:
    """Which timing model shows the paper's Fig. 2 pattern (oscillating EM-P and EM-G-Lidar,
    smooth EM-vrr and EM-mG-Lidar), read off the std of each method's per-frame translation."""
    osc = 0.05  # m: a std above this is an oscillation (the exact motion's is ~0.15 m at 15 km/h)
    out = ["## Which timing model explains the paper's Fig. 2?", "",
           "| timing model | em-p | em-g-lidar | em-vrr | em-mg-lidar | paper's pattern |", "|---|---|---|---|---|---|"]
    for model, st in stats.items():
        kind = {m: ("oscillates" if st[m] > osc else "smooth") for m in ("em-p", "em-g-lidar", "em-vrr", "em-mg-lidar")}
        paper = (kind["em-p"], kind["em-g-lidar"], kind["em-vrr"], kind["em-mg-lidar"]) == \
            ("oscillates", "oscillates", "smooth", "smooth")
        partial = kind["em-p"] == "oscillates" and kind["em-vrr"] == "smooth" and kind["em-mg-lidar"] == "smooth"
        verdict = "yes" if paper else ("EM-P, EM-vrr and EM-mG yes; EM-G-Lidar no" if partial else "no")
        out.append(f"| `{model}` | {kind['em-p']} | {kind['em-g-lidar']} | {kind['em-vrr']} | {kind['em-mg-lidar']} | {verdict} |")
    p13, p1167 = pattern_period(13.0), pattern_period(70.0 / 6.0)
    out += ["", f"Oscillation = std of the per-frame forward translation above {osc} m. The exact radar motion "
            f"always oscillates under VoD timing: delivered scans are 77 or 154 ms apart. Its spacing repeats "
            f"exactly every {p13} frames at 13 Hz / 10 Hz (13 captures per 10 ticks: 3 double gaps per {p13} "
            f"frames, dominant period 10/3 frames). EM-P oscillates like the exact motion only when the poses are "
            f"sampled at the radar capture (`poses-at-radar`, or odometry at 100 Hz taken nearest the capture); "
            f"with poses at the delivery tick (VoD's documented behaviour) it is smooth and off by the timing "
            f"error. With the other models the lidar sweeps are exactly 100 ms apart, so EM-G-Lidar stays smooth unless the "
            f"radar stamps are exposed and its motion is retimed to the capture interval: its oscillation in the "
            f"paper needs timing error between the lidar sweeps themselves (a constant "
            f"`lidar_timestamp_error_s` does not make one); `lidar-jitter` adds that (15 ms random error of each "
            f"sweep's instant, poses taken at the sweeps) and gives the paper's pattern, without its strict "
            f"periodicity. A {6}-frame period, as in the paper, does not follow from 13 Hz: "
            f"the spacing repeats every {pattern_period(70.0 / 6.0)} frames for a radar at 11.67 Hz "
            f"(7 captures per 6 ticks), every {p13} at 13 Hz.", ""]
    assert p1167 == 6
    return out


def main() -> int:
    ap = argparse.ArgumentParser()
    ap.add_argument("--frames", type=int, default=40)
    ap.add_argument("--corr-frames", type=int, default=10)
    args = ap.parse_args()
    RESULTS.mkdir(parents=True, exist_ok=True)
    lines = ["# Fig. 2 reproduced: per-frame longitudinal translation on `straight`, 15 km/h", "",
             f"`python benchmarks/fig2_translation.py --frames {args.frames}`; {args.frames} frames, seed 0, "
             "VoD-like radar, default lidar and odometry noise. Per method: mean, std (oscillation) and "
             "dominant period (frames) of the per-frame forward translation; RPE = mean exact translation error.", ""]
    t0 = time.time()
    stats = {}
    for model, timing in TIMING_MODELS.items():
        sim = Simulator("straight", seed=0, frames=args.frames, speed_kmh=15.0, timing=timing)
        fr = [sim.frame(i) for i in range(len(sim))]
        _, per_frame, _ = score_methods(fr, METHODS, chamfer=False)
        plot(model, per_frame, RESULTS / f"fig2_{model}.png")
        dts = np.diff([f.truth.radar_capture_time for f in fr])
        lines += [f"## timing model `{model}` ({timing or 'VoD defaults'})", "",
                  f"![fig2 {model}](fig2_{model}.png)", "",
                  f"radar scan intervals (ms): {', '.join(f'{1e3 * d:.0f}' for d in dts[:12])}, ...", "",
                  "| method | mean (m) | std (m) | period (frames) | RPE mean (m) |", "|---|---|---|---|---|"]
        for m in METHODS:
            x = series(per_frame, m)
            e = series(per_frame, m, "rpe_trans_m")
            lines.append(f"| {m} | {x.mean():.3f} | {x.std():.3f} | {dominant_period(x):.1f} | {e.mean():.3f} |")
            stats.setdefault(model, {})[m] = float(x.std())
        lines.append("")
    lines += findings(stats)
    corr = rank_correlation(frames=args.corr_frames)
    lines += ["## Does sCD rank the methods as the exact error does?", "",
              f"Spearman rank correlation between mean sCD and mean exact translation error over the methods "
              f"({args.corr_frames} frames per run, VoD timing):", "",
              "| scenario | seed | methods | Spearman rho | best by sCD | best by exact error |", "|---|---|---|---|---|---|"]
    lines += [f"| {sc} | {seed} | {n} | {rho:.2f} | {bs} | {br} |" for sc, seed, n, rho, bs, br in corr]
    lines += ["", f"mean rho: {np.mean([c[3] for c in corr]):.2f}; run time {time.time() - t0:.0f} s", ""]
    (RESULTS / "fig2.md").write_text("\n".join(lines))
    print("\n".join(lines))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
