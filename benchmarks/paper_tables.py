"""The paper's Tables 1-3 on a fixed synthetic benchmark, scored against exact truth.

    python benchmarks/paper_tables.py [--frames 60] [--seeds 0 1] [--scenarios urban intersection] [--out DIR]

The paper scores every method by detection mAP on VoD, where no ground-truth motion exists. Here
the simulator knows the exact motion of the ego vehicle and of every object, so each table gets
exact errors instead:

- Table 1, ego-motion: sCD on static lidar points (the paper's metric), relative pose error
  against the exact radar motion between captures, and the accumulation error of 5 scans
  without dynamic correction (static and dynamic point error medians, tail fraction).
- Table 2, horizons 1/3/5/8/10 with ``em-p``, without and with ``dyn-gt``, and the
  ``em-oracle + dyn-oracle`` rows (the bound).
- Table 3, dynamic correctors at 5 scans, with ``em-p`` and with ``em-oracle``.

Detection mAP columns are left out: the detector is not part of this benchmark yet.

Writes ``OUT/paper_tables.md`` (benchmark definition, machine, timing, the tables, what they
show) and ``OUT/paper_table{1,2,3}.csv``, and prints the markdown. Same configuration, same
numbers: the simulation is seeded, the benchmark's seed list is fixed.
"""
from __future__ import annotations

import argparse
import dataclasses
import os
import platform
import sys
import time
from pathlib import Path

import numpy as np
from scipy.stats import spearmanr

from accumulate import make_estimator
from accumulate.accumulator import accumulate_sequence, ego_motions
from accumulate.evaluation.accumulation import score_accumulation
from accumulate.evaluation.ego import BASELINE, score_methods
from accumulate.evaluation.point_errors import point_errors
from accumulate.reporting import markdown_table, write_csv
from radsim.frame import Frame

sys.path.insert(0, str(Path(__file__).resolve().parent))  # sibling helpers also when loaded by path
from machine import cpu_model, load_average  # noqa: E402
from radsim.sensors.timing import TimingConfig, worst_case_offset
from radsim.simulator import Simulator

RESULTS = Path(__file__).resolve().parent / "results"

# --------------------------------------------------------------------------------------------
# the benchmark
# --------------------------------------------------------------------------------------------
CONFIG = {
    "scenarios": ["urban", "intersection"],
    "seeds": [0, 1],
    "frames": 60,  # per sequence (6 s at 10 Hz)
    "radar": "vod",  # radar preset
    "lidar": True,  # needed by em-g-lidar / em-mg-lidar and by sCD
    "ego_methods": ["em-p", "em-g-lidar", "em-mg-lidar", "em-g-radar", "em-vrr", "em-vrr-angle",
                    "em-so", "em-kf", "em-dicp", "em-pcac", "em-oracle"],  # em-dicp: ours, not in the paper
    "scans": 5,  # Tables 1 and 3
    "horizons": [1, 3, 5, 8, 10],  # Table 2
    "table2_dyn": ["none", "dyn-gt"],  # with em-p
    "table3_dyn": ["none", "dyn-gt", "dyn-vrr", "dyn-vkf", "dyn-pcac", "dyn-oracle"],
    "table3_ego": ["em-p", "em-oracle"],
    "stamps_diagnostic": True,  # em-p again with the radar's capture stamps exposed
}

EXPOSED = "em-p (stamps exposed)"
LEARNED = ("the shipped checkpoint, trained with exact supervision on other seeds of the same two scenarios "
           "(`benchmarks/train_pcac.py`; [pcac.md](pcac.md) has its variants and metrics)")
ORACLE = ("em-oracle", "dyn-oracle")
T1_COLUMNS = ("method", "estimated", "frames", "scd_mean_m", "rpe_trans_median_m", "rpe_trans_mean_m",
              "rpe_rot_median_deg", "rpe_rot_mean_deg", "static_err_median_m", "dynamic_err_median_m",
              "tail_fraction", "ego_ms_per_frame")
ACC_COLUMNS = ("ego", "dyn", "scans", "static_err_median_m", "static_err_p90_m", "dynamic_err_median_m",
               "dynamic_err_p90_m", "tail_fraction", "dynamic_points", "labelled_share", "tail_labelled",
               "tail_unlabelled", "ms_per_frame")


def log(msg: str) -> None:
    print(msg, file=sys.stderr, flush=True)


