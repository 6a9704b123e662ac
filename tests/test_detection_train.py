"""Pillars, targets, a tiny overfitting run, checkpoints / resume, prediction files and CLIs."""
import argparse
import json

import numpy as np
import pytest
import torch

from accumulate.detection import cli_detect, cli_evaluate, cli_train
from accumulate.detection.config import DetectorConfig
from accumulate.detection.data import DetectionDataset
from accumulate.detection.evaluate import evaluate
from accumulate.detection.io import detections_to_kitti, load_pairs, write_predictions
from accumulate.detection.pillars import voxelize
from accumulate.detection.synthetic import write_dataset
from accumulate.detection.targets import anchor_classes, assign, decode, direction_bin, encode, make_anchors
from accumulate.detection.train import Detector, train
from radsim.datasets.vod_files import KittiLabels, read_labels, write_labels

RANGE = [0.0, -12.8, -3.0, 25.6, 12.8, 2.0]


def tiny_config(**kw):
    """slim at 80 x 80 pillars with a quarter of its width: trains in seconds on 2 cores."""
    base = dict(point_range=RANGE, layer_nums=[1, 1, 1], num_filters=[16, 32, 64], upsample_filters=[32, 32, 32],
                pfn_channels=16, batch_size=4, lr=0.01, bn_momentum=0.1,
                flip_x=False, scale_range=[1.0, 1.0])  # no augmentation: the point is to overfit
    base.update(kw)
    return DetectorConfig.preset("slim", **base)


def test_voxelize_features_and_caps():
    rng_pts = np.array([[1.00, 1.00, 0.0, 5, -1, 0.1, 0], [1.10, 1.20, 1.0, 7, -2, 0.2, -1],
                        [5.0, -3.0, -1.0, 1, 0, 0, 0]], np.float32)
    p = voxelize(rng_pts, RANGE, 0.32, max_points=10, max_pillars=100)
    assert p.features.shape == (2, 10, 13) and p.mask.sum() == 3
    # pillar of the first two points: ix = floor(1.0 / 0.32) = 3, iy = floor((1 + 12.8) / 0.32) = 43
    assert p.coords[0].tolist() == [43, 3]
    f = p.features[0]
    np.testing.assert_allclose(f[:2, :7], rng_pts[:2], rtol=1e-6)
    np.testing.assert_allclose(f[:2, 7:10], rng_pts[:2, :3] - rng_pts[:2, :3].mean(0), atol=1e-6)
    centre = [(3 + 0.5) * 0.32, -12.8 + (43 + 0.5) * 0.32, -0.5]
    np.testing.assert_allclose(f[:2, 10:13], rng_pts[:2, :3] - centre, atol=1e-5)
    assert np.all(f[2:] == 0)
    many = np.tile(rng_pts[:1], (15, 1))
    assert voxelize(many, RANGE, 0.32, max_points=10).mask.sum() == 10
    assert len(voxelize(rng_pts, RANGE, 0.32, max_pillars=1)) == 1
    outside = np.array([[30.0, 0, 0, 0, 0, 0, 0]], np.float32)
    assert len(voxelize(outside, RANGE, 0.32)) == 0


def test_box_coder_round_trip_and_assignment():
    cfg = tiny_config()
    anchors = make_anchors(cfg)
    cls = anchor_classes(cfg)
    gt = np.array([[10.0, 2.0, -0.3, 4.1, 1.7, 1.5, 0.2], [5.0, -3.0, -0.1, 0.7, 0.6, 1.7, 2.0]])
    a = anchors[:2]
    res = encode(gt, a)
    np.testing.assert_allclose(decode(torch.from_numpy(res), torch.from_numpy(a)).numpy(), gt, atol=1e-12)
    t = assign(cfg, anchors, cls, gt, np.array([0, 1]))
    pos = np.flatnonzero(t["labels"] > 0)
    assert set(t["labels"][pos]) == {1, 2} and (t["labels"] == 0).sum() > 0.9 * len(anchors)
    # every positive anchor is of its GT's class and decodes back to that GT
    back = decode(torch.from_numpy(t["box_targets"][pos]).double(), torch.from_numpy(anchors[pos])).numpy()
    for i, p in enumerate(pos):
        g = gt[t["labels"][p] - 1]
        assert cls[p] == t["labels"][p] - 1
        np.testing.assert_allclose(back[i], g, atol=1e-5)
    yaw = np.linspace(-3, 3, 13)  # opposite headings fall in opposite bins
    assert np.all(direction_bin(yaw, np.pi / 4) != direction_bin(yaw + np.pi, np.pi / 4))


