"""``radsim`` command line: one entry point, one module per sub-command.

Each sub-command lives in the module that owns its work and exposes ``add_arguments(parser)``
and ``run(args) -> int``. Modules are imported only when their command runs, so ``radsim
generate`` never imports torch. The method-side commands live in ``accumulate``; this file is
the one place on the data side that names them (the CLI sits above both packages).
"""
from __future__ import annotations

import argparse
import importlib
import sys

COMMANDS = {
    "demo": ("accumulate.demo", "simulate a short drive, run and score every method, write a report"),
    "generate": ("radsim.datasets.generate", "write simulated sequences in the View-of-Delft layout"),
    "score-ego": ("accumulate.ego.score", "score ego-motion estimators against exact truth"),
    "score-accumulation": ("accumulate.scoring", "score N-scan accumulation (ego x dynamic correction)"),
    "accumulate": ("accumulate.export", "write an accumulated radar_Nframes-style tree"),
    "train-detector": ("accumulate.detection.cli_train", "train PointPillars on radar point clouds"),
    "detect": ("accumulate.detection.cli_detect", "run a trained detector and write KITTI/VoD predictions"),
    "evaluate-detections": ("accumulate.detection.cli_evaluate", "VoD-protocol 3D/BEV AP of prediction files"),
    "train-accumulator": ("accumulate.pcac.cli", "train the PCAc-style learned accumulator (EM-PCAc, Dyn-PCAc)"),
}


def _usage() -> str:
    width = max(map(len, COMMANDS))
    lines = ["usage: radsim COMMAND [options]", "", "commands:"]
    lines += [f"  {name:<{width}}  {help_}" for name, (_, help_) in COMMANDS.items()]
    lines += ["", "radsim COMMAND --help shows a command's options."]
    return "\n".join(lines)


def main(argv: list[str] | None = None) -> int:
    argv = list(sys.argv[1:] if argv is None else argv)
    if not argv or argv[0] in ("-h", "--help"):
        print(_usage())
        return 0
    name = argv[0]
    if name not in COMMANDS:
        print(f"radsim: unknown command {name!r}; choose one of: {', '.join(COMMANDS)}", file=sys.stderr)
        return 2
    module = importlib.import_module(COMMANDS[name][0])
    parser = argparse.ArgumentParser(prog=f"radsim {name}", description=COMMANDS[name][1])
    module.add_arguments(parser)
    args = parser.parse_args(argv[1:])
    return int(module.run(args) or 0)


if __name__ == "__main__":
    sys.exit(main())
