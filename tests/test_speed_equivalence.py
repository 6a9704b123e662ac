"""Fast paths against the plain forms they replace: the same numbers, bit for bit.

Every optimisation of the hot paths (radar model, ray caster, writers) promises the same bytes as
the straightforward code. These tests pin that on inputs chosen to hit the edge cases (ties, NaN,
empty groups, exhausted groups), comparing with ``np.array_equal`` / byte equality, never with a
tolerance: a difference of one ulp would change a generated dataset.
"""
from __future__ import annotations

import dataclasses

import numpy as np
import pytest

from radsim.sensors.radar.grouping import searchsorted_many, stable_argsort, top_k_per_group


def _lexsort_top_k(group, power, k, rel_floor):
    """The reference selection: rank < k in np.lexsort((-power, group)) order, above the floor."""
    order = np.lexsort((-power, group))
    g, p = group[order], power[order]
    start = np.r_[True, g[1:] != g[:-1]]
    pos = np.arange(len(g))
    first = np.maximum.accumulate(np.where(start, pos, 0))
    keep = np.zeros(len(g), bool)
    keep[order[(pos - first < k) & (p >= rel_floor * p[first])]] = True
    return keep


@pytest.mark.parametrize("k", [1, 2, 3, 5])
def test_top_k_on_sorted_groups_equals_the_lexsort_selection(k):
    rng = np.random.default_rng(k)
    group = np.sort(rng.integers(0, 400, 3000))
    for power in (rng.integers(0, 4, 3000).astype(float),  # many ties, zeros included
                  rng.exponential(1.0, 3000), np.zeros(3000)):
        for floor in (0.0, 10 ** -2.5, 0.5, 1.0):
            assert np.array_equal(top_k_per_group(group, power, k, floor), _lexsort_top_k(group, power, k, floor))


def test_top_k_on_unsorted_groups_and_edge_cases():
    rng = np.random.default_rng(3)
    group = rng.integers(0, 50, 500)
    power = rng.integers(1, 5, 500).astype(float)
    assert np.array_equal(top_k_per_group(group, power, 2, 0.3), _lexsort_top_k(group, power, 2, 0.3))
    assert not top_k_per_group(np.zeros(0, np.int64), np.zeros(0), 2, 0.5).any()
    single = top_k_per_group(np.array([7]), np.array([2.0]), 3, 0.5)
    assert single.tolist() == [True]


def test_stable_argsort_is_numpys_stable_sort():
    rng = np.random.default_rng(11)
    distinct = rng.uniform(0, 1e7, 5000)
    tied = np.round(rng.uniform(0, 50, 5000), 1)  # many equal keys
    with_nan = distinct.copy()
    with_nan[rng.integers(0, 5000, 40)] = np.nan
    signed_zero = np.array([0.0, -0.0, 1.0, -0.0, 0.0])
    ints = rng.integers(0, 30, 2000)
    for keys in (distinct, tied, with_nan, signed_zero, ints, np.zeros(0), np.array([3.0])):
        assert np.array_equal(stable_argsort(keys), np.argsort(keys, kind="stable"))


def test_searchsorted_many_is_searchsorted():
    rng = np.random.default_rng(5)
    a = np.sort(rng.uniform(0, 100, 3000))
    a[100:110] = a[100]  # runs of equal keys
    v = np.concatenate([rng.uniform(-5, 105, (4, 700)).ravel(), a[95:115], [np.nan, -np.inf, np.inf]])
    for side in ("left", "right"):
        assert np.array_equal(searchsorted_many(a, v, side), np.searchsorted(a, v, side))
        assert np.array_equal(searchsorted_many(a, v.reshape(-1, 1), side), np.searchsorted(a, v, side)[:, None])


# --- the CFAR interference map: the prefix-sum axes and their lookups as first written ----------
def _reference_axis(g, x, c, n_groups):
    from radsim.sensors.radar.cfar import _SPAN_M

    key = g * _SPAN_M + (0.5 * _SPAN_M + x)
    order = np.argsort(key, kind="stable")
    c, x = c[order], x[order]
    first = np.searchsorted(g[order], np.arange(n_groups + 1), side="left")
    return key[order], np.concatenate([[0.0], np.cumsum(c)]), np.concatenate([[0.0], np.cumsum(c * x)]), first


