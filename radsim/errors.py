"""Errors a user can fix, and how the command line tells them from bugs.

radsim's library code raises ``ValueError`` for bad input, with a message that names the option,
the field or the file (:class:`radsim.config.ConfigError` and
:class:`radsim.datasets.vod_files.VodFormatError` are ``ValueError``\\ s), and lets ``OSError``
through (a missing file, a full disk, no permission). The command line (:func:`radsim.cli.main`)
prints those as one line ``radsim COMMAND: message`` and exits 2; any other exception is a bug
and shows its traceback.

The commands add two kinds of their own, both ``ValueError``\\ s so that Python callers catch them
as any other bad input::

    raise OptionError("--scans must be >= 1, got 0")
    raise OutputError("runs/a holds a training run (epoch 3 of 3): --resume continues it, --force starts over")
"""
from __future__ import annotations

#: top-level packages whose own ValueErrors mean that radsim handed them bad arrays: a bug, not bad input
NUMERIC_LIBRARIES = frozenset({"numpy", "scipy", "torch", "small_gicp", "embreex", "trimesh", "pybullet",
                               "PIL", "matplotlib"})


class RadsimError(Exception):
    """An error the user can fix; the command line prints its message as one line and exits 2."""


class OptionError(RadsimError, ValueError):
    """A command-line value is wrong; the message names the option (``--scans must be >= 1, got 0``)."""


class OutputError(RadsimError, ValueError):
    """An output a command refuses to write: a folder it did not write, or an earlier result
    that only ``--resume`` or ``--force`` may touch. The message says which and what to do."""


def is_user_error(exc: BaseException) -> bool:
    """Whether ``exc`` is bad input (print one line) rather than a bug (print the traceback).

    Bad input: a :class:`RadsimError`, an ``OSError``, or a ``ValueError`` raised by radsim,
    accumulate or a plug-in. A ``ValueError`` raised inside a numeric library (numpy's
    ``LinAlgError``, a torch shape check) means radsim passed it something wrong: a bug.
    """
    if isinstance(exc, (RadsimError, OSError)):
        return True
    if not isinstance(exc, ValueError):
        return False
    tb = exc.__traceback__
    while tb is not None and tb.tb_next is not None:
        tb = tb.tb_next
    module = tb.tb_frame.f_globals.get("__name__", "") if tb is not None else ""
    return module.split(".")[0] not in NUMERIC_LIBRARIES


def one_line(exc: BaseException) -> str:
    """The message of ``exc`` as one line (the first; an ``OSError`` as ``path: reason``)."""
    if isinstance(exc, OSError) and exc.filename is not None and exc.strerror:
        text = f"{exc.filename}: {exc.strerror}"
    else:
        text = str(exc).strip() or type(exc).__name__
    lines = [ln.strip() for ln in text.splitlines() if ln.strip()]
    first = lines[0] if lines else type(exc).__name__
    return first + (" (... --debug shows the rest)" if len(lines) > 1 else "")


__all__ = ["NUMERIC_LIBRARIES", "OptionError", "OutputError", "RadsimError", "is_user_error", "one_line"]
