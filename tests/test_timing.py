"""Capture / delivery timing against an independent exact-fraction derivation."""
import math
from fractions import Fraction

import numpy as np
import pytest

from radsim.config import ConfigError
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
    assert set(steps.tolist()) == {1, 2}  # one or two radar periods between delivered scans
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


# ------------------------------------------------------------------------------------------------
# The delivered schedule, exactly: capture_j = k_j / r with k_j the nearest capture, ties earlier
# ------------------------------------------------------------------------------------------------
def nearest_k(j: int, r: Fraction, f: Fraction, phase: Fraction = Fraction(0)) -> int:
    """``round(r j / f)`` with ties to the earlier capture (``radsim.sensors.timing``): the capture
    grid position of tick ``j / f`` is ``x = (j / f - phase) r``; its nearest integer is
    ``ceil(x - 1/2)``, which sends x = n + 1/2 down to n."""
    x = (Fraction(j) / f - phase) * r
    return math.ceil(x - Fraction(1, 2))


def _rates(cfg: TimingConfig) -> tuple[Fraction, Fraction]:
    # the rates as the decimals they were written as (13.0, 13.33, 10.0): the intended rationals
    return Fraction(repr(cfg.radar_rate_hz)), Fraction(repr(cfg.lidar_rate_hz))


def test_default_schedule_is_the_nearest_capture_with_ties_to_the_earlier():
    cfg = TimingConfig()
    r, f = _rates(cfg)
    assert 1 < r / f < 2  # VoD: the radar is faster than the lidar but not twice as fast
    clock = Clock(cfg, seed=0, sequence=0)
    n = 400
    k = np.array([nearest_k(j, r, f) for j in range(n)])
    assert [clock.radar_scan(j) for j in range(n)] == k.tolist()
    # phase 0, no jitter: the capture time is k / r in float64, bit for bit
    assert [clock.radar_capture_time(j) for j in range(n)] == [int(kj) / cfg.radar_rate_hz for kj in k]
    # one or two radar periods between delivered scans, both occurring; r / f scans per frame on average
    steps = np.diff(k)
    assert set(steps.tolist()) == {1, 2}
    gaps = clock.capture_intervals(n)
    np.testing.assert_allclose(gaps, steps / cfg.radar_rate_hz, rtol=0, atol=1e-12)
    assert set(np.round(gaps * cfg.radar_rate_hz, 9).tolist()) == {1.0, 2.0}
    assert abs((k[-1] - k[0]) - float(r / f) * (n - 1)) <= 1  # no drift of the grid
    # where r j / f is exactly half-way (13 Hz: j = 5, 15, ...) the earlier capture wins
    for j in range(n):
        x = Fraction(j) / f * r
        if x.denominator == 2:
            assert clock.radar_scan(j) == x.numerator // 2


def test_simulator_frames_carry_the_clock_schedule():
    """What a frame reports: delivered at j / f (the lidar stamp), radar captured at k_j / r, the
    radar's own stamp hidden (VoD). A simulator that captured at 10 Hz would report j / 10."""
    from radsim import Simulator

    sim = Simulator("straight", seed=0, frames=20, lidar=False, radar="ideal", odometry="none")
    cfg = sim.timing
    assert cfg.to_dict() == TimingConfig().to_dict()
    r, f = _rates(cfg)
    for j in range(20):
        frame = sim.frame(j)
        assert frame.timestamp == j / cfg.lidar_rate_hz
        assert frame.truth.radar_capture_time == nearest_k(j, r, f) / cfg.radar_rate_hz
        assert frame.observation.radar_timestamp is None


