"""``radsim generate``: simulated sequences written in the View-of-Delft layout, with exact truth.

::

    radsim generate --scenario urban --sequences 4 --frames 200 --seed 0 --out DIR [--workers N] [--no-lidar]
                    [--engine local|ray] [--address ADDR] [--chunk FRAMES]
    radsim generate --spec drive.toml --sequences 4 --frames 200 --out DIR     # your own scene and sensors
    radsim generate --from DIR/radsim.json --out NEW                           # the same bytes again

writes (``NNNNN`` = 5-digit frame number)::

    DIR/radsim.json                                     written first: version, the command's arguments,
                                                        the fully resolved spec, frame range, split and
                                                        timestamps per sequence
    DIR/lidar/training/{calib,velodyne,label_2,pose}/NNNNN.*
    DIR/radar/training/{calib,velodyne}/NNNNN.*
    DIR/radar_3frames/training/velodyne/NNNNN.bin       last 3 / 5 scans of the same sequence,
    DIR/radar_5frames/training/velodyne/NNNNN.bin       in the newest scan's radar frame
    DIR/{lidar,radar,radar_3frames,radar_5frames}/ImageSets/{train,val,test}.txt
    DIR/ground_truth/NNNNN.npz                          exact truth (radsim.datasets.truth_io)

Frame numbers run on across sequences with ``--gap`` unused numbers between sequences (like VoD's
clips), so sequence ``s`` holds frames ``s * (frames + gap)`` onwards.

What is simulated. Every run resolves its arguments (``--scenario`` and ``--option`` /
``--odometry``, or ``--spec FILE`` with them laid over it) into one spec
(:class:`radsim.specs.Spec`), and radsim.json records it fully resolved (``spec``: every table,
every default, mesh files with their SHA-256), beside the arguments as given (``generator``).
Every sequence is simulated from that spec, so ``--from DIR/radsim.json`` writes the same bytes
again (with the same radsim version).

How it runs. The work unit is a chunk of contiguous frames of one sequence (:class:`WorkUnit`):
the unit makes its sequence's simulator once (the scene, built by the driver for ``radsim.json``,
travels with the unit), simulates its frames in order and writes every file of each frame,
the stacked clouds included, which it makes in memory from the same numbers the single files
hold. A chunk's first frames need the last scans before the chunk: the unit recomputes them
(radar only) rather than read another unit's files, so units are independent and can run
anywhere. Units run on an engine (:mod:`radsim.engines`): ``local`` (this process, and ``--workers`` - 1
spawned ones) or ``ray`` (one task per unit, on a local Ray instance or a cluster). A frame
depends only on (seed, sequence, index), so the bytes depend neither on the engine, nor on the
number of workers, nor on the chunking.

Safety. ``--out`` must be new, empty or a dataset radsim wrote (it has ``radsim.json``); anything
else is refused before a byte is written. ``radsim.json`` is written first; a unit's files go to
temporary siblings, are made durable together (one file-system sync, not one per file) and are
then renamed into place (:class:`~radsim.datasets.vod_files.StagedFiles`), so a killed run never
shows a partial file. An interrupted run resumes: ``radsim.json`` must match, leftover temporary
files are removed, frames whose files all exist are skipped (not rewritten), the rest are written.

Stacked radar (``radar_Nframes``): for frame ``j`` the scans of frames ``j, j-1, ..`` (at most N,
never from an earlier sequence, so fewer at a sequence start) are moved into frame ``j``'s radar
frame with the odometry pose chain of the written files (``vod-format.md``)::

    T_rj_ri = inv(T_camera_radar) @ inv(T_odom_camera(j)) @ T_odom_camera(i) @ T_camera_radar

and get ``time = i - j`` (0, -1, ...), newest scan first; RCS and the velocities are kept as
measured (VoD does not rotate them). The matrices are the numbers the files hold (the calib and
pose files print float64 exactly, the scans are float32), so a cloud made in memory equals one
made by reading the files back.
"""
from __future__ import annotations

import argparse
import hashlib
import json
import math
import os
import time
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from ..errors import OptionError, OutputError
from ..geometry import apply_T
from . import vod_files as vf
from .truth_io import TRUTH_VERSION, truth_bytes
from .vod import SPLITS

