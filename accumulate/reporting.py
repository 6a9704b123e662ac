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


def write_ego_results(out, summary, per_frame, title: str = "Ego-motion scores") -> str:
    """``out/ego_results.csv``, ``out/ego_frames.csv`` and ``out/ego_results.md``; returns the markdown table."""
    out = Path(out)
    write_csv(out / "ego_results.csv", summary, SUMMARY_COLUMNS)
    write_csv(out / "ego_frames.csv", per_frame, FRAME_COLUMNS)
    table = markdown_table(summary, SUMMARY_COLUMNS)
    atomic_write(out / "ego_results.md", f"# {title}\n\n{table}\n")
    return table


def write_accumulation_results(out, rows, title: str = "Accumulation scores") -> str:
    """``out/accumulation_results.csv`` and ``.md``; returns the markdown table."""
    out = Path(out)
    write_csv(out / "accumulation_results.csv", rows, ACCUMULATION_COLUMNS)
    table = markdown_table(rows, ACCUMULATION_TABLE_COLUMNS)
    atomic_write(out / "accumulation_results.md",
                 f"# {title}\n\nErrors (m) over past-scan points against exact truth; `ms_per_frame`: accumulation "
                 f"with correction, estimator excluded.\n\n{table}\n")
    return table


__all__ = ["csv_text", "fmt", "informative_columns", "markdown_table", "sorted_by", "write_accumulation_results", "write_csv",
           "write_ego_results"]
