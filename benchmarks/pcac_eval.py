"""The learned accumulator on the paper-tables benchmark: Tables 1 and 3 with em-pcac / dyn-pcac rows.

    python benchmarks/pcac_eval.py [--out benchmarks/results/pcac.md] [--speed-runs 5] [--no-tables]

On the sequences of ``benchmarks/paper_tables.py`` (urban and intersection, seeds 0 and 1: never
used for training, see ``train_pcac.py``), VoD radar and timing (no capture stamps), default
odometry noise, it writes ``benchmarks/results/pcac.md`` with

- Table 1 (ego-motion) as ``paper_tables.py`` builds it with ``em-pcac`` added, and a row for the
  geometry-only checkpoint (``em-pcac``, ``doppler=False``);
- Table 3 (dynamic correctors, 5 scans) with ``dyn-pcac`` added (ego-motion em-p, em-pcac and
  em-oracle), and rows for its variants: the geometry-only checkpoint and ``compensate="model"``;
- the model's own metrics on every 5-scan window (:mod:`accumulate.pcac.metrics`);
- speed: ms per frame of em-pcac and dyn-pcac (medians of ``--speed-runs`` runs, em-vrr and
  dyn-vkf measured in the same runs as references), and the encoder choice (k-NN edge
  convolutions against a coarse BEV grid of the same width);
- BEV pictures of the segmentation: a benchmark frame against its truth, and the three real VoD
  example scans (no truth; one scan each, so a 1-scan window).
"""
from __future__ import annotations

import argparse
import dataclasses
import statistics
import sys
import time
from pathlib import Path

import numpy as np
import torch

sys.path.insert(0, str(Path(__file__).resolve().parent))
import paper_tables as pt  # noqa: E402
from machine import cpu_model, load_average  # noqa: E402

from accumulate import Accumulator, make_estimator  # noqa: E402
from accumulate.evaluation.accumulation import score_accumulation  # noqa: E402
from accumulate.evaluation.ego import BASELINE, score_methods  # noqa: E402
from accumulate.evaluation.point_errors import point_errors  # noqa: E402
from accumulate.reporting import markdown_table  # noqa: E402

ROOT = Path(__file__).resolve().parents[1]
RESULTS = Path(__file__).resolve().parent / "results"
VOD_EXAMPLE = ROOT.parent / "shared" / "vod_example"
NO_DOPPLER = "em-pcac (no Doppler)"
DYN_VARIANTS = {"dyn-pcac (no Doppler)": {"doppler": False}, "dyn-pcac (compensate=model)": {"compensate": "model"}}
METRIC_COLUMNS = ("variant", "compensation", "windows", "iou_static", "iou_dynamic", "iou_clutter",
                  "instance_precision", "instance_recall", "motion_err_median_m", "motion_err_p90_m",
                  "uncorrected_err_median_m", "ego_trans_median_m", "ego_rot_median_deg", "tau_err_median_s")


def log(msg: str) -> None:
    print(msg, file=sys.stderr, flush=True)


