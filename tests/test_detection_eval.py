"""KITTI / VoD AP on constructed cases whose AP is worked out by hand.

How the devkit's AP works (reproduced by accumulate.detection.evaluate): the scores of the true
positives (TP) sampled at recall steps of 1/40 give at most 41 score thresholds; precision at
threshold index k (made monotone from the right) is averaged over indices 0, 4, ..., 40 (R11,
divided by 11) or 1..40 (R40, divided by 40). With **exactly 40 GT** of a class, every TP
adds a recall of exactly 1/40, so every TP score becomes a threshold: n TPs -> thresholds
t_0 > ... > t_{n-1} and precision index k >= n is 0. With 41 GT or more a perfect detector
fills all 41 indices (AP 100); with 40 it fills 0..39 only (R11 10/11 = 90.91, R40 39/40 = 97.5).
"""
import json

import numpy as np
import pytest

from accumulate.detection.evaluate import EvalBoxes, evaluate, get_thresholds
from accumulate.detection.iou import camera_iou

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


def test_get_thresholds_80_gt_every_other_tp():
    # 80 GT, 80 TP scores: each TP adds recall 1/80, the samples lie 1/40 apart. TP 0 is taken (the
    # sample at recall 0), then a TP whenever its recall is nearer the next sample than the following
    # TP's: recalls 2/80, 4/80, ... (TPs 1, 3, 5, ...); the last TP always: 1 + 40 = 41 thresholds.
    scores = np.linspace(1.0, 0.2, 80)
    want = scores[[0] + list(range(1, 80, 2))]
    np.testing.assert_array_equal(get_thresholds(scores, 80), want)
    np.testing.assert_array_equal(get_thresholds(scores[::-1], 80), want)  # any input order
    # 40 TP of 80 GT: TPs 0, 1, 3, ..., 39 -> 21 thresholds (recall 0 .. 1/2 in steps of 1/40)
    np.testing.assert_array_equal(get_thresholds(scores[:40], 80), scores[[0] + list(range(1, 40, 2))])
    # 11 sample points: recall samples 1/10 apart, 20 GT -> every other TP again
    assert len(get_thresholds(np.linspace(1, 0.1, 20), 20, num_sample_pts=11)) == 11


def _curve(res, cls="Car", area="entire", metric="3d"):
    r = res["areas"][area][metric][cls]
    return np.array(r["precision"]), np.array(r["recall"])


def test_half_the_gt_found_and_the_recall_curve():
    # 40 frames, each with two identical GT cars and one exact detection: one GT of each frame is
    # found, the other is a miss (a detection serves one GT). 40 TP of 80 GT: 21 thresholds (above),
    # precision 1 at indices 0..20. R11: indices 0, 4, ..., 20 -> 6 / 11; R40: indices 1..20 -> 20 / 40.
    gt = [cat(boxes("Car", car_at(i)), boxes("Car", car_at(i))) for i in range(40)]
    dt = [boxes("Car", car_at(i), score=1 - i / 100) for i in range(40)]
    res = evaluate(gt, dt, areas=("entire",))
    assert ap(res) == pytest.approx((100 * 6 / 11, 100 * 20 / 40))
    precision, recall = _curve(res)
    np.testing.assert_array_equal(precision, [1.0] * 21 + [0.0] * 20)
    # recall at threshold k is (2k + ...) / 80, made monotone from the right like precision (the
    # devkit does both): 40 / 80 at every sampled threshold
    np.testing.assert_allclose(recall, [0.5] * 21 + [0.0] * 20, rtol=0, atol=1e-15)


def test_recall_counts_misses_in_frames_without_detections():
    # 64 frames with one car detected exactly, then 16 frames with one car and no detection at all
    # (a chunk of frames without any detection). 64 TP of 80 GT: thresholds at TPs 0, 1, 3, ..., 63
    # (33), precision 1 there: R11 = 9 / 11 (indices 0..32 step 4), R40 = 32 / 40; recall 64 / 80.
    gt = [boxes("Car", car_at(i)) for i in range(80)]
    dt = [boxes("Car", car_at(i), score=1 - i / 200) if i < 64 else empty() for i in range(80)]
    res = evaluate(gt, dt, areas=("entire",))
    assert ap(res) == pytest.approx((100 * 9 / 11, 100 * 32 / 40))
    precision, recall = _curve(res)
    np.testing.assert_array_equal(precision, [1.0] * 33 + [0.0] * 8)
    np.testing.assert_allclose(recall, [0.8] * 33 + [0.0] * 8, rtol=0, atol=1e-15)
    # no detection anywhere: AP 0, every GT counted
    none = evaluate(gt, [empty() for _ in gt], areas=("entire",))
    assert ap(none) == (0.0, 0.0) and none["areas"]["entire"]["3d"]["Car"]["num_gt"] == 80