@pytest.mark.parametrize("phase_ns, later_wins", [(-0.25, False), (0.25, False), (-0.75, True), (0.75, False)])
def test_a_tie_is_one_nanosecond_wide(phase_ns, later_wins):
    # 13 / 10 Hz, frame 5 (t = 0.5 s) lies half-way between captures 6 and 7 (6.5 / 13 s). A phase p
    # moves both: capture 7 is then nearer by -2p. Within 1e-9 s that is still a tie (the earlier,
    # already complete scan); the later one wins only when nearer by more (p = -0.75 ns: 1.5 ns).
    clock = Clock(TimingConfig(radar_rate_hz=13.0, radar_phase_s=phase_ns * 1e-9), 0, 0)
    assert clock.radar_scan(5) == (7 if later_wins else 6)


def test_scan_search_finds_the_nearest_capture_under_jitter():
    # The nearest jittered capture is found among all captures: compare with a brute-force search
    # over +-6 periods, for the largest jitter allowed (sigma a quarter period; the tolerance is
    # opened wide so that the Gaussian tails do not raise).
    cfg = TimingConfig(radar_rate_hz=13.0, radar_jitter_s=0.25 / 13.0, tolerance_s=0.5)
    clock = Clock(cfg, seed=4, sequence=1)
    for j in range(300):
        t = clock.delivery_time(j)
        ks = np.arange(int(t * 13) - 6, int(t * 13) + 7)
        d = np.abs(np.array([clock.capture_time(k) for k in ks]) - t)
        assert clock.radar_scan(j) == ks[np.argmin(d)]


# ------------------------------------------------------------------------------------------------
# worst_case_offset against the schedule itself
# ------------------------------------------------------------------------------------------------
@pytest.mark.parametrize("radar_hz, lidar_hz, phase", [
    (Fraction(13), Fraction(10), Fraction(0)),
    (Fraction(13), Fraction(10), Fraction(1, 100)),
    (Fraction(13), Fraction(10), Fraction(87, 1300)),   # phase x rate = 0.87: the worst tick wraps around
    (Fraction(13), Fraction(10), Fraction(-3, 100)),
    (Fraction(27, 2), Fraction(10), Fraction(7, 1000)),
    (Fraction(33, 10), Fraction(5, 2), Fraction(0)),    # phase 1 s would not be a whole number of periods
])
def test_worst_case_offset_is_the_largest_offset_of_the_schedule(radar_hz, lidar_hz, phase):
    # the offsets repeat with the period of r / f = a / b (b ticks): b frames hold every one of them
    b = (radar_hz / lidar_hz).denominator
    worst = max(abs(Fraction(j) / lidar_hz - (phase + nearest_k(j, radar_hz, lidar_hz, phase) / radar_hz))
                for j in range(2 * b))
    got = worst_case_offset(float(radar_hz), float(lidar_hz), float(phase))
    assert got == pytest.approx(float(worst), rel=0, abs=1e-12)
    if phase == 0:  # phase defaults to 0
        assert worst_case_offset(float(radar_hz), float(lidar_hz)) == got


def test_worst_case_offset_of_an_incommensurable_rate_is_half_a_period():
    # sqrt(2) x 10 Hz against 10 Hz: the ticks visit every phase of the capture grid
    r = 10 * np.sqrt(2)
    assert worst_case_offset(r, 10.0) == 0.5 / r
    # so is a rate 1e-11 off a simple ratio: over enough frames the ticks drift through every phase
    assert worst_case_offset(13.0 * (1 + 1e-11), 10.0) == 0.5 / (13.0 * (1 + 1e-11))


# ------------------------------------------------------------------------------------------------
# configuration errors name the field; boundaries are where the docs put them
# ------------------------------------------------------------------------------------------------
@pytest.mark.parametrize("field, value", [
    ("radar_rate_hz", -1.0), ("lidar_rate_hz", 0.0), ("odometry_rate_hz", float("nan")),
    ("radar_phase_s", float("nan")), ("lidar_timestamp_error_s", float("inf")), ("odometry_phase_s", float("nan")),
    ("radar_jitter_s", -1e-3), ("radar_jitter_s", float("nan")), ("lidar_jitter_s", -1e-3),
    ("pose_timing", "gps"), ("odometry_reference", "wheel"), ("expose_radar_timestamp", "yes"),
    ("tolerance_s", float("nan")),
])
def test_each_bad_field_is_named(field, value):
    with pytest.raises(ConfigError) as e:
        TimingConfig(**{field: value})
    assert e.value.key == field


