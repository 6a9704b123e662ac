"""``radsim score-ego``: run ego-motion estimators on one sequence and score them.

Simulated data (``--scenario``) is scored against the exact radar motion between the capture
times (relative pose error) and with the paper's sCD on static lidar points; real data
(``--data``, a VoD tree) with sCD alone. Writes ``OUT/ego_results.csv`` (one row per method),
``OUT/ego_frames.csv`` (one row per method and frame), ``OUT/ego_results.md`` and prints the
table. ``no-correction`` (identity motion) is the sCD baseline, as in the paper's Table 1.
"""
from __future__ import annotations

import csv
import time
from pathlib import Path

import numpy as np

from ..metrics import LidarChamfer, rpe
from . import ESTIMATORS, NEEDS_LIDAR, make_estimator
from .base import EgoEstimate

BASELINE = "no-correction"
SUMMARY_COLUMNS = ("method", "frames", "estimated", "rpe_trans_median_m", "rpe_trans_mean_m",
                   "rpe_rot_median_deg", "scd_mean_m", "ms_per_frame")
FRAME_COLUMNS = ("method", "frame", "reason", "tx_m", "ty_m", "tz_m", "yaw_deg", "rpe_trans_m",
                 "rpe_rot_deg", "scd_m")


def run_method(name: str, frames, **options) -> tuple[list[EgoEstimate], float]:
    """Estimates of one method on the frames and its cost (ms per frame, wall clock)."""
    if name == BASELINE:
        seq = [f.observation.sequence for f in frames]
        return [EgoEstimate(np.eye(4)) if k and seq[k] == seq[k - 1] else EgoEstimate(None, "first frame")
                for k in range(len(frames))], 0.0
    est = make_estimator(name, **options)
    inputs = frames if name == "em-oracle" else [f.observation for f in frames]
    t0 = time.perf_counter()
    out = est.estimate_sequence(inputs)
    return out, 1e3 * (time.perf_counter() - t0) / max(len(frames), 1)


def available_methods(frames, methods) -> list[str]:
    has_truth = all(f.truth is not None for f in frames)
    has_lidar = all(f.observation.lidar is not None for f in frames)
    names = list(ESTIMATORS) if methods in (None, "all", ["all"]) else list(methods)
    keep = [n for n in names if (has_truth or n != "em-oracle") and (has_lidar or n not in NEEDS_LIDAR)]
    return keep + [BASELINE]


def score_methods(frames, methods="all", chamfer: bool = True, options: dict | None = None):
    """Score methods on one sequence of Frames. Returns (summary rows, per-frame rows, estimates)."""
    from .oracle import exact_motion

    frames = list(frames)
    has_truth = all(f.truth is not None for f in frames)
    gt = [None] + [exact_motion(a.truth, b.truth) if has_truth and a.sequence == b.sequence else None
                   for a, b in zip(frames, frames[1:])]
    has_lidar = all(f.observation.lidar is not None for f in frames)
    cd = LidarChamfer(frames) if (chamfer and has_lidar) else None
    summary, per_frame, estimates = [], [], {}
    for name in available_methods(frames, methods):
        ests, ms = run_method(name, frames, **(options or {}).get(name, {}))
        estimates[name] = ests
        t_err, r_err, scds = [], [], []
        for k, e in enumerate(ests):
            row = dict.fromkeys(FRAME_COLUMNS, "")
            row.update(method=name, frame=k, reason=e.reason or "")
            if e.ok:
                T = e.T_cur_prev
                row.update(tx_m=-T[0, 3], ty_m=-T[1, 3], tz_m=-T[2, 3],
                           yaw_deg=-np.rad2deg(np.arctan2(T[1, 0], T[0, 0])))
                if gt[k] is not None:
                    t, r = rpe(T, gt[k])
                    t_err.append(t), r_err.append(r)
                    row.update(rpe_trans_m=t, rpe_rot_deg=r)
                if cd is not None:
                    s = cd.scd(k, T)
                    scds.append(s)
                    row["scd_m"] = s
            per_frame.append(row)
        n_est = sum(e.ok for e in ests)
        summary.append({
            "method": name, "frames": len(frames), "estimated": n_est,
            "rpe_trans_median_m": float(np.median(t_err)) if t_err else float("nan"),
            "rpe_trans_mean_m": float(np.mean(t_err)) if t_err else float("nan"),
            "rpe_rot_median_deg": float(np.median(r_err)) if r_err else float("nan"),
            "scd_mean_m": float(np.nanmean(scds)) if scds and np.isfinite(scds).any() else float("nan"),
            "ms_per_frame": ms,
        })
    return summary, per_frame, estimates