def test_a_detection_under_40_px_absorbs_its_gt():
    # 40 GT; 30 detected by normal boxes, 10 by boxes 30 px high (ignored detections) scored above
    # every TP, so active at every threshold. An ignored detection matched to a counted GT makes it
    # neither a TP nor a miss (KITTI): the AP equals that of 30 TPs of 40 GT, but recall is 30 / 30
    # where a miss would make it 30 / 40.
    gt = [boxes("Car", car_at(i)) for i in range(40)]
    dt = [boxes("Car", car_at(i), score=1 - i / 100) if i < 30 else
          boxes("Car", car_at(i), score=2 - i / 100, height_px=30.0) for i in range(40)]
    res = evaluate(gt, dt, areas=("entire",))
    assert ap(res) == pytest.approx((100 * 8 / 11, 100 * 29 / 40))
    _, recall = _curve(res)
    np.testing.assert_allclose(recall[:30], 1.0, rtol=0, atol=1e-15)


@pytest.mark.parametrize("gt_px, dt_px, counted, dt_ignored", [
    (40.0, 100.0, False, False),   # GT exactly 40 px high: ignored (height <= 40)
    (40.5, 100.0, True, False),
    (100.0, 40.0, True, False),    # a detection exactly 40 px high counts (ignored under 40)
    (100.0, 39.5, True, True),
    (100.0, -100.0, True, False),  # a detection box given bottom-up: its height is |bottom - top|
])
def test_the_40_px_rule_at_its_edges(gt_px, dt_px, counted, dt_ignored):
    # 41 frames of one GT car and one detection, plus 41 frames of a lone false positive of the same
    # height as the detection, scored under the TPs: an ignored false positive costs nothing.
    gt = [boxes("Car", car_at(i), height_px=gt_px) for i in range(41)] + [empty() for _ in range(41)]
    dt = ([boxes("Car", car_at(i), score=0.9, height_px=dt_px) for i in range(41)]
          + [boxes("Car", [10.0, 1.5, 30.0], score=0.95, height_px=dt_px) for _ in range(41)])
    res = evaluate(gt, dt, areas=("entire",))
    assert res["areas"]["entire"]["3d"]["Car"]["num_gt"] == (41 if counted else 0)
    if not counted:
        assert ap(res) == (0.0, 0.0)
    elif dt_ignored:  # the matches are ignored too: no TP, no FP, no miss -> no threshold, AP 0
        assert ap(res) == (0.0, 0.0)
    else:  # 41 TP at 0.9 behind 41 FP at 0.95: precision 1/2 everywhere
        assert ap(res) == pytest.approx((50.0, 50.0))


def test_occlusion_limit():
    # the devkit ignores GT occluded more than 4 (VoD uses 0-2, so in practice nothing)
    for occ, n in ((4, 41), (5, 0)):
        g = [boxes("Car", car_at(i)) for i in range(41)]
        for b in g:
            b.occluded[:] = occ
        res = evaluate(g, [boxes("Car", car_at(i), score=0.5) for i in range(41)], areas=("entire",))
        assert res["areas"]["entire"]["3d"]["Car"]["num_gt"] == n
        assert ap(res) == pytest.approx((100.0, 100.0) if n else (0.0, 0.0))