def _reference_below(imap, beam, x):
    from radsim.sensors.radar.cfar import _SPAN_M

    x2 = np.atleast_2d(np.asarray(x, np.float64))
    gi = np.searchsorted(imap.groups, beam)
    known = (gi < len(imap.groups)) & (imap.groups[np.minimum(gi, len(imap.groups) - 1)] == beam)
    gi = np.where(known, gi, 0)

    def sums(ax):
        i0 = ax.first[gi]
        i1 = np.searchsorted(ax.key, (gi * _SPAN_M + 0.5 * _SPAN_M + x2).ravel(), side="right").reshape(x2.shape)
        return ax.c[i1] - ax.c[i0], ax.cx[i1] - ax.cx[i0]

    p, _ = sums(imap.points)
    cw, cwa = sums(imap.ramps)
    return np.where(known, p + x2 * cw - cwa, 0.0).reshape(np.shape(x))


def urban_returns(n_scans: int = 3):
    """(model, [RadarReturns of real urban scans]) as the simulator casts them."""
    from radsim import Simulator
    from radsim.geometry import point_velocity
    from radsim.sensing import radar_returns

    sim = Simulator("urban", seed=0, lidar=False, frames=40)
    out = []
    for j in np.linspace(0, 39, n_scans).astype(int):
        t = sim.clock.radar_capture_time(int(j))
        ego = sim.scenario.ego.state(t)
        T_world_ego = ego.T_world_body[0]
        T = T_world_ego @ sim.rig.T_ego_radar
        v = point_velocity(ego.velocity[0], ego.angular_velocity[0], T_world_ego[:3, 3], T[:3, 3])
        out.append(radar_returns(sim.sensor, t, T, v, sim.radar_rays, sim._radar_dirs, max_range=sim._radar_cast_range))
    return sim.radar_model, out


def _scan_interference_inputs():
    """The CFAR inputs of a few real urban scans (returns' beams, intervals, echoes, range bins)."""
    from radsim.sensors.radar.cfar import beam_key

    m, scans = urban_returns()
    out = []
    for ret in scans:
        seen = m._seen(ret)
        b = m.grid.bins(seen.r, seen.v_meas, seen.y / np.maximum(seen.rho, 1e-300), seen.z * seen.inv_r)
        half = 0.5 * seen.extent
        out.append((beam_key(b[1], b[2], b[3]), seen.r - half, seen.r + half, m.loop_gain * seen.echo, b[0]))
    return out, m


def test_interference_map_and_lookups_equal_the_plain_forms_bit_for_bit():
    from radsim.sensors.radar.cfar import InterferenceMap

    scans, m = _scan_interference_inputs()
    rng = np.random.default_rng(2)
    for beam, lo, hi, power, r_bin in scans:
        imap = InterferenceMap.build(beam, lo, hi, power, m.config.range_res_m)
        pt = (hi - lo) < InterferenceMap.POINT_FRACTION * m.config.range_res_m
        sp = ~pt
        g = imap.return_group
        w = power[sp] / (hi[sp] - lo[sp])
        for axis, ref in ((imap.points, _reference_axis(g[pt], 0.5 * (lo[pt] + hi[pt]), power[pt], len(imap.groups))),
                          (imap.ramps, _reference_axis(np.concatenate([g[sp], g[sp]]), np.concatenate([lo[sp], hi[sp]]),
                                                       np.concatenate([w, -w]), len(imap.groups)))):
            for got, want in zip((axis.key, axis.c, axis.cx, axis.first), ref):
                assert np.array_equal(got, want)
        # queries in beams with returns, in beams without, at bin edges and anywhere
        qb = np.concatenate([beam[rng.integers(0, len(beam), 900)], beam[:50] + 1])
        x = np.concatenate([np.floor(rng.uniform(0, 460, (4, 900))) * m.config.range_res_m,
                            rng.uniform(-1, 120, (4, 50))], axis=1)
        assert np.array_equal(imap.below(qb, x), _reference_below(imap, qb, x))
        # the CFAR of the scan's own returns, by beam key and by the map's group rows
        rows = rng.integers(0, len(beam), 700)
        by_key = m.grid.cfar.interference(imap, beam[rows], r_bin[rows])
        by_row = m.grid.cfar.interference(imap, beam[rows], r_bin[rows], group=imap.return_group[rows])
        assert np.array_equal(by_key, by_row)
        n, gd, res = m.grid.cfar.n, m.grid.cfar.g, m.grid.cfar.res
        rb = r_bin[rows]
        edges = np.stack([np.maximum(rb - gd - n, 0), np.maximum(rb - gd, 0), rb + gd + 1, rb + gd + n + 1]) * res
        b = _reference_below(imap, beam[rows], edges)
        want = 1.0 + (np.where(edges[1] > edges[0], b[1] - b[0], 0.0) + b[3] - b[2]) / (np.clip(rb - gd, 0, n) + n)
        assert np.array_equal(by_key, want)