def test_rates_below_one_hz_are_valid():
    # "a positive finite rate": nothing special happens at 1 Hz
    assert Clock(TimingConfig(odometry_rate_hz=0.5, pose_timing="odometry")).pose_time(3) == 0.0  # 0.3 s -> 0 s


def test_jitter_limits_are_a_quarter_period_inclusive():
    r, f = 13.0, 10.0
    tol = 0.5 / r + 0.25 / r  # room for the jitter: not the limit under test
    TimingConfig(radar_rate_hz=r, radar_jitter_s=0.25 / r, tolerance_s=tol)
    with pytest.raises(ConfigError, match="radar_jitter_s"):
        TimingConfig(radar_rate_hz=r, radar_jitter_s=0.25 / r * (1 + 1e-9), tolerance_s=tol)
    TimingConfig(lidar_jitter_s=0.25 / f)
    with pytest.raises(ConfigError, match="lidar_jitter_s"):
        TimingConfig(lidar_jitter_s=0.25 / f * (1 + 1e-9))


def test_tolerance_must_reach_the_worst_case_offset_up_to_rounding():
    worst = worst_case_offset(13.0, 10.0)  # 1 / 26 s
    TimingConfig(radar_rate_hz=13.0, tolerance_s=worst)
    TimingConfig(radar_rate_hz=13.0, tolerance_s=worst - 0.5e-12)  # float rounding of the worst case is forgiven
    with pytest.raises(ConfigError, match="tolerance_s"):
        TimingConfig(radar_rate_hz=13.0, tolerance_s=worst - 1e-9)
    # and a tolerance exactly at the worst case admits every frame, the half-way ties included
    clock = Clock(TimingConfig(radar_rate_hz=13.0, tolerance_s=worst), 0, 0)
    assert [clock.radar_scan(j) for j in range(40)] == [nearest_k(j, Fraction(13), Fraction(10)) for j in range(40)]


def test_default_tolerance_is_vods_40_ms():
    # VoD attaches the nearest radar scan within 0.04 s. A 12.5 Hz radar leaves ticks exactly half
    # its 80 ms period (40 ms) from a capture: that fits; an 11 Hz radar leaves 45.5 ms: it does not.
    assert worst_case_offset(12.5, 10.0) == pytest.approx(0.04, abs=1e-15)
    Clock(TimingConfig(radar_rate_hz=12.5))
    with pytest.raises(ConfigError, match="tolerance_s"):
        TimingConfig(radar_rate_hz=11.0)


def test_clock_validates_again_and_refuses_negative_seeds():
    cfg = TimingConfig()
    cfg.radar_rate_hz = -13.0  # assigned after construction
    with pytest.raises(ConfigError, match="radar_rate_hz"):
        Clock(cfg)
    with pytest.raises(ValueError, match="seed"):
        Clock(TimingConfig(), seed=-1, sequence=0)
    with pytest.raises(ValueError, match="sequence"):
        Clock(TimingConfig(), seed=0, sequence=-1)


@pytest.mark.parametrize("j", [-1, 1.5, -0.5])
def test_frame_index_must_be_a_non_negative_integer(j):
    clock = Clock()
    with pytest.raises(ValueError, match="frame index"):
        clock.delivery_time(j)
    with pytest.raises(ValueError, match="frame index"):
        clock.radar_scan(j)


# ------------------------------------------------------------------------------------------------
# random streams: exactly the documented generators (the dataset bytes depend on them)
# ------------------------------------------------------------------------------------------------
def _first_normal(seed, key, sigma):
    return np.random.default_rng(np.random.SeedSequence(seed, spawn_key=key)).normal(0.0, sigma)