@pytest.mark.parametrize("area, x, z, inside", [
    ("corridor", 4.0, 10.0, True), ("corridor", 4.001, 10.0, False), ("corridor", -4.0, 10.0, True),
    ("corridor", -4.001, 10.0, False), ("corridor", 0.0, 25.0, True), ("corridor", 0.0, 25.001, False),
    ("corridor", 0.0, -2.0, True),  # the corridor has no near limit
    ("SR", 25.6, 10.0, True), ("SR", 25.601, 10.0, False), ("SR", -25.6, 10.0, True), ("SR", -25.601, 10.0, False),
    ("SR", 0.0, 0.0, True), ("SR", 0.0, -0.001, False), ("SR", 0.0, 29.999, True), ("SR", 0.0, 30.0, False),
    ("LR", 0.0, 30.0, True), ("LR", 0.0, 29.999, False), ("LR", 0.0, 51.2, True), ("LR", 0.0, 51.201, False),
    ("LR", 25.6, 40.0, True), ("LR", 25.601, 40.0, False), ("LR", -25.6, 40.0, True), ("LR", -25.601, 40.0, False),
])
def test_area_limits(area, x, z, inside):
    # An object is in an area by its bottom-centre location (camera x right, z forward). Outside GT
    # and detections are ignored: 41 exact detections of 41 GT give 100 inside, no counted GT outside.
    gt = [boxes("Car", [x, 1.5, z]) for _ in range(41)]
    dt = [boxes("Car", [x, 1.5, z], score=1 - i / 100) for i in range(41)]
    res = evaluate(gt, dt, areas=(area, "entire"))
    assert res["areas"][area]["3d"]["Car"]["num_gt"] == (41 if inside else 0)
    assert ap(res, area) == pytest.approx((100.0, 100.0) if inside else (0.0, 0.0))
    assert res["areas"]["entire"]["3d"]["Car"]["num_gt"] == 41


def test_match_needs_iou_above_the_threshold():
    # 5 x 2 x 2 m boxes (l, w, h) moved 3 m along their length: overlap 2 of 5 m, IoU 0.4 / 1.6 = 0.25
    # exactly (dyadic coordinates: the polygon clipping is exact). "Greater than the threshold": a
    # pedestrian (vod 0.25) at IoU 0.25 is no match. Plain IoU (no 0.01 rad turn) to keep it exact.
    dims = (2.0, 2.0, 5.0)
    gt = [boxes("Pedestrian", car_at(i), dims=dims) for i in range(41)]
    dt = [boxes("Pedestrian", np.add(car_at(i), [3.0, 0, 0]), dims=dims, score=0.5) for i in range(41)]
    iou = camera_iou(dt[0].location, dt[0].dims, dt[0].rotation_y, gt[0].location, gt[0].dims, gt[0].rotation_y, "3d")
    assert iou[0, 0] == 0.25
    assert ap(evaluate(gt, dt, dt_heading_offset=0.0), cls="Pedestrian") == (0.0, 0.0)
    # moved 2.99 m the IoU is just above: a match
    dt = [boxes("Pedestrian", np.add(car_at(i), [2.99, 0, 0]), dims=dims, score=0.5) for i in range(41)]
    assert ap(evaluate(gt, dt, dt_heading_offset=0.0), cls="Pedestrian") == pytest.approx((100, 100))


@pytest.mark.parametrize("cls, dims, vod_threshold", [
    ("Car", CAR, 0.5), ("Pedestrian", (1.7, 0.6, 0.8), 0.25), ("Cyclist", (1.7, 0.6, 1.8), 0.25)])
def test_protocol_thresholds_per_class(cls, dims, vod_threshold):
    # moved s of its length along it, a box keeps IoU (1 - s) / (1 + s): s = 0.45 -> 0.379, between
    # 0.25 and 0.5; s = 0.7 -> 0.176, under both. 41 frames: AP 100 where it matches, else 0.
    gt = [boxes(cls, car_at(i), dims=dims) for i in range(41)]
    for s, iou in ((0.45, 0.55 / 1.45), (0.7, 0.3 / 1.7)):
        dt = [boxes(cls, np.add(car_at(i), [s * dims[2], 0, 0]), dims=dims, score=0.5) for i in range(41)]
        for protocol, threshold in (("vod", vod_threshold), ("paper", 0.5)):
            want = (100.0, 100.0) if iou > threshold else (0.0, 0.0)
            res = evaluate(gt, dt, protocol, areas=("entire",))
            assert ap(res, cls=cls) == pytest.approx(want), (s, protocol)
            assert ap(res, metric="bev", cls=cls) == pytest.approx(want), (s, protocol)
            assert res["iou_thresholds"][cls] == threshold


