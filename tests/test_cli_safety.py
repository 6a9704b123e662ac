"""Outputs that are complete or absent, runs that resume, and the splits the detection commands use.

Everything runs through :func:`radsim.cli.main` in-process on the shared small trees of
``tests/cli_trees.py``; Ctrl-C is a ``KeyboardInterrupt`` raised from inside the work (the real
signal is in ``tests/test_bad_inputs.py``).
"""
from __future__ import annotations

import json
import shutil

import numpy as np
import pytest
import torch

from radsim.cli import main

from cli_trees import SYNTH_TRAIN, SYNTH_VAL, checksums, cli_trees, write_synthetic_tree


@pytest.fixture(scope="module")
def t(tmp_path_factory):
    return cli_trees(tmp_path_factory)


def _bins(folder):
    return {p.name: p.read_bytes() for p in sorted(folder.glob("*.bin"))}


# ------------------------------------------------------------------------------- accumulate
def test_interrupted_accumulate_leaves_no_result_and_resumes_to_the_same_bytes(t, tmp_path, monkeypatch, capsys):
    import accumulate.export as export

    fresh, out = tmp_path / "fresh", tmp_path / "out"
    args = ["accumulate", "--data", str(t.tree), "--dyn", "dyn-gt", "--scans", "5"]
    assert main(args + ["--out", str(fresh), "--quiet"]) == 0

    pushes = {"n": 0}

    class Interrupted(export.Accumulator):
        def push(self, frame, T):
            pushes["n"] += 1
            if pushes["n"] == 7:  # in the second of the four 4-frame clips
                raise KeyboardInterrupt
            return super().push(frame, T)

    monkeypatch.setattr(export, "Accumulator", Interrupted)
    capsys.readouterr()
    assert main(args + ["--out", str(out)]) == 130
    assert capsys.readouterr().err.strip().splitlines() == [
        "radsim accumulate: interrupted; run the same command with --resume to continue (the finished clips are kept)"]
    assert not (out / "radar_5frames").exists()  # complete or absent
    partial = out / ".radar_5frames.partial"
    assert json.loads((partial / "progress.json").read_text())["clips"] == [0]
    first_clip = {p.name: p.stat().st_mtime_ns for p in (partial / "training" / "velodyne").glob("*.bin")
                  if int(p.stem) < 4}
    assert len(first_clip) == 4

    assert main(args + ["--out", str(out)]) == 2  # the same command without --resume: refused, says why
    assert "an interrupted run of this job (1 clips done): --resume continues it" in capsys.readouterr().err
    assert main(args + ["--out", str(out), "--resume"]) == 0
    assert pushes["n"] == 7 + 12  # the first clip was not accumulated again
    velodyne = out / "radar_5frames" / "training" / "velodyne"
    assert {p.name: p.stat().st_mtime_ns for p in velodyne.glob("*.bin") if int(p.stem) < 4} == first_clip
    assert _bins(velodyne) == _bins(fresh / "radar_5frames" / "training" / "velodyne")
    assert not partial.exists() and (out / "radar_5frames" / "accumulation.json").is_file()


class FailsOnSecondClip:
    """An estimator that fails on the second clip: the run stops with one line and no result."""

    name = "em-fails"

    def estimate_sequence(self, observations):
        if observations[0].sequence == 1:
            raise ValueError("em-fails: cannot estimate clip 1")
        from accumulate import EgoEstimate

        return [EgoEstimate(None, "first frame")] + [EgoEstimate(np.eye(4)) for _ in observations[1:]]


def test_failed_accumulate_leaves_no_partial_radar_folder(t, tmp_path, capsys):
    out = tmp_path / "out"
    assert main(["accumulate", "--data", str(t.tree), "--ego", f"{__name__}:FailsOnSecondClip",
                 "--out", str(out)]) == 2
    assert capsys.readouterr().err.strip().splitlines() == ["radsim accumulate: em-fails: cannot estimate clip 1"]
    assert not (out / "radar_5frames").exists()


def test_second_horizon_beside_the_first_keeps_the_tree_whole(t, tmp_path, capsys):
    from radsim.datasets.vod import VodDataset

    out = tmp_path / "out"
    source = checksums(t.tree)
    for scans in (3, 5):
        assert main(["accumulate", "--data", str(t.tree), "--scans", str(scans), "--out", str(out)]) == 0
    # the second run keeps the first one's folder and its links (lidar/ included), the source untouched
    assert (out / "lidar").is_symlink() and (out / "lidar").resolve() == (t.tree / "lidar").resolve()
    assert checksums(t.tree) == source
    for folder in ("radar_3frames", "radar_5frames"):
        ds = VodDataset(out, radar=folder, lidar=True)
        assert len(ds) == 16 and ds[5].lidar is not None
        assert (out / folder / "ImageSets" / "train.txt").read_text() == \
            (t.tree / "radar" / "ImageSets" / "train.txt").read_text()
    assert "wrote 16 frames" in capsys.readouterr().out.strip().splitlines()[-1]


