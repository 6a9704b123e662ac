"""KITTI / VoD AP on constructed cases whose AP is worked out by hand.

How the devkit's AP works (reproduced by accumulate.detection.evaluate): the scores of the true
positives (TP) sampled at recall steps of 1/40 give at most 41 score thresholds; precision at
threshold index k (made monotone from the right) is averaged over indices 0, 4, ..., 40 (R11,
divided by 11) or 1..40 (R40, divided by 40). With **exactly 40 GT** of a class, every TP
adds a recall of exactly 1/40, so every TP score becomes a threshold: n TPs -> thresholds
t_0 > ... > t_{n-1} and precision index k >= n is 0. With 41 GT or more a perfect detector
fills all 41 indices (AP 100); with 40 it fills 0..39 only (R11 10/11 = 90.91, R40 39/40 = 97.5).
"""
import numpy as np
import pytest

from accumulate.detection.evaluate import EvalBoxes, evaluate, get_thresholds

CAR = (1.5, 1.6, 3.9)  # h, w, l


def boxes(name, loc, dims=CAR, ry=0.0, score=1.0, height_px=100.0):
    loc = np.atleast_2d(np.asarray(loc, float))
    n = len(loc)
    return EvalBoxes(np.array([name] * n), np.zeros(n, int), np.tile([100.0, 100.0, 200.0, 100 + height_px], (n, 1)),
                     loc, np.tile(dims, (n, 1)).astype(float), np.full(n, ry, float),
                     np.broadcast_to(np.asarray(score, float), (n,)).copy())


def cat(*b):
    return EvalBoxes(*[np.concatenate([getattr(x, f) for x in b]) for f in
                       ("name", "occluded", "bbox", "location", "dims", "rotation_y", "score")])


def empty():
    return boxes("Car", np.zeros((0, 3)))


def car_at(i):
    """GT car i of a frame: inside the corridor (x = 0, z = 10 m), one per frame."""
    return [0.0, 1.5, 10.0]


def ap(res, area="entire", metric="3d", cls="Car"):
    r = res["areas"][area][metric][cls]
    return r["ap11"], r["ap40"]


def test_get_thresholds_40_gt_every_tp_is_a_threshold():
    assert len(get_thresholds(np.linspace(1, 0.1, 30), 40)) == 30
    assert len(get_thresholds(np.linspace(1, 0.1, 41), 41)) == 41


def test_perfect_predictions_give_100():
    rng = np.random.default_rng(0)
    gt, dt = [], []
    for i in range(41):  # 41 of each class -> all 41 thresholds
        g = cat(boxes("Car", [rng.uniform(-3, 3), 1.5, rng.uniform(5, 45)], ry=rng.uniform(-3, 3)),
                boxes("Pedestrian", [rng.uniform(-3, 3) + 8, 1.5, rng.uniform(5, 45)], dims=(1.7, 0.6, 0.8)),
                boxes("Cyclist", [rng.uniform(-3, 3) - 8, 1.5, rng.uniform(5, 45)], dims=(1.7, 0.6, 1.8)))
        gt.append(g)
        d = cat(g)
        d.score = rng.uniform(0.1, 1, 3)
        dt.append(d)
    for protocol in ("vod", "paper"):
        res = evaluate(gt, dt, protocol, areas=("entire",))
        for m in ("3d", "bev"):
            for c in ("Car", "Pedestrian", "Cyclist", "mean"):
                assert res["areas"]["entire"][m][c]["ap11"] == pytest.approx(100.0)
                assert res["areas"]["entire"][m][c]["ap40"] == pytest.approx(100.0)


def test_perfect_with_40_gt_is_capped_by_the_sampling():
    gt = [boxes("Car", car_at(i)) for i in range(40)]
    dt = [boxes("Car", car_at(i), score=1 - i / 100) for i in range(40)]
    assert ap(evaluate(gt, dt)) == pytest.approx((100 * 10 / 11, 100 * 39 / 40))


def test_missing_boxes():
    # 40 GT, the first 30 detected exactly: 30 thresholds, precision 1 at indices 0..29.
    # R11: indices 0, 4, ..., 28 -> 8 of 11 -> 72.73; R40: indices 1..29 -> 29/40 = 72.5.
    gt = [boxes("Car", car_at(i)) for i in range(40)]
    dt = [boxes("Car", car_at(i), score=1 - i / 100) if i < 30 else empty() for i in range(40)]
    assert ap(evaluate(gt, dt)) == pytest.approx((100 * 8 / 11, 100 * 29 / 40))
    assert ap(evaluate(gt, dt), metric="bev") == pytest.approx((100 * 8 / 11, 100 * 29 / 40))


def test_shifted_boxes_with_high_scores_are_false_positives_everywhere():
    # 40 GT; detections 0..9 shifted 3 m sideways (IoU 0) with the 10 highest scores, 10..39 exact.
    # Pass 1: 30 TP -> thresholds = their 30 scores. At threshold k the 10 shifted boxes and k + 1
    # TPs are active: precision (k + 1) / (k + 11), rising with k, so monotone-from-the-right gives
    # 30 / 40 = 0.75 at every index 0..29. R11: 8 x 0.75 / 11 = 54.55; R40: 29 x 0.75 / 40 = 54.375.
    gt = [boxes("Car", car_at(i)) for i in range(40)]
    dt = [boxes("Car", np.add(car_at(i), [3.0, 0, 0]) if i < 10 else car_at(i), score=1 - i / 100)
          for i in range(40)]
    assert ap(evaluate(gt, dt)) == pytest.approx((100 * 8 * 0.75 / 11, 100 * 29 * 0.75 / 40))
    # the same shifted boxes with the lowest scores are never above a threshold: as if missing
    dt_low = [boxes("Car", np.add(car_at(i), [3.0, 0, 0]) if i < 10 else car_at(i),
                    score=0.05 if i < 10 else 1 - i / 100) for i in range(40)]
    assert ap(evaluate(gt, dt_low)) == pytest.approx((100 * 8 / 11, 100 * 29 / 40))


