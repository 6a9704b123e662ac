"""``radsim`` command line: one entry point, one module per sub-command, one error boundary.

Each sub-command lives in the module that owns its work and exposes ``add_arguments(parser)``
and ``run(args) -> int`` (``docs/development.md``, "Commands", has the conventions). Modules are
imported only when their command runs, so ``radsim generate`` never imports torch. The
method-side commands live in ``accumulate``; this file is the one place on the data side that
names them (the CLI sits above both packages).

:func:`main` is the error boundary: bad input (:func:`radsim.errors.is_user_error`) prints one
line ``radsim COMMAND: message`` on stderr and exits 2; Ctrl-C exits 130 with a line saying
whether a rerun resumes; ``--debug`` (before or after the command) adds the traceback; any other
exception is a bug: its traceback and a line saying so, exit 1. Commands never catch errors to
print them themselves.

The helpers below are what every command shares: option types that check a value
(:func:`at_least`), path checks (:func:`existing_folder`, :func:`existing_file`), progress bars
(:func:`progress`) and notes on stderr (:func:`note`).
"""
from __future__ import annotations

import argparse
import importlib
import re
import sys
import textwrap
import traceback
from pathlib import Path

from .errors import OptionError, is_user_error, one_line

COMMANDS = {
    "demo": ("accumulate.commands.demo", "simulate a short drive, run and score every method, write a report"),
    "generate": ("radsim.datasets.generate", "write simulated sequences in the View-of-Delft layout"),
    "spec": ("radsim.specs.cli", "print a preset as an editable spec file, or check spec files (every problem)"),
    "score-ego": ("accumulate.commands.score_ego", "score ego-motion estimators against exact truth"),
    "score-accumulation": ("accumulate.commands.score_accumulation", "score N-scan accumulation (ego x dynamic correction)"),
    "accumulate": ("accumulate.commands.accumulate", "write an accumulated radar_Nframes-style tree"),
    "sweep": ("accumulate.sweep", "score a grid of scenarios x seeds x parameters x methods (local or Ray)"),
    "fidelity": ("radsim.fidelity", "compare simulated radar scans with a VoD tree's (KS, Wasserstein, plots)"),
    "train-detector": ("accumulate.detection.cli_train", "train PointPillars on radar point clouds"),
    "detect": ("accumulate.detection.cli_detect", "run a trained detector and write KITTI/VoD predictions"),
    "evaluate-detections": ("accumulate.detection.cli_evaluate", "VoD-protocol 3D/BEV AP of prediction files"),
    "train-accumulator": ("accumulate.pcac.cli", "train the PCAc-style learned accumulator (EM-PCAc, Dyn-PCAc)"),
}

GLOBAL_FLAGS = ("--debug", "--quiet", "-q")
#: what Ctrl-C prints for a command whose module declares no ``INTERRUPTED`` line
NOTHING_WRITTEN = "interrupted; nothing was written"
RESUMES = "interrupted; run the same command again to resume"
# commands whose module does not declare INTERRUPTED yet but resume by design
_INTERRUPTED_FALLBACK: dict[str, str] = {}


# --------------------------------------------------------------------------------------------
# parsing
# --------------------------------------------------------------------------------------------
class Parser(argparse.ArgumentParser):
    """argparse with its usage errors raised as :class:`OptionError` (one line, exit 2 in main)."""

    def error(self, message: str):
        m = re.match(r"argument ([^:]+): (.*)$", message, re.S)
        if m:
            option = m.group(1).split("/")[-1]
            message = f"{option} {m.group(2)}" if m.group(2).startswith("must ") else f"{option}: {m.group(2)}"
        if message.startswith(("the following arguments are required", "unrecognized arguments")):
            message += f" ({self.prog} --help lists the options)"
        raise OptionError(message)


class HelpFormatter(argparse.RawDescriptionHelpFormatter):
    """Help with every option's default (``(default: 5)``) unless it is None / False or already said."""

    def _get_help_string(self, action):
        text = action.help or ""
        default = action.default
        if (action.required or default is None or default is False or default is argparse.SUPPRESS
                or "default" in text or not action.option_strings):
            return text
        shown = " ".join(map(str, default)) if isinstance(default, (list, tuple)) else str(default)
        return f"{text} (default: {shown.replace('%', '%%')})"


def add_common_arguments(parser: argparse.ArgumentParser) -> None:
    """``--quiet`` and ``--debug``, which every command takes (also before the command name)."""
    group = parser.add_argument_group("every command")
    group.add_argument("-q", "--quiet", action="store_true", help="no progress bars")
    group.add_argument("--debug", action="store_true", help="show the traceback of an error")


def _description(name: str, module) -> str:
    """The command's one-line help, then its module docstring without the first line and reST marks."""
    doc = textwrap.dedent("\n".join((module.__doc__ or "").splitlines()[1:])).strip()
    doc = re.sub(r"``([^`]+)``", r"\1", doc)
    doc = re.sub(r"^::\n+", "", doc).replace("::\n", ":\n")  # reST literal-block marks
    return COMMANDS[name][1] + ("\n\n" + doc if doc else "")


def make_parser(name: str, module) -> Parser:
    parser = Parser(prog=f"radsim {name}", description=_description(name, module), formatter_class=HelpFormatter)
    module.add_arguments(parser)
    add_common_arguments(parser)
    return parser


