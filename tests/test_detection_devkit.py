"""Agreement with the official VoD devkit (``vod-tudelft``) on fixed inputs.

``tests/data/devkit_agreement/`` holds two sets of label files, ground truth (``label_2``) and
predictions (``pred``), and ``devkit_numbers.json``: the devkit's AP on them and their provenance
(devkit, numba and numpy versions, the call, the command that made them, SHA-256 of every input
file). They were made by ``python benchmarks/devkit_agreement.py --make-test-data --devkit-python
PY`` with the devkit in a throwaway venv; the devkit is a reference, never a dependency.

- ``perturbed``: 24 synthetic frames (Car, Pedestrian, Cyclist, plus ``Van`` and
  ``Person_sitting`` ground truth, the KITTI neighbour classes; far objects under the 40 px rule;
  occlusion 0-2) and detections jittered, dropped, duplicated, class-swapped, with false positives.
  Every detection / GT pair has an IoU at least 1e-3 from 0.25 and 0.5, so the devkit's float32
  IoU (off ours by up to ~1.2e-4, benchmarks/results/devkit_agreement.md) decides every pair as
  ours does: the AP must then agree to float64 rounding of the precision sums (1e-9).
- ``straddle``: 41 frames of one 4 x 2 m car and a detection moved 1.325 m along it. Plain IoU
  (4 - 1.325) / (4 + 1.325) = 0.5023 > 0.5, a match; the devkit's ``calculate_iou_partly`` turns
  every detection by 0.01 rad first, and the overlap falls to 0.4992 < 0.5. The devkit scores Car
  AP 0; only an evaluation that turns the detections as it does agrees.

A second test runs the devkit itself, where a Python with it is at hand (this one, or the one
named by ``RADSIM_DEVKIT_PYTHON``), and skips with the reason otherwise.
"""
import hashlib
import importlib.util
import json
import os
import shutil
import sys
from pathlib import Path

import numpy as np
import pytest

from accumulate.detection.evaluate import CLASSES, DT_HEADING_OFFSET, EvalBoxes, evaluate
from accumulate.detection.io import load_pairs
from accumulate.detection.iou import camera_iou

ROOT = Path(__file__).resolve().parents[1]
DATA = Path(__file__).resolve().parent / "data" / "devkit_agreement"
SETS = ("perturbed", "straddle")
DEVKIT_AREA = {"entire": "entire_area", "corridor": "roi"}
DIMS = (1.5, 2.0, 4.0)  # h, w, l of the straddle car
DX = 1.325


@pytest.fixture(scope="module")
def stored():
    return json.loads((DATA / "devkit_numbers.json").read_text())


def devkit_ap(numbers: dict, area: str, metric: str, cls: str) -> tuple[float, float]:
    """(R11, R40) of one class from the devkit's output as stored."""
    a = DEVKIT_AREA[area]
    return numbers["r11"][a][f"{cls}_{metric}_all"], numbers["r40"][a][metric][CLASSES.index(cls)]


def ours(name: str, **kw) -> dict:
    gt, dt, _ = load_pairs(DATA / name / "label_2", DATA / name / "pred", "skip")
    return evaluate(gt, dt, "vod", areas=("entire", "corridor"), **kw)


def test_inputs_are_the_files_the_devkit_scored(stored):
    for name in SETS:
        got = {str(p.relative_to(DATA / name)): hashlib.sha256(p.read_bytes()).hexdigest()
               for p in sorted((DATA / name).rglob("*.txt"))}
        assert got == stored["provenance"]["sha256"][name], f"{name}: inputs changed; rerun --make-test-data"
    assert stored["provenance"]["devkit"].startswith("vod-tudelft 1.0.3")


def test_perturbed_pairs_keep_clear_of_the_thresholds():
    # what makes an exact comparison fair: no pair lies within the devkit's float32 error of a threshold
    gt, dt, _ = load_pairs(DATA / "perturbed" / "label_2", DATA / "perturbed" / "pred", "skip")
    overlaps = 0
    for g, d in zip(gt, dt):
        for m in ("bev", "3d"):
            o = camera_iou(d.location, d.dims, d.rotation_y + DT_HEADING_OFFSET, g.location, g.dims, g.rotation_y, m)
            o = o[o > 0]
            overlaps += o.size
            for t in (0.25, 0.5):
                assert np.all(np.abs(o - t) >= 1e-3)
    assert overlaps > 200


@pytest.mark.parametrize("name", SETS)
def test_ours_reproduces_the_devkit_numbers(stored, name):
    res = ours(name)
    numbers = stored["sets"][name]
    assert numbers["frames"] == res["num_frames"]
    nonzero = 0
    for area in DEVKIT_AREA:
        for metric in ("3d", "bev"):
            for cls in CLASSES:
                mine = res["areas"][area][metric][cls]
                want = devkit_ap(numbers, area, metric, cls)
                assert (mine["ap11"], mine["ap40"]) == pytest.approx(want, rel=0, abs=1e-9), (area, metric, cls)
                nonzero += want[0] > 0
    if name == "perturbed":  # the numbers exercise every class, metric and area: none is a trivial 0
        assert nonzero == 12
        assert {c: res["areas"]["entire"]["3d"][c]["num_gt"] for c in CLASSES} == {"Car": 62, "Pedestrian": 62,
                                                                                  "Cyclist": 65}


