"""Bad invocations of every command: one line ``radsim COMMAND: ...``, exit 2, nothing written or changed.

Each case runs through :func:`radsim.cli.main` in-process (fast) and asserts: exit status 2, stdout
empty, exactly one stderr line starting with ``radsim COMMAND:`` that names the option or file
(the fragment given with the case), no traceback, and the checksums of every file of the shared
trees (and of the test's own folder) unchanged, with no file added. A few run through the real
entry point in a subprocess, Ctrl-C (SIGINT) on a long run included.
"""
from __future__ import annotations

import signal
import subprocess
import sys
import time
from pathlib import Path

import pytest

from radsim.cli import main

from cli_trees import checksums, cli_trees

ROOT = Path(__file__).resolve().parents[1]


@pytest.fixture(scope="module")
def t(tmp_path_factory):
    return cli_trees(tmp_path_factory)


# (id, argv with {placeholders} of the shared trees and {tmp}, a fragment the message must hold)
CASES = [
    # demo: all checked before the 30 s simulation
    ("demo-scans-0", "demo --scans 0 --out {tmp}/d", "--scans must be >= 1, got 0"),
    ("demo-frames-1", "demo --frames 1 --out {tmp}/d", "--frames must be >= 2, got 1"),
    ("demo-frames-below-scans", "demo --frames 3 --scans 5 --out {tmp}/d", "--frames 3 is fewer than --scans 5"),
    ("demo-scenario", "demo --scenario highway --out {tmp}/d", "--scenario highway: unknown preset; choose from straight"),
    ("demo-ego", "demo --ego em-nope --out {tmp}/d", "unknown ego-motion estimator 'em-nope'"),
    ("demo-dyn", "demo --dyn dyn-nope --out {tmp}/d", "unknown dynamic corrector 'dyn-nope'"),
    ("demo-into-dataset", "demo --out {tree}", "holds a dataset"),
    ("demo-seed", "demo --seed -1 --out {tmp}/d", "--seed must be >= 0, got -1"),
    ("demo-frames-word", "demo --frames many --out {tmp}/d", "--frames must be an integer, got 'many'"),
    ("demo-unknown-option", "demo --fast --out {tmp}/d", "unrecognized arguments: --fast"),
    # generate (its own checks, through the same boundary)
    ("generate-frames-0", "generate --out {tmp}/g --frames 0", "--frames must be >= 1, got 0"),
    ("generate-option", "generate --out {tmp}/g --option bad", "--option"),
    ("generate-no-out", "generate --frames 3", "the following arguments are required: --out"),
    ("generate-sequences-word", "generate --out {tmp}/g --sequences two", "--sequences must be an integer, got 'two'"),
    ("generate-option-value", "generate --out {tmp}/g --option actors=forty", "--option actors: actors.count: unknown "
     "name 'forty'"),
    ("generate-option-unknown", "generate --out {tmp}/g --option pedestrain=3", "--option pedestrain: pedestrain: unknown "
     "option"),
    ("generate-option-radar", "generate --out {tmp}/g --option radar={{\"az_fov_deg\":-3}}",
     "--option radar: radar.az_fov_deg: must be > 0, got -3"),
    ("generate-spec-missing", "generate --out {tmp}/g --spec {tmp}/nope.toml", "--spec {tmp}/nope.toml: no such file"),
    ("generate-spec-and-scenario", "generate --out {tmp}/g --spec {tmp}/nope.toml --scenario urban",
     "--scenario: not allowed with argument --spec"),
    ("generate-from-missing", "generate --out {tmp}/g --from {tmp}/radsim.json", "--from {tmp}/radsim.json: no such file"),
    ("generate-from-with-seed", "generate --out {tmp}/g --from {tree}/radsim.json --seed 3",
     "--seed does not apply with --from"),
    # score-ego
    ("score-ego-no-data", "score-ego --data /nonexistent --out {tmp}/s", "--data /nonexistent: no such folder"),
    ("score-ego-scenario", "score-ego --scenario highway --out {tmp}/s", "--scenario highway: unknown preset"),
    ("score-ego-frames-0", "score-ego --scenario straight --frames 0 --out {tmp}/s", "--frames must be >= 2, got 0"),
    ("score-ego-radar-with-data", "score-ego --data {tree} --radar ideal --out {tmp}/s",
     "--radar applies to --scenario only"),
    ("score-ego-radar-model", "score-ego --scenario straight --radar lidarish --out {tmp}/s",
     "--radar lidarish: unknown radar model"),
    ("score-ego-lidar-method-no-lidar", "score-ego --data {nolidar} --methods em-g-lidar --out {tmp}/s",
     "em-g-lidar needs lidar and these frames have none ({nolidar}/lidar/training/velodyne is missing)"),
    ("score-ego-lidar-flag-no-lidar", "score-ego --data {nolidar} --lidar --out {tmp}/s", "--lidar: {nolidar} has no lidar"),
    ("score-ego-truncated", "score-ego --data {truncated} --out {tmp}/s",
     "{truncated}/radar/training/velodyne/00001.bin: truncated or wrong width"),
    ("score-ego-into-data", "score-ego --data {tree} --out {tree}/scores", "lies inside --data {tree}"),
    ("score-ego-into-other-data", "score-ego --data {tree} --out {synth}", "holds a dataset (radar/...)"),
    ("score-ego-two-sources", "score-ego --data {tree} --scenario urban --out {tmp}/s",
     "--scenario: not allowed with argument --data"),
    ("score-ego-method", "score-ego --data {tree} --methods em-nope --out {tmp}/s", "unknown ego-motion estimator"),
    ("score-ego-method-option", "score-ego --data {tree} --methods em-dicp?bogus=1 --out {tmp}/s", "bogus"),
    ("score-ego-not-a-tree", "score-ego --data {synth}/lidar --out {tmp}/s", "is not a VoD tree"),
    # score-accumulation
    ("score-acc-sequences-0", "score-accumulation --scenario straight --sequences 0 --out {tmp}/s",
     "--sequences must be >= 1, got 0"),
    ("score-acc-sequences-with-data", "score-accumulation --data {tree} --sequences 2 --out {tmp}/s",
     "--sequences applies to --scenario only"),
    ("score-acc-scans-0", "score-accumulation --scenario straight --scans 3 0 --out {tmp}/s", "--scans must be >= 1, got 0"),
    ("score-acc-lidar-method", "score-accumulation --scenario straight --frames 3 --ego em-g-lidar --out {tmp}/s",
     "em-g-lidar needs lidar and these frames have none (add --lidar to simulate it)"),
    ("score-acc-no-truth", "score-accumulation --data {notruth} --out {tmp}/s", "--data {notruth} has no exact truth"),
    ("score-acc-dyn", "score-accumulation --scenario straight --dyn dyn-magic --out {tmp}/s", "'dyn-magic'"),
    ("score-acc-no-out", "score-accumulation --scenario straight", "required: --out"),
    # accumulate
    ("accumulate-into-source", "accumulate --data {tree} --out {tree}/acc", "lies inside --data"),
    ("accumulate-no-data", "accumulate --data /nonexistent --out {tmp}/a", "--data /nonexistent: no such folder"),
    ("accumulate-foreign-out", "accumulate --data {tree} --out {foreign}", "holds lidar, which radsim accumulate did not write"),
    ("accumulate-foreign-out-force", "accumulate --data {tree} --out {foreign} --force", "is never modified"),
    ("accumulate-same-result", "accumulate --data {tree} --scans 3 --out {acc}", "already holds this result"),
    ("accumulate-earlier-result", "accumulate --data {tree} --scans 3 --dyn dyn-gt --out {acc}",
     "holds an earlier result (ego em-p, dyn none, 3 scans"),
    ("accumulate-other-source", "accumulate --data {notruth} --scans 5 --out {acc}", "holds an accumulation of another tree"),
    ("accumulate-scans-0", "accumulate --data {tree} --scans 0 --out {tmp}/a", "--scans must be >= 1, got 0"),
    ("fidelity-seeds-0", "fidelity --real {tree} --seeds 0 --out {tmp}/f", "--seeds must be >= 1, got 0"),
    ("fidelity-scenario", "fidelity --real {tree} --scenario nope --out {tmp}/f", "--scenario: unknown preset 'nope'"),
    ("accumulate-lidar-method", "accumulate --data {nolidar} --ego em-g-lidar --out {tmp}/a",
     "em-g-lidar: {nolidar} has no lidar"),
    ("accumulate-truth-reader", "accumulate --data {notruth} --ego em-oracle --out {tmp}/a",
     "em-oracle reads the truth and {notruth} has none"),
    ("accumulate-truncated", "accumulate --data {truncated} --out {tmp}/a", "00001.bin: truncated or wrong width"),
    ("accumulate-margin", "accumulate --data {tree} --dyn dyn-gt --margin -1 --out {tmp}/a",
     "--margin must be a finite number > 0, got -1"),
    ("accumulate-out-is-file", "accumulate --data {tree} --out {tmp_split}", "is a file, expected a folder"),
    # train-detector
    ("train-foreign-out", "train-detector --data {synth} --radar radar --out {tree}", "holds no training run"),
    ("train-existing-run", "train-detector --data {synth} --radar radar --out {run}", "--resume continues it, --force starts over"),
    ("train-epochs-0", "train-detector --data {synth} --epochs 0 --out {tmp}/r", "--epochs must be >= 1, got 0"),
    ("train-split", "train-detector --data {synth} --radar radar --split nosuch --out {tmp}/r", "split 'nosuch'"),
    ("train-no-data", "train-detector --data /nonexistent --out {tmp}/r", "--data /nonexistent: no such folder"),
    ("train-config", "train-detector --data {synth} --config huge --out {tmp}/r", "--config: invalid choice: 'huge'"),
    ("train-radar", "train-detector --data {synth} --radar radar_9frames --out {tmp}/r", "radar 'radar_9frames': no .bin files"),
    ("train-resume-other-epochs", "train-detector --data {synth} --radar radar --epochs 7 --resume --out {run}",
     "resume needs the same --epochs"),
    ("train-lr", "train-detector --data {synth} --lr 0 --out {tmp}/r", "--lr must be a finite number > 0, got 0"),
    ("train-split-lists-missing-frame", "train-detector --data {tree} --radar radar --split {tmp_split} --out {tmp}/r",
     "listed frames have no radar file"),
    # detect
    ("detect-history-json", "detect --checkpoint {run}/history.json --data {synth} --out {tmp}/p",
     "--checkpoint {run}/history.json is not a radsim detector checkpoint (torch.load: "),
    ("detect-truncated-checkpoint", "detect --checkpoint {bad_ckpt} --data {synth} --out {tmp}/p",
     "is not a radsim detector checkpoint"),
    ("detect-no-checkpoint", "detect --checkpoint {tmp}/nope.pt --data {synth} --out {tmp}/p", "--checkpoint {tmp}/nope.pt: no such file"),
    ("detect-no-data", "detect --checkpoint {ckpt} --data /nonexistent --out {tmp}/p", "--data /nonexistent: no such folder"),
    ("detect-earlier-predictions", "detect --checkpoint {ckpt} --data {synth} --radar radar --out {pred}",
     "holds earlier predictions (detect.json): --force replaces them"),
    ("detect-foreign-out", "detect --checkpoint {ckpt} --data {synth} --radar radar --out {gt} --force",
     "radsim detect did not write it"),
    ("detect-batch-0", "detect --checkpoint {ckpt} --data {synth} --batch-size 0 --out {tmp}/p", "--batch-size must be >= 1"),
    ("detect-split", "detect --checkpoint {ckpt} --data {synth} --radar radar --split nosuch --out {tmp}/p", "split 'nosuch'"),
    # evaluate-detections
    ("evaluate-no-gt", "evaluate-detections --gt /nonexistent --pred {pred}", "--gt /nonexistent: no such folder"),
    ("evaluate-no-pred", "evaluate-detections --gt {gt} --pred /nonexistent", "--pred /nonexistent: no such folder"),
    ("evaluate-stale-file", "evaluate-detections --gt {gt} --pred {stale_pred}",
     "{stale_pred}/99999.txt has no ground truth in {gt}"),
    ("evaluate-malformed-file", "evaluate-detections --gt {gt} --pred {bad_pred}", "{bad_pred}/00006.txt: line 1: 3 fields"),
    ("evaluate-empty-pred", "evaluate-detections --gt {gt} --pred {empty_pred}", "holds no NNNNN.txt prediction files of split val"),
    ("evaluate-protocol", "evaluate-detections --gt {gt} --pred {pred} --protocol kitti", "--protocol: invalid choice: 'kitti'"),
    ("evaluate-split", "evaluate-detections --gt {gt} --pred {pred} --split nosuch", "--split nosuch: no such id file"),
]


