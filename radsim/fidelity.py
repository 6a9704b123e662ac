"""How much do simulated radar scans look like real ones? Per-attribute distances against a VoD tree.

::

    radsim fidelity --real PATH/TO/view_of_delft_PUBLIC --out report/
    radsim fidelity --real VOD_EXAMPLE_FRAMES --scenario urban intersection --seeds 3 --frames 10 --out r/
    radsim fidelity --real VOD_EXAMPLE_FRAMES --spec drive.toml --out r/      # your own scene and sensors

compares the single radar scans of any VoD-layout tree (``DIR/radar/training/velodyne/NNNNN.bin``:
real VoD, its example frames, or a tree written by ``radsim generate``) with scans simulated by
radsim (every scenario x seed, ``--frames`` scans per sequence spread evenly over its drive).
Per attribute, point by point: ``range`` (m), ``azimuth`` and ``elevation`` (deg, radar frame),
``rcs`` (dBsm, VoD's column), ``v_r_compensated`` (m/s); per scan: ``points_per_scan``. It writes

- ``OUT/fidelity.csv``: one row per attribute, the two-sample Kolmogorov-Smirnov distance (KS),
  the Wasserstein-1 distance (in the attribute's unit), medians, 5 / 95 % quantiles and counts;
- ``OUT/fidelity.png``: overlaid normalised histograms per attribute, RCS-vs-range and
  azimuth-vs-range densities of both;
- ``OUT/fidelity.md``: the table, the static share (``|v_r_compensated| < 0.3 m/s``) and how it was made.

**Bounded memory.** The scans are streamed (one file at a time, with a progress bar on a terminal)
into fixed histograms (:data:`ATTRIBUTES`: 0.01 of the attribute's unit per bin, one count per
point; 1 per bin for points per scan), so memory does not grow with the number of scans (about
1.3 MB per side for the whole of VoD as for three scans). The distances are computed from the
histograms: for the samples quantised to the bin edges they are exact (both empirical CDFs are
step functions between edges, so KS is their largest difference at an edge and Wasserstein-1 the
sum of ``|F_real - F_syn| * width`` over the edges). Against the unquantised samples Wasserstein-1
is exact to less than one bin width (quantisation by floor is monotone and moves each value by
less than a width), and KS to the largest share of either sample inside a single bin (the CDFs
can cross inside a bin by at most what the bin holds; reported as ``ks_resolution`` in the
markdown: ~1e-3 for three real scans, less for more). Quantiles are the bin's centre, exact to
half a bin width.
"""
from __future__ import annotations

import argparse
import csv
import math
import sys
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from .cli import at_least
from .datasets import vod_files as vf
from .errors import OptionError
from .outputs import claim_report, record_report

STATIC_SPEED_MPS = 0.3  # |v_r_compensated| below this counts as static (VoD: ~80 % of points)


@dataclass(frozen=True)
class Binning:
    """Fixed histogram of one attribute: ``bins`` of ``width`` from ``lo`` (values outside are
    counted in the first / last bin and reported)."""

    unit: str
    label: str
    lo: float
    width: float
    bins: int
    discrete: bool = False  # integer-valued (points per scan): a quantile is its bin's left edge

    @property
    def hi(self) -> float:
        return self.lo + self.width * self.bins

    def index(self, values: np.ndarray) -> np.ndarray:
        return np.clip(np.floor((values - self.lo) / self.width), 0, self.bins - 1).astype(np.int64)


#: Per-point attributes and points per scan: bins of 0.01 m / deg / dB, 0.001 m/s, and 1 point.
ATTRIBUTES = {
    "range": Binning("m", "range (m)", 0.0, 0.01, 40_000),  # 0-400 m
    "azimuth": Binning("deg", "azimuth (deg)", -180.0, 0.01, 36_000),
    "elevation": Binning("deg", "elevation (deg)", -90.0, 0.01, 18_000),
    "rcs": Binning("dBsm", "RCS (dBsm)", -100.0, 0.01, 20_000),
    # finer: static points of real scans crowd within a few mm/s of 0
    "v_r_compensated": Binning("m/s", "v_r compensated (m/s)", -60.0, 0.001, 120_000),
    "points_per_scan": Binning("points", "points per scan", 0.0, 1.0, 20_000, discrete=True),
}
#: Grids of the two density panels (display only): range x RCS and range x azimuth.
DENSITY_GRID = {"range": (0.0, 120.0, 120), "rcs": (-60.0, 40.0, 100), "azimuth": (-90.0, 90.0, 90)}


