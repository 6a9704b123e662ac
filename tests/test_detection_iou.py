"""Rotated IoU against independent computations; rotated NMS on constructed overlaps."""
import numpy as np
import pytest

from accumulate.detection.iou import (bev_corners, bev_intersection_area, bev_iou, camera_iou, camera_to_bev, iou3d,
                                      nearest_bev_iou, paired_intersection_area)
from accumulate.detection.nms import multiclass_nms, rotated_nms


def _corners_ref(b):
    """Corners from a rotation matrix, written independently of iou.bev_corners."""
    cx, cy, l, w, yaw = b
    R = np.array([[np.cos(yaw), -np.sin(yaw)], [np.sin(yaw), np.cos(yaw)]])
    local = np.array([[-l / 2, -w / 2], [l / 2, -w / 2], [l / 2, w / 2], [-l / 2, w / 2]])
    return [tuple(p) for p in local @ R.T + [cx, cy]]


def _clip(subject, clipper):
    """Sutherland-Hodgman: clip polygon ``subject`` by the CCW convex polygon ``clipper`` (pure Python)."""
    out = list(subject)
    for k in range(len(clipper)):
        a, b = clipper[k], clipper[(k + 1) % len(clipper)]
        side = lambda p: (b[0] - a[0]) * (p[1] - a[1]) - (b[1] - a[1]) * (p[0] - a[0])
        inp, out = out, []
        for i in range(len(inp)):
            p, q = inp[i], inp[(i + 1) % len(inp)]
            sp, sq = side(p), side(q)
            if sp >= 0:
                out.append(p)
            if (sp >= 0) != (sq >= 0):
                t = sp / (sp - sq)
                out.append((p[0] + t * (q[0] - p[0]), p[1] + t * (q[1] - p[1])))
        if not out:
            return []
    return out


def _area(poly):
    return 0.5 * abs(sum(poly[i][0] * poly[i - 1][1] - poly[i - 1][0] * poly[i][1] for i in range(len(poly))))


def _iou_ref(a, b):
    inter = _area(_clip(_corners_ref(a), _corners_ref(b))) if True else 0.0
    return inter / (a[2] * a[3] + b[2] * b[3] - inter)


def _random_boxes(rng, n):
    return np.column_stack([rng.uniform(-3, 3, (n, 2)), rng.uniform(0.3, 5, (n, 2)), rng.uniform(-4, 4, n)])


def test_bev_iou_matches_sutherland_hodgman_on_random_boxes():
    rng = np.random.default_rng(0)
    a, b = _random_boxes(rng, 60), _random_boxes(rng, 50)
    got = bev_iou(a, b)
    ref = np.array([[_iou_ref(x, y) for y in b] for x in a])
    assert (ref > 0).mean() > 0.3  # the sample really exercises overlaps
    np.testing.assert_allclose(got, ref, atol=1e-9)


def test_bev_iou_matches_monte_carlo():
    rng = np.random.default_rng(1)
    for _ in range(5):
        a, b = _random_boxes(rng, 1)[0], _random_boxes(rng, 1)[0]
        b[:2] = a[:2] + rng.uniform(-1, 1, 2)
        pts = rng.uniform(-8, 8, (400_000, 2))

        def inside(box):
            d = pts - box[:2]
            c, s = np.cos(box[4]), np.sin(box[4])
            return (np.abs(d @ [c, s]) <= box[2] / 2) & (np.abs(d @ [-s, c]) <= box[3] / 2)

        ia, ib = inside(a), inside(b)
        mc = (ia & ib).sum() / (ia | ib).sum()
        assert bev_iou(a[None], b[None])[0, 0] == pytest.approx(mc, abs=0.01)