# --------------------------------------------------------------------------------------------
# tables
# --------------------------------------------------------------------------------------------
def table1(seqs, config) -> list[dict]:
    """paper_tables' Table 1 with em-pcac, plus the geometry-only checkpoint's row."""
    rows = pt.table1(seqs, config)
    per_frame, ms, estimates = [], [], []
    for frames in seqs:
        summary, rows_f, ests = score_methods(frames, ["em-pcac"], chamfer=True, options={"em-pcac": {"doppler": False}})
        per_frame += [r for r in rows_f if r["method"] == "em-pcac"]
        ms.append(next(s["ms_per_frame"] for s in summary if s["method"] == "em-pcac"))
        estimates.append(ests["em-pcac"])
    col = lambda key: np.array([r[key] for r in per_frame if r[key] != ""], float)  # noqa: E731
    t, r, s = col("rpe_trans_m"), col("rpe_rot_deg"), col("scd_m")
    acc = score_accumulation(seqs, egos=["em-pcac"], dyns=["none"], scans=config["scans"],
                             estimates={"em-pcac": estimates})[0]
    row = {"method": NO_DOPPLER, "estimated": sum(not x["reason"] for x in per_frame), "frames": len(per_frame),
           "scd_mean_m": pt.nanstat(s, np.nanmean), "rpe_trans_median_m": pt.nanstat(t, np.median),
           "rpe_trans_mean_m": pt.nanstat(t, np.mean), "rpe_rot_median_deg": pt.nanstat(r, np.median),
           "rpe_rot_mean_deg": pt.nanstat(r, np.mean), "ego_ms_per_frame": float(np.mean(ms)),
           **{k: acc[k] for k in ("static_err_median_m", "dynamic_err_median_m", "tail_fraction")}}
    at = next(i for i, x in enumerate(rows) if x["method"] == "em-pcac") + 1
    return rows[:at] + [row] + rows[at:]


def labelled_split(seqs, ego, dyn, scans, dyn_options) -> dict:
    """paper_tables' split of the tails by labels, for a corrector with options."""
    lab, out = [], []
    for frames in seqs:
        if ego == BASELINE:
            motions = [np.eye(4)] * len(frames)
        else:
            est = make_estimator(ego)
            inputs = frames if ego == "em-oracle" else [f.observation for f in frames]
            motions = [e.T_cur_prev for e in est.estimate_sequence(inputs)]
        acc = Accumulator(scans, dyn, **dyn_options)
        for f, T in zip(frames, motions):
            cloud = acc.push(f, T)
            e = point_errors(cloud, frames)
            m = (e.age >= 1) & e.dynamic
            lab.append(pt.labelled_in_both(cloud, frames)[m])
            out.append(e.outside[m])
    lab, out = np.concatenate(lab), np.concatenate(out)
    frac = lambda x: float(x.mean()) if len(x) else float("nan")  # noqa: E731
    return {"labelled_share": frac(lab), "tail_labelled": frac(out[lab]), "tail_unlabelled": frac(out[~lab])}


def table3(seqs, config) -> list[dict]:
    """paper_tables' Table 3 with dyn-pcac (and em-pcac as an ego row), plus dyn-pcac's variants."""
    rows = pt.table3(seqs, config)
    for ego in config["table3_ego"]:
        for name, opts in DYN_VARIANTS.items():
            r = score_accumulation(seqs, egos=[ego], dyns=["dyn-pcac"], scans=config["scans"],
                                   dyn_options={"dyn-pcac": opts})[0]
            r = {k: r.get(k, float("nan")) for k in pt.ACC_COLUMNS} | {"dyn": name}
            r.update(labelled_split(seqs, ego, "dyn-pcac", config["scans"], opts))
            at = max(i for i, x in enumerate(rows) if x["ego"] == ego and x["dyn"].startswith("dyn-pcac")) + 1
            rows.insert(at, r)
            log(f"table 3: {ego} {name}")
    return rows


def model_metrics(seqs) -> list[dict]:
    """The learned accumulator's own metrics on every 5-scan window of the benchmark."""
    from accumulate.pcac.dataset import PcacWindows
    from accumulate.pcac.inference import DEFAULT_CHECKPOINT, NO_DOPPLER_CHECKPOINT, PcacRunner
    from accumulate.pcac.metrics import PcacMetrics

    windows = PcacWindows.from_sequences(seqs, scans=5)
    windows = PcacWindows([w for w in windows.samples if w[0].scans == 5])
    rows = []
    for variant, ck in (("Doppler", DEFAULT_CHECKPOINT), ("no Doppler", NO_DOPPLER_CHECKPOINT)):
        runner = PcacRunner(ck)
        for comp, label in (("model", "its own"), ("given", "em-p (odometry chain)")):
            m = PcacMetrics()
            for inputs, targets in windows:
                m.add(runner.run(inputs, compensate=comp), targets, inputs.scan)
            rows.append({"variant": variant, "compensation": label, **m.summary()})
    return rows