def test_duplicated_boxes():
    # 40 GT all detected exactly. GT 0..19 also get a duplicate shifted 0.5 m along the car
    # (IoU 3.4 / 4.4 = 0.77 > 0.5). Scores: originals of 0..19 ~3, duplicates ~2, originals of
    # 20..39 ~1. Pass 1 takes the highest score per GT: 40 TP, thresholds t_0..t_19 (~3), then
    # t_20..t_39 (~1). Index k < 20: only originals active, precision 1. Index k >= 20: all 20
    # duplicates are active and unmatched (each GT takes its largest-overlap box, the original):
    # precision (k + 1) / (k + 21), largest at k = 39: 40 / 60 = 2/3.
    # R11: 5 x 1 (0..16) + 5 x 2/3 (20..36) + 0 (40) over 11 = 75.76
    # R40: 19 x 1 (1..19) + 20 x 2/3 (20..39) over 40 = 80.83
    gt = [boxes("Car", car_at(i)) for i in range(40)]
    dt = []
    for i in range(40):
        if i < 20:
            dt.append(cat(boxes("Car", car_at(i), score=3 - i / 100),
                          boxes("Car", np.add(car_at(i), [0.5, 0, 0]), score=2 - i / 100)))
        else:
            dt.append(boxes("Car", car_at(i), score=1 - i / 100))
    want = (100 * (5 + 5 * 2 / 3) / 11, 100 * (19 + 20 * 2 / 3) / 40)
    assert ap(evaluate(gt, dt)) == pytest.approx(want)
    assert ap(evaluate(gt, dt), metric="bev") == pytest.approx(want)


def test_iou_thresholds_of_the_two_protocols():
    # Pedestrians shifted so that 3D IoU is between 0.25 and 0.5: TP under vod, FP + miss under paper
    ped = (1.7, 0.6, 0.8)
    gt = [boxes("Pedestrian", car_at(i), dims=ped) for i in range(41)]
    dt = [boxes("Pedestrian", np.add(car_at(i), [0.4, 0, 0]), dims=ped, score=1 - i / 100) for i in range(41)]
    # ry = 0: length 0.8 along camera x. Shift 0.4 m along it: overlap 0.4 x 0.6 = 0.24,
    # IoU 0.24 / (2 x 0.48 - 0.24) = 1/3 (BEV and 3D): > 0.25, < 0.5
    assert ap(evaluate(gt, dt, "vod"), cls="Pedestrian") == pytest.approx((100, 100))
    assert ap(evaluate(gt, dt, "paper"), cls="Pedestrian") == pytest.approx((0, 0))


def test_areas_and_ignore_rules():
    # 40 cars in the corridor (detected), 10 cars outside it at x = 10 m (missed) with 10 false
    # positives at x = -10 m, 5 cars under 40 px (missed: ignored) and 5 'bicycle' boxes detected
    # as 'bicycle' (other class: ignored). Corridor: only the 40 count -> the perfect-40 values.
    # Entire area: 50 GT, 40 TP + 10 FP with the lowest scores (never above a threshold) ->
    # 40 thresholds, each TP adds 1/50 recall: see get_thresholds; compare with the same case built
    # without the ignored objects, which must give identical AP.
    gt, dt = [], []
    for i in range(40):
        gt.append(boxes("Car", car_at(i)))
        dt.append(boxes("Car", car_at(i), score=1 - i / 100))
    for i in range(10):
        gt.append(boxes("Car", [10.0, 1.5, 10 + 3 * i]))
        dt.append(boxes("Car", [-10.0, 1.5, 10 + 3 * i], score=0.01))
    base_gt, base_dt = list(gt), list(dt)
    for i in range(5):
        gt.append(cat(boxes("Car", [0.0, 1.5, 40.0], height_px=30), boxes("bicycle", [2.0, 1.5, 20.0])))
        dt.append(boxes("bicycle", [2.0, 1.5, 20.0], score=0.9))
    res = evaluate(gt, dt, areas=("entire", "corridor"))
    assert ap(res, "corridor") == pytest.approx((100 * 10 / 11, 100 * 39 / 40))
    assert res["areas"]["corridor"]["3d"]["Car"]["num_gt"] == 40
    assert res["areas"]["entire"]["3d"]["Car"]["num_gt"] == 50
    assert ap(res, "entire") == pytest.approx(ap(evaluate(base_gt, base_dt, areas=("entire",)), "entire"))
    assert ap(res, "entire")[0] < ap(res, "corridor")[0]


def test_ranges_short_and_long():
    # 41 cars at 10 m detected, 41 cars at 40 m missed: SR 100, LR 0
    gt = [cat(boxes("Car", [0.0, 1.5, 10.0]), boxes("Car", [5.0, 1.5, 40.0])) for _ in range(41)]
    dt = [boxes("Car", [0.0, 1.5, 10.0], score=1 - i / 100) for i in range(41)]
    res = evaluate(gt, dt, areas=("SR", "LR"))
    assert ap(res, "SR") == pytest.approx((100, 100))
    assert ap(res, "LR") == pytest.approx((0, 0))
    assert res["areas"]["LR"]["3d"]["Car"]["num_gt"] == 41