# --------------------------------------------------------------------------------------------
# data
# --------------------------------------------------------------------------------------------
def simulate(config) -> tuple[list[list[Frame]], list[dict]]:
    """One sequence per (scenario, seed), each renumbered to its own ``sequence`` id.

    The simulator is called as ``radsim score-ego --scenario S --seed K`` would (sequence 0); the
    id is rewritten afterwards so that the pooled scoring never confuses two sequences' frames.
    """
    seqs, info = [], []
    for scenario in config["scenarios"]:
        for seed in config["seeds"]:
            t0 = time.perf_counter()
            sim = Simulator(scenario, seed=seed, frames=config["frames"], lidar=config["lidar"], radar=config["radar"])
            k = len(seqs)
            frames = [renumber(sim.frame(j), k) for j in range(len(sim))]
            dt = time.perf_counter() - t0
            seqs.append(frames)
            info.append({"sequence": k, "scenario": scenario, "seed": seed, "frames": len(frames),
                         "radar_points": int(np.mean([len(f.observation.radar) for f in frames])),
                         "sim_s": dt})
            log(f"simulated {scenario} seed {seed}: {len(frames)} frames in {dt:.1f} s")
    return seqs, info


def renumber(frame: Frame, sequence: int) -> Frame:
    return Frame(dataclasses.replace(frame.observation, sequence=sequence), frame.truth)


def with_capture_stamps(frames: list[Frame]) -> list[Frame]:
    """The same frames with the radar's capture stamp exposed (what ``expose_radar_timestamp`` gives)."""
    return [Frame(dataclasses.replace(f.observation, radar_timestamp=f.truth.radar_capture_time), f.truth)
            for f in frames]


# --------------------------------------------------------------------------------------------
# scoring (library calls; this file only pools and formats)
# --------------------------------------------------------------------------------------------
def ego_scores(seqs, methods, chamfer: bool) -> tuple[dict[str, dict], dict[str, list]]:
    """Pose error and sCD per method, pooled over the frames of every sequence, and the estimates
    (``{method: [per sequence: EgoEstimates]}``) so that the accumulation does not rerun them."""
    per_frame, ms, estimates = [], {}, {}
    for frames in seqs:
        summary, rows, ests = score_methods(frames, methods, chamfer=chamfer)
        per_frame += rows
        for name, e in ests.items():
            estimates.setdefault(name, []).append(e)
        for s in summary:
            ms.setdefault(s["method"], []).append((s["ms_per_frame"], len(frames)))
    out = {}
    for name in dict.fromkeys(r["method"] for r in per_frame):
        rows = [r for r in per_frame if r["method"] == name]
        col = lambda key: np.array([r[key] for r in rows if r[key] != ""], float)  # noqa: E731
        t, r, s = col("rpe_trans_m"), col("rpe_rot_deg"), col("scd_m")
        out[name] = {
            "estimated": sum(not r["reason"] for r in rows), "frames": len(rows),
            "scd_mean_m": nanstat(s, np.nanmean), "rpe_trans_median_m": nanstat(t, np.median),
            "rpe_trans_mean_m": nanstat(t, np.mean), "rpe_rot_median_deg": nanstat(r, np.median),
            "rpe_rot_mean_deg": nanstat(r, np.mean),
            "ego_ms_per_frame": sum(m * n for m, n in ms[name]) / sum(n for _, n in ms[name]),
        }
    return out, estimates


def nanstat(x, fn) -> float:
    return float(fn(x)) if len(x) and np.isfinite(x).any() else float("nan")


def accumulation(seqs, egos, dyns, scans, label_split: bool = False, estimates=None) -> list[dict]:
    """score_accumulation's rows (pooled over sequences), optionally with the tails split by labels."""
    rows = score_accumulation(seqs, egos=egos, dyns=dyns, scans=scans, estimates=estimates)
    rows = [{k: r.get(k, float("nan")) for k in ACC_COLUMNS} for r in rows]
    if label_split:
        for r in rows:
            r.update(tails_by_labels(seqs, r["ego"], r["dyn"], r["scans"]))
    return rows


def labelled_in_both(cloud, frames) -> np.ndarray:
    """Per point: its object is labelled (track id) both in its own scan and in the reference scan."""
    ref_ids = frames[cloud.frames[0]].observation.labels.track_id
    out = np.zeros(len(cloud), bool)
    for k in np.unique(cloud.frame):
        sel = cloud.frame == k
        f = frames[k]
        inst = f.truth.radar_instance[cloud.point[sel]]
        out[sel] = (inst >= 0) & np.isin(inst, f.observation.labels.track_id) & np.isin(inst, ref_ids)
    return out


