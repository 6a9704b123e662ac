"""Rotated IoU against independent computations; rotated NMS on constructed overlaps."""
import numpy as np
import pytest

from accumulate.detection.iou import bev_iou, camera_iou, iou3d, nearest_bev_iou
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