# --------------------------------------------------------------------------------------------
# helpers for the commands
# --------------------------------------------------------------------------------------------
def at_least(low, kind=int):
    """An argparse ``type``: a ``kind`` number ``>= low`` (``--scans must be >= 1, got 0``)."""
    def parse(text: str):
        try:
            value = kind(text)
        except ValueError:
            raise argparse.ArgumentTypeError(f"must be {'an integer' if kind is int else 'a number'}, "
                                             f"got {text!r}") from None
        if not value >= low:  # also refuses NaN
            raise argparse.ArgumentTypeError(f"must be >= {low}, got {text}")
        return value

    parse.__name__ = f"{kind.__name__} >= {low}"
    return parse


def above(low: float):
    """An argparse ``type``: a finite number ``> low`` (``--lr must be > 0, got -1``)."""
    def parse(text: str):
        try:
            value = float(text)
        except ValueError:
            raise argparse.ArgumentTypeError(f"must be a number, got {text!r}") from None
        if not (value > low and value < float("inf")):
            raise argparse.ArgumentTypeError(f"must be a finite number > {low}, got {text}")
        return value

    parse.__name__ = f"number > {low}"
    return parse


def existing_folder(path, option: str) -> Path:
    """``path`` as a Path, or OptionError ``--data /x: no such folder``."""
    p = Path(path)
    if not p.is_dir():
        raise OptionError(f"{option} {path}: {'not a folder' if p.exists() else 'no such folder'}")
    return p


def existing_file(path, option: str) -> Path:
    """``path`` as a Path, or OptionError ``--checkpoint /x: no such file``."""
    p = Path(path)
    if not p.is_file():
        raise OptionError(f"{option} {path}: {'is a folder, expected a file' if p.is_dir() else 'no such file'}")
    return p


def progress(iterable=None, *, quiet: bool = False, **kwargs):
    """A tqdm progress bar on stderr, off with ``--quiet`` and when stderr is not a terminal."""
    from tqdm import tqdm

    kwargs.setdefault("leave", False)
    return tqdm(iterable, disable=True if quiet else None, file=sys.stderr, dynamic_ncols=True, **kwargs)


def report_to(bar):
    """A ``progress(done, total, label)`` callback (the runners' kind) that moves ``bar``."""
    def update(done: int, total: int, label: str) -> None:
        bar.total = total
        bar.n = done
        bar.set_postfix_str(label, refresh=False)
        bar.refresh()

    return update


def note(args, text: str) -> None:
    """One line ``radsim COMMAND: text`` on stderr (what was left out, which split, ...)."""
    command = getattr(args, "command", None)
    print(f"radsim {command}: {text}" if command else f"radsim: {text}", file=sys.stderr, flush=True)


# --------------------------------------------------------------------------------------------
# main and the error boundary
# --------------------------------------------------------------------------------------------
def _usage() -> str:
    width = max(map(len, COMMANDS))
    lines = ["usage: radsim [--debug] [--quiet] COMMAND [options]", "", "commands:"]
    lines += [f"  {name:<{width}}  {help_}" for name, (_, help_) in COMMANDS.items()]
    lines += ["", "radsim COMMAND --help shows a command's options and their defaults.",
              "--quiet: no progress bars; --debug: the traceback of an error."]
    return "\n".join(lines)


def _interrupted(name: str, module) -> str:
    line = getattr(module, "INTERRUPTED", None) if module is not None else None
    return line or _INTERRUPTED_FALLBACK.get(name, NOTHING_WRITTEN)


def main(argv: list[str] | None = None) -> int:
    argv = list(sys.argv[1:] if argv is None else argv)
    flags = []
    while argv and argv[0] in GLOBAL_FLAGS:
        flags.append(argv.pop(0))
    if not argv or argv[0] in ("-h", "--help"):
        print(_usage())
        return 0
    if argv[0] == "--version":
        from . import __version__

        print(f"radsim {__version__}")
        return 0
    name = argv.pop(0)
    if name not in COMMANDS:
        print(f"radsim: unknown command {name!r}; choose one of: {', '.join(COMMANDS)}", file=sys.stderr)
        return 2
    argv += flags
    debug = "--debug" in argv[: argv.index("--")] if "--" in argv else "--debug" in argv
    module = None
    try:
        module = importlib.import_module(COMMANDS[name][0])
        args = make_parser(name, module).parse_args(argv)
        args.command = name
        if getattr(args, "no_progress", False):  # commands that predate --quiet
            args.quiet = True
        elif hasattr(args, "no_progress"):
            args.no_progress = args.quiet
        return int(module.run(args) or 0)
    except SystemExit as e:  # --help
        return e.code if isinstance(e.code, int) else 0
    except KeyboardInterrupt:
        if debug:
            traceback.print_exc()
        newline = "\n" if sys.stderr.isatty() else ""  # end the terminal's "^C" line
        print(f"{newline}radsim {name}: {_interrupted(name, module)}", file=sys.stderr)
        return 130
    except Exception as e:  # noqa: BLE001 - the boundary: every error ends here, as one line or as a bug
        if is_user_error(e):
            if debug:
                traceback.print_exc()
            print(f"radsim {name}: {one_line(e)}", file=sys.stderr)
            return 2
        traceback.print_exc()
        print(f"radsim {name}: this is a bug (an unexpected {type(e).__name__}, in radsim or in a plug-in it "
              "ran): please report it with the traceback above", file=sys.stderr)
        return 1


if __name__ == "__main__":
    sys.exit(main())