def scan_attributes(scan: np.ndarray) -> dict[str, np.ndarray]:
    """The per-point attributes of one radar scan in VoD columns ``(N, 7)``."""
    xyz = np.asarray(scan[:, :3], dtype=np.float64)
    r = np.linalg.norm(xyz, axis=1)
    el = np.degrees(np.arcsin(np.clip(xyz[:, 2] / np.maximum(r, 1e-12), -1.0, 1.0)))
    return {"range": r, "azimuth": np.degrees(np.arctan2(xyz[:, 1], xyz[:, 0])), "elevation": el,
            "rcs": np.asarray(scan[:, 3], np.float64), "v_r_compensated": np.asarray(scan[:, 5], np.float64)}


@dataclass
class ScanStatistics:
    """Streaming histograms of one side (real or synthetic): :meth:`add` one scan at a time."""

    counts: dict[str, np.ndarray] = field(default_factory=lambda: {k: np.zeros(b.bins, np.int64)
                                                                    for k, b in ATTRIBUTES.items()})
    outside: dict[str, int] = field(default_factory=lambda: dict.fromkeys(ATTRIBUTES, 0))
    density: dict[str, np.ndarray] = field(default_factory=lambda: {
        "rcs": np.zeros((DENSITY_GRID["range"][2], DENSITY_GRID["rcs"][2]), np.int64),
        "azimuth": np.zeros((DENSITY_GRID["range"][2], DENSITY_GRID["azimuth"][2]), np.int64)})
    scans: int = 0
    points: int = 0
    static: int = 0

    def add(self, scan: np.ndarray) -> None:
        values = scan_attributes(scan)
        values["points_per_scan"] = np.array([float(len(scan))])
        for key, b in ATTRIBUTES.items():
            v = values[key]
            self.counts[key] += np.bincount(b.index(v), minlength=b.bins)
            self.outside[key] += int(np.count_nonzero((v < b.lo) | (v >= b.hi)))
        ri = _grid_index(values["range"], DENSITY_GRID["range"])
        for key in ("rcs", "azimuth"):
            np.add.at(self.density[key], (ri, _grid_index(values[key], DENSITY_GRID[key])), 1)
        self.scans += 1
        self.points += len(scan)
        self.static += int(np.count_nonzero(np.abs(values["v_r_compensated"]) < STATIC_SPEED_MPS))

    @property
    def static_share(self) -> float:
        return self.static / self.points if self.points else float("nan")


def _grid_index(v: np.ndarray, grid) -> np.ndarray:
    lo, hi, n = grid
    return np.clip(np.floor((v - lo) / (hi - lo) * n), 0, n - 1).astype(np.int64)


# --- distances from histograms ---------------------------------------------------------------------
def ks_distance(h1: np.ndarray, h2: np.ndarray) -> float:
    """Two-sample KS distance of two histograms on the same bins (exact for the binned samples)."""
    if h1.sum() == 0 or h2.sum() == 0:
        return float("nan")
    return float(np.max(np.abs(np.cumsum(h1) / h1.sum() - np.cumsum(h2) / h2.sum())))


def wasserstein_distance(h1: np.ndarray, h2: np.ndarray, width: float) -> float:
    """Wasserstein-1 distance of two histograms on the same bins, in the unit of ``width``."""
    if h1.sum() == 0 or h2.sum() == 0:
        return float("nan")
    return float(np.sum(np.abs(np.cumsum(h1) / h1.sum() - np.cumsum(h2) / h2.sum())) * width)


def quantile(h: np.ndarray, b: Binning, q: float) -> float:
    """The ``q`` quantile of a histogram (the centre of the bin where the CDF reaches ``q``)."""
    n = h.sum()
    if n == 0:
        return float("nan")
    i = int(np.searchsorted(np.cumsum(h), q * n, side="left"))
    return b.lo + (min(i, b.bins - 1) + (0.0 if b.discrete else 0.5)) * b.width


def ks_resolution(h1: np.ndarray, h2: np.ndarray) -> float:
    """Bound on |binned KS - KS of the unbinned samples|: the largest share of either in one bin."""
    return float(max(h1.max() / max(h1.sum(), 1), h2.max() / max(h2.sum(), 1)))


CSV_COLUMNS = ["attribute", "ks", "wasserstein", "real_median", "synthetic_median", "real_p05", "real_p95",
               "synthetic_p05", "synthetic_p95", "real_points", "synthetic_points"]