def tails_by_labels(seqs, ego, dyn, scans) -> dict:
    """Tail fraction of past-scan dynamic points whose object is labelled in both frames, and of the rest.

    Labels cover the camera's +-32 deg within 50 m, the radar sees +-60 deg: label-based correctors
    (dyn-gt, dyn-vkf) cannot know the objects outside. Re-runs the accumulation with the library's
    accumulator and point errors (score_accumulation reports pooled numbers only).
    """
    lab, out = [], []
    for frames in seqs:
        motions = ego_motions(frames, ego) if ego != BASELINE else [np.eye(4)] * len(frames)
        for cloud in accumulate_sequence(frames, dyn=dyn, scans=scans, motions=motions):
            e = point_errors(cloud, frames)
            m = (e.age >= 1) & e.dynamic
            lab.append(labelled_in_both(cloud, frames)[m])
            out.append(e.outside[m])
    lab, out = (np.concatenate(x) if x else np.zeros(0, bool) for x in (lab, out))
    frac = lambda x: float(x.mean()) if len(x) else float("nan")  # noqa: E731
    return {"labelled_share": frac(lab), "tail_labelled": frac(out[lab]), "tail_unlabelled": frac(out[~lab])}


def pick(rows, ego, dyn, scans) -> dict:
    return next(r for r in rows if (r["ego"], r["dyn"], r["scans"]) == (ego, dyn, scans))


# --------------------------------------------------------------------------------------------
# tables
# --------------------------------------------------------------------------------------------
def table1(seqs, config) -> list[dict]:
    has_lidar = all(f.observation.lidar is not None for s in seqs for f in s)
    methods = [m for m in config["ego_methods"] if has_lidar or not make_estimator(m).needs_lidar]
    ego, estimates = ego_scores(seqs, methods, chamfer=has_lidar)
    acc = accumulation(seqs, [BASELINE] + methods, ["none"], config["scans"], estimates=estimates)
    order = [BASELINE] + methods
    if config.get("stamps_diagnostic") and "em-p" in methods:
        exposed = [with_capture_stamps(s) for s in seqs]
        ego_x, est_x = ego_scores(exposed, ["em-p"], chamfer=has_lidar)
        ego[EXPOSED] = ego_x["em-p"]
        acc += [dict(r, ego=EXPOSED) for r in accumulation(exposed, ["em-p"], ["none"], config["scans"],
                                                           estimates=est_x)]
        order.append(EXPOSED)
    rows = []
    for name in order:
        a = pick(acc, name, "none", config["scans"])
        rows.append({"method": name, **ego[name], **{k: a[k] for k in
                     ("static_err_median_m", "dynamic_err_median_m", "tail_fraction")}})
    for m in config["ego_methods"]:
        if m not in methods:
            rows.append({"method": m, **dict.fromkeys(T1_COLUMNS[1:], float("nan")), "estimated": "not run (no lidar)"})
    return rows


def table2(seqs, config) -> list[dict]:
    rows = accumulation(seqs, ["em-p"], config["table2_dyn"], config["horizons"], label_split=True)
    rows += accumulation(seqs, [ORACLE[0]], [ORACLE[1]], config["horizons"], label_split=True)
    return rows


def table3(seqs, config) -> list[dict]:
    rows = accumulation(seqs, config["table3_ego"], config["table3_dyn"], config["scans"], label_split=True)
    key = {(e, d): i for i, (e, d) in enumerate((e, d) for e in config["table3_ego"] for d in config["table3_dyn"])}
    return sorted(rows, key=lambda r: key[(r["ego"], r["dyn"])])


# --------------------------------------------------------------------------------------------
# report
# --------------------------------------------------------------------------------------------
def machine() -> dict:
    return {"nproc": len(os.sched_getaffinity(0)) if hasattr(os, "sched_getaffinity") else os.cpu_count(),
            "cpu": cpu_model(), "python": platform.python_version(), "load_1min_at_start": load_average()}


def findings(t1, t2, t3, config) -> list[str]:
    """Sentences read off the numbers (so that a rerun keeps text and tables consistent)."""
    out = []
    for fn in (_scd_finding, _timing_finding, _horizon_finding, _corrector_finding):
        try:
            text = fn(t1, t2, t3, config)
        except (StopIteration, KeyError, ValueError, ZeroDivisionError):
            text = None
        if text:
            out.append(text)
    return out