# --------------------------------------------------------------------------------------------
# speed
# --------------------------------------------------------------------------------------------
def speed(frames, runs: int) -> dict:
    """ms per frame (medians over runs) of the methods on one sequence, wall clock and this
    process's CPU time (on a shared machine the wall clock also counts the other jobs' turns);
    em-vrr, dyn-vkf and none are the references measured in the same runs."""
    obs = [f.observation for f in frames]
    motions = [e.T_cur_prev for e in make_estimator("em-p").estimate_sequence(obs)]
    names = ("em-pcac", "em-vrr", "dyn-pcac", "dyn-vkf", "none")
    wall, cpu = {k: [] for k in names}, {k: [] for k in names}

    def timed(name, fn, n):
        t0, c0 = time.perf_counter(), time.process_time()
        fn()
        wall[name].append(1e3 * (time.perf_counter() - t0) / n)
        cpu[name].append(1e3 * (time.process_time() - c0) / n)

    est_pcac = make_estimator("em-pcac")
    for _ in range(runs):
        for name, est in (("em-pcac", est_pcac), ("em-vrr", make_estimator("em-vrr"))):
            timed(name, lambda: est.estimate_sequence(obs), len(obs))
        for dyn in ("dyn-pcac", "dyn-vkf", "none"):
            acc = Accumulator(5, dyn)
            timed(dyn, lambda: [acc.push(f, T) for f, T in zip(frames, motions)], len(frames))
    out = {k: statistics.median(v) for k, v in wall.items()}
    out.update({f"{k}_cpu": statistics.median(v) for k, v in cpu.items()})
    out["load"] = load_average()
    return out


class BevEncoder(torch.nn.Module):
    """The alternative measured for part 1: PCAc's coarse BEV (pillar means on a grid, 2D convs per
    scan, features read back at the points), the width of the edge-conv encoder."""

    def __init__(self, channels: int, cell: float = 0.4, size: int = 128):
        super().__init__()
        self.cell, self.size = cell, size
        c = channels
        self.net = torch.nn.Sequential(
            torch.nn.Conv2d(6, c, 3, padding=1), torch.nn.ReLU(), torch.nn.Conv2d(c, c, 3, padding=1), torch.nn.ReLU(),
            torch.nn.Conv2d(c, c, 3, stride=2, padding=1), torch.nn.ReLU(), torch.nn.Conv2d(c, c, 3, padding=1),
            torch.nn.ReLU(), torch.nn.Upsample(scale_factor=2), torch.nn.Conv2d(c, c, 3, padding=1))

    def forward(self, pts, mask):
        G, n, _ = pts.shape
        ix = ((pts[..., 0] / self.cell).long()).clamp(0, self.size - 1)
        iy = ((pts[..., 1] / self.cell + self.size / 2).long()).clamp(0, self.size - 1)
        cell = (torch.arange(G)[:, None] * self.size + iy) * self.size + ix
        feats = torch.cat([pts[..., :5], torch.ones_like(pts[..., :1])], -1) * mask[..., None]
        grid = torch.zeros(G * self.size * self.size, 6).index_add_(0, cell.reshape(-1), feats.reshape(-1, 6))
        grid = grid[:, :5] / grid[:, 5:].clamp_min(1)
        grid = torch.cat([grid, (grid[:, :1] != 0).float()], 1)
        img = grid.reshape(G, self.size, self.size, 6).permute(0, 3, 1, 2)
        out = self.net(img).permute(0, 2, 3, 1).reshape(G * self.size * self.size, -1)
        return out[cell.reshape(-1)].reshape(G, n, -1)


