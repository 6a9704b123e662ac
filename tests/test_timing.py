"""Capture / delivery timing against an independent exact-fraction derivation."""
from fractions import Fraction

import numpy as np
import pytest

from radsim.sensors.timing import Clock, NoRadarScanError, TimingConfig, worst_case_offset


def nearest_tick_scans(radar_hz: Fraction, lidar_hz: Fraction, phase: Fraction, n: int) -> list[int]:
    """Scan counter attached to frames 0..n-1, derived in exact arithmetic.

    Capture k is at phase + k / radar_hz; frame j is delivered at j / lidar_hz; the attached scan
    is the nearest capture, ties to the earlier one.
    """
    out = []
    for j in range(n):
        t = Fraction(j) / lidar_hz
        x = (t - phase) * radar_hz  # position on the capture grid, in periods
        lo = x.numerator // x.denominator  # floor
        d_lo, d_hi = x - lo, lo + 1 - x
        out.append(lo if d_lo <= d_hi else lo + 1)
    return out


def test_delivery_ticks_exactly_periodic():
    clock = Clock(TimingConfig(), seed=0, sequence=0)
    t = np.array([clock.delivery_time(j) for j in range(2000)])
    assert t[0] == 0.0
    np.testing.assert_allclose(np.diff(t), 0.1, rtol=0, atol=1e-12)
    # no drift: tick j is j/10 to float precision, not an accumulated sum
    assert t[1999] == 1999 / 10.0


@pytest.mark.parametrize("radar_hz, lidar_hz, phase", [
    (Fraction(13), Fraction(10), Fraction(0)),
    (Fraction(13), Fraction(10), Fraction(7, 1000)),
    (Fraction(15), Fraction(10), Fraction(0)),
    (Fraction(27, 2), Fraction(10), Fraction(-3, 100)),  # 13.5 Hz radar started before t = 0
    (Fraction(20), Fraction(15), Fraction(1, 100)),
])
def test_capture_intervals_match_exact_pattern(radar_hz, lidar_hz, phase):
    cfg = TimingConfig(radar_rate_hz=float(radar_hz), lidar_rate_hz=float(lidar_hz),
                       radar_phase_s=float(phase))
    clock = Clock(cfg, seed=1, sequence=2)
    n = 400
    expected_k = nearest_tick_scans(radar_hz, lidar_hz, phase, n)
    assert [clock.radar_scan(j) for j in range(n)] == expected_k
    expected_dt = np.array([float(Fraction(b - a) / radar_hz) for a, b in zip(expected_k, expected_k[1:])])
    np.testing.assert_allclose(clock.capture_intervals(n), expected_dt, rtol=0, atol=1e-12)
    # every capture lies within the tolerance of its delivery tick
    off = np.array([clock.radar_capture_time(j) - clock.delivery_time(j) for j in range(n)])
    assert np.all(np.abs(off) <= 0.04 + 1e-12)


def test_13_hz_pattern_one_or_two_periods_repeating_every_ten_frames():
    clock = Clock(TimingConfig(radar_rate_hz=13.0), 0, 0)
    k = np.array([clock.radar_scan(j) for j in range(61)])
    steps = np.diff(k)
    assert set(steps.tolist()) == {1, 2}  # 77 ms or 154 ms between delivered scans
    # 13 scans per 10 frames: the step pattern repeats every 10 frames and sums to 13
    assert steps[:10].sum() == 13
    np.testing.assert_array_equal(steps[:50], np.tile(steps[:10], 5))
    off = np.array([clock.radar_capture_time(j) - clock.delivery_time(j) for j in range(61)])
    assert np.max(np.abs(off)) == pytest.approx(1 / 26, abs=1e-12)  # ties at half a period


def test_default_75_ms_cycle_repeats_every_three_frames():
    """40 / 3 Hz against 10 Hz: 4 captures per 3 ticks, scans 75 / 150 / 75 ms apart; the ticks lie
    0, 25 and 25 ms from their captures."""
    clock = Clock(TimingConfig(), 0, 0)
    assert TimingConfig().radar_rate_hz == pytest.approx(13.3333333333333)
    k = np.array([clock.radar_scan(j) for j in range(31)])
    steps = np.diff(k)
    np.testing.assert_array_equal(steps[:3], [1, 2, 1])
    np.testing.assert_array_equal(steps[:30], np.tile(steps[:3], 10))
    np.testing.assert_allclose(clock.capture_intervals(30)[:3], [0.075, 0.15, 0.075], atol=1e-12)
    off = np.array([clock.radar_capture_time(j) - clock.delivery_time(j) for j in range(31)])
    assert np.max(np.abs(off)) == pytest.approx(0.025, abs=1e-12)
    assert worst_case_offset(40.0 / 3.0, 10.0) == pytest.approx(0.025, abs=1e-12)