STACKS = (3, 5)
HISTORY = max(STACKS) - 1  # earlier scans the largest stack needs
DEFAULT_SPLIT = (0.6, 0.15, 0.25)  # roughly VoD's 5139 / 1296 / 2247 frames
MIN_UNIT_FRAMES = 50  # a unit's fixed cost (simulator from its spec, the history scans) is ~60 ms
UNITS_PER_SLOT = 6  # units per worker when sequences are split, so the last ones balance out (a lane's
# consecutive units of one sequence share its simulator and last scans: small units cost little)
COMMIT_SECONDS = 2.0  # a unit makes its written frames durable and visible at least this often


# ----------------------------------------------------------------------------------- layout
def frame_id(number: int) -> str:
    return f"{number:05d}"


def frame_folders(out, lidar: bool) -> list[tuple[str, str]]:
    """``(folder, suffix)`` of every file a frame owns, in :func:`frame_files` order."""
    lid, rad = os.path.join(out, "lidar", "training"), os.path.join(out, "radar", "training")
    folders = [(os.path.join(rad, "velodyne"), ".bin"), (os.path.join(rad, "calib"), ".txt"),
               (os.path.join(lid, "calib"), ".txt"), (os.path.join(lid, "pose"), ".json"),
               (os.path.join(lid, "label_2"), ".txt"), (os.path.join(out, "ground_truth"), ".npz")]
    if lidar:
        folders.append((os.path.join(lid, "velodyne"), ".bin"))
    return folders + [(os.path.join(out, f"radar_{n}frames", "training", "velodyne"), ".bin") for n in STACKS]


def frame_files(out, fid: str, lidar: bool) -> list[str]:
    """Every file that frame ``fid`` owns: radar scan, radar calib, lidar calib, pose, labels,
    truth, (lidar scan,) then the stacked clouds of :data:`STACKS` (paths as strings: a dataset has
    hundreds of thousands)."""
    return [os.path.join(folder, fid + suffix) for folder, suffix in frame_folders(out, lidar)]


def stacked_file(out: Path, n: int, fid: str) -> Path:
    return Path(out) / f"radar_{n}frames" / "training" / "velodyne" / f"{fid}.bin"


def split_sequences(n_sequences: int, fractions=DEFAULT_SPLIT) -> list[str]:
    """Split name of each sequence: the first go to train, then val, then test.

    ``round(f * n)`` sequences (half up) for val and test; train gets the rest, at least one.
    """
    f = np.asarray(fractions, float)
    if f.shape != (3,) or np.any(f < 0) or f.sum() <= 0:
        raise ValueError(f"split fractions must be three non-negative numbers, got {fractions!r}")
    f = f / f.sum()
    n_val, n_test = (int(math.floor(x * n_sequences + 0.5)) for x in f[1:])
    while n_sequences - n_val - n_test < 1 and (n_val or n_test):  # keep one train sequence
        if n_test >= n_val:
            n_test -= 1
        else:
            n_val -= 1
    n_train = n_sequences - n_val - n_test
    return ["train"] * n_train + ["val"] * n_val + ["test"] * n_test


# ----------------------------------------------------------------------------------- metadata
def dataset_spec(meta: dict):
    """The :class:`~radsim.specs.Spec` a dataset was simulated from (its ``radsim.json``'s ``spec``)."""
    from ..specs.spec import Spec

    key = json.dumps(meta["spec"], sort_keys=True)
    spec = _SPECS.get(key)
    if spec is None:
        spec = _SPECS[key] = Spec.from_dict(meta["spec"], source="radsim.json spec")
    return spec


_SPECS: dict = {}  # resolved spec (as JSON) -> Spec, so that a dataset's spec is validated once per process


def sequence_spec(meta: dict, sequence: int):
    """The :class:`~radsim.simulator.SimulatorSpec` of one sequence of the dataset ``meta``
    (the ``radsim.json`` content, or ``{"generator": ..., "spec": ...}``)."""
    from ..simulator import SimulatorSpec

    gen, spec = meta["generator"], dataset_spec(meta)
    return SimulatorSpec(spec.scenario, seed=gen["seed"], sequence=sequence, frames=gen["frames"],
                         **spec.simulator_options())


def _unit_key(meta: dict, sequence: int, run: str) -> str:
    """Names one sequence's simulator in a worker's cache: the dataset's arguments, its spec, the
    sequence and the run (a token of one ``generate`` call: a long-lived worker, e.g. of a Ray
    cluster, never serves a later run from an earlier run's scenes, so every run pays for its own)."""
    keys = ("sequences", "frames", "seed", "gap", "split")
    digest = hashlib.sha256(json.dumps(meta["spec"], sort_keys=True).encode()).hexdigest()[:16]
    return json.dumps({**{k: meta["generator"][k] for k in keys}, "spec": digest, "sequence": sequence, "run": run},
                      sort_keys=True)