def _fill(text: str, t, tmp: Path) -> str:
    return text.format(tmp=tmp, tmp_split=tmp / "ids.txt", **{k: v for k, v in vars(t).items()})


@pytest.mark.parametrize("case,argv,fragment", CASES, ids=[c[0] for c in CASES])
def test_bad_invocation_is_one_line_and_changes_nothing(case, argv, fragment, t, tmp_path, capsys):
    (tmp_path / "ids.txt").write_text("00001\n00099\n")  # an id-list file naming a frame the tree lacks
    before = checksums(t.base, tmp_path)
    args = _fill(argv, t, tmp_path).split()
    rc = main(args)
    out, err = capsys.readouterr()
    lines = err.strip().splitlines()
    assert rc == 2, err
    assert out == ""
    assert len(lines) == 1 and lines[0].startswith(f"radsim {args[0]}: "), err
    assert "Traceback" not in err
    assert _fill(fragment, t, tmp_path) in lines[0]
    assert checksums(t.base, tmp_path) == before  # nothing written, changed or removed


def test_at_least_forty_bad_invocations_over_every_command():
    commands = {c[1].split()[0] for c in CASES}
    assert len(CASES) >= 40
    assert commands == {"demo", "generate", "score-ego", "score-accumulation", "accumulate", "train-detector",
                        "detect", "evaluate-detections", "fidelity"}


