"""Outputs a command owns: never written into data radsim did not write, complete or not at all.

::

    check_separate(out, data, "--out", "--data")   # out is not data, not inside it, data not inside it
    refuse_dataset(out, "--out")                    # a report never goes into a dataset's folder
    claim_report(out, ["scores.csv", "scores.md"])   # ... nor over files radsim did not write there
    record_report(out, ["scores.csv", "scores.md"])  # (once computed) theirs to replace on a rerun
    with staged(PRED) as tmp:                       # build in PRED/../.PRED.partial ...
        write files under tmp                       # ... and swap it in when the block succeeds
    swap_in(new, final)                             # replace ``final`` (already checked to be ours)

Single files go through :func:`radsim.datasets.vod_files.atomic_write`. A folder is built beside
its final place under a hidden name and renamed into place, so a reader sees the old result or
the new one, never half of one. Whether an existing ``final`` may be replaced is the command's
decision (its own earlier result and ``--force``); these helpers only do the moving.
"""
from __future__ import annotations

import os
import shutil
from contextlib import contextmanager
from pathlib import Path

from .errors import OutputError

#: the names of the report files radsim wrote into a folder, one a line (so a rerun may replace them)
REPORT_RECORD = ".radsim-report"

#: entries that make a folder a dataset (VoD layout or radsim generate): reports never go there
DATASET_MARKERS = ("radar", "lidar", "radsim.json", "ground_truth")


def entries(folder) -> list[Path]:
    """The entries of ``folder`` (sorted), or [] when it does not exist."""
    folder = Path(folder)
    return sorted(folder.iterdir()) if folder.is_dir() else []


def check_separate(out, data, out_option: str = "--out", data_option: str = "--data") -> None:
    """OutputError unless ``out`` and ``data`` are apart: the source tree is never written into."""
    o, d = Path(out).resolve(), Path(data).resolve()
    if o == d or d in o.parents:
        raise OutputError(f"{out_option} {out} lies inside {data_option} {data}: the source tree is never "
                          f"written into; choose a folder outside it")
    if o in d.parents:
        raise OutputError(f"{data_option} {data} lies inside {out_option} {out}: choose an output folder "
                          "that does not hold the source")


def refuse_dataset(out, option: str = "--out") -> None:
    """OutputError when ``out`` is a file or holds a dataset (``radar/``, ``lidar/``, ``radsim.json``)."""
    out = Path(out)
    if out.exists() and not out.is_dir():
        raise OutputError(f"{option} {out} is a file, expected a folder")
    found = [m for m in DATASET_MARKERS if (out / m).exists()]
    if found:
        raise OutputError(f"{option} {out} holds a dataset ({found[0]}/...): results go into a folder of "
                          "their own, never into a data tree")


def _recorded(out: Path) -> set[str]:
    record = out / REPORT_RECORD
    return set(record.read_text().split("\n")) - {""} if record.is_file() else set()


def claim_report(out, names, option: str = "--out") -> None:
    """Before anything is computed: may ``out`` take the report files ``names``? It is no dataset
    (:func:`refuse_dataset`), and a file there of one of these names must be one radsim wrote (its
    name is in the folder's :data:`REPORT_RECORD`): a report replaces its own earlier files, never a
    researcher's. Writes nothing; :func:`record_report` does, once the report is computed."""
    out = Path(out)
    refuse_dataset(out, option)
    ours = _recorded(out)
    for name in names:
        if (out / name).exists() and name not in ours:
            raise OutputError(f"{option} {out} holds {name}, which radsim did not write: a report replaces only "
                              "its own files; choose another folder or move that file")


def record_report(out, names) -> None:
    """Record ``names`` as radsim's in ``out`` (the folder made if needed), just before they are written, so
    that a run stopped while writing can still be rerun into the same folder."""
    from .datasets.vod_files import atomic_write

    out = Path(out)
    ours = _recorded(out) | set(names)
    atomic_write(out / REPORT_RECORD, "".join(f"{n}\n" for n in sorted(ours)))


def _make_parents(folder: Path) -> list[Path]:
    """Create ``folder``'s missing parents; returns those created, outermost first."""
    missing = [p for p in reversed(folder.parents) if not p.exists()]
    for p in missing:
        p.mkdir(exist_ok=True)
    return missing


def swap_in(new: Path, final: Path) -> None:
    """Put the folder ``new`` at ``final``, replacing what is there (a link, or a folder the caller owns)."""
    new, final = Path(new), Path(final)
    if final.is_symlink() or final.is_file():
        final.unlink()
    if not final.exists():
        os.replace(new, final)
        return
    old = final.with_name(f".{final.name}.old")
    if old.exists():
        shutil.rmtree(old)
    os.replace(final, old)
    os.replace(new, final)
    shutil.rmtree(old)


@contextmanager
def staged(final, keep_on_error: bool = False):
    """Yield an empty hidden sibling of ``final``; on success it replaces ``final`` (:func:`swap_in`).

    On an error or Ctrl-C the sibling (and any parent folder made for it) is removed, unless
    ``keep_on_error`` (a command that resumes from it).
    """
    final = Path(final)
    tmp = final.with_name(f".{final.name}.partial")
    made = _make_parents(tmp)
    if tmp.exists():
        shutil.rmtree(tmp)
    tmp.mkdir()
    try:
        yield tmp
    except BaseException:
        if not keep_on_error:
            shutil.rmtree(tmp, ignore_errors=True)
            for p in reversed(made):
                try:
                    p.rmdir()
                except OSError:
                    pass
        raise
    swap_in(tmp, final)


__all__ = ["DATASET_MARKERS", "REPORT_RECORD", "check_separate", "claim_report", "entries", "record_report",
           "refuse_dataset", "staged", "swap_in"]
