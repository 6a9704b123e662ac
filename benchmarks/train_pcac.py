"""Train the shipped PCAc checkpoints, in one reproducible command.

    python benchmarks/train_pcac.py [--work DIR] [--epochs 24 [24]] [--sequences 12] [--frames 80]
                                    [--variants default no-doppler] [--no-ship]

1. generates the training data with ``radsim generate`` (``urban`` seed 1000, ``intersection`` seed
   1001; radar only; split 85 % train / 15 % val by sequence): never the seeds of
   ``benchmarks/paper_tables.py`` (0 and 1), so that benchmark stays unseen;
2. trains each variant with ``radsim train-accumulator`` (seed 0; ``--resume``, so an interrupted
   run continues where it stopped and a finished one is read back);
3. picks the test-time clustering (link radius, dynamic-probability threshold) on the val windows
   by the mean motion error of the dynamic points;
4. exports ``best.pt`` with those settings to ``accumulate/pcac/checkpoints/pcac.pt`` (Doppler)
   and ``pcac_no_doppler.pt`` (unless ``--no-ship``);
5. writes ``benchmarks/results/pcac_training.md``: data, machine and load, wall times, the
   history of every epoch and the val metrics (:mod:`accumulate.pcac.metrics`).

Same command, same data bytes (radsim generate's guarantee) and the same training order (seeded);
torch's CPU kernels may still differ in the last bits between machines.
"""
from __future__ import annotations

import argparse
import json
import os
import platform
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import torch

sys.path.insert(0, str(Path(__file__).resolve().parent))
from machine import cpu_model, load_average  # noqa: E402

ROOT = Path(__file__).resolve().parents[1]
RESULTS = Path(__file__).resolve().parent / "results"
DATA_SEEDS = {"urban": 1000, "intersection": 1001}  # paper_tables uses seeds 0 and 1: never train on them
SPLIT = "0.85,0.15,0"
TRAIN_SEED = 0
SHIPPED = {"default": "pcac.pt", "no-doppler": "pcac_no_doppler.pt"}
CLUSTER_GRID = {"cluster_radius": (0.5, 0.8, 1.2, 1.6), "dynamic_threshold": (0.3, 0.5, 0.7)}


def log(msg: str) -> None:
    print(msg, file=sys.stderr, flush=True)


def uptime() -> str:
    try:
        return subprocess.run(["uptime"], capture_output=True, text=True, check=True).stdout.strip()
    except (OSError, subprocess.CalledProcessError):
        return f"load average {load_average():.2f}"


def radsim(*args: str) -> None:
    """Run one ``radsim`` command (the installed CLI, this interpreter), failing loudly."""
    cmd = [sys.executable, "-m", "radsim", *args]
    log("$ radsim " + " ".join(args))
    subprocess.run(cmd, check=True, cwd=ROOT)


def generate(work: Path, sequences: int, frames: int) -> tuple[list[Path], float]:
    t0 = time.perf_counter()
    roots = []
    for scenario, seed in DATA_SEEDS.items():
        out = work / "data" / scenario
        radsim("generate", "--scenario", scenario, "--sequences", str(sequences), "--frames", str(frames),
               "--seed", str(seed), "--out", str(out), "--no-lidar", "--split", SPLIT, "--no-progress")
        roots.append(out)
    return roots, time.perf_counter() - t0


def tune_clustering(best: Path, roots: list[Path], every: int = 1) -> tuple[dict, list[dict]]:
    """Test-time clustering settings with the lowest mean motion error on the val windows (every
    ``every``-th one: each setting reruns the model on every window)."""
    import numpy as np

    from accumulate.pcac.dataset import PcacWindows
    from accumulate.pcac.inference import PcacRunner
    from accumulate.pcac.metrics import PcacMetrics

    val = PcacWindows.from_trees(roots, "val", torch.load(best, weights_only=True)["config"]["scans"])
    val = PcacWindows(val.samples[::every])
    runner = PcacRunner(best)
    rows = []
    if not len(val):
        log("  no val windows: the configuration's clustering is kept")
        return {k: getattr(runner.cfg, k) for k in CLUSTER_GRID}, rows
    for radius in CLUSTER_GRID["cluster_radius"]:
        for thr in CLUSTER_GRID["dynamic_threshold"]:
            runner.cfg = runner.cfg.replace(cluster_radius=radius, dynamic_threshold=thr)
            m = PcacMetrics()
            for inputs, targets in val:
                m.add(runner.run(inputs), targets, inputs.scan)
            row = {"cluster_radius": radius, "dynamic_threshold": thr, **m.summary(),
                   "motion_err_mean_m": float(np.mean(m.motion)) if m.motion else float("nan")}
            rows.append(row)
            log(f"  radius {radius} threshold {thr}: mean motion error {row['motion_err_mean_m']:.4f} m")
    best_row = min(rows, key=lambda r: r["motion_err_mean_m"])
    return {k: best_row[k] for k in CLUSTER_GRID}, rows


