"""Where a scoring command's frames come from: a VoD-layout tree (``--data``) or a simulation (``--scenario``
a preset, or ``--spec FILE``: your own scene and sensors, ``docs/specs.md``).

Everything is checked before a frame is read or simulated (:func:`resolve_source`), and the
methods are chosen against what the source will hold (:func:`choose_estimators`), so a bad option
or a method the data cannot feed fails at once, naming the option.

Lidar: a tree's lidar is read when the tree has it and a chosen method (or sCD) uses it
(``--no-lidar`` skips it); a simulation has lidar with ``--lidar`` (``score-ego``: unless
``--no-lidar``, for its sCD), because the 64-beam lidar makes a frame ~6x slower to simulate.
"""
from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path

from radsim.cli import at_least, existing_file, existing_folder, progress
from radsim.errors import OptionError

from ..evaluation.ego import BASELINE
from ..registry import CORRECTORS, ESTIMATORS

SIM_ONLY = ("radar", "expose_radar_timestamp", "sequences")  # options that mean nothing for a tree


def add_source_arguments(parser, data_help: str, frames_help: str, min_frames: int = 1,
                         sequences: bool = False, lidar_default: bool = False) -> None:
    """The options ``score-ego`` and ``score-accumulation`` share: a data tree or a simulation."""
    src = parser.add_mutually_exclusive_group(required=True)
    src.add_argument("--data", help=data_help)
    src.add_argument("--scenario", help="simulated scenario preset: straight, urban, intersection, campus, old_town")
    src.add_argument("--spec", metavar="FILE", help="simulate a spec file (.toml or .json): your own scene and sensors")
    parser.add_argument("--frames", type=at_least(min_frames), default=None,
                        help=f"{frames_help} (default: every frame of the tree / the preset's 20 s)")
    parser.add_argument("--seed", type=at_least(0), default=0, help="simulation seed")
    if sequences:
        parser.add_argument("--sequences", type=at_least(1), default=None,
                            help="simulation: sequences 0..K-1 of the seed (default 1)")
    parser.add_argument("--radar", default=None, help="simulation: radar model, vod or ideal (default: vod, or the "
                                                      "spec's)")
    parser.add_argument("--expose-radar-timestamp", action="store_true",
                        help="simulation: give methods the radar's own capture stamps")
    lidar = parser.add_mutually_exclusive_group()
    sim = "simulated unless --no-lidar" if lidar_default else "simulated only with --lidar"
    lidar.add_argument("--lidar", action="store_true", default=None,
                       help=f"also simulate the 64-beam lidar (em-g-lidar, em-mg-lidar, sCD); a tree's lidar is "
                            f"read when it has one; a simulation's is {sim} (it is ~6x slower)")
    lidar.add_argument("--no-lidar", dest="lidar", action="store_false", default=None,
                       help="neither read nor simulate lidar")


@dataclass
class Source:
    """What the frames will hold, known before any is read: the checked options of one command."""

    data: Path | None
    lidar: bool  # the frames can have lidar (the tree has it / it will be simulated)
    truth: bool  # every frame has exact truth
    why_no_lidar: str  # the end of a message saying why there is none

    def describe(self, args) -> str:
        if self.data is not None:
            return str(self.data)
        if getattr(args, "spec", None):
            return f"spec {args.spec}, seed {args.seed}" + (f", radar {args.radar}" if args.radar else "")
        return f"scenario {args.scenario}, seed {args.seed}, radar {args.radar or 'vod'}"


def resolve_source(args, lidar_default: bool = False) -> Source:
    """Check the source options (before any frame is read); OptionError names the option."""
    if args.data is not None:
        given = [f"--{k.replace('_', '-')}" for k in SIM_ONLY if getattr(args, k, None)]
        if given:
            raise OptionError(f"{given[0]} applies to --scenario only (a tree holds what it holds)")
        from radsim.datasets.vod import VodDataset

        root = existing_folder(args.data, "--data")
        ds = VodDataset(root, lidar=False)  # checks the layout and every file's presence
        ds.check_sizes()
        has_lidar = (root / "lidar" / "training" / "velodyne").is_dir()
        if args.lidar and not has_lidar:
            raise OptionError(f"--lidar: {root} has no lidar (no lidar/training/velodyne)")
        lidar = has_lidar and args.lidar is not False
        why = "(--no-lidar)" if has_lidar else f"({root}/lidar/training/velodyne is missing)"
        truth = all(ds.has_truth(i) for i in range(len(ds)))
        return Source(root, lidar, truth, why)
    from radsim.scenario.presets import PRESETS

    radars = _radar_presets()
    if args.radar is not None and args.radar not in radars:
        raise OptionError(f"--radar {args.radar}: unknown radar model; choose from {', '.join(radars)}")
    if getattr(args, "spec", None) is not None:
        check_spec(args.spec)
    elif args.scenario not in PRESETS:
        raise OptionError(f"--scenario {args.scenario}: unknown preset; choose from {', '.join(PRESETS)}")
    lidar = bool(args.lidar) if args.lidar is not None else lidar_default
    why = "(--no-lidar)" if args.lidar is False else "(add --lidar to simulate it)"
    return Source(None, lidar, True, why)