def encoder_choice(frames, runs: int) -> dict:
    """Forward and forward+backward ms of the two encoders on the same 5-scan window."""
    from accumulate.pcac.config import PcacConfig
    from accumulate.pcac.data import collate, window_inputs
    from accumulate.pcac.model import ScanEncoder, knn

    j = min(15, len(frames))  # frames 10-14 (the last five of a short --frames check)
    obs = [f.observation for f in frames[j - 5:j]][::-1]
    b = collate([window_inputs(obs)])
    B, S, N, _ = b["points"].shape
    pts, mask, v = b["points"].reshape(B * S, N, 5), b["mask"].reshape(B * S, N), b["v_init"].reshape(B * S, 3)
    cfg = PcacConfig()
    edge, bev = ScanEncoder(cfg), BevEncoder(cfg.enc_channels)
    out = {}
    for name, fn in (("edge", lambda: edge(pts, mask, v)["feat"]), ("bev", lambda: bev(pts, mask))):
        fwd, both = [], []
        for _ in range(runs):
            t0 = time.perf_counter()
            with torch.no_grad():
                fn()
            fwd.append(1e3 * (time.perf_counter() - t0))
            t0 = time.perf_counter()
            fn().sum().backward()
            both.append(1e3 * (time.perf_counter() - t0))
        out[name] = {"forward_ms": statistics.median(fwd), "train_ms": statistics.median(both)}
    out["points"] = int(mask.sum())
    # neighbour indices over the whole window (the spatio-temporal module's graph): torch or scipy
    xyz = pts[..., :3][mask][None]
    one = torch.ones(1, xyz.shape[1], dtype=torch.bool)
    t_torch, t_tree = [], []
    for _ in range(runs):
        t0 = time.perf_counter()
        torch.topk(torch.cdist(xyz, xyz), cfg.st_k, dim=-1, largest=False)
        t_torch.append(1e3 * (time.perf_counter() - t0))
        t0 = time.perf_counter()
        knn(xyz, one, cfg.st_k)
        t_tree.append(1e3 * (time.perf_counter() - t0))
    out["knn_torch_ms"], out["knn_tree_ms"] = statistics.median(t_torch), statistics.median(t_tree)
    return out


# --------------------------------------------------------------------------------------------
# pictures
# --------------------------------------------------------------------------------------------
COLOURS = {0: "#9e9e9e", 1: "#d62728", 2: "#1f77b4"}
NAMES = {0: "static", 1: "dynamic", 2: "clutter (false alarm / ghost)"}


def _scatter(ax, xy, cls, title, size=6):
    for c in (0, 2, 1):
        m = cls == c
        ax.scatter(xy[m, 1], xy[m, 0], s=size, c=COLOURS[c], label=f"{NAMES[c]} ({int(m.sum())})", linewidths=0)
    ax.set_xlim(30, -30)
    ax.set_ylim(0, 52)
    ax.set_aspect("equal")
    ax.set_xlabel("y (m, left)")
    ax.set_ylabel("x (m, forward)")
    ax.set_title(title, fontsize=9)
    ax.legend(loc="upper right", fontsize=7, markerscale=2)


def picture_synthetic(seqs, path: Path) -> None:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    from accumulate.pcac.data import window_inputs
    from accumulate.pcac.inference import PcacRunner
    from accumulate.pcac.targets import window_targets

    frames = seqs[0]
    j = min(40, len(frames) - 1)
    win = [frames[j - s] for s in range(5)]
    inputs = window_inputs([f.observation for f in win])
    res, tg = PcacRunner().run(inputs), window_targets(win)
    fig, axes = plt.subplots(1, 3, figsize=(15, 5.5))
    _scatter(axes[0], res.x_ref, tg.cls, "truth (5 scans, ego-compensated by em-pcac)")
    _scatter(axes[1], res.x_ref, res.cls, "dyn-pcac segmentation")
    corrected = res.x_corr
    _scatter(axes[2], corrected, res.cls, "after the per-instance motion")
    fig.suptitle(f"benchmark sequence 0 (urban, seed 0), frame {j}: BEV, radar frame", fontsize=10)
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)