def fmt(v) -> str:
    if isinstance(v, float):
        return f"{v:.4f}" if abs(v) < 100 else f"{v:.0f}"
    return str(v)


def table(rows: list[dict], cols: list[str]) -> str:
    lines = ["| " + " | ".join(cols) + " |", "|" + "---|" * len(cols)]
    lines += ["| " + " | ".join(fmt(r.get(c, "")) for c in cols) + " |" for r in rows]
    return "\n".join(lines)


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--work", type=Path, default=Path(tempfile.gettempdir()) / "radsim_pcac",
                    help="data and run folders (default: outside the repository, in the temporary folder)")
    ap.add_argument("--epochs", type=int, nargs="+", default=[24],
                    help="epochs, one value for every variant or one per variant (in --variants order)")
    ap.add_argument("--sequences", type=int, default=12, help="sequences per scenario")
    ap.add_argument("--frames", type=int, default=80, help="frames per sequence")
    ap.add_argument("--variants", nargs="+", default=list(SHIPPED), choices=list(SHIPPED))
    ap.add_argument("--threads", type=int, default=1, help="torch threads (1: the 2 cores are shared)")
    ap.add_argument("--tune-every", type=int, default=1,
                    help="tune the clustering on every N-th val window (1: all; more: faster)")
    ap.add_argument("--no-ship", action="store_true", help="do not overwrite the shipped checkpoints")
    ap.add_argument("--out", type=Path, default=RESULTS / "pcac_training.md")
    args = ap.parse_args(argv)
    if len(args.epochs) not in (1, len(args.variants)):
        ap.error(f"--epochs: give one value or one per variant ({len(args.variants)}), got {len(args.epochs)}")
    epochs = dict(zip(args.variants, args.epochs * len(args.variants) if len(args.epochs) == 1 else args.epochs))
    torch.set_num_threads(args.threads)

    from accumulate.pcac.inference import CHECKPOINTS
    from accumulate.pcac.model import count_parameters
    from accumulate.pcac.train import export

    machine = {"cpu": cpu_model(), "nproc": os.cpu_count(), "python": platform.python_version(),
               "torch": torch.__version__, "uptime_start": uptime()}
    roots, gen_s = generate(args.work, args.sequences, args.frames)
    results = {}
    for variant in args.variants:
        run = args.work / f"run_{variant}"
        t0 = time.perf_counter()
        up0 = uptime()
        done_before = len(json.loads((run / "history.json").read_text())) if (run / "history.json").exists() else 0
        cmd = ["train-accumulator", "--data", *map(str, roots), "--out", str(run), "--epochs", str(epochs[variant]),
               "--seed", str(TRAIN_SEED), "--threads", str(args.threads), "--resume", "--no-progress"]
        if variant == "no-doppler":
            cmd.append("--no-doppler")
        radsim(*cmd)
        wall = time.perf_counter() - t0
        history = json.loads((run / "history.json").read_text())
        log(f"{variant}: tuning the test-time clustering on the val windows")
        chosen, grid = tune_clustering(run / "best.pt", roots, args.tune_every)
        ck = torch.load(run / "best.pt", map_location="cpu", weights_only=True)
        meta = {"command": "python benchmarks/train_pcac.py " + " ".join(argv or sys.argv[1:]),
                "data_seeds": DATA_SEEDS, "sequences": args.sequences, "frames": args.frames, "split": SPLIT,
                "train_seed": TRAIN_SEED, "best_epoch": ck["epoch"], "clustering": chosen}
        shipped = None
        if not args.no_ship:
            shipped = export(run / "best.pt", CHECKPOINTS / SHIPPED[variant], meta, config_overrides=chosen)
        from accumulate.pcac.config import PcacConfig
        from accumulate.pcac.model import PcacModel

        results[variant] = {
            "wall_s": wall, "done_before": done_before, "uptime_start": up0, "uptime_end": uptime(), "history": history, "grid": grid,
            "chosen": chosen, "best_epoch": ck["epoch"], "windows": ck["data"]["windows"],
            "parameters": count_parameters(PcacModel(PcacConfig.from_dict(ck["config"]))),
            "shipped": str(shipped.relative_to(ROOT)) if shipped else None,
            "shipped_bytes": shipped.stat().st_size if shipped else None}
    (args.out).parent.mkdir(parents=True, exist_ok=True)
    args.out.write_text(render(args, machine, roots, gen_s, results))
    log(f"wrote {args.out}")
    return 0


