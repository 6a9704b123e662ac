"""``radsim sweep``: score a grid of scenarios x seeds x parameter values x estimators x correctors x
horizons, on this machine's processes or on Ray, resumable per grid cell.

::

    radsim sweep --config sweep.toml --out DIR [--engine local|ray] [--workers N] [--address ADDR]

``sweep.toml`` (every key but ``scenarios`` and ``seeds`` optional)::

    scenarios = ["urban", "intersection"]
    seeds = [0, 1]
    frames = 40                    # frames per simulated sequence (default 40)
    lidar = false                  # simulate the lidar (em-g-lidar, em-mg-lidar and sCD need it)
    estimators = ["em-p", "em-vrr", "em-oracle"]   # what score-ego accepts (default: all usable)
    correctors = ["none", "dyn-gt"]                # what score-accumulation accepts (default: all)
    scans = [1, 5]                                 # accumulation horizons (default [5])
    pivot = ["rpe_trans_median_m", "dynamic_err_median_m"]   # metrics of results.md

    [parameters]                   # each key is one more axis of the grid: a Simulator keyword,
    "timing.expose_radar_timestamp" = [false, true]   # dotted for a field of its config
    "radar.az_fov_deg" = [30.0, 60.0]                 # ("radar.preset" picks the base preset)

A **cell** is one (scenario, seed, parameter values): one simulated sequence, on which every
estimator is scored with :func:`score_methods` (as ``score-ego``) and every estimator x corrector x
horizon with :func:`score_accumulation` (as ``score-accumulation``, reusing the estimates). Cells
are the work units of the engine (:mod:`radsim.engines`); each cell's result is written atomically
to ``DIR/cells/CELL.json`` with the cell's full parameters, and a rerun skips every cell whose file
is there with the same parameters, so an interrupted sweep resumes and a grid that grows computes
only its new cells. Written beside them:

* ``results.csv``: tidy, long format, one row per (cell, table, estimator, corrector, scans,
  metric): ``cell, scenario, seed, <one column per parameter>, table, estimator, corrector, scans,
  metric, value`` (``table`` is ``ego`` or ``accumulation``);
* ``results.md``: per pivot metric, the mean over seeds with methods as rows and (scenario,
  parameter values) as columns;
* ``sweep.json``: the grid as read and the versions (radsim, numpy, python; ray when used).

Timing columns (``ms_per_frame``) are left out: they depend on the machine and its load, and the
numbers of a sweep must not depend on where its cells ran (``benchmarks/`` measures speed).
"""
from __future__ import annotations

import dataclasses
import hashlib
import itertools
import json
import math
import platform
from pathlib import Path

import numpy as np

# The scoring functions of score-ego / score-accumulation and the resolvers of the method names
# they accept: from accumulate.evaluation and accumulate.registry (the layout after the registry
# refactor), else from where they lived before it. The only place this module names them.
try:
    from .evaluation.accumulation import COLUMNS as ACCUMULATION_COLUMNS, score_accumulation
    from .evaluation.ego import BASELINE, SUMMARY_COLUMNS as EGO_COLUMNS, score_methods
    from .registry import make_corrector, make_estimator
except ImportError:
    from .dynamic import make_corrector
    from .ego import make_estimator
    from .ego.score import BASELINE, SUMMARY_COLUMNS as EGO_COLUMNS, score_methods
    from .scoring import COLUMNS as ACCUMULATION_COLUMNS, score_accumulation

EGO_METRICS = tuple(c for c in EGO_COLUMNS if c not in ("method", "ms_per_frame"))
ACCUMULATION_METRICS = tuple(c for c in ACCUMULATION_COLUMNS
                             if c not in ("ego", "dyn", "scans", "ms_per_frame", "ego_ms_per_frame"))
DEFAULT_PIVOT = ("rpe_trans_median_m", "static_err_median_m", "dynamic_err_median_m")
KEYS = ("scenarios", "seeds", "frames", "lidar", "estimators", "correctors", "scans", "pivot", "parameters")


class SweepError(ValueError):
    """A bad sweep configuration or output folder; the message names the key or the folder."""


