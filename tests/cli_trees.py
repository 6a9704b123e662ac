"""Small trees, runs and prediction folders the command-line tests share (built once per session).

``cli_trees(tmp_path_factory)`` returns a namespace of paths:

- ``tree``: ``radsim generate`` (straight, 4 sequences x 4 frames, lidar): splits train / val / test
  of 2 / 1 / 1 sequences; ``nolidar``, ``notruth``, ``truncated`` (00001.bin cut by 3 bytes): copies
  without ``lidar/training/velodyne``, without ``ground_truth/``, and with a broken file;
- ``acc``: ``radsim accumulate`` of ``tree`` (em-p, none, 3 scans); ``foreign``: a folder holding a
  researcher's own ``lidar/`` and ``notes.txt``;
- ``synth``: the 8-frame synthetic detection tree with ``lidar/ImageSets/{train,val}.txt`` (6 / 2);
  ``run``: a one-epoch run on it (a tiny model, ``last.pt``, ``history.json``); ``pred``: its val
  predictions (``radsim detect``); ``stale_pred``, ``bad_pred``, ``empty_pred``: a prediction folder
  with an extra frame, one with a 3-field line, an empty one; ``bad_ckpt``: a truncated ``last.pt``.
"""
from __future__ import annotations

import hashlib
import shutil
from pathlib import Path
from types import SimpleNamespace

_BUILT: dict[str, SimpleNamespace] = {}

SYNTH_TRAIN = [f"{i:05d}" for i in range(6)]
SYNTH_VAL = ["00006", "00007"]


def tiny_detector_config():
    """slim at 80 x 80 pillars with a quarter of its width (as tests/test_detection_train.py): seconds to train."""
    from accumulate.detection.config import DetectorConfig

    return DetectorConfig.preset("slim", point_range=[0.0, -12.8, -3.0, 25.6, 12.8, 2.0], layer_nums=[1, 1, 1],
                                 num_filters=[16, 32, 64], upsample_filters=[32, 32, 32], pfn_channels=16,
                                 batch_size=4, lr=0.01, bn_momentum=0.1)


def write_synthetic_tree(root: Path) -> Path:
    from accumulate.detection.synthetic import write_dataset

    write_dataset(root, n_frames=8, seed=0)
    sets = root / "lidar" / "ImageSets"
    sets.mkdir(parents=True)
    (sets / "train.txt").write_text("".join(f"{i}\n" for i in SYNTH_TRAIN))
    (sets / "val.txt").write_text("".join(f"{i}\n" for i in SYNTH_VAL))
    return root


def cli_trees(tmp_path_factory) -> SimpleNamespace:
    key = str(tmp_path_factory.getbasetemp())
    if key not in _BUILT:
        _BUILT[key] = _build(tmp_path_factory.mktemp("cli_trees"))
    return _BUILT[key]


def _build(base: Path) -> SimpleNamespace:
    import torch

    from accumulate.detection.data import DetectionDataset
    from accumulate.detection.train import train
    from accumulate.export import accumulate_tree
    from radsim.cli import main
    from radsim.datasets.generate import generate

    t = SimpleNamespace(base=base)
    t.tree = base / "tree"
    generate(t.tree, scenario="straight", sequences=4, frames=4, seed=0, lidar=True, gap=10, progress=False)
    t.nolidar = base / "nolidar"
    shutil.copytree(t.tree, t.nolidar, ignore=lambda d, names: ["velodyne"] if d.endswith("lidar/training") else [])
    t.notruth = base / "notruth"
    shutil.copytree(t.tree, t.notruth, ignore=lambda d, names: ["ground_truth"] if Path(d) == t.tree else [])
    t.truncated = base / "truncated"
    shutil.copytree(t.tree, t.truncated)
    broken = t.truncated / "radar" / "training" / "velodyne" / "00001.bin"
    broken.write_bytes(broken.read_bytes()[:-3])
    t.acc = base / "acc"
    accumulate_tree(t.tree, t.acc, ego="em-p", dyn="none", scans=3)
    t.foreign = base / "foreign"
    shutil.copytree(t.tree / "lidar", t.foreign / "lidar")
    (t.foreign / "notes.txt").write_text("my own notes\n")

    t.synth = write_synthetic_tree(base / "synth")
    torch.set_num_threads(1)
    cfg = tiny_detector_config()
    t.run = base / "run"
    train(DetectionDataset(t.synth, cfg, radar="radar", split="train"), cfg, epochs=1, out_dir=t.run, seed=0,
          progress=False)
    t.ckpt = t.run / "last.pt"
    t.bad_ckpt = base / "truncated.pt"
    t.bad_ckpt.write_bytes(t.ckpt.read_bytes()[:1000])
    t.pred = base / "pred"
    assert main(["detect", "--checkpoint", str(t.ckpt), "--data", str(t.synth), "--radar", "radar", "--threads", "1",
                 "--out", str(t.pred), "--quiet"]) == 0
    t.gt = t.synth / "lidar" / "training" / "label_2"
    t.stale_pred = base / "stale_pred"
    shutil.copytree(t.pred, t.stale_pred)
    (t.stale_pred / "99999.txt").write_text("")
    t.bad_pred = base / "bad_pred"
    shutil.copytree(t.pred, t.bad_pred)
    (t.bad_pred / "00006.txt").write_text("Car 0 0\n")
    t.empty_pred = base / "empty_pred"
    t.empty_pred.mkdir()
    return t


_DIGESTS: dict[str, tuple[tuple, str]] = {}  # path -> (stat key, sha1): a file is hashed again when it changes


def checksums(*roots) -> dict[str, str]:
    """``{path: sha1}`` of every file under ``roots`` (a link as ``-> target``), so that a test sees
    any file written, changed or removed. A file whose inode, size and nanosecond mtime are as at
    its last hashing keeps its digest (any write changes the mtime), so the 80 cases do not
    rehash the same 100 MB."""
    out = {}
    for root in roots:
        for p in sorted(Path(root).rglob("*")):
            if p.is_symlink():
                out[str(p)] = "-> " + str(p.readlink())
            elif p.is_file():
                st = p.stat()
                key = (st.st_ino, st.st_size, st.st_mtime_ns)
                cached = _DIGESTS.get(str(p))
                if cached is None or cached[0] != key:
                    cached = _DIGESTS[str(p)] = (key, hashlib.sha1(p.read_bytes()).hexdigest())
                out[str(p)] = cached[1]
    return out