def test_neighbour_classes_absorb_detections():
    # A Car detection on a Van GT is neither a TP nor an FP for Car (the Van is ignored GT); on a
    # Truck (no neighbour of Car) or a Cyclist GT it is a false positive. Person_sitting is
    # Pedestrian's neighbour; Cyclist has none. 41 frames, the real GT detected exactly at score
    # 0.5, the extra detection on the other box scored 0.9 (ahead of every TP): precision 1/2 if FP.
    def case(cls, other):
        gt = [cat(boxes(cls, car_at(i)), boxes(other, [8.0, 1.5, 20.0])) for i in range(41)]
        dt = [cat(boxes(cls, car_at(i), score=0.5), boxes(cls, [8.0, 1.5, 20.0], score=0.9)) for i in range(41)]
        return ap(evaluate(gt, dt, areas=("entire",)), cls=cls)

    assert case("Car", "Van") == pytest.approx((100, 100))
    assert case("Car", "Truck") == pytest.approx((50, 50))
    assert case("Pedestrian", "Person_sitting") == pytest.approx((100, 100))
    assert case("Pedestrian", "Van") == pytest.approx((50, 50))
    assert case("Cyclist", "Person_sitting") == pytest.approx((50, 50))
    assert case("Car", "Cyclist") == pytest.approx((50, 50))
    # another class's GT that is itself ignored (30 px high) still does not absorb anything
    gt = [cat(boxes("Car", car_at(i)), boxes("Cyclist", [8.0, 1.5, 20.0], height_px=30)) for i in range(41)]
    dt = [cat(boxes("Car", car_at(i), score=0.5), boxes("Car", [8.0, 1.5, 20.0], score=0.9)) for i in range(41)]
    assert ap(evaluate(gt, dt, areas=("entire",))) == pytest.approx((50, 50))


def test_eval_boxes_from_label_fields():
    from radsim.datasets.vod_files import KittiLabels

    k = KittiLabels(np.array(["Car", "Cyclist"]), np.array([3, 4]), np.array([1, 2]), np.zeros(2),
                    np.array([[1.0, 2, 3, 4], [5, 6, 7, 8]]), np.array([[1.5, 1.6, 3.9], [1.7, 0.6, 1.8]]),
                    np.array([[0.0, 1.5, 10], [2, 1.5, 20]]), np.array([0.1, 0.2]), np.array([0.7, 0.8]))
    e = EvalBoxes.from_kitti(k)
    assert e.name.tolist() == ["Car", "Cyclist"] and e.occluded.tolist() == [1, 2] and len(e) == 2
    np.testing.assert_array_equal(e.bbox, k.bbox)
    np.testing.assert_array_equal(e.location, k.location)
    np.testing.assert_array_equal(e.dims, k.dims)
    np.testing.assert_array_equal(e.rotation_y, k.rotation_y)
    np.testing.assert_array_equal(e.score, [0.7, 0.8])

    class NoScore:  # ground truth read by a tool that keeps no score column: scores 0
        cls, occluded, bbox, location, dims, rotation_y = k.cls[:1], k.occluded[:1], k.bbox[0], k.location[0], \
            k.dims[0], k.rotation_y[:1]

    e = EvalBoxes.from_kitti(NoScore)
    assert e.bbox.shape == (1, 4) and e.location.shape == (1, 3) and e.dims.shape == (1, 3)
    np.testing.assert_array_equal(e.score, [0.0])


def test_mean_and_frame_count_checks():
    gt = [boxes("Car", car_at(i)) for i in range(41)]
    dt = [boxes("Car", car_at(i), score=0.5) for i in range(41)]
    res = evaluate(gt, dt, areas=("entire",))
    # Car 100, Pedestrian and Cyclist have no GT: AP 0 (as the devkit); the mean is over the three
    assert res["areas"]["entire"]["3d"]["mean"]["ap40"] == pytest.approx(100 / 3)
    assert res["areas"]["entire"]["bev"]["mean"]["ap11"] == pytest.approx(100 / 3)
    assert res["num_frames"] == 41
    with pytest.raises(ValueError, match="41 GT frames but 40 prediction frames"):
        evaluate(gt, dt[:40])


def test_no_frames_at_all():
    res = evaluate([], [], areas=("entire",))
    assert res["num_frames"] == 0
    for c in ("Car", "Pedestrian", "Cyclist"):
        assert ap(res, cls=c) == (0.0, 0.0) and res["areas"]["entire"]["3d"][c]["num_gt"] == 0