# ----------------------------------------------------------------------------------- the grid
@dataclasses.dataclass(frozen=True)
class Grid:
    """A sweep configuration, validated (see the module docstring for the keys)."""

    scenarios: tuple[str, ...]
    seeds: tuple[int, ...]
    frames: int = 40
    lidar: bool = False
    estimators: tuple[str, ...] = ()  # empty: every estimator the frames allow
    correctors: tuple[str, ...] = ()  # empty: every corrector
    scans: tuple[int, ...] = (5,)
    pivot: tuple[str, ...] = DEFAULT_PIVOT
    parameters: tuple[tuple[str, tuple], ...] = ()  # (dotted key, values), in the file's order

    @classmethod
    def from_dict(cls, data: dict, source: str = "sweep config") -> "Grid":
        def fail(key, problem):
            raise SweepError(f"{source}: {key}: {problem}")

        unknown = [k for k in data if k not in KEYS]
        if unknown:
            fail(unknown[0], f"unknown key; the keys are {', '.join(KEYS)}")

        def names(key, allowed=None, required=False, kind=str):
            value = data.get(key)
            if value is None:
                if required:
                    fail(key, "missing (a list)")
                return ()
            if not isinstance(value, list) or not value or not all(isinstance(v, kind) and not isinstance(v, bool)
                                                                   for v in value):
                fail(key, f"must be a non-empty list of {kind.__name__}s, got {value!r}")
            if allowed is not None:
                bad = [v for v in value if v not in allowed]
                if bad:
                    fail(key, f"unknown {bad[0]!r}; choose from {', '.join(allowed)}")
            if len(set(value)) != len(value):
                fail(key, "lists a value twice")
            return tuple(value)

        from radsim.scenario import PRESETS

        scenarios = names("scenarios", list(PRESETS), required=True)
        seeds = names("seeds", required=True, kind=int)
        if any(s < 0 for s in seeds):
            fail("seeds", "must be >= 0")
        frames = data.get("frames", 40)
        if not isinstance(frames, int) or isinstance(frames, bool) or frames < 2:
            fail("frames", f"must be an integer >= 2, got {frames!r}")
        lidar = data.get("lidar", False)
        if not isinstance(lidar, bool):
            fail("lidar", f"must be true or false, got {lidar!r}")
        scans = names("scans", kind=int) or (5,)
        if any(n < 1 for n in scans):
            fail("scans", "horizons must be >= 1")
        pivot = names("pivot", EGO_METRICS + ACCUMULATION_METRICS) or DEFAULT_PIVOT
        params = data.get("parameters", {})
        if not isinstance(params, dict):
            fail("parameters", "must be a table of KEY = [values]")
        parameters = []
        for key, values in params.items():
            if not isinstance(values, list) or not values:
                fail(f"parameters.{key}", f"must be a non-empty list of values, got {values!r}")
            head = key.split(".")[0]
            if head in ("scenario", "seed", "sequence", "frames", "lidar"):
                fail(f"parameters.{key}", f"{head!r} has its own key in the sweep config")
            parameters.append((key, tuple(values)))
        grid = cls(scenarios, seeds, frames, lidar, names("estimators"), names("correctors"), scans, pivot,
                   tuple(parameters))
        for key, make, methods in (("estimators", make_estimator, grid.estimators),
                                   ("correctors", make_corrector, grid.correctors)):
            for method in methods:  # whatever the scoring functions accept (names, module:Class specs)
                if method != BASELINE:
                    try:
                        make(method)
                    except (ValueError, TypeError, ImportError, AttributeError) as e:
                        fail(key, str(e))
        for values in grid.parameter_values():
            try:
                simulator_options(dict(zip(grid.parameter_names, values)))
            except ValueError as e:
                fail("parameters", str(e))
        return grid

    @property
    def parameter_names(self) -> tuple[str, ...]:
        return tuple(k for k, _ in self.parameters)

    def parameter_values(self) -> list[tuple]:
        return list(itertools.product(*(v for _, v in self.parameters)))

    def cells(self) -> list["Cell"]:
        """Every cell, in grid order (scenario, then parameter values, then seed)."""
        return [Cell(sc, seed, tuple(zip(self.parameter_names, values)), self.frames, self.lidar,
                     self.estimators, self.correctors, self.scans)
                for sc in self.scenarios for values in self.parameter_values() for seed in self.seeds]

    def to_dict(self) -> dict:
        d = {k: (list(v) if isinstance(v, tuple) else v) for k, v in dataclasses.asdict(self).items()}
        d["parameters"] = {k: list(v) for k, v in self.parameters}
        return d


def load_grid(path) -> Grid:
    import tomllib

    path = Path(path)
    try:
        data = tomllib.loads(path.read_text())
    except FileNotFoundError:
        raise SweepError(f"--config {path}: no such file") from None
    except (tomllib.TOMLDecodeError, UnicodeDecodeError) as e:
        raise SweepError(f"--config {path}: not valid TOML ({e})") from None
    return Grid.from_dict(data, source=str(path))