@pytest.fixture(scope="module")
def trained(tmp_path_factory):
    """A tiny synthetic tree and a detector overfitted on it (one run shared by the tests below)."""
    # one thread: on a shared 2-core machine two OpenMP threads can run 10-50x slower (spin-waits)
    torch.set_num_threads(1)
    root = write_dataset(tmp_path_factory.mktemp("vod"), n_frames=8, seed=0, n_objects=5, max_range=24.0)
    cfg = tiny_config()
    ds = DetectionDataset(root, cfg, radar="radar")
    run = tmp_path_factory.mktemp("run")
    untrained = Detector(cfg)
    res = train(ds, cfg, epochs=40, out_dir=run, seed=0, progress=False)
    return root, ds, run, res, untrained


def _ap_on(det, ds):
    gt, dt = [], []
    from accumulate.detection.evaluate import EvalBoxes
    for i in range(len(ds)):
        s = ds[i]
        d = det.predict([s])[0]
        dt.append(EvalBoxes.from_kitti(detections_to_kitti(d, det.cfg.classes, s["T_camera_radar"], s["P2"],
                                                           s["T_camera_lidar"])))
        gt.append(EvalBoxes.from_kitti(read_labels(ds.label_dir / f"{s['frame_id']}.txt")))
    return evaluate(gt, dt, "vod", areas=("entire",)), evaluate(gt, gt, "vod", areas=("entire",))