def test_exact_special_cases():
    sq = np.array([[0, 0, 2, 2, 0.0]])
    assert bev_iou(sq, sq)[0, 0] == pytest.approx(1.0)
    assert bev_iou(sq, [[1, 1, 2, 2, 0]])[0, 0] == pytest.approx(1 / 7)  # 1 / (4 + 4 - 1)
    octagon = 8 * (np.sqrt(2) - 1)  # square and itself turned 45 deg
    assert bev_iou(sq, [[0, 0, 2, 2, np.pi / 4]])[0, 0] == pytest.approx(octagon / (8 - octagon))
    assert bev_iou(sq, [[5, 0, 2, 2, 0.3]])[0, 0] == 0.0
    assert bev_iou(sq, [[0, 0, 2, 2, np.pi / 2]])[0, 0] == pytest.approx(1.0)
    # 3D, radar frame: same footprint, half the height overlapping -> V/2 / (3V/2)
    box = np.array([[1, 2, 0.5, 4, 2, 1.5, 0.4]])
    shifted = box.copy()
    shifted[0, 2] += 0.75
    assert iou3d(box, shifted)[0, 0] == pytest.approx(1 / 3)


def test_camera_iou_convention_against_3d_sampling():
    """KITTI camera boxes: heading (cos ry, 0, -sin ry), box spans [y - h, y] (y down)."""
    rng = np.random.default_rng(2)
    loc = np.array([[1.0, 1.6, 10.0], [1.8, 1.2, 10.9]])
    dims = np.array([[1.5, 1.6, 3.9], [1.6, 1.8, 4.2]])  # h, w, l
    ry = np.array([0.5, 0.9])
    pts = rng.uniform([-4, -2, 5], [7, 3, 16], (600_000, 3))

    def inside(i):
        c, s = np.cos(ry[i]), np.sin(ry[i])
        d = pts - loc[i]
        along = d[:, 0] * c - d[:, 2] * s  # heading (c, -s) in (x, z)
        across = d[:, 0] * s + d[:, 2] * c
        return (np.abs(along) <= dims[i, 2] / 2) & (np.abs(across) <= dims[i, 1] / 2) & \
            (d[:, 1] <= 0) & (d[:, 1] >= -dims[i, 0])

    ia, ib = inside(0), inside(1)
    mc = (ia & ib).sum() / (ia | ib).sum()
    got = camera_iou(loc[:1], dims[:1], ry[:1], loc[1:], dims[1:], ry[1:], "3d")[0, 0]
    assert got == pytest.approx(mc, abs=0.01)
    assert mc > 0.1


def test_nearest_bev_iou_snaps_yaw():
    a = np.array([[0, 0, 4, 2, np.pi / 2 - 0.1]])  # nearer to 90 deg: treated as 2 x 4
    assert nearest_bev_iou(a, [[0, 0, 2, 4, 0]])[0, 0] == pytest.approx(1.0)
    assert nearest_bev_iou(a, [[0, 0, 4, 2, 0]])[0, 0] == pytest.approx(4 / 12)


def test_rotated_nms_constructed_overlaps():
    boxes = np.array([[0, 0, 4, 2, 0.0],     # 0: best
                      [0.5, 0, 4, 2, 0.1],   # 1: overlaps 0 -> suppressed
                      [10, 0, 4, 2, 0.0],    # 2: alone -> kept
                      [10, 3, 4, 2, 0.0],    # 3: touches nothing (gap 1 m) -> kept
                      [0, 1.9, 4, 2, 0.0]])  # 4: overlaps 0 by 0.1 m -> IoU 0.026
    scores = np.array([0.9, 0.8, 0.7, 0.6, 0.5])
    assert rotated_nms(boxes, scores, 0.01).tolist() == [0, 2, 3]
    assert rotated_nms(boxes, scores, 0.05).tolist() == [0, 2, 3, 4]  # 0.026 <= 0.05 survives
    assert rotated_nms(boxes, scores, 0.01, post_max=2).tolist() == [0, 2]
    assert rotated_nms(boxes, scores, 0.01, pre_max=1).tolist() == [0]
    # a lower score suppressed by a higher one regardless of input order
    assert rotated_nms(boxes[::-1], scores[::-1], 0.01).tolist() == [4, 2, 1]
    # per-class NMS keeps overlapping boxes of different classes
    keep = multiclass_nms(boxes, scores, np.array([0, 1, 0, 0, 0]), 0.01)
    assert sorted(keep.tolist()) == [0, 1, 2, 3]
    assert rotated_nms(np.zeros((0, 5)), np.zeros(0), 0.1).tolist() == []