def _scd_finding(t1, t2, t3, config):
    by = {r["method"]: r for r in t1}
    real = [r for r in t1 if r["method"] not in (BASELINE, EXPOSED) and not make_estimator(r["method"]).reads_truth
            and isinstance(r["estimated"], int) and np.isfinite(r["scd_mean_m"])]
    if len(real) < 3:
        return None
    scd = [r["scd_mean_m"] for r in real]
    rho = spearmanr(scd, [r["rpe_trans_median_m"] for r in real])[0]
    rho_s = spearmanr(scd, [r["static_err_median_m"] for r in real])[0]
    verdict = "Hardly" if abs(rho) < 0.5 and abs(rho_s) < 0.5 else "Partly" if max(rho, rho_s) < 0.8 else "Yes"
    text = (f"**Does sCD rank the methods as the exact error does?** {verdict}: over the {len(real)} estimators the "
            f"rank correlation of sCD with the exact translation error is {rho:+.2f}, with the 5-scan static "
            f"point error {rho_s:+.2f}.")
    p = by["em-p"]
    tick = [r for r in real if abs(r["rpe_trans_median_m"] / p["rpe_trans_median_m"] - 1) < 0.05]
    if len(tick) >= 2:
        span = lambda key: f"{min(r[key] for r in tick):.3f}-{max(r[key] for r in tick):.3f} m"  # noqa: E731
        text += (f" {len(tick)} of them ({', '.join(r['method'] for r in tick)}) estimate the motion between "
                 f"the 10 Hz delivery ticks and share one exact error ({span('rpe_trans_median_m')} median "
                 f"translation): the timing mismatch. sCD spreads them over {span('scd_mean_m')} by how well they "
                 f"fit the tick motion, a difference the accumulation does not see (static error "
                 f"{span('static_err_median_m')}).")
    g = by.get("em-g-radar")
    if g is not None and np.isfinite(g["scd_mean_m"]):
        nc = by[BASELINE]
        text += (f" em-g-radar aligns the radar scans themselves: the lowest translation error of the estimators "
                 f"({g['rpe_trans_median_m']:.3f} m) " if g is min(real, key=lambda r: r["rpe_trans_median_m"])
                 else f" em-g-radar aligns the radar scans themselves: translation error {g['rpe_trans_median_m']:.3f} m, ")
        above = g["scd_mean_m"] > nc["scd_mean_m"]
        text += (f"yet sCD {g['scd_mean_m']:.3f} m ({'above' if above else 'below'} no correction's "
                 f"{nc['scd_mean_m']:.3f} m{'; above it in the paper too' if above else ''}), and its "
                 f"rotation error ({g['rpe_rot_median_deg']:.2f} deg median) gives a static error of "
                 f"{g['static_err_median_m']:.3f} m.")
    o = by.get("em-oracle")
    if o is not None and np.isfinite(o["scd_mean_m"]):
        text += (f" The exact motion scores sCD {o['scd_mean_m']:.3f} m, worse than {sum(r['scd_mean_m'] < o['scd_mean_m'] for r in real)} "
                 f"of the estimators: the lidar sweeps are taken at the ticks, so sCD rewards the tick-to-tick "
                 f"motion, not the capture-to-capture motion accumulation needs.")
    so = by.get("em-so")
    if so is not None and isinstance(so["estimated"], int) and so["estimated"] < 0.9 * p["estimated"]:
        text += (f" (em-so estimates {so['estimated']} of {so['frames']} frames; its sCD and errors are over "
                 f"those frames only.)")
    return text


def _rates() -> str:
    """'13.33/10 Hz' from the default (VoD) timing, so the text follows the configuration."""
    t = TimingConfig()
    return f"{t.radar_rate_hz:.4g}/{t.lidar_rate_hz:.4g} Hz"


def _worst_offset_ms() -> float:
    t = TimingConfig()
    return 1e3 * worst_case_offset(t.radar_rate_hz, t.lidar_rate_hz, t.radar_phase_s)