def test_foreign_trees_are_refused_and_untouched(t, capsys):
    """accumulate and train-detector never write into a folder they did not write, --force or not."""
    before = checksums(t.foreign)
    for argv in (["accumulate", "--data", str(t.tree), "--out", str(t.foreign)],
                 ["accumulate", "--data", str(t.tree), "--out", str(t.foreign), "--force", "--resume"],
                 ["train-detector", "--data", str(t.synth), "--radar", "radar", "--out", str(t.foreign)],
                 ["train-detector", "--data", str(t.synth), "--radar", "radar", "--out", str(t.foreign), "--force"]):
        assert main(argv) == 2
        err = capsys.readouterr().err
        assert f"--out {t.foreign} holds" in err or f"{t.foreign} is not empty and holds no training run" in err
    assert checksums(t.foreign) == before


def test_unknown_command_is_one_line(capsys):
    assert main(["acumulate"]) == 2
    assert capsys.readouterr().err.strip().splitlines() == [
        "radsim: unknown command 'acumulate'; choose one of: " + ", ".join(__import__("radsim.cli").cli.COMMANDS)]


def test_debug_shows_the_traceback_before_or_after_the_command(t, tmp_path, capsys):
    for argv in (["--debug", "score-ego", "--data", "/nonexistent", "--out", str(tmp_path)],
                 ["score-ego", "--data", "/nonexistent", "--out", str(tmp_path), "--debug"]):
        assert main(argv) == 2
        err = capsys.readouterr().err
        assert "Traceback (most recent call last)" in err and "OptionError" in err
        assert err.strip().splitlines()[-1] == "radsim score-ego: --data /nonexistent: no such folder"


