"""``radsim detect``: run a trained detector over a VoD-layout tree and write prediction files.

::

    radsim detect --checkpoint RUN/last.pt --data ROOT --radar radar_5frames --out RUN/pred

predicts the ``val`` split by default (``ROOT/lidar/ImageSets/val.txt``; ``--split`` takes another
name, an id file or ``all``) and writes one ``NNNNN.txt`` per frame (16 KITTI fields with a score;
empty when nothing is detected) and ``detect.json`` (checkpoint, data, split, frames). The folder
is built beside ``--out`` and renamed into place, so it is complete or absent; an earlier
``radsim detect`` folder is replaced only with ``--force``, any other non-empty folder never.
"""
from __future__ import annotations

import json
import time
from pathlib import Path

from radsim.cli import at_least, existing_file, existing_folder, note, progress
from radsim.errors import OptionError, OutputError
from radsim.outputs import entries, staged

from .cli_train import resolve_split

MANIFEST = "detect.json"


def add_arguments(parser) -> None:
    parser.add_argument("--checkpoint", required=True, help="a checkpoint written by train-detector (RUN/last.pt)")
    parser.add_argument("--data", required=True, help="VoD-layout root")
    parser.add_argument("--radar", default="radar_5frames", help="radar flavour or folder, as for train-detector")
    parser.add_argument("--split", default=None,
                        help="ImageSets split name, id-list file, or 'all' (default: val; every frame when the tree "
                             "has no ImageSets/val.txt, with a note)")
    parser.add_argument("--batch-size", type=at_least(1), default=4)
    parser.add_argument("--threads", type=at_least(1), default=None, help="torch CPU threads (default: torch's choice)")
    parser.add_argument("--force", action="store_true", help="replace an earlier radsim detect folder at --out")
    parser.add_argument("--out", required=True, help="folder for the NNNNN.txt prediction files")


def check_prediction_folder(out, force: bool) -> None:
    """OutputError unless ``out`` is new, empty, or (with ``force``) an earlier detect folder."""
    out = Path(out)
    if out.exists() and not out.is_dir():
        raise OutputError(f"--out {out} is a file, expected a folder")
    found = entries(out)
    if not found:
        return
    if not (out / MANIFEST).is_file():
        raise OutputError(f"--out {out} holds {found[0].name}, and radsim detect did not write it (no {MANIFEST}); "
                          "it is never written into: choose a new or empty folder")
    if not force:
        raise OutputError(f"--out {out} holds earlier predictions ({MANIFEST}): --force replaces them, or choose "
                          "another folder")


def run(args) -> int:
    import torch

    from .data import DetectionDataset
    from .io import detections_to_kitti, write_predictions
    from .train import Detector

    existing_folder(args.data, "--data")
    existing_file(args.checkpoint, "--checkpoint")
    check_prediction_folder(args.out, args.force)
    if args.threads:
        torch.set_num_threads(args.threads)
    try:
        det = Detector.load(args.checkpoint)
    except ValueError as e:
        raise OptionError(f"--checkpoint {e}") from e
    split = resolve_split(args, "val")
    ds = DetectionDataset(args.data, det.cfg, radar=args.radar, split=split, require_labels=False)
    note(args, f"predicting {ds.split_source}: {len(ds)} frames, radar {ds.velodyne}")
    out = Path(args.out)
    t0, n_boxes = time.perf_counter(), 0
    with staged(out) as tmp:
        with progress(total=len(ds), desc="detect", unit="frame", quiet=getattr(args, "quiet", False)) as bar:
            for start in range(0, len(ds), args.batch_size):
                samples = [ds[i] for i in range(start, min(start + args.batch_size, len(ds)))]
                for s, d in zip(samples, det.predict(samples)):
                    k = detections_to_kitti(d, det.cfg.classes, s["T_camera_radar"], s["P2"], s["T_camera_lidar"])
                    write_predictions(tmp / f"{s['frame_id']}.txt", k)
                    n_boxes += len(k)
                bar.update(len(samples))
        manifest = {"checkpoint": str(Path(args.checkpoint).resolve()), "data": str(Path(args.data).resolve()),
                    "radar": str(ds.velodyne), "split": ds.split_source, "frames": len(ds), "boxes": n_boxes}
        (tmp / MANIFEST).write_text(json.dumps(manifest, indent=1) + "\n")
    dt = time.perf_counter() - t0
    print(f"wrote {len(ds)} prediction files ({n_boxes} boxes, {1000 * dt / max(len(ds), 1):.1f} ms/frame) to {out}")
    return 0
