"""Fig. 2 of the paper, explained: per-frame longitudinal translation of every ego-motion method
on ``straight`` at 15 km/h, beside the exact radar motion, for each timing model.

Writes ``benchmarks/results/fig2_<model>.png`` per timing model and ``benchmarks/results/fig2.md``
(amplitude and dominant period of each series, which radar rate reproduces the paper's pattern
best, and the rank correlation of sCD with the exact error over scenarios and seeds).
Usage: ``python benchmarks/fig2_translation.py [--frames 40] [--rate-frames 89]``.

The paper's own Fig. 2 series are read from the pgfplots tables in ``../shared/reference/paper.tex``
(where that file exists) to compare periods, autocorrelations and amplitudes with the simulated ones.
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
PAPER_TEX = Path(__file__).resolve().parents[2] / "shared" / "reference" / "paper.tex"
# radar rates compared (Hz): VoD's nominal ~13 Hz, a 75 ms cycle (8 captures per 6 ticks, 4 per 3)
# and 7 captures per 6 ticks
RATES = {"13": 13.0, "13.33": 40.0 / 3.0, "11.67": 70.0 / 6.0}
PAPER_NAMES = {"EM-P": "em-p", "EM-G-Lidar": "em-g-lidar", "EM-mG-Lidar": "em-mg-lidar", "EM-G-Radar": "em-g-radar",
               "EM-$v_{rr}$": "em-vrr"}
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


def paper_series(path: Path = PAPER_TEX) -> dict[str, np.ndarray]:
    """The paper's Fig. 2 series (upper panel and EM-vrr), method name -> per-frame translation (m)."""
    import re

    if not path.exists():
        return {}
    lines = path.read_text().splitlines()
    out, i = {}, 0
    while i < len(lines):
        if lines[i].strip().startswith("table {%"):
            j, pts = i + 1, []
            while not lines[j].strip().startswith("};"):
                f = lines[j].split()
                if len(f) == 2:
                    pts.append(float(f[1]))
                j += 1
            k = j
            while "addlegendentry" not in lines[k]:
                k += 1
            name = re.search(r"addlegendentry\{(.*)\}", lines[k]).group(1)
            if name in PAPER_NAMES and PAPER_NAMES[name] not in out:
                out[PAPER_NAMES[name]] = np.array(pts)
            i = j
        i += 1
    return out


def autocorrelation(x: np.ndarray, lag: int) -> float:
    x = np.asarray(x, float) - np.mean(x)
    if np.std(x) < 1e-4 or lag >= len(x) - 2:
        return float("nan")
    return float(np.corrcoef(x[:-lag], x[lag:])[0, 1])


def best_cross_correlation(x: np.ndarray, y: np.ndarray) -> float:
    """Largest normalised correlation of two series over relative shifts of up to 12 frames (their
    phases are arbitrary), on the overlapping frames."""
    best = float("nan")
    for lag in range(-12, 13):
        a, b = (x[lag:], y) if lag >= 0 else (x, y[-lag:])
        n = min(len(a), len(b))
        if n < 20 or np.std(a[:n]) < 1e-4 or np.std(b[:n]) < 1e-4:
            continue
        c = float(np.corrcoef(a[:n], b[:n])[0, 1])
        best = c if not np.isfinite(best) or c > best else best
    return best


def best_phase(radar_hz: float, lidar_hz: float = 10.0) -> float:
    """0 where phase 0 keeps every tick within VoD's 40 ms of a capture, else the phase (a multiple
    of 1/48 period) with the smallest worst offset: at 11.67 Hz phase 0 puts some ticks 42.9 ms
    from any capture, a twelfth of a period (7.1 ms) brings the worst to 35.7 ms."""
    from radsim.sensors.timing import worst_case_offset

    if worst_case_offset(radar_hz, lidar_hz, 0.0) <= 0.04:
        return 0.0
    phases = np.arange(48) / 48 / radar_hz
    worst = [worst_case_offset(radar_hz, lidar_hz, p) for p in phases]
    return float(phases[int(np.argmin(np.round(worst, 12)))])