def test_copied_tree_is_owned_and_force_replaces_only_the_result(t, tmp_path, capsys):
    out = tmp_path / "out"
    assert main(["accumulate", "--data", str(t.tree), "--scans", "2", "--copy", "--out", str(out)]) == 0
    assert (out / "radar").is_dir() and not (out / "radar").is_symlink()
    lidar = checksums(out / "lidar")
    assert main(["accumulate", "--data", str(t.tree), "--scans", "2", "--dyn", "dyn-gt", "--out", str(out)]) == 2
    assert "holds an earlier result (ego em-p, dyn none, 2 scans" in capsys.readouterr().err
    assert main(["accumulate", "--data", str(t.tree), "--scans", "2", "--dyn", "dyn-gt", "--force", "--out",
                 str(out)]) == 0
    assert json.loads((out / "radar_2frames" / "accumulation.json").read_text())["dyn"] == "dyn-gt"
    assert checksums(out / "lidar") == lidar and not list(out.glob(".radar_2frames.*"))


# ------------------------------------------------------------------------------- training
def _train(t, out, *extra):
    return main(["train-detector", "--data", str(t.synth), "--radar", "radar", "--epochs", "3", "--batch-size", "4",
                 "--threads", "1", "--quiet", "--out", str(out), *extra])


def test_interrupted_training_resumes_where_it_stopped(t, tmp_path, monkeypatch, capsys):
    import accumulate.detection.data as data

    run = tmp_path / "run"
    calls = {"n": 0}
    real = data.DetectionDataset.__getitem__

    def interrupted(self, i):
        calls["n"] += 1
        if calls["n"] == len(SYNTH_TRAIN) + 3:  # inside the second epoch
            raise KeyboardInterrupt
        return real(self, i)

    monkeypatch.setattr(data.DetectionDataset, "__getitem__", interrupted)
    assert _train(t, run) == 130
    assert capsys.readouterr().err.strip().splitlines()[-1] == (
        "radsim train-detector: interrupted; run the same command with --resume to continue from the last "
        "finished epoch")
    monkeypatch.setattr(data.DetectionDataset, "__getitem__", real)
    first = json.loads((run / "history.json").read_text())
    assert [h["epoch"] for h in first] == [0]
    assert torch.load(run / "last.pt", weights_only=True)["epoch"] == 0

    assert _train(t, run) == 2  # the same command without --resume: refused, nothing touched
    assert "holds a training run (epoch 1 done): --resume continues it" in capsys.readouterr().err
    assert _train(t, run, "--resume") == 0
    captured = capsys.readouterr()
    assert "resuming on split train" in captured.err
    assert captured.out.strip().splitlines()[-1].startswith(f"wrote {run / 'last.pt'} (epoch 3 of 3, resumed after epoch 1)")
    history = json.loads((run / "history.json").read_text())
    assert [h["epoch"] for h in history] == [0, 1, 2] and history[0] == first[0]  # continued, not restarted
    assert torch.load(run / "last.pt", weights_only=True)["epoch"] == 2

    assert _train(t, run, "--force") == 0  # starts over: a fresh history of 3 epochs
    again = json.loads((run / "history.json").read_text())
    assert [h["epoch"] for h in again] == [0, 1, 2] and "starting over" in capsys.readouterr().err


def test_training_uses_the_train_split_by_default(t, tmp_path, capsys):
    run = tmp_path / "run"
    assert _train(t, run) == 0
    err = capsys.readouterr().err
    assert f"training on split train ({t.synth / 'lidar' / 'ImageSets' / 'train.txt'}): 6 frames" in err
    data = torch.load(run / "last.pt", weights_only=True)["data"]
    assert data["frames"] == len(SYNTH_TRAIN) and data["split"].startswith("split train")


def test_a_tree_without_image_sets_trains_on_every_labelled_frame_and_says_so(tmp_path, capsys):
    root = write_synthetic_tree(tmp_path / "synth")
    shutil.rmtree(root / "lidar" / "ImageSets")
    run = tmp_path / "run"
    assert main(["train-detector", "--data", str(root), "--radar", "radar", "--epochs", "1", "--batch-size", "8",
                 "--threads", "1", "--quiet", "--out", str(run)]) == 0
    err = capsys.readouterr().err
    assert "has no ImageSets/train.txt (in lidar/ or radar/): using every frame" in err
    assert torch.load(run / "last.pt", weights_only=True)["data"]["frames"] == 8