def test_devkit_heading_offset_is_needed_to_agree(stored):
    # The devkit scores the straddle set 0 everywhere: with its 0.01 rad turn we agree (above); the
    # plain geometric IoU (offset 0) matches every car and reports 100 where the devkit says 0.
    numbers = stored["sets"]["straddle"]
    plain = ours("straddle", dt_heading_offset=0.0)
    for area in DEVKIT_AREA:
        for metric in ("3d", "bev"):
            assert devkit_ap(numbers, area, metric, "Car") == (0.0, 0.0)
            car = plain["areas"][area][metric]["Car"]
            assert car["num_gt"] == 41
            assert (car["ap11"], car["ap40"]) == pytest.approx((100.0, 100.0))


def _car(loc, ry=0.0):
    loc = np.atleast_2d(np.asarray(loc, float))
    return EvalBoxes(np.array(["Car"]), np.zeros(1, int), np.array([[100.0, 100.0, 200.0, 200.0]]), loc,
                     np.array([DIMS]), np.full(1, ry), np.ones(1))


def test_overlap_straddles_the_threshold():
    g, d = _car([0.0, 1.5, 20.0]), _car([DX, 1.5, 20.0])
    for m in ("bev", "3d"):
        plain = camera_iou(d.location, d.dims, d.rotation_y, g.location, g.dims, g.rotation_y, m)[0, 0]
        turned = camera_iou(d.location, d.dims, d.rotation_y + 0.01, g.location, g.dims, g.rotation_y, m)[0, 0]
        assert np.isclose(plain, (4 - DX) / (4 + DX))
        assert plain > 0.5 > turned


def test_offset_turns_the_detection_not_the_ground_truth():
    # a detection at the GT's heading - 0.01 rad is exactly aligned once turned: IoU 1, AP 100 even
    # under the paper's 0.5 for every class; the GT turned instead would stay 0.02 rad apart
    g, d = _car([0.0, 1.5, 20.0]), _car([0.0, 1.5, 20.0], ry=-0.01)
    res = evaluate([g] * 41, [d] * 41, "paper")
    assert np.isclose(res["areas"]["entire"]["3d"]["Car"]["ap11"], 100.0)
    # moved 1.325 m (plain IoU 0.5023, 0.4992 at 0.01 rad): a detection at -0.01 rad is turned back
    # into line and matches; one at +0.01 rad ends up 0.02 rad off and does not. (A turn of the GT,
    # or of the detection by -0.01, would reverse the two.)
    d_back = _car([DX, 1.5, 20.0], ry=-0.01)
    d_away = _car([DX, 1.5, 20.0], ry=+0.01)
    assert evaluate([g] * 41, [d_back] * 41, "paper")["areas"]["entire"]["3d"]["Car"]["ap40"] == pytest.approx(100)
    assert evaluate([g] * 41, [d_away] * 41, "paper")["areas"]["entire"]["3d"]["Car"]["ap40"] == 0.0


def _devkit_python() -> tuple[str | None, str]:
    given = os.environ.get("RADSIM_DEVKIT_PYTHON")
    if given:
        return given, ""
    if importlib.util.find_spec("vod") is None:
        return None, ("the VoD devkit (vod-tudelft) is not importable here; to run it, install it in a throwaway "
                      "venv (python3 -m venv /tmp/devkit && /tmp/devkit/bin/pip install --no-deps vod-tudelft "
                      "&& /tmp/devkit/bin/pip install numpy numba) and set RADSIM_DEVKIT_PYTHON=/tmp/devkit/bin/python; "
                      "its stored numbers are checked by test_ours_reproduces_the_devkit_numbers")
    if importlib.util.find_spec("numba") is None:
        return None, "the VoD devkit is importable but numba, which its evaluation needs, is not"
    return sys.executable, ""


def test_the_devkit_itself_gives_the_stored_numbers(stored, tmp_path):
    python, why = _devkit_python()
    if python is None:
        pytest.skip(why)
    spec = importlib.util.spec_from_file_location("devkit_agreement", ROOT / "benchmarks" / "devkit_agreement.py")
    bench = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(bench)
    pairs = []
    for name in SETS:  # copies: the runner writes the devkit's overlaps beside the prediction folder
        shutil.copytree(DATA / name, tmp_path / name)
        pairs.append((tmp_path / name / "label_2", tmp_path / name / "pred"))
    fresh = bench.run_devkit(python, pairs)
    for name, numbers in zip(SETS, fresh):
        for area in DEVKIT_AREA:
            for metric in ("3d", "bev"):
                for cls in CLASSES:
                    assert devkit_ap(numbers, area, metric, cls) == pytest.approx(
                        devkit_ap(stored["sets"][name], area, metric, cls), rel=0, abs=1e-12)
    # the devkit's own float32 overlaps: every pair on the same side of each threshold as ours
    check = bench.overlap_check(pairs[0][0], pairs[0][1])
    assert check["flips"] == [] and check["max_iou_diff"] < 2e-4