def markdown_table(rows, columns=SUMMARY_COLUMNS) -> str:
    def fmt(v):
        if isinstance(v, float):
            return "-" if not np.isfinite(v) else f"{v:.4f}" if abs(v) < 100 else f"{v:.1f}"
        return str(v)

    lines = ["| " + " | ".join(columns) + " |", "|" + "---|" * len(columns)]
    lines += ["| " + " | ".join(fmt(r[c]) for c in columns) + " |" for r in rows]
    return "\n".join(lines)


def write_csv(path: Path, rows, columns) -> None:
    with open(path, "w", newline="") as fh:
        w = csv.DictWriter(fh, fieldnames=list(columns))
        w.writeheader()
        w.writerows(rows)


def add_source_arguments(parser, data_help: str, frames_help: str) -> None:
    """The options ``score-ego`` and ``score-accumulation`` share: a data tree or a simulation."""
    src = parser.add_mutually_exclusive_group(required=True)
    src.add_argument("--data", help=data_help)
    src.add_argument("--scenario", help="simulated scenario (urban, straight, intersection)")
    parser.add_argument("--frames", type=int, default=None, help=frames_help)
    parser.add_argument("--seed", type=int, default=0)
    parser.add_argument("--radar", default="vod", help="radar model for simulation: vod or ideal")
    parser.add_argument("--expose-radar-timestamp", action="store_true",
                        help="simulation: give methods the radar's own capture stamps")


def simulate(args, sequence: int = 0, lidar: bool = True) -> list:
    """The frames of one simulated sequence, as :func:`add_source_arguments`'s options ask."""
    from radsim.simulator import Simulator

    sim = Simulator(scenario=args.scenario, seed=args.seed, sequence=sequence, frames=args.frames, lidar=lidar,
                    radar=args.radar, timing={"expose_radar_timestamp": bool(args.expose_radar_timestamp)})
    return [sim.frame(i) for i in range(len(sim))]


def describe_source(args) -> str:
    return args.data or f"scenario {args.scenario}, seed {args.seed}, radar {args.radar}"


def load_frames(args) -> list:
    if args.data:
        from radsim.datasets.vod import VodDataset

        ds = VodDataset(args.data)
        frames = [ds[i] for i in range(len(ds))]
        return frames[: args.frames] if args.frames else frames
    return simulate(args)


def add_arguments(parser) -> None:
    add_source_arguments(parser, "a VoD-layout directory (real data: sCD only)",
                         "number of frames (simulation) or first N (data)")
    parser.add_argument("--methods", nargs="+", default=["all"],
                        help=f"'all' or names from: {', '.join(ESTIMATORS)}")
    parser.add_argument("--no-scd", action="store_true", help="skip the lidar Chamfer distance")
    parser.add_argument("--out", required=True, help="output directory")


def run(args) -> int:
    frames = load_frames(args)
    if len(frames) < 2:
        print("score-ego: need at least two frames")
        return 2
    methods = "all" if args.methods == ["all"] else args.methods
    unknown = [m for m in (methods if methods != "all" else []) if m not in ESTIMATORS]
    if unknown:
        print(f"score-ego: unknown methods {unknown}; choose from {', '.join(ESTIMATORS)}")
        return 2
    summary, per_frame, _ = score_methods(frames, methods, chamfer=not args.no_scd)
    out = Path(args.out)
    out.mkdir(parents=True, exist_ok=True)
    write_csv(out / "ego_results.csv", summary, SUMMARY_COLUMNS)
    write_csv(out / "ego_frames.csv", per_frame, FRAME_COLUMNS)
    table = markdown_table(summary)
    title = f"Ego-motion scores: {describe_source(args)}, {len(frames)} frames"
    (out / "ego_results.md").write_text(f"# {title}\n\n{table}\n")
    print(table)
    return 0