def _timing_finding(t1, t2, t3, config):
    by = {r["method"]: r for r in t1}
    p, e = by["em-p"], by[EXPOSED]
    share = 1 - e["rpe_trans_median_m"] / p["rpe_trans_median_m"]
    text = (f"**Is em-p's error the {_rates()} timing?** {'Mostly' if share > 0.5 else 'Not mainly'}: its median translation error is "
            f"{p['rpe_trans_median_m']:.3f} m per frame with VoD's timing and {e['rpe_trans_median_m']:.3f} m when "
            f"the radar's capture stamps are exposed and the pose motion is rescaled to the capture interval "
            f"({100 * share:.0f} % of it is timing, the rest odometry noise); 5-scan static error "
            f"{p['static_err_median_m']:.3f} m vs {e['static_err_median_m']:.3f} m.")
    d = by.get("em-dicp")
    if d is not None and isinstance(d["estimated"], int):
        text += (f" em-dicp (ours, not in the paper), which fits the scan interval from the radar data, gets "
                 f"{d['rpe_trans_median_m']:.3f} m (static error {d['static_err_median_m']:.3f} m) without stamps.")
    c = by.get("em-pcac")
    if c is not None and isinstance(c["estimated"], int):
        text += (f" em-pcac (learned, PCAc-style; its ego head fits each scan's interval too) gets "
                 f"{c['rpe_trans_median_m']:.3f} m (static error {c['static_err_median_m']:.3f} m): {LEARNED}.")
    st = [(r["scans"], r["static_err_median_m"]) for r in t2 if (r["ego"], r["dyn"]) == ("em-p", "none") and r["scans"] > 1]
    if len(st) >= 2:
        text += (f" The static error does not grow with the horizon ({', '.join(f'{v:.2f}' for _, v in st)} m at "
                 f"{'/'.join(str(n) for n, _ in st)} scans): composed tick motions telescope, so a past scan is off "
                 f"by the ego motion over the difference of two capture offsets (<= {_worst_offset_ms():.0f} ms each), "
                 f"whatever its age.")
    return text


def _horizon_finding(t1, t2, t3, config):
    n_max = max(config["horizons"])
    n5, g5 = pick(t2, "em-p", "none", config["scans"]), pick(t2, "em-p", "dyn-gt", config["scans"])
    nmax, gmax = pick(t2, "em-p", "none", n_max), pick(t2, "em-p", "dyn-gt", n_max)
    o5 = pick(t2, *ORACLE, config["scans"])
    verdict = "On labelled objects, nearly" if g5["tail_labelled"] < 0.1 else "No"
    return (f"**Does dyn-gt remove the tails?** {verdict}: without dynamic correction the tail "
            f"fraction grows with the horizon ({n5['tail_fraction']:.2f} at {config['scans']} scans, "
            f"{nmax['tail_fraction']:.2f} at {n_max}; dynamic error {n5['dynamic_err_median_m']:.2f} and "
            f"{nmax['dynamic_err_median_m']:.2f} m median); dyn-gt brings it to {g5['tail_fraction']:.2f} and "
            f"{gmax['tail_fraction']:.2f}, and to {g5['tail_labelled']:.2f} and {gmax['tail_labelled']:.2f} for "
            f"points of objects labelled in both their scan and the reference scan. The rest "
            f"({100 * (1 - g5['labelled_share']):.0f} % of the dynamic points at {config['scans']} scans, "
            f"{100 * (1 - gmax['labelled_share']):.0f} % at {n_max}) belong to objects without a label in one of "
            f"the two frames (labels cover the camera's +-32 deg within 50 m, the radar +-60 deg), and dyn-gt "
            f"leaves them as they are (tails {g5['tail_unlabelled']:.2f}). The bound (em-oracle + dyn-oracle) "
            f"has zero motion error ({max(o5['static_err_p90_m'], o5['dynamic_err_p90_m']):.0e} m at the 90th "
            f"percentile) and a tail fraction of {o5['tail_fraction']:.3f}: radar noise alone puts that share "
            f"of points outside the 0.2 m box margin.")


