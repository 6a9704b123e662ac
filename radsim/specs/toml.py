"""A small TOML writer (the standard library only reads TOML): what ``radsim spec show`` prints.

``dumps(data)`` writes a dict of tables, numbers, strings, booleans and lists as TOML that
``tomllib.loads`` reads back to the same dict: floats as ``repr`` (exact), ``inf`` / ``nan`` as
TOML has them, lists of tables as arrays of inline tables (one per line), matrices one row per
line. TOML has no null: None is written as the string ``"none"``, which the spec loader reads
as None. ``comment(path)`` may give an end-of-line comment for a key (its unit, what it is).
"""
from __future__ import annotations

import json
import math
import re

_BARE = re.compile(r"^[A-Za-z0-9_-]+$")


def _key(k) -> str:
    k = str(k)
    return k if _BARE.match(k) else json.dumps(k)


def scalar(v) -> str:
    """One TOML value (no tables)."""
    if v is None:
        return '"none"'
    if isinstance(v, bool):
        return "true" if v else "false"
    if isinstance(v, int):
        return str(v)
    if isinstance(v, float):
        if math.isnan(v):
            return "nan"
        if math.isinf(v):
            return "inf" if v > 0 else "-inf"
        return repr(v)
    if isinstance(v, str):
        return json.dumps(v)  # a TOML basic string: the same escapes
    if isinstance(v, dict):
        return "{ " + ", ".join(f"{_key(k)} = {scalar(x)}" for k, x in v.items()) + " }" if v else "{}"
    if isinstance(v, (list, tuple)):
        return "[" + ", ".join(scalar(x) for x in v) + "]"
    if hasattr(v, "item"):  # a numpy scalar
        return scalar(v.item())
    raise TypeError(f"cannot write {type(v).__name__} {v!r} as TOML")


def _value(v, indent: str = "") -> str:
    """A value, lists of tables and matrices spread over lines."""
    if isinstance(v, (list, tuple)) and v and all(isinstance(x, (dict, list, tuple)) for x in v):
        inner = indent + "    "
        return "[\n" + "".join(f"{inner}{scalar(x)},\n" for x in v) + indent + "]"
    return scalar(v)


def _is_table(v) -> bool:
    return isinstance(v, dict)


def dumps(data: dict, comment=None, header: str = "") -> str:
    """``data`` as TOML text; ``comment(path) -> str | None`` adds end-of-line comments."""
    lines = [f"# {ln}" if ln else "#" for ln in header.splitlines()] if header else []

    def table(d: dict, path: tuple):
        scalars = [(k, v) for k, v in d.items() if not _is_table(v)]
        tables = [(k, v) for k, v in d.items() if _is_table(v)]
        if path and (scalars or not tables):
            if lines and lines[-1] != "":
                lines.append("")
            lines.append("[" + ".".join(_key(p) for p in path) + "]")
        for k, v in scalars:
            text = f"{_key(k)} = {_value(v)}"
            note = comment(path + (k,)) if comment else None
            lines.append(f"{text}  # {note}" if note else text)
        for k, v in tables:
            table(v, path + (k,))

    table(data, ())
    return "\n".join(lines).strip("\n") + "\n"


__all__ = ["dumps", "scalar"]