def picture_vod(path: Path) -> list[dict]:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    from accumulate.pcac.data import window_inputs
    from accumulate.pcac.inference import PcacRunner
    from radsim.datasets.vod import VodDataset

    ds = VodDataset(VOD_EXAMPLE, lidar=False)
    runner = PcacRunner()
    fig, axes = plt.subplots(1, len(ds), figsize=(5 * len(ds), 5.5))
    rows = []
    for ax, i in zip(np.atleast_1d(axes), range(len(ds))):
        f = ds[i]
        res = runner.run(window_inputs([f.observation]))
        cls = res.cls
        # VoD's own compensated radial velocity, as a reference the model never reads
        vrc = f.observation.radar[:, 5]
        moving = np.abs(vrc) > 0.5
        rows.append({"frame": f.observation.frame_id, "points": len(cls), "static": int((cls == 0).sum()),
                     "dynamic": int((cls == 1).sum()), "clutter": int((cls == 2).sum()),
                     "vod_moving": int(moving.sum()), "dynamic_and_moving": int(((cls == 1) & moving).sum())})
        _scatter(ax, res.x_ref, cls, f"VoD frame {f.observation.frame_id} (one scan), dyn-pcac")
        ax.scatter(res.x_ref[moving, 1], res.x_ref[moving, 0], s=28, facecolors="none", edgecolors="k",
                   linewidths=0.5, label="|v_r_compensated| > 0.5 m/s (VoD)")
        ax.legend(loc="upper right", fontsize=7, markerscale=1.5)
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)
    return rows


# --------------------------------------------------------------------------------------------
def fmt_rows(rows, columns) -> str:
    return markdown_table([{c: r.get(c, "") for c in columns} for r in rows], columns)


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--out", type=Path, default=RESULTS / "pcac.md")
    ap.add_argument("--speed-runs", type=int, default=5)
    ap.add_argument("--no-tables", action="store_true", help="speed, metrics and pictures only")
    ap.add_argument("--frames", type=int, default=None, help=f"frames per sequence (default {pt.CONFIG['frames']}; "
                    "fewer for a quick check, not for the results)")
    args = ap.parse_args(argv)
    torch.set_num_threads(1)
    from accumulate.pcac.inference import DEFAULT_CHECKPOINT, load_checkpoint

    _, meta = load_checkpoint(DEFAULT_CHECKPOINT)
    # paper_tables' benchmark (its Tables 1 and 3 hold em-pcac and dyn-pcac), Table 3 also with em-pcac's ego
    config = {**pt.CONFIG, "table3_ego": ["em-p", "em-pcac", "em-oracle"], **({"frames": args.frames} if args.frames else {})}
    mach = {"cpu": cpu_model(), "load": load_average()}
    t0 = time.perf_counter()
    seqs, info = pt.simulate(config)
    timing = {}
    t1 = t3 = None
    if not args.no_tables:
        t = time.perf_counter()
        t1 = table1(seqs, config)
        timing["table1"] = time.perf_counter() - t
        log(f"table 1: {timing['table1']:.0f} s")
        t = time.perf_counter()
        t3 = table3(seqs, config)
        timing["table3"] = time.perf_counter() - t
        log(f"table 3: {timing['table3']:.0f} s")
    t = time.perf_counter()
    metrics = model_metrics(seqs)
    timing["metrics"] = time.perf_counter() - t
    radar_only = [[dataclasses.replace(f, observation=dataclasses.replace(f.observation, lidar=None)) for f in s]
                  for s in seqs]
    sp = speed(radar_only[0], args.speed_runs)
    enc = encoder_choice(radar_only[0], args.speed_runs * 2)
    picture_synthetic(seqs, RESULTS / "pcac_segmentation_synthetic.png")
    vod = picture_vod(RESULTS / "pcac_vod_example.png") if (VOD_EXAMPLE / "radar").is_dir() else []
    timing["total"] = time.perf_counter() - t0
    md = render(config, info, mach, timing, meta, t1, t3, metrics, sp, enc, vod)
    args.out.write_text(md)
    print(md)
    return 0