def test_bev_corners_counter_clockwise():
    # a 4 x 2 box at (1, 2) turned 90 deg: its length axis points along +y
    c = bev_corners([[1.0, 2.0, 4.0, 2.0, np.pi / 2]])  # array-likes are accepted
    np.testing.assert_allclose(c[0], [[2, 4], [0, 4], [0, 0], [2, 0]], atol=1e-12)
    # counter-clockwise: the shoelace sum is +l w for any box
    rng = np.random.default_rng(3)
    boxes = _random_boxes(rng, 20)
    c = bev_corners(boxes)
    signed = 0.5 * (c[:, :, 0] * np.roll(c[:, :, 1], -1, 1) - np.roll(c[:, :, 0], -1, 1) * c[:, :, 1]).sum(1)
    np.testing.assert_allclose(signed, boxes[:, 2] * boxes[:, 3], rtol=1e-12)
    np.testing.assert_allclose(c.mean(1), boxes[:, :2], atol=1e-12)


def test_small_boxes_are_not_skipped_by_the_quick_rejection():
    # 0.3 m squares 0.1 m apart in x and y: overlap 0.2 x 0.2, IoU 0.04 / (0.09 + 0.09 - 0.04) = 2 / 7.
    # The circumscribed circles (radius 0.212 m each) overlap, so the pair must be computed.
    for d in (0.1, -0.1):
        got = bev_iou([[0.0, 0.0, 0.3, 0.3, 0.0]], [[d, d, 0.3, 0.3, 0.0]])[0, 0]
        assert got == pytest.approx(2 / 7, abs=1e-12)
    # 0.25 m apart in x and y the centres are 0.354 m apart, the circles' radii sum to 0.424 m:
    # overlap 0.05 x 0.05, IoU 0.0025 / 0.1775
    got = bev_intersection_area([[0.0, 0.0, 0.3, 0.3, 0.0]], [[0.25, 0.25, 0.3, 0.3, 0.0], [0.45, 0.0, 0.3, 0.3, 0.0]])
    np.testing.assert_allclose(got, [[0.0025, 0.0]], atol=1e-12)
    assert paired_intersection_area([[0, 0, 0.3, 0.3, 0], [0, 0, 2, 2, 0], [0, 0, 2, 2, 0]],
                                    [[0.1, 0.1, 0.3, 0.3, 0], [1, 1, 2, 2, 0], [3, 0, 2, 2, 0]]) == \
        pytest.approx([0.04, 1.0, 0.0], abs=1e-12)


def test_degenerate_boxes_give_zero_not_nan():
    flat = [[0.0, 0.0, 0.0, 0.0, 0.0]]
    assert bev_iou(flat, flat)[0, 0] == 0.0
    assert iou3d([[0, 0, 0, 0, 0, 0, 0.0]], [[0, 0, 0, 0, 0, 0, 0.0]])[0, 0] == 0.0
    assert bev_iou(np.zeros((0, 5)), [[0, 0, 1, 1, 0]]).shape == (0, 1)
    assert bev_iou([[0, 0, 1, 1, 0]], np.zeros((0, 5))).shape == (1, 0)


def _overlap_1d(lo_a, hi_a, lo_b, hi_b):
    return max(0.0, min(hi_a, hi_b) - max(lo_a, lo_b))