def render(args, machine, roots, gen_s, results) -> str:
    parts = ["# PCAc training (shipped checkpoints)", "",
             "Produced by `python benchmarks/train_pcac.py" + "".join(f" {a}" for a in sys.argv[1:] if " " not in a)
             + "`; rerun after any change to the simulator (the data are regenerated by `radsim generate`).", "",
             "## Data", "",
             f"- `radsim generate --no-lidar --split {SPLIT}`: "
             + ", ".join(f"`{s}` seed {seed}" for s, seed in DATA_SEEDS.items())
             + f", {args.sequences} sequences x {args.frames} frames each ({gen_s:.0f} s). The benchmark of "
             "`paper_tables.py` uses seeds 0 and 1: never seen in training.",
             "- One window per frame (the last 5 scans; fewer at a sequence start), train split for training, "
             "val split for `best.pt` and the test-time clustering.", "",
             "## Machine", "",
             f"- {machine['nproc']} CPUs ({machine['cpu']}), Python {machine['python']}, torch {machine['torch']}, "
             f"{args.threads} torch thread(s); the cores are shared with other jobs, so the load is given.",
             f"- at start: `{machine['uptime_start']}`", ""]
    for variant, r in results.items():
        h = r["history"]
        parts += [f"## Variant `{variant}`", "",
                  f"- {r['windows']} training windows, {r['parameters']} parameters, {len(h)} epochs; "
                  f"best epoch {r['best_epoch'] + 1} (lowest val loss).",
                  (f"- **wall time of the training: {r['wall_s'] / 60:.1f} min** "
                   f"(sum of epochs {sum(e['seconds'] for e in h) / 60:.1f} min, validation included in the wall time)."
                   if not r["done_before"] else
                   f"- **training: sum of the {len(h)} epochs {sum(e['seconds'] for e in h) / 60:.1f} min** "
                   f"({r['done_before']} epochs were trained by an earlier, interrupted invocation and read back "
                   "with `--resume`; the per-epoch seconds below are theirs)."),
                  f"- load: at start `{r['uptime_start']}`; at the end `{r['uptime_end']}`.",
                  f"- shipped: `{r['shipped']}` ({(r['shipped_bytes'] or 0) / 1024:.0f} KiB)" if r["shipped"] else
                  "- not shipped (`--no-ship`)",
                  f"- test-time clustering chosen on val"
                  + (f" (every {args.tune_every}th window)" if args.tune_every > 1 else "")
                  + f": radius {r['chosen']['cluster_radius']} m, dynamic threshold {r['chosen']['dynamic_threshold']}.",
                  "",
                  "Per epoch (training means; `val_*` on the val windows; ego and motion in m):", "",
                  table([{**e, "epoch": e["epoch"] + 1} for e in h],
                        ["epoch", "loss", "ego", "motion", "seg", "offset", "val_loss", "val_ego", "val_motion",
                         "seconds"]), "",
                  "Test-time clustering on the val windows (model's own ego-compensation):", "",
                  table(r["grid"], ["cluster_radius", "dynamic_threshold", "motion_err_mean_m", "motion_err_median_m",
                                    "iou_static", "iou_dynamic", "instance_precision", "instance_recall",
                                    "ego_trans_median_m", "tau_err_median_s"]), ""]
    return "\n".join(parts) + "\n"


if __name__ == "__main__":
    sys.exit(main())
