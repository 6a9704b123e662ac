"""Where a scoring command's frames come from: a VoD-layout tree (``--data``) or a simulation (``--scenario``)."""
from __future__ import annotations


def add_source_arguments(parser, data_help: str, frames_help: str) -> None:
    """The options ``score-ego`` and ``score-accumulation`` share: a data tree or a simulation."""
    src = parser.add_mutually_exclusive_group(required=True)
    src.add_argument("--data", help=data_help)
    src.add_argument("--scenario", help="simulated scenario (urban, straight, intersection)")
    parser.add_argument("--frames", type=int, default=None, help=frames_help)
    parser.add_argument("--seed", type=int, default=0)
    parser.add_argument("--radar", default="vod", help="radar model for simulation: vod or ideal")
    parser.add_argument("--expose-radar-timestamp", action="store_true",
                        help="simulation: give methods the radar's own capture stamps")


def simulate(args, sequence: int = 0, lidar: bool = True) -> list:
    """The frames of one simulated sequence, as :func:`add_source_arguments`'s options ask."""
    from radsim.simulator import Simulator

    sim = Simulator(scenario=args.scenario, seed=args.seed, sequence=sequence, frames=args.frames, lidar=lidar,
                    radar=args.radar, timing={"expose_radar_timestamp": bool(args.expose_radar_timestamp)})
    return [sim.frame(i) for i in range(len(sim))]


def describe_source(args) -> str:
    return args.data or f"scenario {args.scenario}, seed {args.seed}, radar {args.radar}"


def load_frames(args) -> list:
    """The frames of one sequence: the first ``--frames`` of the tree, or one simulated sequence."""
    if args.data:
        from radsim.datasets.vod import VodDataset

        ds = VodDataset(args.data)
        frames = [ds[i] for i in range(len(ds))]
        return frames[: args.frames] if args.frames else frames
    return simulate(args)


def load_sequences(args) -> list[list]:
    """Frames per sequence from ``--data`` (a tree with truth) or ``--scenario`` (simulated here)."""
    if args.data:
        from radsim.datasets.vod import VodDataset

        ds = VodDataset(args.data, lidar=args.lidar)
        return [[ds[i] for i in clip.indices[: args.frames]] for clip in ds.sequences()]
    return [simulate(args, sequence=k, lidar=args.lidar) for k in range(args.sequences)]