def compare(real: ScanStatistics, synthetic: ScanStatistics) -> list[dict]:
    """One row per attribute (:data:`CSV_COLUMNS`)."""
    rows = []
    for key, b in ATTRIBUTES.items():
        h1, h2 = real.counts[key], synthetic.counts[key]
        rows.append({"attribute": key, "ks": ks_distance(h1, h2), "wasserstein": wasserstein_distance(h1, h2, b.width),
                     "real_median": quantile(h1, b, 0.5), "synthetic_median": quantile(h2, b, 0.5),
                     "real_p05": quantile(h1, b, 0.05), "real_p95": quantile(h1, b, 0.95),
                     "synthetic_p05": quantile(h2, b, 0.05), "synthetic_p95": quantile(h2, b, 0.95),
                     "real_points": int(h1.sum()), "synthetic_points": int(h2.sum())})
    return rows


# --- the two sides -----------------------------------------------------------------------------------
def radar_folder(root) -> Path:
    return Path(root) / "radar" / "training" / "velodyne"


def real_scan_files(root) -> list[Path]:
    """The single radar scans of a VoD-layout tree, in frame order; VodFormatError naming the folder
    when there are none."""
    folder = radar_folder(root)
    files = sorted((p for p in folder.glob("*.bin") if p.stem.isdigit() and len(p.stem) >= 5),
                   key=lambda p: int(p.stem)) if folder.is_dir() else []
    if not files:
        raise vf.VodFormatError(folder, "no radar scans (NNNNN.bin); --real must be a VoD-layout tree "
                                        "holding radar/training/velodyne/")
    return files


def synthetic_frame_indices(n_frames: int, frames: int) -> list[int]:
    """``frames`` indices spread evenly over a sequence of ``n_frames`` (first and last included)."""
    if frames >= n_frames:
        return list(range(n_frames))
    return sorted({int(round(x)) for x in np.linspace(0, n_frames - 1, frames)})


def _bar(items, total: int, desc: str, progress: bool):
    from tqdm import tqdm

    return tqdm(items, total=total, desc=desc, unit="scan", disable=not (progress and sys.stderr.isatty()))


def measure_real(root, progress: bool = True) -> ScanStatistics:
    """Histograms of every single radar scan of a VoD tree, one file at a time."""
    files = real_scan_files(root)
    stats = ScanStatistics()
    for path in _bar(files, len(files), "real scans", progress):
        stats.add(vf.read_bin(path, vf.RADAR_WIDTH))
    return stats


def measure_synthetic(scenarios=("urban", "intersection"), seeds: int = 3, frames: int = 10, radar="vod",
                      progress: bool = True) -> ScanStatistics:
    """Histograms of simulated scans: every scenario (a preset or a spec file) x seed
    ``0..seeds-1``, ``frames`` per sequence; ``radar`` None: each spec's own radar (``vod`` for presets)."""
    from .simulator import Simulator
    from .specs.spec import is_spec_path

    stats = ScanStatistics()
    jobs = [(sc, seed) for sc in scenarios for seed in range(seeds)]
    with _bar(None, len(jobs) * frames, "simulated scans", progress) as bar:
        for sc, seed in jobs:
            own = {} if radar is None and is_spec_path(sc) else {"radar": radar or "vod"}
            sim = Simulator(sc, seed=seed, lidar=False, **own)
            for j in synthetic_frame_indices(len(sim), frames):
                stats.add(sim.frame(j).radar)
                bar.update()
    return stats


# --- report ------------------------------------------------------------------------------------------
def _fmt(x) -> str:
    if isinstance(x, (int, np.integer)):
        return str(int(x))
    return "nan" if not math.isfinite(x) else f"{x:.4g}"


def write_csv(rows: list[dict], path: Path) -> None:
    lines = [",".join(CSV_COLUMNS)] + [",".join(_fmt(r[c]) if c != "attribute" else r[c] for c in CSV_COLUMNS)
                                        for r in rows]
    vf.atomic_write(path, "\n".join(lines) + "\n")