def _describe_sequence(task) -> tuple[dict, object]:
    """``(radsim.json entry, SimulatorSpec with its scene built)`` of one sequence (a unit of the
    engine's first pass). The simulator stays in this worker's cache for a unit of the sequence."""
    from ..parallel import cached_simulator

    head, sequence, split = task
    gen = head["generator"]
    sim = cached_simulator(sequence_spec(head, sequence), _unit_key(head, sequence, head["run"]))
    first = sequence * (gen["frames"] + gen["gap"])
    entry = {
        "sequence": sequence, "split": split, "first_frame": first, "last_frame": first + len(sim) - 1,
        "frames": len(sim),
        "timestamps": [sim.clock.delivery_time(j) for j in range(len(sim))],
        "radar_timestamps": [sim.clock.radar_timestamp(j) for j in range(len(sim))],
        "config": sim.config,
    }
    return entry, sim.spec


def _meta(head: dict, entries: list[dict]) -> dict:
    import radsim

    meta = {"format": "radsim-vod", "radsim_version": radsim.__version__, "truth_version": TRUTH_VERSION,
            "generator": head["generator"], "spec": head["spec"], "sequences": entries}
    return json.loads(json.dumps(meta))  # normalise (tuples -> lists) so resume compares like with like


def build_meta(head: dict, engine=None) -> tuple[dict, list]:
    """The ``radsim.json`` content (JSON-able; floats round-trip exactly through ``json``) and each
    sequence's simulator spec with its scene built (sent with the units, so that they do not build
    it again). ``head``: ``{"generator": the arguments, "spec": the resolved spec, "run": the run's
    token}``. The sequences are described on ``engine`` (default: here), in parallel."""
    from ..engines import LocalEngine

    gen = head["generator"]
    splits = split_sequences(gen["sequences"], gen["split"])
    tasks = [(head, s, splits[s]) for s in range(gen["sequences"])]
    found = {item[1]: result for item, result, _ in (engine or LocalEngine()).map(_describe_sequence, tasks)}
    entries = [found[s][0] for s in range(gen["sequences"])]
    return _meta(head, entries), [found[s][1] for s in range(gen["sequences"])]


def check_out(out) -> Path:
    """``out`` as a folder ``generate`` may write: new, empty, or a dataset radsim wrote (it holds
    ``radsim.json``). Raises :class:`OutputError` naming ``--out`` and the folder otherwise."""
    if out is None or str(out).strip() == "":
        raise OutputError(f"--out {str(out or '')!r}: an empty path would write into the current folder; "
                          "give the dataset folder")
    path = Path(out)
    if path.exists() and not path.is_dir():
        raise OutputError(f"--out {path}: is a file, not a folder")
    if path.is_dir() and not (path / "radsim.json").is_file() and any(path.iterdir()):
        raise OutputError(f"--out {path}: folder is not empty and has no radsim.json, so radsim did not "
                          "write it; refusing to write into it (choose a new or empty folder)")
    return path


def _write_or_check_meta(out: Path, meta: dict) -> None:
    path = out / "radsim.json"
    if path.exists():
        try:
            old = json.loads(path.read_text())
        except (json.JSONDecodeError, UnicodeDecodeError) as e:
            raise vf.VodFormatError(path, f"cannot resume: existing radsim.json is not JSON ({e})") from None
        if old != meta:
            diff = sorted(k for k in set(old) | set(meta) if old.get(k) != meta.get(k)) \
                if isinstance(old, dict) else ["everything"]
            raise vf.VodFormatError(path, f"cannot resume: {out} holds a different dataset (radsim.json "
                                          f"differs in {', '.join(diff)}); use a new --out folder")
        return
    vf.atomic_write(path, json.dumps(meta, indent=1) + "\n")


def _write_image_sets(out: Path, meta: dict) -> None:
    ids = {name: [] for name in SPLITS}
    for s in meta["sequences"]:
        ids[s["split"]] += [frame_id(n) for n in range(s["first_frame"], s["last_frame"] + 1)]
    for tree in ("lidar", "radar") + tuple(f"radar_{n}frames" for n in STACKS):
        for name in SPLITS:
            path, text = out / tree / "ImageSets" / f"{name}.txt", "".join(f"{i}\n" for i in ids[name])
            if not (path.is_file() and path.read_text() == text):  # a resumed run leaves them be
                vf.atomic_write(path, text)