def simulator_options(parameters: dict) -> dict:
    """Simulator keywords from the cell's parameters: ``"a.b": v`` sets field ``b`` of option ``a``
    (a dict of its config's fields; for ``radar`` a ``RadarConfig`` from ``radar.preset`` and the
    fields given)."""
    options: dict = {}
    for key, value in parameters.items():
        head, _, field = key.partition(".")
        if not field:
            options[head] = value
            continue
        if "." in field:
            raise ValueError(f"{key}: one level of dots only (OPTION.FIELD)")
        sub = options.setdefault(head, {})
        if not isinstance(sub, dict):
            raise ValueError(f"{key}: {head!r} is also given as a whole value")
        sub[field] = value
    if isinstance(options.get("radar"), dict):
        from radsim.sensors.radar import RadarConfig

        options["radar"] = RadarConfig.from_dict(options["radar"], "radar")  # errors name radar.FIELD
    return options


@dataclasses.dataclass(frozen=True)
class Cell:
    """One simulated sequence of the grid and the methods scored on it (a work unit)."""

    scenario: str
    seed: int
    parameters: tuple[tuple[str, object], ...]
    frames: int
    lidar: bool
    estimators: tuple[str, ...]
    correctors: tuple[str, ...]
    scans: tuple[int, ...]

    def record(self) -> dict:
        """Everything that decides this cell's numbers (JSON): a cell file is reused only if equal."""
        d = dataclasses.asdict(self)
        d["parameters"] = dict(self.parameters)
        return json.loads(json.dumps(d))

    @property
    def id(self) -> str:
        text = json.dumps({"scenario": self.scenario, "seed": self.seed, "parameters": dict(self.parameters)},
                          sort_keys=True)
        return f"{self.scenario}-seed{self.seed}-{hashlib.sha256(text.encode()).hexdigest()[:10]}"


# ----------------------------------------------------------------------------------- one cell
def run_cell(cell: Cell) -> list[dict]:
    """Simulate the cell's sequence and score it: the cell's long-format rows (a work unit)."""
    from radsim.simulator import Simulator

    sim = Simulator(cell.scenario, seed=cell.seed, frames=cell.frames, lidar=cell.lidar,
                    **simulator_options(dict(cell.parameters)))
    frames = [sim.frame(j) for j in range(len(sim))]
    methods = [m for m in cell.estimators if m != BASELINE] or "all"  # score_methods adds the baseline itself
    summary, _, estimates = score_methods(frames, methods, chamfer=cell.lidar)
    egos = list(cell.estimators) if cell.estimators else "all"
    acc = score_accumulation([frames], egos=egos, dyns=list(cell.correctors) or "all", scans=list(cell.scans),
                             estimates={name: [e] for name, e in estimates.items()})
    base = {"cell": cell.id, "scenario": cell.scenario, "seed": cell.seed, **dict(cell.parameters)}
    rows = []
    for r in summary:
        rows += [{**base, "table": "ego", "estimator": r["method"], "corrector": "", "scans": "",
                  "metric": m, "value": _plain(r[m])} for m in EGO_METRICS]
    for r in acc:
        rows += [{**base, "table": "accumulation", "estimator": r["ego"], "corrector": r["dyn"],
                  "scans": r["scans"], "metric": m, "value": _plain(r[m])} for m in ACCUMULATION_METRICS]
    return rows


def _plain(v):
    if isinstance(v, (np.integer, int)) and not isinstance(v, bool):
        return int(v)
    v = float(v)
    return v if math.isfinite(v) else None  # JSON has no NaN: an empty cell in the CSV


# ----------------------------------------------------------------------------------- the sweep
def _check_out(out) -> Path:
    if out is None or str(out).strip() == "":
        raise SweepError(f"--out {str(out or '')!r}: an empty path would write into the current folder")
    path = Path(out)
    if path.exists() and not path.is_dir():
        raise SweepError(f"--out {path}: is a file, not a folder")
    if path.is_dir() and not (path / "sweep.json").is_file() and any(path.iterdir()):
        raise SweepError(f"--out {path}: folder is not empty and has no sweep.json, so radsim did not write "
                         "it; refusing to write into it (choose a new or empty folder)")
    return path


def _read_cell(path: Path, cell: Cell) -> list[dict] | None:
    """The rows of a finished cell file whose parameters are this cell's, else None."""
    try:
        data = json.loads(path.read_text())
    except (FileNotFoundError, json.JSONDecodeError, UnicodeDecodeError):
        return None
    return data.get("rows") if isinstance(data, dict) and data.get("cell") == cell.record() else None


