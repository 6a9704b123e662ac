"""Score tables as files: CSV (every column) and markdown (the columns a reader needs).

::

    write_ego_results(OUT, summary, per_frame, title)     # OUT/ego_results.{csv,md}, OUT/ego_frames.csv
    write_accumulation_results(OUT, rows, title)          # OUT/accumulation_results.{csv,md}

Floats print with 4 decimals below 100 and 1 above; NaN (nothing to score) prints as ``-``.
"""
from __future__ import annotations

import csv
from pathlib import Path

import numpy as np

from .evaluation.accumulation import COLUMNS as ACCUMULATION_COLUMNS
from .evaluation.accumulation import TABLE_COLUMNS as ACCUMULATION_TABLE_COLUMNS
from .evaluation.ego import FRAME_COLUMNS, SUMMARY_COLUMNS


def markdown_table(rows, columns=SUMMARY_COLUMNS) -> str:
    """A markdown table of ``rows`` (dicts) with one column per key in ``columns``."""
    def fmt(v):
        if isinstance(v, float):
            return "-" if not np.isfinite(v) else f"{v:.4f}" if abs(v) < 100 else f"{v:.1f}"
        return str(v)

    lines = ["| " + " | ".join(columns) + " |", "|" + "---|" * len(columns)]
    lines += ["| " + " | ".join(fmt(r[c]) for c in columns) + " |" for r in rows]
    return "\n".join(lines)


def write_csv(path: Path, rows, columns) -> None:
    """``rows`` (dicts) as a CSV file with a header of ``columns``."""
    with open(path, "w", newline="") as fh:
        w = csv.DictWriter(fh, fieldnames=list(columns))
        w.writeheader()
        w.writerows(rows)


def write_ego_results(out, summary, per_frame, title: str = "Ego-motion scores") -> str:
    """``out/ego_results.csv``, ``out/ego_frames.csv`` and ``out/ego_results.md``; returns the markdown table."""
    out = Path(out)
    out.mkdir(parents=True, exist_ok=True)
    write_csv(out / "ego_results.csv", summary, SUMMARY_COLUMNS)
    write_csv(out / "ego_frames.csv", per_frame, FRAME_COLUMNS)
    table = markdown_table(summary, SUMMARY_COLUMNS)
    (out / "ego_results.md").write_text(f"# {title}\n\n{table}\n")
    return table


def write_accumulation_results(out, rows, title: str = "Accumulation scores") -> str:
    """``out/accumulation_results.csv`` and ``.md``; returns the markdown table."""
    out = Path(out)
    out.mkdir(parents=True, exist_ok=True)
    write_csv(out / "accumulation_results.csv", rows, ACCUMULATION_COLUMNS)
    table = markdown_table(rows, ACCUMULATION_TABLE_COLUMNS)
    (out / "accumulation_results.md").write_text(
        f"# {title}\n\nErrors (m) over past-scan points against exact truth; `ms_per_frame`: accumulation "
        f"with correction, estimator excluded.\n\n{table}\n")
    return table


__all__ = ["markdown_table", "write_accumulation_results", "write_csv", "write_ego_results"]