# ------------------------------------------------------------------------------- detect / evaluate
def test_detect_and_evaluate_default_to_val(t, tmp_path, capsys):
    assert sorted(p.stem for p in t.pred.glob("*.txt")) == SYNTH_VAL  # the shared fixture: detect's defaults
    assert json.loads((t.pred / "detect.json").read_text())["split"].startswith("split val")
    every = tmp_path / "every"
    assert main(["detect", "--checkpoint", str(t.ckpt), "--data", str(t.synth), "--radar", "radar", "--split",
                 "all", "--threads", "1", "--quiet", "--out", str(every)]) == 0
    assert len(list(every.glob("*.txt"))) == 8
    capsys.readouterr()
    out_json = tmp_path / "eval.json"
    assert main(["evaluate-detections", "--gt", str(t.gt), "--pred", str(every), "--json", str(out_json)]) == 0
    captured = capsys.readouterr()
    assert "left out 6 prediction files of frames outside split val" in captured.err
    assert json.loads(out_json.read_text())["frames"].startswith("split val")
    assert captured.out.strip().splitlines()[-1] == \
        f"wrote {out_json} (2 frames; split val ({t.synth / 'lidar' / 'ImageSets' / 'val.txt'}))"


def test_detect_force_replaces_an_earlier_prediction_folder_whole(t, tmp_path, capsys):
    pred = tmp_path / "pred"
    shutil.copytree(t.pred, pred)
    (pred / "00003.txt").write_text("")  # an old prediction of a frame the new run does not predict
    assert main(["detect", "--checkpoint", str(t.ckpt), "--data", str(t.synth), "--radar", "radar", "--threads",
                 "1", "--quiet", "--force", "--out", str(pred)]) == 0
    assert sorted(p.stem for p in pred.glob("*.txt")) == SYNTH_VAL  # no stale file survives
    assert not list(tmp_path.glob(".pred.*"))


# ------------------------------------------------------------------------------- lidar from a tree
def test_a_tree_with_lidar_feeds_the_lidar_methods_and_all_says_what_it_left_out(t, tmp_path, capsys):
    import csv

    assert main(["score-accumulation", "--data", str(t.tree), "--ego", "em-g-lidar", "--dyn", "none", "--scans", "3",
                 "--quiet", "--out", str(tmp_path / "a")]) == 0  # read because the tree has it and the method needs it
    rows = list(csv.DictReader(open(tmp_path / "a" / "accumulation_results.csv")))
    assert [(r["ego"], r["dyn"]) for r in rows] == [("em-g-lidar", "none")]
    capsys.readouterr()
    assert main(["score-ego", "--data", str(t.nolidar), "--methods", "all", "--no-scd", "--quiet",
                 "--out", str(tmp_path / "e")]) == 0
    captured = capsys.readouterr()
    assert captured.err.strip().splitlines() == [
        f"radsim score-ego: left out em-g-lidar, em-mg-lidar: they need lidar and the frames have none "
        f"({t.nolidar}/lidar/training/velodyne is missing)"]
    assert captured.out.strip().splitlines()[-1].startswith(f"wrote {tmp_path / 'e' / 'ego_results.csv'}")


# ------------------------------------------------------------------------------- report folders
@pytest.mark.parametrize("command, theirs", [
    (["score-ego", "--methods", "em-p", "--no-scd"], "ego_results.csv"),
    (["score-accumulation", "--ego", "em-p", "--dyn", "none", "--scans", "2"], "accumulation_results.md"),
])
def test_a_report_replaces_its_own_files_never_a_researchers(t, tmp_path, capsys, command, theirs):
    out = tmp_path / "report"
    out.mkdir()
    (out / theirs).write_text("my own results\n")
    argv = [command[0], "--data", str(t.tree), *command[1:], "--out", str(out), "--quiet"]
    assert main(argv) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and f"holds {theirs}, which radsim did not write" in err[0], err
    assert sorted(p.name for p in out.iterdir()) == [theirs] and (out / theirs).read_text() == "my own results\n"

    (out / theirs).unlink()
    assert main(argv) == 0  # radsim's own report ...
    first = {p.name: p.read_bytes() for p in out.iterdir()}
    assert theirs in first and ".radsim-report" in first
    assert main(argv) == 0  # ... is replaced by a rerun (the tables hold timings, so their bytes differ)
    assert sorted(p.name for p in out.iterdir()) == sorted(first)
    assert (out / ".radsim-report").read_bytes() == first[".radsim-report"]
    capsys.readouterr()


@pytest.mark.parametrize("command, theirs", [(["demo", "--frames", "10"], "report.md"),
                                             (["fidelity", "--seeds", "1", "--frames", "1"], "fidelity.md")])
def test_demo_and_fidelity_refuse_a_researchers_file_before_any_work(t, tmp_path, capsys, command, theirs):
    out = tmp_path / "report"
    out.mkdir()
    (out / theirs).write_text("mine\n")
    real = ["--real", str(t.tree)] if command[0] == "fidelity" else []
    assert main([*command, *real, "--out", str(out), "--quiet"]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and f"holds {theirs}, which radsim did not write" in err[0], err
    assert sorted(p.name for p in out.iterdir()) == [theirs] and (out / theirs).read_text() == "mine\n"