def check_spec(path, option: str = "--spec"):
    """The spec of ``--spec FILE``, checked (every problem is named; the first one in the message)."""
    from radsim.specs import Spec

    return Spec.load(existing_file(path, option))


def _radar_presets() -> tuple[str, ...]:
    from radsim.sensors.radar import RadarConfig

    return RadarConfig.presets()


def _check_named(registry, specs, source: Source) -> None:
    """A method named explicitly that the source cannot feed fails now, saying which option helps."""
    for spec in specs:
        if spec == "all" or spec == BASELINE:
            continue
        m = registry.make(spec)
        if getattr(m, "needs_lidar", False) and not source.lidar:
            raise OptionError(f"{m.name} needs lidar and these frames have none {source.why_no_lidar}")
        if getattr(m, "reads_truth", False) and not source.truth:
            raise OptionError(f"{m.name} reads the truth and {source.data} has none (no ground_truth/: real "
                              "data); it runs on simulated data and radsim generate trees only")


def _with_reason(notes: list[str], source: Source) -> list[str]:
    return [f"{n} {source.why_no_lidar}" if "lidar" in n else n for n in notes]


def choose_estimators(specs, source: Source) -> tuple[list, list[str]]:
    """The estimators to run (``no-correction`` added with ``all``) and the notes on what ``all`` left out."""
    _check_named(ESTIMATORS, specs, source)
    chosen, notes = ESTIMATORS.select(specs, lidar=source.lidar, truth=source.truth, keep=(BASELINE,))
    if "all" in specs and BASELINE not in chosen:
        chosen.append(BASELINE)
    return chosen, _with_reason(notes, source)


def choose_correctors(specs, source: Source) -> tuple[list, list[str]]:
    _check_named(CORRECTORS, specs, source)
    chosen, notes = CORRECTORS.select(specs, lidar=source.lidar, truth=source.truth)
    return chosen, _with_reason(notes, source)


def needs_lidar(*method_lists) -> bool:
    return any(getattr(m, "needs_lidar", False) for methods in method_lists for m in methods)


def simulate(args, sequence: int = 0, lidar: bool = True, bar=None) -> list:
    """The frames of one simulated sequence, as :func:`add_source_arguments`'s options ask."""
    from radsim.simulator import Simulator

    options = {}
    if args.radar is not None or not getattr(args, "spec", None):
        options["radar"] = args.radar or "vod"
    if args.expose_radar_timestamp or not getattr(args, "spec", None):  # a spec's own timing unless asked
        options["timing"] = {"expose_radar_timestamp": bool(args.expose_radar_timestamp)}
    source = args.spec if getattr(args, "spec", None) else args.scenario
    sim = Simulator(source, seed=args.seed, sequence=sequence, frames=args.frames, lidar=lidar, **options)
    frames = []
    for i in range(len(sim)):
        frames.append(sim.frame(i))
        if bar is not None:
            bar.update()
    return frames


def load_frames(args, source: Source, lidar: bool) -> list:
    """The frames of one sequence: the first ``--frames`` of the tree, or one simulated sequence."""
    return load_sequences(args, source, lidar, one_sequence=True)[0]


def load_sequences(args, source: Source, lidar: bool, one_sequence: bool = False) -> list[list]:
    """Frames per sequence from ``--data`` (per clip, first ``--frames`` of each) or ``--scenario``.

    With ``one_sequence`` the tree's first ``--frames`` frames come back as one list (clip breaks
    are in the frames' ``sequence``; the scoring handles them).
    """
    quiet = getattr(args, "quiet", False)
    if source.data is not None:
        from radsim.datasets.vod import VodDataset

        ds = VodDataset(source.data, lidar=lidar)
        if lidar:
            ds.check_sizes()
        if one_sequence:
            groups = [list(range(len(ds)))[: args.frames]]
        else:
            groups = [clip.indices[: args.frames] for clip in ds.sequences()]
        with progress(total=sum(map(len, groups)), desc="read", unit="frame", quiet=quiet) as bar:
            out = []
            for g in groups:
                out.append([ds[i] for i in g])
                bar.update(len(g))
            return out
    k = 1 if one_sequence else (getattr(args, "sequences", None) or 1)
    with progress(total=None if args.frames is None else k * args.frames, desc="simulate", unit="frame",
                  quiet=quiet) as bar:
        return [simulate(args, sequence=s, lidar=lidar, bar=bar) for s in range(k)]