def test_iou3d_against_the_clipped_footprint_times_the_height_overlap():
    # radar boxes [x, y, z, l, w, h, yaw], z up and centred: footprint by Sutherland-Hodgman, the
    # vertical overlap of [z - h/2, z + h/2], volumes l w h
    rng = np.random.default_rng(4)
    n = 40
    a = np.column_stack([rng.uniform(-2, 2, (n, 2)), rng.uniform(-1, 1, n), rng.uniform(0.5, 5, (n, 2)),
                         rng.uniform(0.5, 2.5, n), rng.uniform(-4, 4, n)])
    b = a + np.column_stack([rng.uniform(-1.5, 1.5, (n, 3)), rng.uniform(-0.4, 0.4, (n, 3)), rng.uniform(-1, 1, n)])
    got = iou3d(a, b)
    ref = np.zeros((n, n))
    for i, x in enumerate(a):
        for j, y in enumerate(b):
            inter = _area(_clip(_corners_ref(x[[0, 1, 3, 4, 6]]), _corners_ref(y[[0, 1, 3, 4, 6]])))
            inter *= _overlap_1d(x[2] - x[5] / 2, x[2] + x[5] / 2, y[2] - y[5] / 2, y[2] + y[5] / 2)
            ref[i, j] = inter / (x[3] * x[4] * x[5] + y[3] * y[4] * y[5] - inter)
    assert (np.diag(ref) > 0).mean() > 0.5 and (ref == 0).any()
    np.testing.assert_allclose(got, ref, atol=1e-9)


def test_camera_iou_against_the_kitti_reading_of_the_label_fields():
    # KITTI camera boxes: bottom centre (x, y, z), dims (h, w, l), heading (cos ry, -sin ry) in the
    # x-z plane, i.e. a BEV box [x, z, l, w, -ry]; the box spans [y - h, y] (camera y points down)
    rng = np.random.default_rng(5)
    n = 30
    loc_a = np.column_stack([rng.uniform(-2, 2, n), rng.uniform(1, 2, n), rng.uniform(8, 12, n)])
    dims_a = np.column_stack([rng.uniform(0.5, 2, n), rng.uniform(0.5, 1.5, n), rng.uniform(2, 5, n)])
    ry_a = rng.uniform(-3, 3, n)
    loc_b = loc_a + rng.uniform(-1, 1, (n, 3)) * [1.5, 0.5, 1.5]
    dims_b = dims_a * rng.uniform(0.7, 1.3, (n, 3))
    ry_b = ry_a + rng.uniform(-0.5, 0.5, n)
    got3, gotb = (camera_iou(loc_a, dims_a, ry_a, loc_b, dims_b, ry_b, m) for m in ("3d", "bev"))
    ref3, refb = np.zeros((n, n)), np.zeros((n, n))
    for i in range(n):
        for j in range(n):
            ba = (loc_a[i, 0], loc_a[i, 2], dims_a[i, 2], dims_a[i, 1], -ry_a[i])
            bb = (loc_b[j, 0], loc_b[j, 2], dims_b[j, 2], dims_b[j, 1], -ry_b[j])
            inter = _area(_clip(_corners_ref(ba), _corners_ref(bb)))
            refb[i, j] = inter / (ba[2] * ba[3] + bb[2] * bb[3] - inter)
            inter *= _overlap_1d(loc_a[i, 1] - dims_a[i, 0], loc_a[i, 1], loc_b[j, 1] - dims_b[j, 0], loc_b[j, 1])
            ref3[i, j] = inter / (np.prod(dims_a[i]) + np.prod(dims_b[j]) - inter)
    assert (np.diag(ref3) > 0).mean() > 0.5 and (ref3 < refb - 0.05).any()
    np.testing.assert_allclose(gotb, refb, atol=1e-9)
    np.testing.assert_allclose(got3, ref3, atol=1e-9)
    with pytest.raises(ValueError, match="metric must be 'bev' or '3d'"):
        camera_iou(loc_a, dims_a, ry_a, loc_b, dims_b, ry_b, "2d")