def test_a_bug_prints_its_traceback_and_says_so(monkeypatch, capsys):
    import accumulate.commands.score_ego as score_ego

    def broken(args):
        return None + 1  # a TypeError: a bug, not bad input

    monkeypatch.setattr(score_ego, "run", broken)
    assert main(["score-ego", "--scenario", "straight", "--out", "x"]) == 1
    err = capsys.readouterr().err
    assert "Traceback (most recent call last)" in err and "TypeError" in err
    assert err.strip().splitlines()[-1].startswith("radsim score-ego: this is a bug (an unexpected TypeError")


def test_help_shows_the_defaults(capsys):
    assert main(["accumulate", "--help"]) == 0
    text = capsys.readouterr().out
    assert "horizon N (writes radar_{N}frames) (default: 5)" in " ".join(text.split())
    assert "(default: em-p)" in text and "--quiet" in text and "--debug" in text


# ------------------------------------------------------------------ the real entry point
def _radsim(*args, **kw):
    return subprocess.run([sys.executable, "-m", "radsim", *args], capture_output=True, text=True, cwd=ROOT,
                          timeout=120, **kw)


@pytest.mark.parametrize("argv,fragment", [
    (["demo", "--scans", "0", "--out", "{tmp}/d"], "radsim demo: --scans must be >= 1, got 0"),
    (["score-ego", "--data", "/nonexistent", "--out", "{tmp}/s"], "radsim score-ego: --data /nonexistent: no such folder"),
    (["--quiet", "evaluate-detections", "--gt", "/nonexistent", "--pred", "{tmp}"],
     "radsim evaluate-detections: --gt /nonexistent: no such folder"),
])
def test_entry_point_bad_input(argv, fragment, tmp_path):
    r = subprocess.run([sys.executable, "-m", "radsim", *(a.format(tmp=tmp_path) for a in argv)],
                       capture_output=True, text=True, cwd=tmp_path, timeout=120)
    assert r.returncode == 2 and r.stdout == ""
    assert r.stderr.strip().splitlines() == [fragment]
    assert list(tmp_path.iterdir()) == []  # nothing written


