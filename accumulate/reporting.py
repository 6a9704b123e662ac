"""Score tables as files: CSV (every column) and markdown (the columns a reader needs).

::

    write_ego_results(OUT, summary, per_frame, title)     # OUT/ego_results.{csv,md}, OUT/ego_frames.csv
    write_accumulation_results(OUT, rows, title)          # OUT/accumulation_results.{csv,md}
    kept, constant = informative_columns(rows, columns)   # leave out columns that say nothing
    rows = sorted_by(rows, "rpe_trans_median_m")          # best first, NaN last

Floats print with 4 decimals below 100 and 1 above; NaN (nothing to score) prints as ``-``. Every
file is written atomically (:func:`radsim.datasets.vod_files.atomic_write`).
"""
from __future__ import annotations

import csv
import io
import math
from pathlib import Path

import numpy as np

from radsim.datasets.vod_files import atomic_write

from .evaluation.accumulation import COLUMNS as ACCUMULATION_COLUMNS
from .evaluation.accumulation import TABLE_COLUMNS as ACCUMULATION_TABLE_COLUMNS
from .evaluation.ego import FRAME_COLUMNS, SUMMARY_COLUMNS


def fmt(v) -> str:
    """A table cell: floats to 4 decimals (1 above 100), NaN as ``-``."""
    if isinstance(v, float):
        return "-" if not np.isfinite(v) else f"{v:.4f}" if abs(v) < 100 else f"{v:.1f}"
    return str(v)


def markdown_table(rows, columns=SUMMARY_COLUMNS) -> str:
    """A markdown table of ``rows`` (dicts) with one column per key in ``columns``."""
    lines = ["| " + " | ".join(columns) + " |", "|" + "---|" * len(columns)]
    lines += ["| " + " | ".join(fmt(r[c]) for c in columns) + " |" for r in rows]
    return "\n".join(lines)


def _is_nan(v) -> bool:
    return isinstance(v, float) and math.isnan(v) or v == ""


def informative_columns(rows, columns) -> tuple[list[str], dict]:
    """The columns that tell rows apart, and ``{column: value}`` of those with one value in every row.

    A column whose every value is NaN (nothing scored) is left out of both. With fewer than two
    rows every column is kept.
    """
    if len(rows) < 2:
        return list(columns), {}
    kept, constant = [], {}
    for c in columns:
        values = [r[c] for r in rows]
        if all(_is_nan(v) for v in values):
            continue
        if len({fmt(v) for v in values}) == 1:
            constant[c] = values[0]
        else:
            kept.append(c)
    return kept, constant


def sorted_by(rows, *keys) -> list[dict]:
    """``rows`` sorted by ``keys`` (ascending), NaN and empty values last."""
    def key(r):
        return tuple(float("inf") if _is_nan(r[k]) else float(r[k]) for k in keys)

    return sorted(rows, key=key)


def csv_text(rows, columns) -> str:
    """``rows`` (dicts) as CSV text with a header of ``columns``."""
    buf = io.StringIO(newline="")
    w = csv.DictWriter(buf, fieldnames=list(columns))
    w.writeheader()
    w.writerows(rows)
    return buf.getvalue()


def write_csv(path: Path, rows, columns) -> None:
    """``rows`` (dicts) as a CSV file with a header of ``columns``."""
    atomic_write(path, csv_text(rows, columns))


#: the files write_ego_results and write_accumulation_results write (a report folder claims them first)
EGO_FILES = ("ego_results.csv", "ego_frames.csv", "ego_results.md")
ACCUMULATION_FILES = ("accumulation_results.csv", "accumulation_results.md")


def write_ego_results(out, summary, per_frame, title: str = "Ego-motion scores") -> str:
    """The :data:`EGO_FILES` in ``out`` (summary CSV, per-frame CSV, markdown); returns the markdown table."""
    out = Path(out)
    results_csv, frames_csv, results_md = EGO_FILES
    write_csv(out / results_csv, summary, SUMMARY_COLUMNS)
    write_csv(out / frames_csv, per_frame, FRAME_COLUMNS)
    table = markdown_table(summary, SUMMARY_COLUMNS)
    atomic_write(out / results_md, f"# {title}\n\n{table}\n")
    return table


def write_accumulation_results(out, rows, title: str = "Accumulation scores") -> str:
    """The :data:`ACCUMULATION_FILES` in ``out`` (CSV, markdown); returns the markdown table."""
    out = Path(out)
    results_csv, results_md = ACCUMULATION_FILES
    write_csv(out / results_csv, rows, ACCUMULATION_COLUMNS)
    table = markdown_table(rows, ACCUMULATION_TABLE_COLUMNS)
    atomic_write(out / results_md,
                 f"# {title}\n\nErrors (m) over past-scan points against exact truth; `ms_per_frame`: accumulation "
                 f"with correction, estimator excluded.\n\n{table}\n")
    return table


__all__ = ["ACCUMULATION_FILES", "EGO_FILES", "csv_text", "fmt", "informative_columns", "markdown_table", "sorted_by",
           "write_accumulation_results", "write_csv",
           "write_ego_results"]