def test_capture_jitter_streams_for_scan_zero_and_negative_scans():
    sigma = 0.001
    # phase 70 ms > half a period: frame 0 (t = 0) takes scan -1, captured at 70 - 76.9 ms
    cfg = TimingConfig(radar_rate_hz=13.0, radar_phase_s=0.07, radar_jitter_s=sigma)
    clock = Clock(cfg, seed=9, sequence=2)
    assert clock.radar_scan(0) == -1
    assert clock.capture_time(-1) == 0.07 - 1 / 13.0 + _first_normal(9, (2, 5, 0, 1), sigma)
    assert clock.capture_time(-4) == 0.07 - 4 / 13.0 + _first_normal(9, (2, 5, 0, 4), sigma)
    assert clock.capture_time(0) == 0.07 + _first_normal(9, (2, 5, 0), sigma)
    assert clock.capture_time(3) == 0.07 + 3 / 13.0 + _first_normal(9, (2, 5, 3), sigma)
    # the defaults are seed 0, sequence 0
    assert Clock(cfg).capture_time(5) == Clock(cfg, seed=0, sequence=0).capture_time(5)
    assert Clock(cfg).capture_time(5) == 0.07 + 5 / 13.0 + _first_normal(0, (0, 5, 5), sigma)


def test_lidar_jitter_stream():
    cfg = TimingConfig(lidar_jitter_s=0.002, lidar_timestamp_error_s=0.001)
    clock = Clock(cfg, seed=3, sequence=1)
    for j in (0, 7, 123):
        assert clock.lidar_time(j) == j / 10.0 + 0.001 + _first_normal(3, (1, 5, 2, j), 0.002)


# ------------------------------------------------------------------------------------------------
# odometry sampling: the nearest sample of the 100 Hz grid, ties to the earlier
# ------------------------------------------------------------------------------------------------
def test_odometry_sample_nearest_with_ties_to_the_earlier():
    # default 100 Hz; phase 5 ms puts every delivery tick j / 10 exactly half-way between samples
    # 0.005 + (10 j - 1) / 100 and 0.005 + 10 j / 100: the earlier one is taken
    clock = Clock(TimingConfig(pose_timing="odometry", odometry_phase_s=0.005), 0, 0)
    for j in (1, 2, 7):
        assert clock.pose_time(j) == pytest.approx(j / 10 - 0.005, abs=1e-12)
    # phase 3 ms: the nearest sample to j / 10 is 3 ms after it (not 7 ms before)
    clock = Clock(TimingConfig(pose_timing="odometry", odometry_phase_s=0.003), 0, 0)
    for j in (1, 2, 7):
        assert clock.pose_time(j) == pytest.approx(j / 10 + 0.003, abs=1e-12)
    # referenced to the radar capture (frame 1: captured at 1 / 13 = 76.9 ms -> sample 73 ms, 3.9 ms
    # before it, not 83 ms, 6.1 ms after)
    clock = Clock(TimingConfig(radar_rate_hz=13.0, pose_timing="odometry", odometry_phase_s=0.003,
                               odometry_reference="radar"), 0, 0)
    assert clock.pose_time(1) == pytest.approx(0.073, abs=1e-12)
    clock = Clock(TimingConfig(pose_timing="odometry", lidar_timestamp_error_s=0.0123, odometry_reference="lidar"), 0, 0)
    assert clock.pose_time(2) == pytest.approx(0.21, abs=1e-12)  # 212.3 ms -> 210 ms


def test_jitter_is_drawn_whatever_its_size_and_scan_counters_may_be_whole_floats():
    # a slow radar allows a large jitter (1 s at 0.2 Hz is under a quarter of its 5 s period)
    cfg = TimingConfig(radar_rate_hz=0.2, lidar_rate_hz=0.1, radar_jitter_s=1.0, tolerance_s=30.0)
    clock = Clock(cfg, seed=1, sequence=0)
    assert clock.capture_time(3) == 3 / 0.2 + _first_normal(1, (0, 5, 3), 1.0)
    assert clock.capture_time(3.0) == clock.capture_time(np.int64(3)) == clock.capture_time(3)