def _remove_stale_temp_files(out: Path) -> int:
    """Temporary files an interrupted run left behind (``.NAME.XXXX.tmp``)."""
    n = 0
    for p in out.rglob(f".*{vf.TEMP_SUFFIX}"):
        if p.is_file():
            p.unlink()
            n += 1
    return n


def _existing_names(out: Path, lidar: bool) -> dict[str, set[str]]:
    """The file names in each folder a frame writes to (one listing per folder, not a stat per file)."""
    names = {}
    for folder, _ in frame_folders(out, lidar):
        try:
            names[folder] = {e.name for e in os.scandir(folder)}
        except FileNotFoundError:
            names[folder] = set()
    return names


# ----------------------------------------------------------------------------------- work units
@dataclass
class WorkUnit:
    """Frames ``start .. stop - 1`` of one sequence, written by one task."""

    out: str  # the dataset folder (absolute: the task may run in another folder or on another machine)
    sequence: int
    start: int  # first frame index within the sequence
    stop: int  # one past the last
    first_frame: int  # frame number of the sequence's frame 0
    lidar: bool
    spec: object  # the sequence's SimulatorSpec, its scene built
    key: str  # names the spec in a worker's simulator cache: the sequence's arguments as JSON

    @property
    def frames(self) -> int:
        return self.stop - self.start


@dataclass
class UnitResult:
    sequence: int
    start: int
    stop: int
    written: int  # frames written (the others were already complete)


def plan_units(out: Path, meta: dict, specs: list, slots: int, chunk: int | None = None,
               run: str = "") -> list[WorkUnit]:
    """The units of frames still to write. Each sequence is cut into chunks of about ``chunk``
    frames (default: one unit per sequence on one slot, else enough units for
    :data:`UNITS_PER_SLOT` per slot, each at least :data:`MIN_UNIT_FRAMES` frames); ``run``: the
    run's token for the simulator caches (:func:`_unit_key`)."""
    total = sum(s["frames"] for s in meta["sequences"])
    if chunk is None:
        chunk = total if slots <= 1 else max(MIN_UNIT_FRAMES, math.ceil(total / (UNITS_PER_SLOT * slots)))
    lidar = meta["generator"]["lidar"]
    names = _existing_names(out, lidar)
    folders = frame_folders(out, lidar)
    units = []
    for s, sequence_spec_ in zip(meta["sequences"], specs):
        n = s["frames"]
        pieces = max(1, math.ceil(n / chunk))
        bounds = [round(k * n / pieces) for k in range(pieces + 1)]  # nearly equal chunks
        key = _unit_key(meta, s["sequence"], run)
        for a, b in zip(bounds, bounds[1:]):
            done = all(frame_id(s["first_frame"] + j) + suffix in names[folder]
                       for j in range(a, b) for folder, suffix in folders)
            if not done:
                units.append(WorkUnit(str(out.resolve()), s["sequence"], a, b, s["first_frame"], lidar,
                                      sequence_spec_, key))
    return units


def _frame_done(folders: list[tuple[str, str]], fid: str) -> bool:
    return all(os.path.exists(os.path.join(folder, fid + suffix)) for folder, suffix in folders)


def _calib_as_read(T: np.ndarray) -> np.ndarray:
    """``T`` as ``read_calib`` returns it from the written file: the printed 3 x 4 rows (exact)
    under the row 0 0 0 1."""
    out = np.eye(4)
    out[:3] = np.asarray(T, np.float64)[:3]
    return out


def stack_radar(history: list[tuple[int, np.ndarray, np.ndarray, np.ndarray]], n: int) -> np.ndarray:
    """The ``radar_{n}frames`` cloud of the newest frame of ``history``.

    ``history``: ``(index, scan (N, 7) float32, T_camera_radar, T_odom_camera)`` of consecutive
    frames of one sequence, oldest first, ending with the frame to stack (at most ``n`` of them
    are used; the matrices as the files hold them). The arithmetic is that of reading the files
    back, so the bytes are the same.
    """
    parts = _moved_scans(history, n)
    return np.concatenate(parts, axis=0)