def test_json_result_and_table():
    from accumulate.detection.evaluate import format_table, without_curves

    gt = [boxes("Car", car_at(i)) for i in range(40)]
    dt = [boxes("Car", car_at(i), score=1 - i / 100) for i in range(40)]
    res = evaluate(gt, dt, areas=("entire", "corridor"))
    slim = without_curves(res)
    car = slim["areas"]["corridor"]["bev"]["Car"]
    assert set(car) == {"ap11", "ap40", "num_gt"} and car["num_gt"] == 40
    assert car["ap40"] == pytest.approx(97.5)
    assert "precision" in res["areas"]["corridor"]["bev"]["Car"]  # the input keeps its curves
    json.dumps(slim)  # plain JSON
    table = format_table(res).splitlines()
    assert table[0] == "protocol vod: IoU Car 0.5, Pedestrian 0.25, Cyclist 0.25; 40 frames"
    assert table[1].split() == ["area", "metric", "points", "Car", "Pedestrian", "Cyclist", "mean"]
    assert set(table[2]) == {"-"} and len(table[2]) == len(table[1])
    rows = {tuple(line.split()[:3]): line for line in table[3:-1]}
    assert len(rows) == 2 * 2 * 2  # areas x metrics x (R11, R40)
    assert all(len(line) == len(table[1]) for line in rows.values())  # columns under their heads
    # perfect on 40 cars: R11 90.91, R40 97.50; no pedestrians or cyclists: 0.00 with 0 counted
    assert rows[("corridor", "3d", "R40")].split()[3:] == ["97.50", "(40)", "0.00", "(", "0)", "0.00", "(", "0)", "32.50"]
    assert rows[("entire", "bev", "R11")].split()[3:5] == ["90.91", "(40)"]
    assert table[-1] == "(n) = ground-truth objects counted per class"


def test_table_keeps_every_digit_with_many_gt():
    # 41 frames x 25 cars (5 m apart along z), all detected: AP 100 with 1025 GT, printed whole
    from accumulate.detection.evaluate import format_table

    row = [[0.0, 1.5, 10.0 + 5 * k] for k in range(25)]
    gt = [boxes("Car", row) for _ in range(41)]
    dt = [boxes("Car", row, score=0.5) for _ in range(41)]
    res = evaluate(gt, dt, areas=("entire",), metrics=("bev",))
    assert res["areas"]["entire"]["bev"]["Car"]["num_gt"] == 1025
    table = format_table(res).splitlines()
    r40 = next(line for line in table if line.startswith("entire") and " R40 " in line)
    assert r40.split()[3:5] == ["100.00", "(1025)"]


def test_a_detection_of_another_class_takes_nothing():
    # each Car GT has its exact Car detection (score 0.5) and, on the same spot, a Pedestrian
    # detection scored higher (0.9). For Car the pedestrian box is another class: it must neither
    # take the GT (the devkit's first pass lets only this class's detections compete) nor count.
    gt = [boxes("Car", car_at(i)) for i in range(41)]
    dt = [cat(boxes("Pedestrian", car_at(i), score=0.9), boxes("Car", car_at(i), score=0.5)) for i in range(41)]
    res = evaluate(gt, dt, areas=("entire",))
    assert ap(res) == pytest.approx((100.0, 100.0))
    assert ap(res, cls="Pedestrian") == (0.0, 0.0)  # no pedestrian GT: AP 0, not a crash


def test_thresholds_at_an_exact_float_tie():
    # 52 TP of 52 GT: at TP 5 the recall 6/52 lies exactly (in float64) as far below the next
    # sample point as 7/52 above it. The devkit skips a TP only when the next is strictly nearer
    # ("<"), so TP 5 is a threshold.
    scores = np.linspace(1.0, 0.1, 52)
    assert scores[5] in get_thresholds(scores, 52)


def test_padding_of_frames_with_fewer_gt_counts_nothing():
    # even frames hold two identical GT cars and one exact detection, odd frames one of each: the
    # odd frames are padded to two GT slots in the vectorised passes. 60 GT, 40 found: recall 40/60.
    gt = [cat(boxes("Car", car_at(i)), boxes("Car", car_at(i))) if i % 2 == 0 else boxes("Car", car_at(i))
          for i in range(40)]
    dt = [boxes("Car", car_at(i), score=1 - i / 100) for i in range(40)]
    res = evaluate(gt, dt, areas=("entire",))
    assert res["areas"]["entire"]["3d"]["Car"]["num_gt"] == 60
    _, recall = _curve(res)
    assert recall[0] == pytest.approx(40 / 60, abs=1e-15)


def test_first_pass_lets_an_ignored_detection_take_the_gt():
    # The devkit's first pass gives each GT its highest-scoring overlapping detection, ignored ones
    # (under 40 px) included, and records a threshold only for a counted one. Here every GT has an
    # ignored exact box at 0.9 and a counted exact box at 0.5: no threshold at all, AP 0 (although the
    # second pass would count each GT as found by the counted box).
    gt = [boxes("Car", car_at(i)) for i in range(41)]
    dt = [cat(boxes("Car", car_at(i), score=0.9, height_px=30.0), boxes("Car", car_at(i), score=0.5))
          for i in range(41)]
    assert ap(evaluate(gt, dt, areas=("entire",))) == (0.0, 0.0)


