"""Regression tests for agreement with the official VoD devkit (benchmarks/devkit_agreement.py).

The devkit's ``calculate_iou_partly`` adds 0.01 rad to the ``rotation_y`` of the boxes in its first
argument before the BEV and 3D IoU, and ``eval_class`` passes the *detections* there. Without that
offset our AP differed from the devkit's by up to 0.3 (Car, IoU 0.5) on perturbed predictions; with
it the two agree to 1e-13 (benchmarks/results/devkit_agreement.md).

Constructed case (checked with the devkit, vod-tudelft 1.0.3): a 4 x 2 m car and a detection
moved 1.325 m along its length. Plain IoU (4 - 1.325) / (4 + 1.325) = 0.5023 > 0.5: a match; with the
detection turned by 0.01 rad the overlap falls to 0.4992 < 0.5: no match. With 41 such frames the
devkit scores Car AP 0 (R11 and R40, BEV and 3D); the plain geometric IoU would give 100.
"""
import numpy as np

from accumulate.detection.evaluate import DT_HEADING_OFFSET, EvalBoxes, evaluate
from accumulate.detection.iou import camera_iou

DIMS = (1.5, 2.0, 4.0)  # h, w, l
DX = 1.325


def _car(loc):
    loc = np.atleast_2d(np.asarray(loc, float))
    return EvalBoxes(np.array(["Car"]), np.zeros(1, int), np.array([[100.0, 100.0, 200.0, 200.0]]), loc,
                     np.array([DIMS]), np.zeros(1), np.ones(1))


def _frames():
    gt = [_car([0.0, 1.5, 20.0]) for _ in range(41)]
    dt = [_car([DX, 1.5, 20.0]) for _ in range(41)]
    return gt, dt


def test_overlap_straddles_the_threshold():
    g, d = _car([0.0, 1.5, 20.0]), _car([DX, 1.5, 20.0])
    for m in ("bev", "3d"):
        plain = camera_iou(d.location, d.dims, d.rotation_y, g.location, g.dims, g.rotation_y, m)[0, 0]
        turned = camera_iou(d.location, d.dims, d.rotation_y + 0.01, g.location, g.dims, g.rotation_y, m)[0, 0]
        assert np.isclose(plain, (4 - DX) / (4 + DX))
        assert plain > 0.5 > turned


def test_devkit_heading_offset_is_the_default():
    assert DT_HEADING_OFFSET == 0.01
    gt, dt = _frames()
    res = evaluate(gt, dt, "vod")
    for area in ("entire", "corridor"):
        for m in ("3d", "bev"):
            car = res["areas"][area][m]["Car"]
            assert car["num_gt"] == 41
            assert car["ap11"] == 0.0 and car["ap40"] == 0.0  # the devkit's numbers on these files


def test_heading_offset_zero_gives_geometric_iou():
    gt, dt = _frames()
    res = evaluate(gt, dt, "vod", dt_heading_offset=0.0)
    for m in ("3d", "bev"):
        assert np.isclose(res["areas"]["entire"][m]["Car"]["ap11"], 100.0)
        assert np.isclose(res["areas"]["entire"][m]["Car"]["ap40"], 100.0)


def test_offset_turns_the_detection_not_the_ground_truth():
    # a detection at the GT's heading - 0.01 rad is exactly aligned once turned: IoU 1
    g = _car([0.0, 1.5, 20.0])
    d = _car([0.0, 1.5, 20.0])
    d.rotation_y = d.rotation_y - 0.01
    gt, dt = [g] * 41, [d] * 41
    res = evaluate(gt, dt, "paper")
    assert np.isclose(res["areas"]["entire"]["3d"]["Car"]["ap11"], 100.0)