def _moved_scans(history, n: int) -> list[np.ndarray]:
    """Each of the last ``n`` scans of ``history`` in the newest scan's radar frame, newest first."""
    j, _, T_cr_j, T_odom_j = history[-1]
    T_rj_odom = np.linalg.inv(T_cr_j) @ np.linalg.inv(T_odom_j)
    parts = []
    for i, scan, T_cr_i, T_odom_i in reversed(history[-n:]):
        T = T_rj_odom @ T_odom_i @ T_cr_i
        moved = scan.astype(np.float64)
        moved[:, :3] = apply_T(T, moved[:, :3])
        moved[:, 6] = i - j
        parts.append(moved.astype(np.float32))
    return parts


def write_unit(unit: WorkUnit) -> UnitResult:
    """Simulate and write the frames of ``unit`` whose files are not all there yet (the task of
    every engine; idempotent: run again, it writes what is missing, with the same bytes)."""
    from ..parallel import cached_simulator

    folders = frame_folders(unit.out, unit.lidar)
    todo = [j for j in range(unit.start, unit.stop) if not _frame_done(folders, frame_id(unit.first_frame + j))]
    if not todo:
        return UnitResult(unit.sequence, unit.start, unit.stop, 0)
    sim = cached_simulator(unit.spec, unit.key)
    wanted = set(todo)
    needed = wanted | {i for j in todo for i in range(max(0, j - HISTORY), j)}  # earlier scans of the stacks
    known = {h[0]: h for h in _LAST_SCANS.get(unit.key, [])}  # this process's previous unit, if it ended here
    history: list = []  # (index, scan, T_camera_radar, T_odom_camera) of the last frames, oldest first
    calib_texts: dict = {}
    staged = vf.StagedFiles()
    last_commit = time.monotonic()
    try:
        for j in range(min(needed), todo[-1] + 1):
            if j not in needed:
                continue
            history = [h for h in history if h[0] >= j - HISTORY]
            if j in known and j not in wanted:  # simulated by this process for the unit before
                history.append(known[j])
                continue
            if j in wanted:
                frame = sim.frame(j)
                obs = frame.observation
                radar, poses, calib = obs.radar, obs.poses, obs.calib
            else:  # an earlier scan a stack needs: recomputed, radar only (never read from another unit)
                radar, poses = sim.radar_and_poses(j)
                calib = sim.rig.calibration
            history.append((j, np.ascontiguousarray(radar, "<f4"), _calib_as_read(calib.T_camera_radar),
                            np.asarray(poses.T_odom_camera, np.float64)))
            if j in wanted:
                _stage_frame(staged, folders, unit, sim, frame, history, calib_texts)
                if time.monotonic() - last_commit > COMMIT_SECONDS:
                    staged.commit()
                    last_commit = time.monotonic()
        staged.commit()
    except BaseException:
        staged.discard()  # Ctrl-C or an error: no temporary file left, no partial file ever shown
        raise
    _LAST_SCANS.clear()  # only the newest unit's last scans are kept: memory stays flat
    _LAST_SCANS[unit.key] = history
    return UnitResult(unit.sequence, unit.start, unit.stop, len(todo))


# the last scans of the unit this process wrote last (key -> history): when the next unit it gets
# continues that sequence, its first stacks need not recompute them
_LAST_SCANS: dict[str, list] = {}


def _stage_frame(staged, folders, unit: WorkUnit, sim, frame, history, calib_texts: dict) -> None:
    """Every file of one frame, staged (see :class:`~radsim.datasets.vod_files.StagedFiles`)."""
    obs = frame.observation
    fid = frame_id(unit.first_frame + obs.index)
    files = [os.path.join(folder, fid + suffix) for folder, suffix in folders]
    calib = obs.calib

    def calib_text(T):  # the same for every frame of a rig: printed once per unit
        key = (np.asarray(T).tobytes(), np.asarray(calib.P2).tobytes())
        if key not in calib_texts:
            calib_texts[key] = vf.calib_text(T, calib.P2)  # repr numbers: exact (see write_calib)
        return calib_texts[key]

    kitti = vf.labels_to_kitti(obs.labels, calib.T_camera_radar, calib.P2, sim.rig.image_size,
                               T_camera_lidar=calib.T_camera_lidar)
    staged.stage(files[0], vf.bin_bytes(obs.radar, files[0]))
    staged.stage(files[1], calib_text(calib.T_camera_radar))
    staged.stage(files[2], calib_text(calib.T_camera_lidar))
    staged.stage(files[3], vf.pose_text(obs.poses, files[3]))
    staged.stage(files[4], vf.labels_text(kitti, files[4]))
    staged.stage(files[5], truth_bytes(frame.truth))
    if unit.lidar:
        staged.stage(files[6], vf.bin_bytes(obs.lidar, files[6]))
    parts = _moved_scans(history, max(STACKS))  # newest first: each stack is a prefix
    for n, path in zip(STACKS, files[-len(STACKS):]):
        staged.stage(path, vf.bin_bytes(np.concatenate(parts[:n], axis=0), path))