# --- writers ------------------------------------------------------------------------------------
def test_npy_member_bytes_equal_write_array():
    import io

    from radsim.datasets.truth_io import _npy

    rng = np.random.default_rng(0)
    arrays = [np.array(3, np.int64), np.array(1.5), np.zeros(0), np.zeros((0, 3)), rng.random((230, 3)),
              rng.integers(-3, 9, 71), np.array(["Car", "Pedestrian", ""]).astype("<U16"), rng.random((5, 4, 4)),
              rng.random(7).astype(np.float32), np.array([True, False])]
    for a in arrays + arrays:  # twice: the second time from the header cache
        buf = io.BytesIO()
        np.lib.format.write_array(buf, a, allow_pickle=False)
        assert _npy(a) == buf.getvalue()


def test_remembered_deflate_equals_a_fresh_one():
    import zlib

    from radsim.datasets import truth_io

    rng = np.random.default_rng(1)
    for raw in (b"", b"x" * 100, rng.random(300).tobytes(), rng.random(5000).tobytes()):
        for _ in range(2):
            assert truth_io._deflate(raw) == (zlib.crc32(raw), zlib.compress(raw, zlib.Z_DEFAULT_COMPRESSION, -15))


def _labels_text_reference(kitti):
    from radsim.datasets.vod_files import _fmt, _fmt_score

    nums = np.column_stack([kitti.alpha, kitti.bbox, kitti.dims, kitti.location, kitti.rotation_y,
                            kitti.score]).astype(np.float64) if len(kitti) else np.zeros((0, 13))
    lines = []
    for i in range(len(kitti)):
        fields = [str(kitti.cls[i]), str(int(kitti.track_id[i])), str(int(kitti.occluded[i]))]
        lines.append(" ".join(fields + [_fmt(x) for x in nums[i, :12]] + [_fmt_score(nums[i, 12])]) + "\n")
    return "".join(lines)


def test_label_files_equal_the_plain_encoding():
    from radsim import Simulator
    from radsim.datasets import vod_files as vf

    sim = Simulator("intersection", seed=1, lidar=False, frames=30)
    for j in (0, 14, 29):
        obs = sim.frame(j).observation
        c = obs.calib
        kitti = vf.labels_to_kitti(obs.labels, c.T_camera_radar, c.P2, sim.rig.image_size, T_camera_lidar=c.T_camera_lidar)
        assert vf.labels_text(kitti) == _labels_text_reference(kitti)
        # the rig's inverses are remembered: the same numbers as computed in place
        T_lr = np.linalg.inv(c.T_camera_lidar) @ c.T_camera_radar
        yaw = vf._lidar_yaw(np.asarray(obs.labels.yaw, np.float64), np.linalg.inv(T_lr)[:3, :3])
        assert np.array_equal(kitti.rotation_y, -yaw - np.pi / 2)
    scored = dataclasses.replace(kitti, score=np.linspace(0.1, 1.0, len(kitti)))
    assert vf.labels_text(scored) == _labels_text_reference(scored)