def _corrector_finding(t1, t2, t3, config):
    ego = config["table3_ego"][0]
    rows = {r["dyn"]: r for r in t3 if r["ego"] == ego}
    real = [r for d, r in rows.items() if d not in ("none", "dyn-oracle")]
    best = min(real, key=lambda r: r["tail_fraction"])
    text = (f"**Correctors ({ego}, {config['scans']} scans).** Fewest tails and lowest dynamic error of the "
            f"estimated correctors: {best['dyn']} (tails {best['tail_fraction']:.2f}, "
            f"{best['dynamic_err_median_m']:.2f} m median; none: {rows['none']['tail_fraction']:.2f}, "
            f"{rows['none']['dynamic_err_median_m']:.2f} m)." if best is min(real, key=lambda r: r["dynamic_err_median_m"])
            else f"**Correctors ({ego}, {config['scans']} scans).** Fewest tails: {best['dyn']} "
                 f"({best['tail_fraction']:.2f}; none: {rows['none']['tail_fraction']:.2f}).")
    hand = [r for r in real if r["dyn"] != "dyn-pcac"]
    if best["dyn"] == "dyn-pcac" and hand:
        best = min(hand, key=lambda r: r["tail_fraction"])
        text += (f" dyn-pcac is learned: {LEARNED}. Of the hand-made correctors {best['dyn']} has the fewest "
                 f"tails ({best['tail_fraction']:.2f}, {best['dynamic_err_median_m']:.2f} m median).")
    if best["dyn"] == "dyn-vkf" and "dyn-gt" in rows:
        text += (f" It keeps a track's velocity when its object leaves the labelled view (tails on such points "
                 f"{best['tail_unlabelled']:.2f}, dyn-gt {rows['dyn-gt']['tail_unlabelled']:.2f}).")
    if "dyn-vrr" in rows:
        v, n = rows["dyn-vrr"], rows["none"]
        rises = v["tail_fraction"] > n["tail_fraction"]
        text += (f" dyn-vrr moves points along the line of sight only: the dynamic error goes "
                 f"{n['dynamic_err_median_m']:.2f} -> {v['dynamic_err_median_m']:.2f} m (median) and the tail "
                 f"fraction {n['tail_fraction']:.2f} -> {v['tail_fraction']:.2f}; what is left is the tangential "
                 f"part of the motion, perpendicular to the line of sight, which v_r does not see.")
        if rises and v["dynamic_err_median_m"] < n["dynamic_err_median_m"]:
            text += (" Smaller errors yet more tails: for an obliquely seen car the residual points partly across "
                     "its narrow box instead of along it (a geometric reading, not measured).")
        g = rows.get("dyn-gt")
        if g is not None and g["tail_fraction"] < v["tail_fraction"] and g["dynamic_err_median_m"] < v["dynamic_err_median_m"]:
            text += (" The paper ranks dyn-vrr above dyn-gt by mAP on VoD, whose labels are imperfect; with exact "
                     "labels dyn-gt has both the lower error and fewer tails here.")
    if "dyn-oracle" in rows:
        text += (f" Even the exact object motion leaves {rows['dyn-oracle']['dynamic_err_median_m']:.2f} m on "
                 f"dynamic points with {ego}: its ego error.")
    return text


def fmt_table(rows, columns) -> str:
    return markdown_table([{c: r.get(c, "") for c in columns} for r in rows], columns)