def rate_comparison(frames: int) -> list[str]:
    """Fig. 2 at each radar rate of RATES, beside the paper's own series: which methods oscillate,
    with which period (FFT and autocorrelation at 3 and 6 frames) and amplitude (std)."""
    paper = paper_series()
    methods = ["em-p", "em-g-lidar", "em-mg-lidar", "em-g-radar", "em-vrr", "em-oracle"]
    out = ["## Which radar rate reproduces the paper's pattern?", ""]
    if paper:
        out += [f"The paper's series (Fig. 2, {len(paper['em-p'])} frames, read from `paper.tex`): std, dominant "
                "FFT period, autocorrelation at lags 3 and 6 frames.", "",
                "| method | std (m) | period (frames) | autocorr lag 3 | autocorr lag 6 |", "|---|---|---|---|---|"]
        for m in methods[:-1]:
            x = paper[m]
            out.append(f"| paper {m} | {x.std():.3f} | {dominant_period(x):.2f} | {autocorrelation(x, 3):.2f} | "
                       f"{autocorrelation(x, 6):.2f} |")
        out.append("")
    out += [f"Simulated: `straight`, 15 km/h, seed 0, {frames} frames, per radar rate (phase "
            f"{', '.join(f'{best_phase(hz) * 1e3:.1f} ms' for hz in RATES.values())}: the smallest worst "
            f"tick-to-capture offset, within VoD's 40 ms) and timing model; "
            "xcorr = the best correlation with the paper's series of the same method over shifts of up to 12 "
            "frames (1 = the same pattern).", "",
            "| rate (Hz) | spacing repeats every | timing model | method | std (m) | period (frames) | autocorr lag 3 | "
            "autocorr lag 6 | xcorr with paper |", "|---|---|---|---|---|---|---|---|---|"]
    summary = {}
    for label, hz in RATES.items():
        for model in ("vod", "poses-at-radar"):
            timing = dict(TIMING_MODELS[model], radar_rate_hz=hz, radar_phase_s=best_phase(hz), tolerance_s=0.04)
            sim = Simulator("straight", seed=0, frames=frames, speed_kmh=15.0, timing=timing)
            fr = [sim.frame(i) for i in range(len(sim))]
            _, per_frame, _ = score_methods(fr, methods, chamfer=False)
            for m in methods:
                x = series(per_frame, m)
                xc = best_cross_correlation(x, paper[m]) if m in paper else float("nan")
                summary[(label, model, m)] = (x.std(), dominant_period(x), xc)
                out.append(f"| {label} | {pattern_period(hz)} frames | `{model}` | {m} | {x.std():.3f} | "
                           f"{dominant_period(x):.2f} | {autocorrelation(x, 3):.2f} | {autocorrelation(x, 6):.2f} | "
                           f"{xc:.2f} |")
    out.append("")
    if paper:
        score = {label: np.mean([summary[(label, "poses-at-radar", "em-p")][2], summary[(label, "vod", "em-g-radar")][2]])
                 for label in RATES}
        best = max(score, key=score.get)
        out += [f"Verdict: the radar-timed series (EM-P with poses at the capture, EM-G-Radar, the exact motion) "
                f"match the paper's best at {best} Hz (mean xcorr of EM-P and EM-G-Radar with the paper's: "
                + ", ".join(f"{k} Hz {v:.2f}" for k, v in score.items())
                + f"). The paper's EM-P has its dominant period at {dominant_period(paper['em-p']):.2f} frames and "
                f"equal autocorrelation at 3 and 6 frames ({autocorrelation(paper['em-p'], 3):.2f}, "
                f"{autocorrelation(paper['em-p'], 6):.2f}): a 3-frame repeat, which of these rates only 13.33 Hz has "
                f"(4 captures per 3 ticks, scans 75 / 150 / 75 ms apart); 13 Hz repeats every 10 frames (dominant "
                f"period 3.3), 11.67 Hz every 6 with no 3-frame component (lag-3 autocorrelation negative), and "
                f"11.67 Hz also needs a phase to keep VoD's 40 ms attachment rule. The amplitude of the paper's EM-P "
                f"(std {paper['em-p'].std():.3f} m) is two thirds of the exact motion's "
                f"({summary[(best, 'vod', 'em-oracle')][0]:.3f} m). No rate makes EM-G-Lidar oscillate (the lidar "
                f"sweeps are 100 ms apart whatever the radar does); the paper's EM-G-Lidar repeats every 6 frames "
                f"(autocorrelation {autocorrelation(paper['em-g-lidar'], 6):.2f} at lag 6), with a 2-frame component "
                f"no radar rate explains: lidar timing error, as the `lidar-jitter` model above.", ""]
    return out, summary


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
    from radsim.sensors.timing import TimingConfig

    hz = TimingConfig().radar_rate_hz
    p = pattern_period(hz)
    out += ["", f"Oscillation = std of the per-frame forward translation above {osc} m. The exact radar motion "
            f"always oscillates under VoD timing: delivered scans are one or two radar periods apart "
            f"({1e3 / hz:.0f} or {2e3 / hz:.0f} ms at the default {hz:.2f} Hz, a spacing that repeats every {p} "
            f"frames). EM-P oscillates like the exact motion only when the poses are sampled at the radar capture "
            f"(`poses-at-radar`, or odometry at 100 Hz taken nearest the capture); with poses at the delivery tick "
            f"(VoD's documented behaviour) it is smooth and off by the timing error. With the other models the lidar "
            f"sweeps are exactly 100 ms apart, so EM-G-Lidar stays smooth unless the radar stamps are exposed and its "
            f"motion is retimed to the capture interval: its oscillation in the paper needs timing error between the "
            f"lidar sweeps themselves (a constant `lidar_timestamp_error_s` does not make one); `lidar-jitter` adds "
            f"that (15 ms random error of each sweep's instant, poses taken at the sweeps) and gives the paper's "
            f"pattern, without its strict periodicity. Which radar rate gives the paper's period: the next section.", ""]
    return out


def main() -> int:
    ap = argparse.ArgumentParser()
    ap.add_argument("--frames", type=int, default=40)
    ap.add_argument("--corr-frames", type=int, default=10)
    ap.add_argument("--rate-frames", type=int, default=89, help="frames per run of the radar-rate comparison "
                    "(89, as the paper's Fig. 2)")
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
    rate_lines, _ = rate_comparison(args.rate_frames)
    lines += rate_lines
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