def render(config, info, mach, timing, meta, t1, t3, metrics, sp, enc, vod) -> str:
    n_frames = sum(i["frames"] for i in info)
    p = ["# Learned accumulation (PCAc-style) on the paper-tables benchmark", "",
         "Produced by `python benchmarks/pcac_eval.py`; the checkpoints by `python benchmarks/train_pcac.py` "
         f"(data seeds {meta.get('data_seeds')}, best epoch {meta.get('best_epoch', 0) + 1}; see "
         "[pcac_training.md](pcac_training.md)). Errors against exact truth, as in "
         "[paper_tables.md](paper_tables.md).", "",
         "## Benchmark", "",
         f"- The sequences of `paper_tables.py`: {', '.join(config['scenarios'])} x seeds {config['seeds']}, "
         f"{config['frames']} frames each ({n_frames} frames), VoD radar and timing (capture stamps hidden), default "
         "odometry noise. None of these seeds was used in training.",
         f"- Machine: 2-core {mach['cpu']}, one torch thread, shared with other jobs (1-min load at start "
         f"{mach['load']:.1f}); wall time {timing['total']:.0f} s.", ""]
    if t1 is not None:
        p += ["## Table 1 with em-pcac (5 scans, no dynamic correction)", "",
              f"`{NO_DOPPLER}`: the geometry-only checkpoint (x, y, z, RCS, scan age; planar Kabsch on the "
              "soft matches), as the seed paper ran PCAc on VoD.", "",
              fmt_rows(t1, pt.T1_COLUMNS), "",
              "## Table 3 with dyn-pcac (5 scans)", "",
              "`dyn-pcac` compensates the window with the given ego-motion (the row's `ego`) and moves the points "
              "of its instances; `dyn-pcac (compensate=model)` replaces, for those points, the given ego-motion by "
              "its own (PCAc's pipeline, as in the paper's Dyn-PCAc); `dyn-pcac (no Doppler)`: the geometry-only "
              "checkpoint. Columns as in paper_tables.md.", "",
              fmt_rows(t3, pt.ACC_COLUMNS), ""]
    p += ["## The model's metrics (every 5-scan window of the benchmark)", "",
          "Segmentation IoU over all points of a window; instances matched one to one at point IoU >= 0.5; motion "
          "error of the truly dynamic past-scan points after correction (`uncorrected`: ego-compensated only); ego "
          "error of the previous scan's motion (what em-pcac returns) and of its fitted interval.", "",
          fmt_rows(metrics, METRIC_COLUMNS), "",
          "## Speed (ms per frame, medians of runs on benchmark sequence 0, radar only)", "",
          "| method | wall ms / frame | CPU ms / frame |", "|---|---|---|",
          *[f"| {k} | {sp[k]:.2f} | {sp[k + '_cpu']:.2f} |" for k in ("em-pcac", "em-vrr", "dyn-pcac", "dyn-vkf", "none")],
          "",
          f"1-min load average at the end: {sp['load']:.1f}. `dyn-pcac`, `dyn-vkf`, `none`: the whole accumulation "
          "of 5 scans with em-p's motions, the model included for dyn-pcac (a 5-scan window per frame, each scan "
          "encoded once); em-pcac runs on the last two scans.", "",
          f"Encoder choice (part 1, one 5-scan window, {enc['points']} points): k-NN edge convolutions "
          f"{enc['edge']['forward_ms']:.1f} ms forward / {enc['edge']['train_ms']:.1f} ms forward + backward; a "
          f"coarse BEV grid (0.4 m cells, 128 x 128, the same width) {enc['bev']['forward_ms']:.1f} / "
          f"{enc['bev']['train_ms']:.1f} ms. Radar gives ~300 points a scan: a grid is > 99 % empty and its "
          "convolutions cost the same whatever the points, the k-NN graph scales with them. Neighbour "
          f"indices over the window's {enc['points']} points: `torch.cdist` + `topk` {enc['knn_torch_ms']:.1f} ms, "
          f"scipy's k-d tree {enc['knn_tree_ms']:.1f} ms (the model uses the tree; indices carry no gradient).", ""]
    p += ["## Pictures", "",
          "![synthetic](pcac_segmentation_synthetic.png)", "",
          "A benchmark frame (5 scans): truth, the predicted classes and the cloud after the per-instance motion.", ""]
    if vod:
        p += ["![vod](pcac_vod_example.png)", "",
              "The three real VoD example scans through `VodDataset` (no truth; the frames are not consecutive, so "
              "each is a 1-scan window: the segmentation rests on its Doppler and geometry alone). Black rings: "
              "VoD's own `|v_r_compensated| > 0.5 m/s`, which the model does not read.", "",
              fmt_rows(vod, ("frame", "points", "static", "dynamic", "clutter", "vod_moving", "dynamic_and_moving")),
              ""]
    p += ["## Targets of issue 16", ""]
    if t1 is not None and t3 is not None:
        p += [f"- {s}" for s in findings(t1, t3)]
    ok = sp["dyn-pcac_cpu"] <= 30 and sp["em-pcac_cpu"] <= 30
    p += [f"- inference <= 30 ms per 5-scan frame: dyn-pcac {sp['dyn-pcac_cpu']:.1f} ms CPU "
          f"({sp['dyn-pcac']:.1f} ms wall at load {sp['load']:.1f}; the whole 5-scan accumulation), em-pcac "
          f"{sp['em-pcac_cpu']:.1f} ms CPU: **{'met' if ok else 'missed'}** (CPU time of this process; the wall "
          "clock on a shared machine also counts other jobs' turns)."]
    return "\n".join(p) + "\n"