def _perfect_ap(n: int) -> tuple[float, float]:
    """(R11, R40) of detections equal to the ``n`` counted GT of a class, all with one score.

    Every TP score is the same, so ``get_thresholds`` keeps one threshold per TP while n <= 40
    (each TP adds a recall 1/n >= 1/40): precision is 1 at indices 0..n-1 and 0 beyond. R40 sums
    indices 1..40: (n - 1) / 40; R11 counts the indices 0, 4, ..., 40 below n: ceil(n / 4) / 11.
    From 41 GT on every index is filled (100). No GT: AP 0.
    """
    if n == 0:
        return 0.0, 0.0
    if n > 40:
        return 100.0, 100.0
    return 100.0 * -(-n // 4) / 11, 100.0 * (n - 1) / 40


def test_tiny_training_overfits(trained):
    root, ds, run, res, untrained = trained
    losses = [h["loss"] for h in res["history"]]
    # measured over training seeds 0-7: the last epoch's loss is 0.9-1.6 % of the first (2.8-3.0 ->
    # 0.025-0.045); 5 % leaves 3x the worst seed's ratio
    assert losses[-1] < 0.05 * losses[0], losses
    det = Detector.load(run / "last.pt")
    after, perfect = _ap_on(det, ds)
    before, _ = _ap_on(untrained, ds)
    assert before["areas"]["entire"]["bev"]["mean"]["ap40"] < 5
    got, ceiling = after["areas"]["entire"]["bev"], perfect["areas"]["entire"]["bev"]
    print("train-set BEV mAP (R40)", got["mean"]["ap40"], "of at most", ceiling["mean"]["ap40"])
    for c in ("Car", "Pedestrian", "Cyclist"):  # the ceiling is the exact value of the GT count
        assert ceiling[c]["ap40"] == pytest.approx(_perfect_ap(ceiling[c]["num_gt"])[1], abs=1e-9)
    # Trained for 40 epochs on its own 8 frames, the detector finds every pedestrian and cyclist at
    # the top of its ranking in each of seeds 0-7: AP equals the ceiling. Of the 18 cars it finds 16
    # or 17 (R40 37.5 or 40.0 of 42.5, one step is one car: 100 / 40 = 2.5). The bound allows one car
    # more than the worst seed: 3 steps under the ceiling (mean 30.0 +- 0.8 of 30.83 over the seeds).
    for c in ("Pedestrian", "Cyclist"):
        assert got[c]["ap40"] == pytest.approx(ceiling[c]["ap40"], abs=1e-9), (c, got[c], ceiling[c])
    assert got["Car"]["ap40"] >= ceiling["Car"]["ap40"] - 3 * 100 / 40 - 1e-9, got["Car"]
    # BEV and 3D agree: a box found at BEV IoU > 0.5 has the right height too (the boxes stand on the ground)
    assert after["areas"]["entire"]["3d"]["mean"]["ap40"] == pytest.approx(got["mean"]["ap40"], abs=1e-9)


def test_checkpoint_loads_with_weights_only_and_resume_matches(tmp_path, trained):
    root = trained[0]
    cfg = tiny_config(batch_size=4)
    ds = DetectionDataset(root, cfg, radar="radar")
    ds.frame_ids = ds.frame_ids[:4]
    train(ds, cfg, epochs=2, out_dir=tmp_path / "full", seed=3, progress=False)
    train(ds, cfg, epochs=2, out_dir=tmp_path / "part", seed=3, progress=False, max_steps=1)
    ck = torch.load(tmp_path / "part" / "last.pt", weights_only=True)
    assert ck["epoch"] == 0 and ck["config"]["name"] == "slim"
    train(ds, cfg, epochs=2, out_dir=tmp_path / "part", seed=3, progress=False, resume=True)
    a = torch.load(tmp_path / "full" / "last.pt", weights_only=True)["model"]
    b = torch.load(tmp_path / "part" / "last.pt", weights_only=True)["model"]
    for k in a:
        torch.testing.assert_close(a[k], b[k], rtol=1e-5, atol=1e-6)
    with pytest.raises(ValueError, match="resume"):
        train(ds, cfg, epochs=3, out_dir=tmp_path / "part", seed=3, progress=False, resume=True)


def _args(module, argv):
    p = argparse.ArgumentParser()
    module.add_arguments(p)
    return p.parse_args(argv)


def _evaluate_cli(gt_dir, pred, tmp_path, protocol="vod") -> dict:
    out_json = tmp_path / f"eval_{pred.name}_{protocol}.json"
    assert cli_evaluate.run(_args(cli_evaluate, ["--gt", str(gt_dir), "--pred", str(pred), "--protocol", protocol,
                                                 "--json", str(out_json)])) == 0
    return json.loads(out_json.read_text())


def _shifted_copy(gt_dir, out_dir, fraction: float):
    """The GT label files with every box moved ``fraction`` of its length along its heading
    (camera x-z heading (cos ry, -sin ry)); the 2D boxes, hence the 40 px rule, are unchanged."""
    out_dir.mkdir()
    for f in sorted(gt_dir.glob("*.txt")):
        k = read_labels(f)
        step = fraction * k.dims[:, 2]
        k.location = k.location + np.column_stack([step * np.cos(k.rotation_y), 0 * step, -step * np.sin(k.rotation_y)])
        write_labels(out_dir / f.name, k)
    return out_dir


def test_detect_and_evaluate_clis(tmp_path, trained, capsys):
    root, ds, run, _, _ = trained
    pred = tmp_path / "pred"
    assert cli_detect.run(_args(cli_detect, ["--checkpoint", str(run / "last.pt"), "--data", str(root),
                                             "--radar", "radar", "--out", str(pred)])) == 0
    files = sorted(pred.glob("*.txt"))
    assert [f.stem for f in files] == ds.frame_ids
    lines = [ln for f in files for ln in f.read_text().splitlines()]
    assert lines and all(len(ln.split(" ")) == 16 for ln in lines)
    k = read_labels(files[0])
    assert np.all(k.score <= 1) and np.all(k.bbox[:, 2] >= k.bbox[:, 0])
    gt_dir = root / "lidar" / "training" / "label_2"

    # the files and the command give the AP of the detector's predictions in memory, to the bit
    # (prediction files print every number as its shortest round-tripping decimal)
    res = _evaluate_cli(gt_dir, pred, tmp_path)
    assert "corridor" in capsys.readouterr().out
    in_memory, _ = _ap_on(Detector.load(run / "last.pt"), ds)
    for m in ("3d", "bev"):
        for c in ("Car", "Pedestrian", "Cyclist", "mean"):
            for key in ("ap11", "ap40"):
                assert res["areas"]["entire"][m][c][key] == in_memory["areas"]["entire"][m][c][key], (m, c, key)

    # predictions equal to the GT (score 1 each): the exact value of each class's GT count, in every area
    exact = _evaluate_cli(gt_dir, gt_dir, tmp_path)
    counted = 0
    for area, per_metric in exact["areas"].items():
        for m, per_class in per_metric.items():
            for c in ("Car", "Pedestrian", "Cyclist"):
                n = per_class[c]["num_gt"]
                counted += n
                assert (per_class[c]["ap11"], per_class[c]["ap40"]) == pytest.approx(_perfect_ap(n), abs=1e-9), \
                    (area, m, c, n)
    assert counted > 0 and exact["areas"]["entire"]["bev"]["Car"]["num_gt"] == 18  # 8 frames x 5 objects, in view

    # Shifted along their length by a fraction s of it, same size and heading, boxes overlap with
    # IoU (1 - s) / (1 + s) in BEV and in 3D (same height): s = 0.3 gives 0.54, over every threshold;
    # s = 0.45 gives 0.38, under Car's 0.5 but over Pedestrian's and Cyclist's 0.25. The devkit's
    # 0.01 rad turn of each detection lowers these by < 0.01.
    entire = exact["areas"]["entire"]
    near = _evaluate_cli(gt_dir, _shifted_copy(gt_dir, tmp_path / "s30", 0.3), tmp_path)["areas"]["entire"]
    far_dir = _shifted_copy(gt_dir, tmp_path / "s45", 0.45)
    far = _evaluate_cli(gt_dir, far_dir, tmp_path)["areas"]["entire"]
    paper = _evaluate_cli(gt_dir, far_dir, tmp_path, "paper")["areas"]["entire"]
    for m in ("3d", "bev"):
        for c in ("Car", "Pedestrian", "Cyclist"):
            assert near[m][c]["ap40"] == pytest.approx(entire[m][c]["ap40"], abs=1e-9)
            assert far[m][c]["ap40"] == pytest.approx(0.0 if c == "Car" else entire[m][c]["ap40"], abs=1e-9)
            assert far[m][c]["ap11"] == pytest.approx(0.0 if c == "Car" else entire[m][c]["ap11"], abs=1e-9)
            assert paper[m][c]["ap40"] == 0.0 and paper[m][c]["ap11"] == 0.0

    # a frame with no prediction file: skipped (devkit) or counted as empty
    files[0].unlink()
    gt, dt, info = load_pairs(gt_dir, pred, "skip")
    assert len(gt) == len(files) - 1 and info["gt_frames_without_predictions"] == [files[0].stem]
    gt, dt, _ = load_pairs(gt_dir, pred, "empty")
    assert len(gt) == len(files) and len(dt[0]) == 0


def test_empty_detections_write_an_empty_file(tmp_path):
    from radsim.sensors.rig import SensorRig
    rig = SensorRig()
    none = {"boxes": np.zeros((0, 7)), "scores": np.zeros(0), "classes": np.zeros(0, np.int64)}
    write_predictions(tmp_path / "00007.txt", detections_to_kitti(none, ("Car",), rig.T_camera_radar, rig.P2))
    assert (tmp_path / "00007.txt").read_bytes() == b""
    assert isinstance(read_labels(tmp_path / "00007.txt"), KittiLabels)


def test_train_cli_runs(tmp_path, trained):
    root = trained[0]
    args = _args(cli_train, ["--data", str(root), "--radar", "radar", "--config", "slim", "--epochs", "1",
                             "--batch-size", "8", "--no-progress", "--out", str(tmp_path / "r")])
    assert cli_train.run(args) == 0
    assert torch.load(tmp_path / "r" / "last.pt", weights_only=True)["config"]["pillar_size"] == 0.32