# ----------------------------------------------------------------------------------- driver
def resolve_spec(scenario: str | None = None, spec=None, frames: int = 200, lidar: bool | None = None,
                 options: dict | None = None, option_name=None):
    """The :class:`~radsim.specs.Spec` a run simulates: ``spec`` (a file, a dict, a Spec) or the
    preset ``scenario`` (default ``urban``), Simulator ``options`` laid over it one by one (a bad
    one raises naming it: ``option_name(key)`` gives its name, e.g. ``--option actors``), the lidar
    as ``lidar`` says when not None, lengthened for ``frames``."""
    from ..config import ConfigError
    from ..specs.spec import Spec

    if spec is not None and scenario is not None:
        raise OptionError("--scenario and --spec: give one (a spec names its own scenario)")
    if spec is not None:
        resolved = spec if isinstance(spec, Spec) else Spec.load(spec)
    else:
        resolved = Spec.from_options(scenario or "urban")
    for key, value in (options or {}).items():
        try:
            resolved = resolved.with_options(**{key: value})
        except ConfigError as e:
            name = option_name(key) if option_name else key
            raise OptionError(f"{name}: {e}") from None
    if lidar is not None:
        resolved = resolved.with_options(lidar=bool(lidar))
    return resolved.for_frames(int(frames))


def generate(out, scenario: str | None = None, sequences: int = 1, frames: int = 200, seed: int = 0,
             workers: int = 1, lidar: bool | None = None, gap: int = 100, split=DEFAULT_SPLIT,
             progress: bool = True, engine="local", address: str | None = None, chunk: int | None = None,
             on_unit=None, spec=None, provenance: dict | None = None, **options) -> dict:
    """Write (or finish writing) a dataset; returns the ``radsim.json`` content.

    What is simulated: the preset ``scenario`` (default ``urban``) or ``spec`` (a spec file, a
    dict of its tables or a :class:`radsim.specs.Spec`), with ``options`` (any keyword of
    :class:`radsim.simulator.Simulator`: ``odometry="none"``, ``radar={...}``, ``actors=12``)
    laid over it; ``lidar`` (default: the spec's, on) switches the lidar. They must be JSON-able,
    since radsim.json records them. ``engine``: ``"local"`` (``workers`` processes; spawned, so a
    calling script needs the usual ``if __name__ == "__main__":`` guard), ``"ray"`` (``address``:
    ``"local"`` by default, ``"auto"``, ``ray://HOST:PORT``) or an engine object of
    :mod:`radsim.engines` (used as it is, not closed). ``chunk``: frames per work unit (default:
    see :func:`plan_units`). ``on_unit(result, where)`` is called here for every finished unit
    (``where``: the process or Ray node that wrote it). ``provenance``: the ``generator`` record to
    write (``--from`` copies the original's, so that radsim.json is the same bytes).
    """
    from ..cli import progress as progress_bar
    from ..engines import make_engine
    from ..parallel import clear_simulators

    out = check_out(out)
    for name, v, lo in (("sequences", sequences, 1), ("frames", frames, 1), ("workers", workers, 1),
                        ("gap", gap, 1), ("seed", seed, 0)):
        if isinstance(v, bool) or int(v) != v or v < lo:
            raise ValueError(f"{name} must be an integer >= {lo}, got {v!r}")
    if chunk is not None and (int(chunk) != chunk or chunk < 1):
        raise ValueError(f"chunk must be an integer >= 1 (frames per work unit), got {chunk!r}")
    try:
        json.dumps(options)
    except TypeError as e:
        raise ValueError(f"simulator options must be JSON-able to be recorded in radsim.json: {e}") from None
    split = [float(x) for x in split]
    split_sequences(int(sequences), split)  # bad fractions fail here, before any work
    resolved = resolve_spec(scenario, spec, frames, lidar, options)
    spec_file = str(Path(spec).resolve()) if isinstance(spec, (str, Path)) else None
    generator = provenance or {"scenario": resolved.scenario.name, "sequences": int(sequences), "frames": int(frames),
                               "seed": int(seed), "lidar": resolved.lidar, "gap": int(gap), "split": split,
                               "options": options, "spec_file": spec_file}
    head = json.loads(json.dumps({"generator": generator, "spec": resolved.to_dict()}))
    if head["spec"] != json.loads(json.dumps(dataset_spec(head).to_dict())):  # resolving must be idempotent
        raise AssertionError("the resolved spec does not resolve to itself")  # a bug, never bad input

    own = isinstance(engine, str)
    runner = make_engine(engine, workers=int(workers), address=address) if own else engine
    try:
        runner.start()  # workers start (import radsim, ~0.5 s) meanwhile
        # the first pass, on the engine's workers when it has several (a cluster describes thousands of
        # sequences in parallel; locally this process describes while the others import radsim, then
        # they share the rest), else here
        head["run"] = os.urandom(8).hex()  # names this run's simulators in the workers' caches (not the bytes)
        meta, specs = build_meta(head, runner if runner.slots > 1 else None)
        out.mkdir(parents=True, exist_ok=True)
        _write_or_check_meta(out, meta)
        _remove_stale_temp_files(out)
        _write_image_sets(out, meta)
        units = plan_units(out, meta, specs, runner.slots, chunk, head["run"])
        total = sum(s["frames"] for s in meta["sequences"])
        with progress_bar(total=total, initial=total - sum(u.frames for u in units), unit="frame",
                          desc=f"radsim generate {out.name}", quiet=not progress) as bar:
            for _, result, where in runner.map(write_unit, units):
                bar.update(result.stop - result.start)
                if on_unit is not None:
                    on_unit(result, where)
    finally:
        if own:
            runner.close()
        clear_simulators()  # the scenes this process built are not kept past the run
        _LAST_SCANS.clear()
        if (out / "radsim.json").is_file():
            # no unit runs any more (the engines wait for, or kill, theirs): the temporary files
            # of a unit that died (and ran again) or was stopped by Ctrl-C can go
            _remove_stale_temp_files(out)
    return meta