@pytest.mark.parametrize("yaw, swapped", [
    (np.pi / 4 - 0.01, False), (np.pi / 4 + 0.01, True), (3 * np.pi / 4 - 0.01, True), (3 * np.pi / 4 + 0.01, False),
    (-np.pi / 2 + 0.1, True), (np.pi - 0.1, False), (2 * np.pi + np.pi / 2, True), (-np.pi + 0.2, False),
])
def test_nearest_bev_iou_snaps_to_the_nearest_axis(yaw, swapped):
    # a 4 x 2 box snapped to the axes: against the same box at yaw 0, IoU 1 unswapped, 2 x 2 / 12 swapped
    got = nearest_bev_iou([[0, 0, 4, 2, yaw]], [[0, 0, 4, 2, 0.0]])[0, 0]
    assert got == pytest.approx(1 / 3 if swapped else 1.0)


def test_nearest_bev_iou_of_offset_rectangles():
    # x [-2, 2] y [-1, 1] against x [0, 2] y [-0.5, 1.5]: overlap 2 x 1.5 = 3, union 8 + 4 - 3 = 9
    assert nearest_bev_iou([[0, 0, 4, 2, 0]], [[1, 0.5, 2, 2, 0]])[0, 0] == pytest.approx(1 / 3)
    assert nearest_bev_iou([[0, 0, 4, 2, 0]], [[3, 0.5, 2, 2, 0]])[0, 0] == 0.0  # touching at x = 2
    # x [-2, 2] y [-1, 1] against x [0.5, 2.5] y [-0.5, 1.5]: 1.5 x 1.5 = 2.25 of 8 + 4 - 2.25
    assert nearest_bev_iou([[0, 0, 4, 2, 0]], [[1.5, 0.5, 2, 2, 0]])[0, 0] == pytest.approx(2.25 / 9.75)
    assert nearest_bev_iou([[0, 0, 2, 4, 0]], [[0.5, 1.5, 2, 2, 0]])[0, 0] == pytest.approx(2.25 / 9.75)
    assert nearest_bev_iou([[0, 0, 0, 0, 0]], [[0, 0, 0, 0, 0]])[0, 0] == 0.0
    got = nearest_bev_iou([[0, 0, 4, 2, 0], [5, 5, 1, 1, 0]], [[1, 0.5, 2, 2, 0], [0, 0, 4, 2, 0], [5, 5.5, 1, 1, 0]])
    np.testing.assert_allclose(got, [[1 / 3, 1, 0], [0, 0, 1 / 3]], atol=1e-12)


def test_small_boxes_and_single_camera_boxes():
    # boxes smaller than 1 m^2 / 1 m^3 are boxes too: identical ones overlap with IoU 1
    small = [[0.0, 0.0, 0.0, 0.5, 0.4, 0.3, 0.2]]
    assert iou3d(small, small)[0, 0] == pytest.approx(1.0)
    assert bev_iou([[0, 0, 0.5, 0.4, 0.2]], [[0, 0, 0.5, 0.4, 0.2]])[0, 0] == pytest.approx(1.0)
    assert camera_iou([0, 1, 5], [0.3, 0.4, 0.5], 0.1, [0, 1, 5], [0.3, 0.4, 0.5], 0.1)[0, 0] == pytest.approx(1.0)
    # one KITTI box given flat: [x, z, l, w, -ry]
    np.testing.assert_allclose(camera_to_bev([1.0, 1.5, 10.0], [1.5, 1.6, 3.9], 0.3), [[1.0, 10.0, 3.9, 1.6, -0.3]])


def test_boxes_apart_along_one_axis_only():
    # overlapping in y but 1 m apart in x (and the other way round): no overlap, whatever the other axis
    assert nearest_bev_iou([[0, 0, 4, 2, 0]], [[4, 0.5, 2, 2, 0]])[0, 0] == 0.0
    assert nearest_bev_iou([[0, 0, 4, 2, 0]], [[0.5, 3, 2, 2, 0]])[0, 0] == 0.0
    assert nearest_bev_iou([[0, 0, 0.5, 0.4, 0]], [[0, 0, 0.5, 0.4, 0]])[0, 0] == pytest.approx(1.0)  # < 1 m^2
    # zero-size camera boxes: IoU 0, not NaN
    assert camera_iou([0, 1, 5], [0, 0, 0], 0.0, [0, 1, 5], [0, 0, 0], 0.0)[0, 0] == 0.0