def findings(t1, t3) -> list[str]:
    by1 = {r["method"]: r for r in t1}
    by3 = {(r["ego"], r["dyn"]): r for r in t3}
    out = []
    e, g = by1["em-pcac"], by1["em-g-radar"]
    ok = e["rpe_trans_median_m"] < g["rpe_trans_median_m"]
    out.append(f"em-pcac median translation error {e['rpe_trans_median_m']:.3f} m against em-g-radar's "
               f"{g['rpe_trans_median_m']:.3f} m (target: below): **{'met' if ok else 'missed'}**; no Doppler "
               f"{by1[NO_DOPPLER]['rpe_trans_median_m']:.3f} m; em-dicp {by1['em-dicp']['rpe_trans_median_m']:.3f} m.")
    p, v = by3[("em-p", "dyn-pcac")], by3[("em-p", "dyn-vkf")]
    ok = p["tail_fraction"] <= v["tail_fraction"] and p["dynamic_err_median_m"] <= v["dynamic_err_median_m"]
    out.append(f"em-p + dyn-pcac: tail fraction {p['tail_fraction']:.3f}, dynamic error median "
               f"{p['dynamic_err_median_m']:.3f} m against dyn-vkf's {v['tail_fraction']:.3f} and "
               f"{v['dynamic_err_median_m']:.3f} m (target: at or below both): **{'met' if ok else 'missed'}**.")
    for name in DYN_VARIANTS:
        r = by3[("em-p", name)]
        out.append(f"em-p + {name}: tails {r['tail_fraction']:.3f}, dynamic median {r['dynamic_err_median_m']:.3f} m.")
    return out


if __name__ == "__main__":
    sys.exit(main())