def regenerate(source, out, **engine_options) -> dict:
    """The dataset of ``source`` (a ``radsim.json``, or the folder holding it) written again into
    ``out``: the same arguments and the same resolved spec, so the same bytes (``engine_options``:
    ``workers``, ``engine``, ``address``, ``chunk``, ``progress``, ``on_unit``)."""
    path = Path(source)
    if path.is_dir():
        path = path / "radsim.json"
    try:
        meta = json.loads(path.read_text())
    except (json.JSONDecodeError, UnicodeDecodeError) as e:
        raise OptionError(f"--from {path}: not a radsim.json ({e})") from None
    if not (isinstance(meta, dict) and meta.get("format") == "radsim-vod" and isinstance(meta.get("spec"), dict)
            and isinstance(meta.get("generator"), dict)):
        raise OptionError(f"--from {path}: not the radsim.json of a dataset radsim generate wrote (with its spec)")
    gen = meta["generator"]
    if Path(out).resolve() == path.parent.resolve():
        raise OptionError(f"--out {out}: is the dataset --from names; give a new folder")
    return generate(out, spec=meta["spec"], sequences=gen["sequences"], frames=gen["frames"], seed=gen["seed"],
                    lidar=gen["lidar"], gap=gen["gap"], split=gen["split"], provenance=gen, **engine_options)


INTERRUPTED = "interrupted; the frames written so far are complete: run the same command again to resume"