def markdown(rows: list[dict], real: ScanStatistics, synthetic: ScanStatistics, real_name: str,
             synthetic_name: str) -> str:
    out = [f"Real: {real_name}, {real.scans} scans, {real.points} points. Synthetic: {synthetic_name}, "
           f"{synthetic.scans} scans, {synthetic.points} points.", "",
           "| attribute | KS | KS resolution | Wasserstein | real median | synthetic median | real 5-95 % | "
           "synthetic 5-95 % |", "|---|---|---|---|---|---|---|---|"]
    for r in rows:
        key = r["attribute"]
        u = ATTRIBUTES[key].unit
        res = ks_resolution(real.counts[key], synthetic.counts[key]) if key != "points_per_scan" else 0.0
        out.append(f"| {key} | {r['ks']:.3f} | {res:.0e} | {_fmt(r['wasserstein'])} {u} | {_fmt(r['real_median'])} | "
                   f"{_fmt(r['synthetic_median'])} | {_fmt(r['real_p05'])} .. {_fmt(r['real_p95'])} | "
                   f"{_fmt(r['synthetic_p05'])} .. {_fmt(r['synthetic_p95'])} |")
    clipped = {k: real.outside[k] + synthetic.outside[k] for k in ATTRIBUTES if real.outside[k] + synthetic.outside[k]}
    out += ["", f"Static share (|v_r_compensated| < {STATIC_SPEED_MPS} m/s): real {real.static_share:.3f}, "
            f"synthetic {synthetic.static_share:.3f}.", "",
            f"Distances from fixed histograms (bins of 0.01 m, deg, dB, 0.001 m/s; 1 point per scan): Wasserstein "
            f"exact to one bin width, quantiles to half of one, KS to its resolution (the largest share of either "
            f"sample in one bin; points per scan are integers, exact). "
            f"With n real and m synthetic values, two samples of one distribution differ by KS "
            f"~1.36 sqrt((n + m) / (n m)) at the 5 % level (~{1.36 * math.sqrt(1 / max(real.points, 1) + 1 / max(synthetic.points, 1)):.3f} "
            f"per point here).",
            ""]
    if clipped:
        out += [f"Values outside the histogram ranges (counted at the edges): {clipped}.", ""]
    return "\n".join(out)