def render(config, info, mach, timing, t1, t2, t3) -> str:
    seq_lines = "\n".join(f"| {i['sequence']} | {i['scenario']} | {i['seed']} | {i['frames']} | {i['radar_points']} "
                          f"| {i['sim_s']:.1f} |" for i in info)
    n_frames = sum(i["frames"] for i in info)
    parts = [
        "# The paper's tables on synthetic data",
        "",
        "Produced by `python benchmarks/paper_tables.py`. All errors are against the simulator's exact truth.",
        "Detection mAP columns (the paper's main metric) are **not available yet**: the detector is not part "
        "of this benchmark; they join when it lands.",
        "",
        "## Benchmark",
        "",
        f"- Scenarios {', '.join(config['scenarios'])}; seeds {config['seeds']} (fixed); {config['frames']} frames "
        f"per sequence at 10 Hz; {len(info)} sequences, {n_frames} frames in all.",
        f"- Radar preset `{config['radar']}`, VoD timing (radar captured at {TimingConfig().radar_rate_hz:.4g} Hz, delivered at the 10 Hz lidar "
        f"tick, capture stamps not exposed), default odometry noise; lidar {'on' if config['lidar'] else 'off'}.",
        "- Pose error: per frame, against the exact radar motion between the two captures, pooled over all "
        "frames. sCD: the paper's symmetric Chamfer distance on static, non-ground lidar points of "
        "consecutive frames (mean over frames).",
        "- Accumulation error: per past-scan point (age >= 1), |corrected - exact target| with the measured point "
        "moved by the exact ego and object motion; static and dynamic (object faster than 0.1 m/s) apart; "
        "tail fraction = dynamic points outside their object's true box grown by 0.2 m. Pooled over all points.",
        f"- Machine: {mach['nproc']} CPUs ({mach['cpu']}), Python {mach['python']}; 1-min load average at start "
        f"{mach['load_1min_at_start']:.1f}.",
        f"- Wall time {timing['total_s']:.0f} s: simulation {timing['sim_s']:.0f} s, Table 1 "
        f"{timing['table1_s']:.0f} s, Table 2 {timing['table2_s']:.0f} s, Table 3 {timing['table3_s']:.0f} s.",
        "",
        "| sequence | scenario | seed | frames | radar points / scan | simulation (s) |",
        "|---|---|---|---|---|---|",
        seq_lines,
        "",
        f"## Table 1: ego-motion estimation ({config['scans']} scans, no dynamic correction)",
        "",
        "`no-correction` is the identity motion (the paper's \"No correction\"). "
        f"`{EXPOSED}` is a diagnostic row, not a method of the paper: em-p given the radar's capture stamps. "
        "`ego_ms_per_frame`: the estimator's cost.",
        "",
        fmt_table(t1, T1_COLUMNS),
        "",
        "## Table 2: accumulation horizon (em-p; em-p + dyn-gt; bound em-oracle + dyn-oracle)",
        "",
        "With 1 scan no point is moved, so there are no past-scan errors (`-`). `labelled_share`: share of the "
        "dynamic past-scan points whose object is labelled in both its scan and the reference scan; "
        "`tail_labelled` / `tail_unlabelled`: the tail fraction of those points and of the rest. `ms_per_frame`: "
        "accumulation with correction, estimator excluded.",
        "",
        fmt_table(t2, ACC_COLUMNS),
        "",
        f"## Table 3: dynamic correctors ({config['scans']} scans)",
        "",
        "`dyn-vkf` is the Doppler-tracking corrector (full object velocity from the v_r of its points, "
        "Kalman-tracked per track id); `dyn-oracle` rows are the bound.",
        "",
        fmt_table(t3, ACC_COLUMNS),
        "",
        "## What the tables show",
        "",
    ]
    parts += [f"- {s}" for s in findings(t1, t2, t3, config)] or ["- (too few methods to compare)"]
    return "\n".join(parts) + "\n"


# --------------------------------------------------------------------------------------------
def main(argv=None, config: dict | None = None, out: Path | str | None = None) -> dict:
    """Run the benchmark; returns the tables (lists of row dicts) and the markdown."""
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--frames", type=int, help=f"frames per sequence (default {CONFIG['frames']})")
    ap.add_argument("--seeds", type=int, nargs="+", help=f"seeds (default {CONFIG['seeds']})")
    ap.add_argument("--scenarios", nargs="+", help=f"scenarios (default {CONFIG['scenarios']})")
    ap.add_argument("--out", type=Path, default=None, help=f"output directory (default {RESULTS})")
    args = ap.parse_args([] if argv is None and config is not None else argv)
    config = {**CONFIG, **(config or {})}
    for key in ("frames", "seeds", "scenarios"):
        if getattr(args, key) is not None:
            config[key] = getattr(args, key)
    out = Path(out or args.out or RESULTS)

    mach = machine()
    t0 = time.perf_counter()
    seqs, info = simulate(config)
    timing = {"sim_s": time.perf_counter() - t0}
    tables = {}
    for name, fn in (("table1", table1), ("table2", table2), ("table3", table3)):
        t = time.perf_counter()
        tables[name] = fn(seqs, config)
        timing[f"{name}_s"] = time.perf_counter() - t
        log(f"{name}: {timing[f'{name}_s']:.1f} s")
    timing["total_s"] = time.perf_counter() - t0

    md = render(config, info, mach, timing, tables["table1"], tables["table2"], tables["table3"])
    out.mkdir(parents=True, exist_ok=True)
    (out / "paper_tables.md").write_text(md)
    write_csv(out / "paper_table1.csv", tables["table1"], T1_COLUMNS)
    write_csv(out / "paper_table2.csv", tables["table2"], ACC_COLUMNS)
    write_csv(out / "paper_table3.csv", tables["table3"], ACC_COLUMNS)
    print(md)
    return {**tables, "markdown": md, "timing": timing, "sequences": info}


if __name__ == "__main__":
    main()