def sweep(grid: Grid, out, engine="local", workers: int = 1, address: str | None = None,
          progress: bool = True) -> list[dict]:
    """Run (or finish) the sweep ``grid`` into ``out``; returns the long-format rows."""
    from tqdm import tqdm

    import radsim
    from radsim.datasets.vod_files import atomic_write
    from radsim.engines import make_engine

    out = _check_out(out)
    cells = grid.cells()
    own = isinstance(engine, str)
    runner = make_engine(engine, workers=workers, address=address) if own else engine
    try:
        runner.start()
        out.mkdir(parents=True, exist_ok=True)
        versions = {"radsim": radsim.__version__, "numpy": np.__version__, "python": platform.python_version(),
                    **runner.versions()}
        atomic_write(out / "sweep.json", json.dumps({"grid": grid.to_dict(), "engine": runner.name,
                                                     "versions": versions, "cells": [c.id for c in cells]},
                                                    indent=1) + "\n")
        todo = [c for c in cells if _read_cell(out / "cells" / f"{c.id}.json", c) is None]
        bar = tqdm(total=len(cells), initial=len(cells) - len(todo), unit="cell", desc="radsim sweep",
                   disable=not progress)
        try:
            for cell, rows, _ in runner.map(run_cell, todo):
                atomic_write(out / "cells" / f"{cell.id}.json",
                             json.dumps({"cell": cell.record(), "rows": rows}) + "\n")
                bar.update()
        finally:
            bar.close()
    finally:
        if own:
            runner.close()
    rows = [r for c in cells for r in _read_cell(out / "cells" / f"{c.id}.json", c)]
    atomic_write(out / "results.csv", results_csv(rows, grid.parameter_names))
    atomic_write(out / "results.md", pivot_markdown(rows, grid))
    return rows


def results_csv(rows: list[dict], parameter_names) -> str:
    import csv
    import io

    columns = ["cell", "scenario", "seed", *parameter_names, "table", "estimator", "corrector", "scans",
               "metric", "value"]
    buf = io.StringIO()
    writer = csv.DictWriter(buf, fieldnames=columns, lineterminator="\n")
    writer.writeheader()
    for r in rows:
        writer.writerow({**r, "value": "" if r["value"] is None else repr(r["value"])})
    return buf.getvalue()


def pivot_markdown(rows: list[dict], grid: Grid) -> str:
    """Per pivot metric: mean over seeds, methods as rows, (scenario, parameter values) as columns."""
    def column(r):
        return " ".join([r["scenario"]] + [f"{k}={r[k]}" for k in grid.parameter_names])

    lines = [f"# Sweep: {len(grid.cells())} cells ({len(grid.scenarios)} scenarios x {len(grid.seeds)} seeds"
             f" x {len(grid.parameter_values())} parameter values), {grid.frames} frames each", "",
             "Mean over seeds; `-`: no value (the method could not run, or no points).", ""]
    for metric in grid.pivot:
        sel = [r for r in rows if r["metric"] == metric]
        if not sel:
            continue
        cols = list(dict.fromkeys(column(r) for r in sel))
        methods = list(dict.fromkeys((r["estimator"], r["corrector"], r["scans"]) for r in sel))
        values: dict = {}
        for r in sel:
            values.setdefault(((r["estimator"], r["corrector"], r["scans"]), column(r)), []).append(r["value"])
        head = ["estimator", "corrector", "scans"] if sel[0]["table"] == "accumulation" else ["estimator"]
        lines += [f"## {metric}", "", "| " + " | ".join(head + cols) + " |", "|" + "---|" * (len(head) + len(cols))]
        for m in methods:
            cells = []
            for c in cols:
                v = [x for x in values.get((m, c), []) if x is not None]
                cells.append(f"{np.mean(v):.4f}" if v else "-")
            lines.append("| " + " | ".join([str(x) for x in m[:len(head)]] + cells) + " |")
        lines.append("")
    return "\n".join(lines)


# ----------------------------------------------------------------------------------- command
def add_arguments(parser) -> None:
    from radsim.cli import at_least

    parser.add_argument("--config", required=True, help="the grid, a TOML file (see `radsim sweep` docs)")
    parser.add_argument("--out", required=True, help="output folder: new, empty, or a sweep to resume")
    parser.add_argument("--engine", default="local", choices=("local", "ray"),
                        help="local: this machine's processes; ray: one Ray task per cell (pip install 'radsim[ray]')")
    parser.add_argument("--workers", type=at_least(1), default=1,
                        help="local: processes; ray: CPUs of a fresh local Ray instance (default %(default)s)")
    parser.add_argument("--address", default=None,
                        help="ray only: 'local' (default), 'auto', HOST:PORT or ray://HOST:PORT")
    parser.add_argument("--no-progress", action="store_true", help="no progress bar (as --quiet)")


INTERRUPTED = "interrupted; finished cells are kept: run the same command again to resume"


def run(args) -> int:
    from radsim.errors import OptionError

    if args.address is not None and args.engine != "ray":
        raise OptionError("--address only applies to --engine ray")
    grid = load_grid(args.config)
    rows = sweep(grid, args.out, engine=args.engine, workers=args.workers, address=args.address,
                 progress=not (args.quiet or args.no_progress))
    print(f"wrote {len(rows)} rows of {len(grid.cells())} cells to {Path(args.out) / 'results.csv'} "
          f"(pivot: results.md)")
    return 0