def _interrupt(argv, ready, tmp_path) -> subprocess.CompletedProcess:
    """Start ``radsim argv``, wait until ``ready()`` (work has begun), send SIGINT, collect the result."""
    p = subprocess.Popen([sys.executable, "-m", "radsim", *argv], stdout=subprocess.PIPE, stderr=subprocess.PIPE,
                         text=True, cwd=tmp_path)
    try:
        deadline = time.monotonic() + 90
        while not ready() and p.poll() is None and time.monotonic() < deadline:
            time.sleep(0.05)
        assert p.poll() is None, "finished before it could be interrupted"
        p.send_signal(signal.SIGINT)
        out, err = p.communicate(timeout=60)
    finally:
        if p.poll() is None:
            p.kill()
    return subprocess.CompletedProcess(p.args, p.returncode, out, err)


def test_ctrl_c_in_generate_says_a_rerun_resumes(tmp_path):
    out = tmp_path / "data"
    r = _interrupt(["generate", "--scenario", "urban", "--frames", "600", "--no-lidar", "--quiet", "--out", str(out)],
                   lambda: (out / "radar" / "training" / "velodyne" / "00001.bin").exists(), tmp_path)
    lines = r.stderr.strip().splitlines()
    assert r.returncode == 130 and "Traceback" not in r.stderr, r.stderr
    assert len(lines) == 1 and lines[0].startswith("radsim generate: interrupted") and "resume" in lines[0]


def test_ctrl_c_in_training_says_how_to_resume(t, tmp_path):
    run = tmp_path / "run"
    r = _interrupt(["train-detector", "--data", str(t.synth), "--radar", "radar", "--epochs", "500",
                    "--batch-size", "8", "--threads", "1", "--out", str(run)],
                   lambda: (run / "last.pt").exists(), tmp_path)
    assert r.returncode == 130 and "Traceback" not in r.stderr, r.stderr
    assert r.stderr.strip().splitlines()[-1] == ("radsim train-detector: interrupted; run the same command with "
                                                 "--resume to continue from the last finished epoch")
    assert (run / "last.pt").is_file() and not list(run.glob(".*.tmp"))  # the last finished epoch, whole