def test_jitter_reproducible_by_random_access():
    cfg = TimingConfig(radar_rate_hz=13.0, radar_jitter_s=0.0005)
    a = Clock(cfg, seed=7, sequence=3)
    forward = [a.radar_capture_time(j) for j in range(200)]
    b = Clock(cfg, seed=7, sequence=3)
    backward = [b.radar_capture_time(j) for j in reversed(range(200))][::-1]
    assert forward == backward
    # the jitter of capture k is exactly the documented generator's first normal draw
    k = a.radar_scan(123)
    rng = np.random.default_rng(np.random.SeedSequence(7, spawn_key=(3, 5, k)))
    assert a.capture_time(k) == pytest.approx(k / 13.0 + rng.normal(0, 0.0005), abs=1e-15)
    # jitter is real, and differs across sequences
    c = Clock(cfg, seed=7, sequence=4)
    nominal = np.array([a.radar_scan(j) / 13.0 for j in range(200)])
    jit = np.array(forward) - nominal
    # sample std of 200 normal draws (the frames' scans are distinct): within 4 standard errors
    # (sigma / sqrt(2 n)) of 0.0005 s
    assert abs(np.std(jit) - 0.0005) < 4 * 0.0005 / np.sqrt(400)
    assert forward != [c.radar_capture_time(j) for j in range(200)]


def test_pose_timing_models():
    j = 7
    base = dict(radar_phase_s=0.01)
    d = Clock(TimingConfig(**base), 0, 0)
    assert d.pose_time(j) == d.delivery_time(j)
    r = Clock(TimingConfig(pose_timing="radar", **base), 0, 0)
    assert r.pose_time(j) == r.radar_capture_time(j)
    o = Clock(TimingConfig(pose_timing="odometry", odometry_rate_hz=30.0, odometry_phase_s=0.012,
                           odometry_reference="radar", **base), 0, 0)
    t_ref = o.radar_capture_time(j)
    grid = 0.012 + np.arange(-100, 200) / 30.0
    assert o.pose_time(j) == pytest.approx(grid[np.argmin(np.abs(grid - t_ref))], abs=1e-12)
    e = Clock(TimingConfig(lidar_timestamp_error_s=0.013), 0, 0)
    assert e.lidar_time(j) - e.delivery_time(j) == pytest.approx(0.013)
    assert e.radar_timestamp(j) is None
    assert Clock(TimingConfig(expose_radar_timestamp=True), 0, 0).radar_timestamp(j) == e.radar_capture_time(j)


def test_invalid_configs_raise_clear_errors():
    with pytest.raises(ValueError, match="positive"):
        Clock(TimingConfig(radar_rate_hz=0.0))
    with pytest.raises(ValueError, match="pose_timing"):
        Clock(TimingConfig(pose_timing="gps"))
    # 5 Hz radar, 10 Hz lidar: every other tick is 0.1 s from a capture
    with pytest.raises(ValueError, match=r"tolerance_s >= 0\.1"):
        Clock(TimingConfig(radar_rate_hz=5.0))
    with pytest.raises(ValueError, match="tolerance_s"):
        Clock(TimingConfig(radar_rate_hz=13.0, tolerance_s=0.03))
    with pytest.raises(ValueError, match="tolerance_s"):
        Clock(TimingConfig(tolerance_s=0.02))  # the default 75 ms cycle puts ticks 25 ms off
    assert worst_case_offset(13.0, 10.0) == pytest.approx(1 / 26)
    # 20 Hz radar with phase 0 aligns with every tick
    assert worst_case_offset(20.0, 10.0) == pytest.approx(0.0, abs=1e-12)


def test_jitter_beyond_tolerance_raises():
    # tolerance just above the jitter-free worst case: some jittered frame must miss it
    cfg = TimingConfig(radar_rate_hz=13.0, radar_jitter_s=0.004, tolerance_s=1 / 26 + 1e-6)
    clock = Clock(cfg, seed=0, sequence=0)
    with pytest.raises(NoRadarScanError, match="beyond tolerance"):
        for j in range(2000):
            clock.radar_scan(j)


def test_lidar_jitter_moves_the_sweep_not_the_stamp_and_poses_can_follow_the_sweep():
    cfg = TimingConfig(lidar_jitter_s=0.01, pose_timing="lidar")
    a, b = Clock(cfg, seed=3, sequence=1), Clock(cfg, seed=3, sequence=1)
    offsets = np.array([a.lidar_time(j) - a.delivery_time(j) for j in range(400)])
    assert [a.delivery_time(j) for j in range(5)] == [j / 10.0 for j in range(5)]  # stamps stay on the grid
    # sample std of 400 normal draws: within 4 standard errors (sigma / sqrt(2 n)) of 0.01 s
    assert abs(offsets.std() - 0.01) < 4 * 0.01 / np.sqrt(800)
    assert abs(offsets.mean()) < 4 * 0.01 / np.sqrt(400)
    assert b.lidar_time(77) == a.lidar_time(77)  # random access reproduces the frame's draw
    assert a.pose_time(5) == a.lidar_time(5)
    with pytest.raises(ValueError, match="lidar_jitter_s"):
        Clock(TimingConfig(lidar_jitter_s=0.05))