def add_arguments(parser: argparse.ArgumentParser) -> None:
    from ..cli import at_least

    parser.add_argument("--out", required=True,
                        help="output folder: new, empty, or a radsim dataset to resume (anything else is refused)")
    what = parser.add_mutually_exclusive_group()
    what.add_argument("--scenario", default=None,
                      help="scenario preset: straight, urban (the default), intersection, campus, old_town")
    what.add_argument("--spec", default=None, metavar="FILE",
                      help="a spec file (.toml or .json): your own scenario and sensors (docs/specs.md)")
    what.add_argument("--from", dest="from_", default=None, metavar="RADSIM_JSON",
                      help="regenerate the dataset of this radsim.json (its arguments and spec): the same bytes")
    parser.add_argument("--sequences", type=at_least(1), default=None, help="number of sequences (clips) (default: 1)")
    parser.add_argument("--frames", type=at_least(1), default=None, help="frames per sequence (10 Hz) (default: 200)")
    parser.add_argument("--seed", type=at_least(0), default=None, help="dataset seed (same seed, same bytes) (default: 0)")
    parser.add_argument("--engine", default="local", choices=("local", "ray"),
                        help="local: this machine's processes; ray: one Ray task per work unit (pip install 'radsim[ray]')")
    parser.add_argument("--workers", type=at_least(1), default=1,
                        help="local: processes; ray: CPUs of a fresh local Ray instance (the bytes do not depend on it)")
    parser.add_argument("--address", default=None,
                        help="ray only: 'local' (default, a fresh instance), 'auto' (the cluster of `ray start`), "
                             "HOST:PORT or ray://HOST:PORT")
    parser.add_argument("--chunk", type=at_least(1), default=None,
                        help="frames per work unit (default: whole sequences on one worker, else about 6 units per worker)")
    parser.add_argument("--no-lidar", action="store_true", help="skip the lidar (much faster; no lidar/velodyne)")
    parser.add_argument("--odometry", default=None, choices=("default", "none"),
                        help="odometry noise preset ('none': exact poses) (default: the spec's, default)")
    parser.add_argument("--gap", type=at_least(1), default=None, help="unused frame numbers between sequences "
                                                                      "(default: 100)")
    parser.add_argument("--split", default=None,
                        help=f"train,val,test fractions of the sequences (default: {','.join(map(str, DEFAULT_SPLIT))})")
    parser.add_argument("--option", action="append", default=[], metavar="KEY=JSON",
                        help="a Simulator keyword, value as JSON, laid over the scenario or spec (e.g. "
                             "timing='{\"radar_jitter_s\": 0.002}', actors=12, radar='{\"az_fov_deg\": 30}')")
    parser.add_argument("--no-progress", action="store_true", help="no progress bar (as --quiet)")


def _parse_options(items: list[str]) -> dict:
    options = {}
    for item in items:
        key, sep, value = item.partition("=")
        if not sep or not key.isidentifier():
            raise OptionError(f"--option expects KEY=JSON, got {item!r}")
        try:
            options[key] = json.loads(value)
        except json.JSONDecodeError:
            options[key] = value  # a bare word, e.g. raycaster=embree
    return options


def _split(text: str) -> list[float]:
    try:
        split = [float(x) for x in text.split(",")]
        split_sequences(1, split)
    except ValueError:
        raise OptionError(f"--split must be three non-negative fractions train,val,test, got {text!r}") from None
    return split


def run(args) -> int:
    from ..cli import existing_file

    if args.address is not None and args.engine != "ray":
        raise OptionError("--address only applies to --engine ray")
    quiet = args.quiet or args.no_progress
    engine = dict(workers=args.workers, engine=args.engine, address=args.address, chunk=args.chunk,
                  progress=not quiet)
    if args.from_ is not None:
        given = [flag for flag, v in (("--sequences", args.sequences), ("--frames", args.frames), ("--seed", args.seed),
                                      ("--gap", args.gap), ("--split", args.split), ("--odometry", args.odometry),
                                      ("--option", args.option), ("--no-lidar", args.no_lidar)) if v]
        if given:
            raise OptionError(f"{given[0]} does not apply with --from (the dataset's own arguments are used)")
        meta = regenerate(existing_file(args.from_, "--from"), args.out, **engine)
    else:
        options = _parse_options(args.option)
        if args.odometry is not None:
            options["odometry"] = args.odometry
        if args.spec is not None:
            existing_file(args.spec, "--spec")
        split = _split(args.split) if args.split is not None else DEFAULT_SPLIT
        resolve_spec(args.scenario, args.spec, args.frames or 200, False if args.no_lidar else None, options,
                     option_name=lambda key: f"--option {key}" if key != "odometry" or args.odometry is None
                     else "--odometry")  # every option checked before a folder is made
        meta = generate(args.out, scenario=args.scenario, spec=args.spec, sequences=args.sequences or 1,
                        frames=args.frames or 200, seed=args.seed or 0, lidar=False if args.no_lidar else None,
                        gap=args.gap or 100, split=split, **engine, **options)
    n = sum(s["frames"] for s in meta["sequences"])
    print(f"wrote {n} frames in {len(meta['sequences'])} sequences to {args.out}")
    return 0