def plot(real: ScanStatistics, synthetic: ScanStatistics, rows: list[dict], path: Path) -> None:
    """Overlaid normalised histograms per attribute plus the two density panels per side."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, axes = plt.subplots(2, 5, figsize=(22, 8.5))
    ks = {r["attribute"]: r["ks"] for r in rows}
    for ax, (key, b) in zip(axes.ravel()[:6], ATTRIBUTES.items()):
        h1, h2 = real.counts[key], synthetic.counts[key]
        both = h1 + h2
        nz = np.flatnonzero(both)
        if len(nz) == 0:
            ax.set_visible(False)
            continue
        # display range: 0.5-99.5 % of both, in ~60 display bins made of whole histogram bins
        cdf = np.cumsum(both) / both.sum()
        i0, i1 = int(np.searchsorted(cdf, 0.005)), int(np.searchsorted(cdf, 0.995)) + 1
        step = max(1, (i1 - i0) // 60)
        for h, label, color in ((h1, "real", "k"), (h2, "synthetic", "tab:orange")):
            if h.sum() == 0:
                continue
            coarse = np.add.reduceat(h[i0:i1], np.arange(0, i1 - i0, step)) / h.sum() / (step * b.width)
            edges = b.lo + b.width * (i0 + np.arange(len(coarse) + 1) * step)
            ax.stairs(coarse, edges, label=f"{label} (n={int(h.sum())})", color=color, lw=1.5)
        ax.set_xlabel(b.label)
        ax.set_ylabel(f"density (1/{b.unit})")
        ax.set_title(f"{key}: KS {ks[key]:.3f}")
        ax.legend(fontsize=8)
    panels = [(real, "rcs", "real"), (synthetic, "rcs", "synthetic"), (real, "azimuth", "real"),
              (synthetic, "azimuth", "synthetic")]
    for ax, (st, key, side) in zip(axes.ravel()[6:], panels):
        lo_r, hi_r, _ = DENSITY_GRID["range"]
        lo, hi, _ = DENSITY_GRID[key]
        d = st.density[key].T / max(st.points, 1)
        im = ax.imshow(np.where(d > 0, d, np.nan), origin="lower", aspect="auto", extent=(lo_r, hi_r, lo, hi),
                       cmap="viridis", norm=matplotlib.colors.LogNorm())
        ax.set_xlabel("range (m)")
        ax.set_ylabel(ATTRIBUTES[key].label)
        ax.set_title(f"{side}: {key} vs range")
        fig.colorbar(im, ax=ax, label="share of points per cell")
    fig.tight_layout()
    path.parent.mkdir(parents=True, exist_ok=True)
    tmp = path.with_name(f".{path.name}.tmp.png")
    fig.savefig(tmp, dpi=90)
    plt.close(fig)
    tmp.replace(path)


@dataclass
class FidelityReport:
    rows: list[dict]
    real: ScanStatistics
    synthetic: ScanStatistics
    markdown: str


FIDELITY_FILES = ("fidelity.csv", "fidelity.png", "fidelity.md")  # what a report writes into OUT


def fidelity(real_dir, out=None, scenarios=("urban", "intersection"), seeds: int = 3, frames: int = 10,
             radar="vod", progress: bool = True, title: str = "Radar fidelity", specs=()) -> FidelityReport:
    """Compare the radar scans of the VoD tree ``real_dir`` with simulated ones (the presets
    ``scenarios`` and the spec files ``specs``); write the report to ``out`` (``fidelity.csv``,
    ``fidelity.png``, ``fidelity.md``) when given. ``radar`` None: ``vod`` for the presets, each
    spec's own radar."""
    from .scenario import PRESETS
    from .sensors.radar import RadarConfig
    from .specs import Spec

    unknown = [s for s in scenarios if s not in PRESETS]
    if unknown:  # before streaming what may be thousands of real scans
        raise OptionError(f"--scenario: unknown preset {unknown[0]!r}; choose from {', '.join(PRESETS)}")
    for path in specs:
        Spec.load(path)  # every problem named before any work
    if out is not None:
        claim_report(out, FIDELITY_FILES)
    scenarios = tuple(scenarios) + tuple(str(p) for p in specs)
    if radar is not None:
        RadarConfig.coerce(radar, "--radar")
    real = measure_real(real_dir, progress)
    synthetic = measure_synthetic(tuple(scenarios), seeds, frames, radar, progress)
    rows = compare(real, synthetic)
    if radar is None:
        radar_name = "vod` (presets) / each spec's own `radar" if specs else "vod"
    else:
        radar_name = radar if isinstance(radar, str) else "custom"
    syn_name = (f"radsim `{radar_name}` radar, {' + '.join(scenarios)}, seeds 0-{seeds - 1}, "
                f"{frames} frames per sequence spread over its drive")
    md = f"# {title}\n\n" + markdown(rows, real, synthetic, f"`{real_dir}`", syn_name) + \
        "\n![fidelity](fidelity.png)\n"
    if out is not None:
        out = Path(out)
        record_report(out, FIDELITY_FILES)
        write_csv(rows, out / "fidelity.csv")
        plot(real, synthetic, rows, out / "fidelity.png")
        vf.atomic_write(out / "fidelity.md", md)
    return FidelityReport(rows, real, synthetic, md)


# --- command line ------------------------------------------------------------------------------------
def add_arguments(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("--real", required=True, metavar="DIR", help="a VoD-layout tree (radar/training/velodyne)")
    parser.add_argument("--scenario", nargs="+", default=None, metavar="NAME",
                        help="scenario presets to simulate (default: urban intersection; none with --spec)")
    parser.add_argument("--spec", nargs="+", default=[], metavar="FILE",
                        help="spec files to simulate (their own radar unless --radar is given)")
    parser.add_argument("--seeds", type=at_least(1), default=3, help="seeds 0..N-1 per scenario (default 3)")
    parser.add_argument("--frames", type=at_least(1), default=10,
                        help="scans per sequence, spread over it (default 10)")
    parser.add_argument("--radar", default=None, metavar="PRESET",
                        help="radar preset (default: vod for the presets, a spec's own radar)")
    parser.add_argument("--out", required=True, help="output folder (fidelity.csv, fidelity.png, fidelity.md)")
    parser.add_argument("--no-progress", action="store_true", help="no progress bar")


def run(args) -> int:
    scenarios = args.scenario if args.scenario is not None else ([] if args.spec else ["urban", "intersection"])
    report = fidelity(args.real, args.out, scenarios, args.seeds, args.frames, args.radar,
                      progress=not args.no_progress, specs=args.spec)
    print(report.markdown)
    print(f"wrote {Path(args.out) / 'fidelity.csv'}, fidelity.png, fidelity.md")
    return 0


__all__ = ["ATTRIBUTES", "ScanStatistics", "compare", "fidelity", "ks_distance", "measure_real",
           "measure_synthetic", "wasserstein_distance"]