def test_first_pass_needs_iou_above_the_threshold_too():
    # each pedestrian GT has an exact detection (0.5) and one at IoU exactly 0.25 scored higher (0.9).
    # Only the exact one is a match (IoU > 0.25): thresholds at 0.5, where the 0.9 box is an
    # unmatched false positive: precision 1/2, AP 50.
    dims = (2.0, 2.0, 5.0)
    gt = [boxes("Pedestrian", car_at(i), dims=dims) for i in range(41)]
    dt = [cat(boxes("Pedestrian", np.add(car_at(i), [3.0, 0, 0]), dims=dims, score=0.9),
              boxes("Pedestrian", car_at(i), dims=dims, score=0.5)) for i in range(41)]
    assert ap(evaluate(gt, dt, dt_heading_offset=0.0, areas=("entire",)), cls="Pedestrian") == pytest.approx((50, 50))


def test_gt_in_file_order_an_ignored_van_first():
    # A Van GT and a Car GT on the same spot, in that file order, and one exact Car detection: the
    # Van (ignored GT for Car) comes first and takes the detection in both passes; the Car is missed.
    gt = [cat(boxes("Van", car_at(i)), boxes("Car", car_at(i))) for i in range(41)]
    dt = [boxes("Car", car_at(i), score=0.5) for i in range(41)]
    res = evaluate(gt, dt, areas=("entire",))
    assert res["areas"]["entire"]["3d"]["Car"]["num_gt"] == 41
    assert ap(res) == (0.0, 0.0)


def test_second_pass_needs_iou_above_the_threshold():
    # 41 pedestrians found exactly (0.5) give the thresholds; 41 more each have only a box at IoU
    # exactly 0.25 (0.9). That box is no match in either pass: the AP equals that of the same case
    # with those boxes moved far away (plain false positives).
    dims = (2.0, 2.0, 5.0)
    far = [0.0, 1.5, 40.0]
    gt = [boxes("Pedestrian", car_at(i), dims=dims) for i in range(41)] + \
        [boxes("Pedestrian", far, dims=dims) for _ in range(41)]
    found = [boxes("Pedestrian", car_at(i), dims=dims, score=0.5) for i in range(41)]
    at_threshold = found + [boxes("Pedestrian", np.add(far, [3.0, 0, 0]), dims=dims, score=0.9) for _ in range(41)]
    away = found + [boxes("Pedestrian", np.add(far, [30.0, 0, 0]), dims=dims, score=0.9) for _ in range(41)]
    a = ap(evaluate(gt, at_threshold, dt_heading_offset=0.0, areas=("entire",)), cls="Pedestrian")
    b = ap(evaluate(gt, away, dt_heading_offset=0.0, areas=("entire",)), cls="Pedestrian")
    assert a == b and 0 < a[0] < 100


def test_a_detection_outside_the_area_absorbs_its_gt():
    # corridor |x| <= 4 m: GT B at x = 3.9 m (inside) is detected by a box at x = 4.1 m (outside: an
    # ignored detection, IoU 3.7 / 4.1). Like any ignored detection it absorbs the GT (neither found
    # nor missed): with GT A found exactly in each frame, recall is 41 / 41, not 41 / 82.
    gt = [cat(boxes("Car", [0.0, 1.5, 10.0]), boxes("Car", [3.9, 1.5, 18.0])) for _ in range(41)]
    dt = [cat(boxes("Car", [0.0, 1.5, 10.0], score=0.5), boxes("Car", [4.1, 1.5, 18.0], score=0.6)) for _ in range(41)]
    res = evaluate(gt, dt, areas=("corridor",))
    assert res["areas"]["corridor"]["3d"]["Car"]["num_gt"] == 82
    _, recall = _curve(res, area="corridor")
    assert recall[0] == pytest.approx(1.0, abs=1e-15)


def test_table_columns_stay_aligned_at_100():
    # an AP of 100 fills its 7-wide field (" 100.00 (41)"): the cells stay under their 12-wide headers
    from accumulate.detection.evaluate import format_table

    gt = [boxes("Car", car_at(i)) for i in range(41)]
    dt = [boxes("Car", car_at(i), score=0.5) for i in range(41)]
    table = format_table(evaluate(gt, dt, areas=("entire",))).splitlines()
    assert "100.00 (41)" in table[3]
    assert all(len(line) == len(table[1]) for line in table[3:-1])
