"""Radar detection model: exact behaviour of ``ideal`` and the statistics of every phenomenon.

Returns are built by hand. Statistical tests draw many seeded scans and compare against the
model's formulas with tolerances derived from the sampling distributions (binomial, chi-square,
Poisson); each is set at a ~1e-4 false-failure level or lower and is deterministic for its seed.
"""
from __future__ import annotations

import math
from dataclasses import replace

import numpy as np
import pytest
from scipy import stats

from radsim.frame import FALSE_ALARM, GHOST, STATIC
from radsim.geometry import T_from_xyz_rpy, apply_T, inv_T, rotate
from radsim.config import ConfigError
from radsim.sensors.radar import (MaterialRCS, RadarConfig, RadarDetections, RadarModel, default_materials,
                                  required_snr_db, swerling1_pd)
from radsim.sensors.returns import Material, RadarReturns, ReflectingPlane

DEG = math.pi / 180


def make_returns(xyz, v_r=0.0, instance=STATIC, material=Material.METAL, cos_inc=0.5, micro=0.0,
                 az_step=0.2 * DEG, el_step=0.2 * DEG, object_index=None, cls="") -> RadarReturns:
    xyz = np.atleast_2d(np.asarray(xyz, dtype=float)).reshape(-1, 3)
    n = len(xyz)

    def col(v, dtype=float):
        return np.broadcast_to(np.asarray(v, dtype=dtype), (n,)).copy()

    instance = col(instance, np.int64)
    obj = np.arange(n) if object_index is None else col(object_index, np.int64)
    u = xyz / np.maximum(np.linalg.norm(xyz, axis=1, keepdims=True), 1e-12)
    return RadarReturns(xyz=xyz, v_r=col(v_r), instance=instance, object_index=obj, material=col(material, np.int64),
                        cos_incidence=col(cos_inc), normal=-u, body_xyz=xyz + 100.0, cls=np.full(n, cls),
                        micro_v_r=col(micro), ray_az_step=az_step, ray_el_step=el_step)


def sph(r, az_deg, el_deg):
    r, az, el = np.broadcast_arrays(np.asarray(r, float), np.asarray(az_deg, float) * DEG,
                                    np.asarray(el_deg, float) * DEG)
    return np.stack([r * np.cos(el) * np.cos(az), r * np.cos(el) * np.sin(az), r * np.sin(el)], axis=-1)


def clean(**kw) -> RadarConfig:
    """vod with the clutter (and the CFAR that reacts to it) switched off, for isolating one phenomenon.

    The sensitivity and the metal RCS density are pinned here so that re-tuning the ``vod`` preset
    does not move the SNR ranges these tests are built to span.
    """
    mats = default_materials()
    mats[Material.METAL] = MaterialRCS(-4.0, 1.0, 12.0, 10.0)
    base = dict(has_false_alarms=False, has_ghosts=False, max_reports=None, has_micro_doppler=False,
                has_antenna_pattern=False, has_cfar=False, has_near_range_noise=False, max_angles_per_rd_cell=None,
                range_ref_m=60.0, materials=mats)
    base.update(kw)
    return RadarConfig(**base)


# --- presets and exactness -----------------------------------------------------------------------
def test_presets():
    assert RadarConfig.presets() == ("vod", "ideal")
    assert RadarConfig.preset("vod") == RadarConfig()
    with pytest.raises(ConfigError, match="vod, ideal"):
        RadarConfig.preset("carla")
    with pytest.raises(ConfigError, match=r"^range_res_m: must be > 0"):
        RadarConfig(range_res_m=0.0)


def test_config_round_trips_with_the_materials_by_name():
    import json

    cfg = RadarConfig.preset("vod", az_fov_deg=30.0)
    d = json.loads(json.dumps(cfg.to_dict()))  # what a spec file or radsim.json holds
    assert list(d["materials"]) == list(Material.NAMES)
    assert RadarConfig.from_dict(d) == cfg
    # a materials table names only what it changes (by name or code); the rest keep the defaults
    part = RadarConfig.from_dict({"preset": "ideal", "materials": {"road": {"diffuse_db": -30.0}, 4: {"diffuse_db": -5.0}}})
    assert part.materials[Material.ROAD] == MaterialRCS(-30.0)
    assert part.materials[Material.METAL] == MaterialRCS(-5.0)
    assert part.materials[Material.GLASS] == default_materials()[Material.GLASS]
    assert not part.has_noise  # the preset's fields
    for bad, match in (({"materials": {"wood": {"diffuse_db": 0.0}}}, r"^radar\.materials\.wood: unknown material"),
                       ({"materials": {"road": {"diffuse_exponent": 1.0}}}, r"^radar\.materials\.road\.diffuse_db: required"),
                       ({"materials": {"glass": {"diffuse_db": 0.0, "specular_width_deg": 0.0}}},
                        r"^radar\.materials\.glass\.specular_width_deg: must be > 0"),
                       ({"el_fov_deg": 95.0}, r"^radar\.el_fov_deg: must be < 90"),
                       ({"fov": 3}, r"^radar\.fov: unknown key")):
        with pytest.raises(ConfigError, match=match):
            RadarConfig.from_dict(bad, "radar")


def test_model_and_simulator_take_a_dict():
    from radsim import Simulator

    assert RadarModel({"preset": "vod", "az_fov_deg": 30.0}).config == RadarConfig(az_fov_deg=30.0)
    sim = Simulator("straight", seed=0, frames=2, lidar=False, radar={"preset": "ideal", "has_noise": True})
    assert sim.radar_model.config == RadarConfig.preset("ideal", has_noise=True)
    with pytest.raises(ConfigError, match=r"^radar: must be a preset name \(vod, ideal\)"):
        Simulator("straight", seed=0, frames=2, lidar=False, radar=3)
    # one field-of-view source: the ray fan covers the radar's FoV
    narrow = Simulator("straight", seed=0, frames=2, lidar=False, radar={"az_fov_deg": 30.0, "el_fov_deg": 8.0})
    d = narrow._radar_dirs
    assert np.degrees(np.abs(np.arctan2(d[:, 1], d[:, 0]))).max() == pytest.approx(30.0)
    assert np.degrees(np.abs(np.arcsin(d[:, 2]))).max() == pytest.approx(8.0)
    with pytest.raises(ConfigError, match=r"^radar_rays\.az_fov_deg: unknown key"):
        Simulator("straight", seed=0, frames=2, lidar=False, radar_rays={"az_fov_deg": 30.0})


def test_ideal_every_return_is_exactly_one_detection():
    rng = np.random.default_rng(0)
    n = 3000
    xyz = sph(rng.uniform(0.5, 150, n), rng.uniform(-80, 80, n), rng.uniform(-20, 20, n))
    ret = make_returns(xyz, v_r=rng.uniform(-60, 60, n), instance=rng.integers(-1, 20, n),
                       material=rng.integers(0, 8, n), cos_inc=rng.uniform(0, 1, n), micro=rng.normal(0, 1, n))
    det = RadarModel("ideal").detect(ret, np.random.default_rng(1))
    assert len(det) == n
    np.testing.assert_array_equal(det.xyz, ret.xyz)
    np.testing.assert_array_equal(det.true_xyz, ret.xyz)
    np.testing.assert_array_equal(det.body_xyz, ret.body_xyz)
    np.testing.assert_array_equal(det.v_r, ret.v_r)  # no aliasing, no micro-Doppler in ideal
    np.testing.assert_array_equal(det.instance, ret.instance)
    np.testing.assert_array_equal(det.object_index, ret.object_index)
    # the reported RCS is the return's own RCS
    np.testing.assert_allclose(10 ** (det.rcs_dbsm / 10), RadarModel("ideal").ray_rcs(ret), rtol=1e-9)


def test_reproducible_from_the_generator():
    rng = np.random.default_rng(5)
    xyz = sph(rng.uniform(3, 60, 2000), rng.uniform(-55, 55, 2000), rng.uniform(-10, 10, 2000))
    ret = make_returns(xyz, v_r=rng.uniform(-5, 5, 2000))
    m = RadarModel("vod")
    a, b = m.detect(ret, np.random.default_rng(9)), m.detect(ret, np.random.default_rng(9))
    for f in ("xyz", "v_r", "rcs_dbsm", "instance"):
        np.testing.assert_array_equal(getattr(a, f), getattr(b, f))


# --- RCS and the radar equation -------------------------------------------------------------------
def test_object_rcs_does_not_depend_on_ray_density():
    """A plate at 20 m seen over 6 x 3 deg: the summed RCS is the same for a coarse and a fine ray grid."""
    model = RadarModel("vod")
    totals = []
    for step in (0.5, 0.1):
        az = -3.0 + step * (np.arange(round(6.0 / step)) + 0.5)
        el = -1.5 + step * (np.arange(round(3.0 / step)) + 0.5)
        A, E = np.meshgrid(az * DEG, el * DEG, indexing="ij")
        d = np.stack([np.cos(E) * np.cos(A), np.cos(E) * np.sin(A), np.sin(E)], -1).reshape(-1, 3)
        xyz = d * (20.0 / d[:, :1])  # plate x = 20 m, facing the radar
        ret = make_returns(xyz, cos_inc=d[:, 0], az_step=step * DEG, el_step=step * DEG)
        totals.append(model.ray_rcs(ret).sum())
    assert totals[0] == pytest.approx(totals[1], rel=0.02)


def test_loop_gain_gives_reference_pd():
    m = RadarModel("vod")
    c = m.config
    snr = 10 ** (m.expected_snr_db(c.rcs_ref_dbsm, c.range_ref_m) / 10)
    assert m.detection_probability(snr) == pytest.approx(c.pd_ref, abs=1e-12)
    # -12 dB per doubling of range
    assert m.expected_snr_db(0.0, 2 * c.range_ref_m) - m.expected_snr_db(0.0, c.range_ref_m) == \
        pytest.approx(-40 * math.log10(2))
    m0 = RadarModel(RadarConfig(swerling=0))
    snr0 = 10 ** (m0.expected_snr_db(c.rcs_ref_dbsm, c.range_ref_m) / 10)
    assert m0.detection_probability(snr0) == pytest.approx(c.pd_ref, abs=1e-9)
    assert required_snr_db(0.9, 1e-6) == pytest.approx(10 * math.log10(math.log(1e-6) / math.log(0.9) - 1))


def test_detection_probability_follows_swerling1():
    """Isolated returns over a range of SNRs: detection counts are binomial with p = Pfa^(1/(1+SNR))."""
    cfg = clean(has_noise=False)
    m = RadarModel(cfg)
    r = np.geomspace(3, 99, 60)
    ret = make_returns(sph(r, 0.0, 0.0), instance=np.arange(60), cos_inc=0.4, az_step=0.35 * DEG, el_step=0.35 * DEG)
    snr = m.loop_gain * m.ray_rcs(ret) / r ** 4
    p = swerling1_pd(snr, cfg.false_alarm_rate)
    assert p.min() < 0.2 and p.max() > 0.95  # the test spans the whole curve
    trials = 400
    rng = np.random.default_rng(11)
    hits = np.zeros(60)
    for _ in range(trials):
        det = m.detect(ret, rng)
        hits[det.instance] += 1
    # chi-square over the 60 independent binomials (variance floor keeps p ~ 1 cells finite)
    z2 = (hits - trials * p) ** 2 / np.maximum(trials * p * (1 - p), 1.0)
    assert z2.sum() < stats.chi2.ppf(1 - 1e-4, 60)
    # and the overall count within 4 sigma
    assert abs(hits.sum() - trials * p.sum()) < 4 * math.sqrt(trials * np.sum(p * (1 - p)))


# --- antenna pattern, reported RCS, near-range noise -------------------------------------------------
def test_antenna_gain_is_3_db_down_one_way_at_half_a_beamwidth():
    """Gaussian element beams: one-way -3 dB at half the -3 dB width, so two-way -6 dB (x 1/4 to
    within the 2 x 10 log10(2) = 6.02 dB of a half-power point); separable in azimuth and elevation."""
    from radsim.sensors.radar.antenna import AntennaPattern

    cfg = RadarConfig(az_beamwidth_deg=40.0, el_beamwidth_deg=14.0)
    ant = AntennaPattern(cfg)
    half = 0.5 * DEG
    assert ant.gain(20.0 * DEG, 0.0) == pytest.approx(0.25, rel=1e-12)
    assert ant.gain(0.0, -7.0 * DEG) == pytest.approx(0.25, rel=1e-12)
    assert ant.gain(20.0 * DEG, 7.0 * DEG) == pytest.approx(0.25 ** 2, rel=1e-12)
    assert ant.gain(0.0, 0.0) == 1.0
    np.testing.assert_array_equal(ant.gain_db([0.1, 0.2], [0.0, 0.1]), ant.gain_db(np.array([0.1, 0.2]),
                                                                                     np.array([0.0, 0.1])))
    np.testing.assert_array_equal(ant.gain([0.1, 0.2], [0.0, 0.1]), ant.gain(np.array([0.1, 0.2]), np.array([0.0, 0.1])))
    az = np.linspace(-60, 60, 13) * DEG
    np.testing.assert_allclose(ant.gain_db(az, 3 * half), 10 * np.log10(ant.gain(az, 3 * half)), atol=1e-9)
    # in the direction of points, the same gain
    xyz = sph(np.full(13, 30.0), az / DEG, 1.5)
    np.testing.assert_allclose(ant.gain_at(*xyz.T, np.full(13, 30.0)), ant.gain(az, 1.5 * DEG), rtol=1e-12)
    off = AntennaPattern(replace(cfg, has_antenna_pattern=False))
    assert np.all(off.gain(az, az) == 1.0)
    # off: 0 dB and gain 1 everywhere, in the shape of the query (az and el broadcast)
    assert off.gain_db(az[:, None], az[None, :3]).shape == (13, 3) and np.all(off.gain_db(az, 0.0) == 0.0)
    assert off.gain(az[:, None], az[None, :3]).shape == (13, 3)
    assert np.all(off.gain_at(*xyz.T, np.full(13, 30.0)) == 1.0) and off.gain_at(*xyz.T, np.full(13, 30.0)).shape == (13,)


def test_a_point_target_is_reported_at_its_rcs():
    """An isolated return off boresight (where the antenna loses 7.1 dB two-way): the radar reports
    ``(P - N) R^4 / (LoopGain G(az, el))`` with the gain compensated, so the mean reported RCS
    (linear) is the return's RCS: E[P - N] = SNR for the square-law power. Tolerance: 4.5 standard
    errors of the mean of an exponential (relative std 1) over the detected draws (Pd > 0.999 here)."""
    cfg = clean(has_noise=False, has_antenna_pattern=True, az_beamwidth_deg=40.0, el_beamwidth_deg=14.0)
    m = RadarModel(cfg)
    ret = make_returns(sph(6.0, 20.0, 3.0), cos_inc=1.0, az_step=DEG, el_step=DEG)
    sigma = m.ray_rcs(ret)[0]
    g_db = m.antenna.gain_db(20.0 * DEG, 3.0 * DEG)
    assert g_db == pytest.approx(-6.0206 - 24 * (3 / 14) ** 2 * 1.0034, abs=0.01)  # -7.1 dB
    snr = 10 ** (m.expected_snr_db(10 * np.log10(sigma), 6.0, 20.0 * DEG, 3.0 * DEG) / 10)
    assert m.detection_probability(snr) > 0.999
    rng = np.random.default_rng(21)
    reported = np.concatenate([m.detect(ret, rng).rcs_dbsm for _ in range(4000)])
    assert len(reported) > 3990
    mean = np.mean(10 ** (reported / 10))
    assert abs(mean / sigma - 1) < 4.5 / math.sqrt(len(reported))


def test_near_range_noise_floor_sets_the_detection_probability():
    """With the noise floor N(R) = 1 + (R_c / R)^m a Swerling-1 cell of expected SNR s is detected
    with P[(N + s) E > -ln(Pfa) N] = Pfa^(N / (N + s)); binomial counts at three ranges within
    4.5 sigma."""
    cfg = clean(has_noise=False, has_near_range_noise=True, near_noise_corner_m=20.0, near_noise_exponent=2.0)
    m = RadarModel(cfg)
    assert m.noise_floor(20.0) == pytest.approx(2.0) and m.noise_floor(5.0) == pytest.approx(17.0)
    r = np.array([4.0, 10.0, 40.0])
    ret = make_returns(sph(r, [0.0, 20.0, -20.0], 0.0), instance=np.arange(3), cos_inc=[0.9, 0.9, 1.0],
                       az_step=0.1 * DEG, el_step=0.1 * DEG)
    snr = m.loop_gain * m.ray_rcs(ret) / r ** 4
    noise = m.noise_floor(r)
    p = cfg.false_alarm_rate ** (noise / (noise + snr))
    assert p.min() < 0.5 < p.max()  # the floor matters here
    trials = 3000
    rng = np.random.default_rng(4)
    hits = np.zeros(3)
    for _ in range(trials):
        hits[m.detect(ret, rng).instance] += 1
    assert np.all(np.abs(hits - trials * p) <= 4.5 * np.sqrt(trials * p * (1 - p)) + 1)


# --- range extent of a footprint, CFAR ------------------------------------------------------------------
def test_footprint_extent_of_a_ray_on_road_wall_and_facing_plate():
    """L = (|n.e_az| d_az rho + |n.e_el| d_el R) / |n.u|: the road ahead gives R d_el / tan(grazing),
    a wall parallel to the drive R tan(theta) d_az cos(el), a plate facing the radar 0."""
    from radsim.sensors.radar.rcs import footprint_extent

    d_az, d_el = 0.5 * DEG, 1.0 * DEG
    el = -3.0 * DEG  # the road 14.3 m ahead of a radar 0.75 m up
    r = 0.75 / math.sin(-el)
    x, z = r * math.cos(el), r * math.sin(el)
    up = np.array([[0.0, 0.0, 1.0]])
    L = footprint_extent(up, np.array([x]), np.array([0.0]), np.array([z]), np.array([x]), np.array([r]), d_az, d_el)
    assert L[0] == pytest.approx(r * d_el / math.tan(-el), rel=1e-9)  # |dR/d(el)| = R / tan(grazing)
    # a wall at y = 6 m seen at 30 m: incidence theta from its normal, extent along azimuth only
    p = np.array([30.0 * math.cos(math.asin(6 / 30)), 6.0, 0.0])
    n = np.array([[0.0, -1.0, 0.0]])
    rr = np.linalg.norm(p)
    theta = math.acos(6 / rr)
    L = footprint_extent(n, *p[:, None], np.array([np.hypot(p[0], p[1])]), np.array([rr]), d_az, d_el)
    assert L[0] == pytest.approx(rr * math.tan(theta) * d_az, rel=1e-9)
    L = footprint_extent(np.array([[-1.0, 0.0, 0.0]]), np.array([20.0]), np.array([0.0]), np.array([0.0]),
                         np.array([20.0]), np.array([20.0]), d_az, d_el)
    assert L[0] == 0.0


def test_interference_map_sums_spread_power_exactly():
    """Window sums of the prefix-sum map against brute-force overlaps of every interval."""
    from radsim.sensors.radar.cfar import InterferenceMap

    rng = np.random.default_rng(7)
    n = 400
    beam = rng.integers(0, 5, n)
    mid = rng.uniform(0, 60, n)
    length = np.where(rng.random(n) < 0.3, 0.0, rng.uniform(0.05, 8.0, n))  # points and intervals
    power = rng.exponential(10.0, n)
    imap = InterferenceMap.build(beam, mid - length / 2, mid + length / 2, power, 0.22)
    qb = rng.integers(0, 6, 200)  # beam 5 holds nothing
    x0 = rng.uniform(-2, 60, 200)
    x1 = x0 + rng.uniform(0, 5, 200)
    got = imap.window(qb, x0, x1)
    lo, hi = mid - length / 2, mid + length / 2
    for i in range(200):
        same = beam == qb[i]
        pt = same & (hi - lo < InterferenceMap.POINT_FRACTION * 0.22)
        sp = same & ~pt
        want = power[pt & (mid > x0[i]) & (mid <= x1[i])].sum()
        ov = np.clip(np.minimum(hi[sp], x1[i]) - np.maximum(lo[sp], x0[i]), 0, None)
        want += (power[sp] * ov / (hi[sp] - lo[sp])).sum()
        assert got[i] == pytest.approx(want, rel=1e-9, abs=1e-9)
    # an empty or reversed window holds nothing
    assert np.all(imap.window(qb, x0, x0) == 0.0) and np.all(imap.window(qb, x1, x0) == 0.0)


def test_cfar_threshold_follows_the_interference_of_the_training_cells():
    """A target in one beam with a clutter patch in the same beam a few range cells away: its
    interference estimate is 1 + (the patch's power in the 2N training cells) / 2N, and it is
    detected with Pfa^(Z / (1 + SNR)) (Swerling 1, threshold -ln(Pfa) Z). Binomial within 4.5 sigma."""
    cfg = clean(has_noise=False, has_cfar=True, cfar_training_cells=8, cfar_guard_cells=2)
    m = RadarModel(cfg)
    res = cfg.range_res_m
    # the target at range bin 100 (22.0-22.22 m); clutter returns in bins 104..110 (training cells
    # are bins 103..110 on the near side of 100 + 2 guard + 8), same direction and Doppler
    r_t = 100.5 * res
    r_c = (np.arange(104, 111) + 0.5) * res
    xyz = sph(np.concatenate([[r_t], r_c]), 0.3, 0.3)
    ret = make_returns(xyz, instance=[5] + [STATIC] * 7, object_index=[0] + [1] * 7, cos_inc=[0.6] + [0.15] * 7,
                       az_step=DEG, el_step=DEG)
    w = m.loop_gain * m.ray_rcs(ret) / np.linalg.norm(xyz, axis=1) ** 4
    z_expected = 1.0 + w[1:].sum() / 16
    cells, _ = m.grid.merge(m._seen(ret), ret.body_xyz, m.loop_gain, None, None, False)
    target = np.flatnonzero(cells.instance == 5)[0]
    assert cells.interference[target] == pytest.approx(z_expected, rel=1e-9)
    # without the clutter the same target trains on noise alone
    alone = make_returns(xyz[:1], instance=5, cos_inc=0.6, az_step=DEG, el_step=DEG)
    cells0, _ = m.grid.merge(m._seen(alone), alone.body_xyz, m.loop_gain, None, None, False)
    assert cells0.interference[0] == 1.0
    snr = w[0]
    p = cfg.false_alarm_rate ** (z_expected / (1 + snr))
    p0 = cfg.false_alarm_rate ** (1 / (1 + snr))
    assert p < 0.5 < p0  # the clutter masks the target
    trials, rng = 2000, np.random.default_rng(9)
    hits = sum(int(np.any(m.detect(ret, rng).instance == 5)) for _ in range(trials))
    assert abs(hits - trials * p) <= 4.5 * math.sqrt(trials * p * (1 - p)) + 1


# --- measurement noise ----------------------------------------------------------------------------
def test_noise_std_per_dimension_follows_sigma_formula():
    cfg = clean(has_detection_loss=False, has_aliasing=False)
    m = RadarModel(cfg)
    r = np.repeat([6.0, 25.0, 70.0], 8)
    az = np.tile([-50.0, -30, -10, 0, 10, 20, 40, 55], 3)
    el = np.tile([-10.0, -4, 0, 3, 6, 9, 12, -12], 3)
    xyz = sph(r, az, el)
    n = len(xyz)
    ret = make_returns(xyz, v_r=np.linspace(-8, 8, n), instance=np.arange(n), cos_inc=0.3,
                       az_step=0.45 * DEG, el_step=0.45 * DEG)
    snr = m.loop_gain * m.ray_rcs(ret) / r ** 4
    assert 10 * np.log10(snr).min() < 8 and 10 * np.log10(snr).max() > 25  # resolution- and SNR-limited
    inv = 1 / np.sqrt(2 * snr)
    s_r = cfg.range_res_m * np.sqrt(inv ** 2 + cfg.range_bias_fraction ** 2)
    s_a = cfg.az_res_deg * DEG / np.cos(az * DEG) * np.sqrt(inv ** 2 + cfg.az_bias_fraction ** 2)
    s_e = cfg.el_res_deg * DEG / np.cos(el * DEG) * np.sqrt(inv ** 2 + cfg.el_bias_fraction ** 2)
    s_v = cfg.v_res_mps * np.sqrt(inv ** 2 + cfg.v_bias_fraction ** 2)
    rng = np.random.default_rng(3)
    trials = 300
    z = {k: [] for k in "raev"}
    for _ in range(trials):
        det = m.detect(ret, rng)
        i = det.instance
        rr = np.linalg.norm(det.xyz, axis=1)
        z["r"].append((rr - r[i]) / s_r[i])
        z["a"].append((np.arctan2(det.xyz[:, 1], det.xyz[:, 0]) - az[i] * DEG) / s_a[i])
        z["e"].append((np.arcsin(det.xyz[:, 2] / rr) - el[i] * DEG) / s_e[i])
        z["v"].append((det.v_r - ret.v_r[i]) / s_v[i])
    N = trials * n
    for k, v in z.items():
        v = np.concatenate(v)
        assert len(v) == N
        # normalised errors are N(0, 1): mean z^2 ~ chi2_N / N, mean z ~ N(0, 1/N)
        lo, hi = stats.chi2.ppf([1e-5, 1 - 1e-5], N) / N
        assert lo < np.mean(v ** 2) < hi, k
        assert abs(np.mean(v)) < 4.5 / math.sqrt(N), k
    # the four errors are independent draws: every pair uncorrelated (|r| < 4.5 / sqrt(N))
    r = np.corrcoef(np.stack([np.concatenate(z[k]) for k in "raev"]))[np.triu_indices(4, 1)]
    assert np.all(np.abs(r) < 4.5 / math.sqrt(N)), r
    # the measured Doppler folds into [-v_max, v_max) only when aliasing is on: 29.99 m/s plus noise
    # (sigma = 0.05 v_res = 0.012 m/s at this SNR) crosses +30 in ~20 % of the draws; without aliasing
    # 40 m/s stays 40 (within 1 m/s: ~80 sigma)
    for aliasing, v0 in ((True, 29.99), (False, 40.0)):
        mm = RadarModel(clean(has_detection_loss=False, has_aliasing=aliasing))
        ret1 = make_returns(sph(np.full(400, 20.0), np.linspace(-20, 20, 400), 0.0), v_r=v0, instance=np.arange(400))
        v = mm.detect(ret1, np.random.default_rng(8)).v_r
        if aliasing:
            assert np.all((v >= -cfg.v_max_mps) & (v < cfg.v_max_mps)) and np.any(v < 0)  # some folded to ~-30
        else:
            assert np.all(np.abs(v - 40.0) < 1.0)


def test_static_detections_match_sensor_velocity():
    """Static points seen from a moving radar: v_r = -u . v_sensor, within the Doppler noise model."""
    cfg = clean()
    m = RadarModel(cfg)
    rng = np.random.default_rng(8)
    n = 400
    xyz = sph(rng.uniform(3, 60, n), rng.uniform(-58, 58, n), rng.uniform(-12, 12, n))
    v_sensor = np.array([6.0, -0.8, 0.1])  # forward plus the lateral lever-arm term of a yaw rate
    u = xyz / np.linalg.norm(xyz, axis=1, keepdims=True)
    ret = make_returns(xyz, v_r=-u @ v_sensor, instance=STATIC, cos_inc=0.8, object_index=0)
    zs = []
    for _ in range(20):
        det = m.detect(ret, rng)
        assert len(det) > 100 and np.all(det.instance == STATIC)
        ut = det.true_xyz / np.linalg.norm(det.true_xyz, axis=1, keepdims=True)
        # exact for single returns; a cell merging several returns averages v_r over them (~1e-4 m/s here)
        np.testing.assert_allclose(det.true_v_r, -ut @ v_sensor, atol=1e-3)
        snr = 10 ** (m.expected_snr_db(10 * np.log10(np.maximum(_cell_rcs(m, ret, det), 1e-30)),
                                       np.linalg.norm(det.true_xyz, axis=1)) / 10)
        s_v = cfg.v_res_mps * np.sqrt(1 / (2 * snr) + cfg.v_bias_fraction ** 2)
        zs.append((det.v_r + ut @ v_sensor) / s_v)
    zs = np.concatenate(zs)
    lo, hi = stats.chi2.ppf([1e-5, 1 - 1e-5], len(zs)) / len(zs)
    assert lo < np.mean(zs ** 2) < hi
    # compensated with the measured direction: ~0 within a few tenths of a m/s
    assert np.median(np.abs(det.v_r + (det.xyz / np.linalg.norm(det.xyz, axis=1, keepdims=True)) @ v_sensor)) < 0.3


def _cell_rcs(m, ret, det):
    """Summed RCS of the returns that were merged into each detection (by shared cell membership)."""
    rcs = m.ray_rcs(ret)
    # returns merged into a detection are those nearest its true position (cells are small and sparse here)
    d = np.linalg.norm(ret.xyz[None, :, :] - det.true_xyz[:, None, :], axis=2)
    out = np.zeros(len(det))
    owner = np.argmin(d, axis=0)
    near = d[owner, np.arange(len(ret))] < 0.5
    np.add.at(out, owner[near], rcs[near])
    return out


# --- resolution cells -----------------------------------------------------------------------------
def test_returns_in_one_cell_merge_power_weighted():
    cfg = clean(has_noise=False, has_detection_loss=False)
    m = RadarModel(cfg)
    a, b = sph(20.03, 0.1, 0.1), sph(20.05, 0.3, 0.3)  # same range/az/el/Doppler cell
    ret = make_returns(np.stack([a, b]), instance=[3, 7], object_index=[0, 1], cos_inc=[1.0, 0.2])
    det = m.detect(ret, np.random.default_rng(0))
    assert len(det) == 1
    w = m.ray_rcs(ret) / np.linalg.norm(ret.xyz, axis=1) ** 4
    np.testing.assert_allclose(det.xyz[0], (w[:, None] * ret.xyz).sum(0) / w.sum(), rtol=1e-12)
    assert det.instance[0] == 3 and w[0] > w[1]  # the stronger object owns the detection
    np.testing.assert_allclose(det.true_xyz[0], a)
    assert det.n_returns[0] == 2
    # measured RCS = radar equation inverted at the merged position: sum(sigma_i / R_i^4) * R_cell^4
    # (exact up to rounding; within ~4 dR / R = 4e-3 of the plain RCS sum here)
    rcs = m.ray_rcs(ret)
    expected = (rcs / np.linalg.norm(ret.xyz, axis=1) ** 4).sum() * np.linalg.norm(det.xyz[0]) ** 4
    np.testing.assert_allclose(10 ** (det.rcs_dbsm[0] / 10), expected, rtol=1e-12)
    # a different Doppler separates them
    ret2 = make_returns(np.stack([a, b]), v_r=[0.0, 1.0], instance=[3, 7], object_index=[0, 1])
    assert len(m.detect(ret2, np.random.default_rng(0))) == 2


def test_azimuth_cells_widen_off_boresight():
    """A dense fan of returns over 12 deg at one range: it spans 12 cos(az0) / 1.2 azimuth cells."""
    cfg = clean(has_noise=False, has_detection_loss=False)
    m = RadarModel(cfg)
    counts = {}
    for az0 in (0.0, 45.0):
        az = az0 + np.linspace(-6, 6, 2401)
        ret = make_returns(sph(30.05, az, 0.5), cos_inc=0.5, object_index=0)
        counts[az0] = len(m.detect(ret, np.random.default_rng(0)))
        expected = (math.sin((az0 + 6) * DEG) - math.sin((az0 - 6) * DEG)) / (cfg.az_res_deg * DEG)
        assert abs(counts[az0] - expected) <= 1.0, (az0, counts[az0], expected)
    assert counts[45.0] < counts[0.0]


def test_angle_peaks_limited_per_range_doppler_cell():
    cfg = clean(has_noise=False, has_detection_loss=False, max_angles_per_rd_cell=2, angle_sidelobe_db=100)
    m = RadarModel(cfg)
    ret = make_returns(sph(30.05, np.linspace(-40, 40, 9), 0.0), cos_inc=np.linspace(0.1, 0.9, 9))
    det = m.detect(ret, np.random.default_rng(0))
    assert len(det) == 2
    strongest = np.argsort(-m.ray_rcs(ret))[:2]
    assert set(det.object_index) == set(strongest)


def test_one_angle_peak_fast_path_equals_the_general_selection():
    """k = 1 on sorted groups takes a one-pass path; it must keep exactly the rows the general
    (lexsort) selection keeps, ties included (the first row of equal powers)."""
    from radsim.sensors.radar.cells import top_k_per_group as _top_k_per_group

    rng = np.random.default_rng(5)
    group = np.sort(rng.integers(0, 300, 2000))
    power = rng.integers(1, 6, 2000).astype(float)  # few distinct values: many ties
    fast = _top_k_per_group(group, power, 1, 0.5)
    # the general path: the same rows presented unsorted, then mapped back
    perm = rng.permutation(len(group))
    slow = np.zeros(len(group), bool)
    slow[perm] = _top_k_per_group(group[perm], power[perm], 1, 0.5)
    # ties are broken by row order, which the permutation changes: compare group maxima, one per group
    assert fast.sum() == len(np.unique(group)) == slow.sum()
    group_max = np.maximum.reduceat(power, np.flatnonzero(np.r_[True, group[1:] != group[:-1]]))
    for sel in (fast, slow):
        assert np.array_equal(group[sel], np.unique(group)) and np.array_equal(power[sel], group_max)
    # without ties both paths pick the same rows
    power = rng.random(2000)
    slow[perm] = _top_k_per_group(group[perm], power[perm], 1, 0.5)
    assert np.array_equal(_top_k_per_group(group, power, 1, 0.5), slow)


# --- Doppler --------------------------------------------------------------------------------------
def test_aliasing_folds_into_unambiguous_interval():
    v_max = 20.0
    cfg = replace(RadarConfig.preset("ideal"), has_aliasing=True, v_max_mps=v_max)
    v = np.linspace(-95, 95, 381)
    ret = make_returns(sph(np.linspace(5, 80, 381), 10.0, 0.0), v_r=v)
    det = RadarModel(cfg).detect(ret, np.random.default_rng(0))
    expected = v - 2 * v_max * np.floor((v + v_max) / (2 * v_max))
    np.testing.assert_allclose(det.v_r, expected, atol=1e-9)
    assert np.all((det.v_r >= -v_max) & (det.v_r < v_max))
    np.testing.assert_allclose(det.true_v_r, v)  # the truth keeps the unaliased value
    # velocities 2 v_max apart fall into one Doppler cell and merge
    cfg2 = clean(has_noise=False, has_detection_loss=False, v_max_mps=v_max)
    ret2 = make_returns(np.stack([sph(20.05, 0.2, 0.2)] * 2), v_r=[3.0, 3.0 + 2 * v_max], object_index=[0, 1])
    det2 = RadarModel(cfg2).detect(ret2, np.random.default_rng(0))
    assert len(det2) == 1 and det2.v_r[0] == pytest.approx(3.0)


def test_micro_doppler_is_added_when_on():
    xyz = sph(np.linspace(5, 40, 50), 0.0, 0.0)
    ret = make_returns(xyz, v_r=2.0, micro=np.linspace(-1.5, 1.5, 50))
    on = RadarModel(replace(RadarConfig.preset("ideal"), has_micro_doppler=True)).detect(ret, np.random.default_rng(0))
    off = RadarModel("ideal").detect(ret, np.random.default_rng(0))
    np.testing.assert_allclose(on.v_r, 2.0 + ret.micro_v_r)
    np.testing.assert_allclose(off.v_r, 2.0)


# --- false alarms -----------------------------------------------------------------------------------
def test_false_alarm_counts_follow_configured_rate():
    cfg = RadarConfig(false_alarm_rate=2e-7, has_ghosts=False, max_reports=None)
    m = RadarModel(cfg)
    n_cells = ((cfg.range_max_m - cfg.range_min_m) / cfg.range_res_m
               * 2 * math.sin(cfg.az_fov_deg * DEG) / (cfg.az_res_deg * DEG)
               * 2 * math.sin(cfg.el_fov_deg * DEG) / (cfg.el_res_deg * DEG)
               * 2 * cfg.v_max_mps / cfg.v_res_mps)
    lam = cfg.false_alarm_rate * n_cells
    assert m.expected_false_alarms == pytest.approx(lam)
    empty = make_returns(np.zeros((0, 3)))
    rng = np.random.default_rng(4)
    scans = 400
    counts, ranges, vs, sin_az, sin_el, snr, rcs = [], [], [], [], [], [], []
    for _ in range(scans):
        det = m.detect(empty, rng)
        assert np.all(det.instance == FALSE_ALARM) and np.all(np.isnan(det.true_xyz))
        counts.append(len(det))
        ranges.append(np.linalg.norm(det.xyz, axis=1))
        vs.append(det.v_r)
        sin_az.append(det.xyz[:, 1] / np.hypot(det.xyz[:, 0], det.xyz[:, 1]))
        sin_el.append(det.xyz[:, 2] / ranges[-1])
        snr.append(det.snr_db)
        rcs.append(det.rcs_dbsm)
    counts = np.array(counts)
    total = counts.sum()
    assert abs(total - scans * lam) < 4.5 * math.sqrt(scans * lam)  # Poisson(scans * lam)
    # Poisson dispersion: sum (k - lam)^2 / lam ~ chi2(scans - 1)
    disp = np.sum((counts - counts.mean()) ** 2) / counts.mean()
    assert stats.chi2.ppf(1e-5, scans - 1) < disp < stats.chi2.ppf(1 - 1e-5, scans - 1)
    # uniform over the cell grid: uniform in range, in radial velocity and in the direction cosines
    # sin(az), sin(el) over the FoV (the cells are uniform in those)
    sa, se = math.sin(cfg.az_fov_deg * DEG), math.sin(cfg.el_fov_deg * DEG)
    for x, lo, hi in ((np.concatenate(ranges), cfg.range_min_m, cfg.range_max_m),
                      (np.concatenate(vs), -cfg.v_max_mps, cfg.v_max_mps),
                      (np.concatenate(sin_az), -sa, sa), (np.concatenate(sin_el), -se, se)):
        h = np.histogram(x, bins=10, range=(lo, hi))[0]
        assert h.sum() == total
        assert stats.chisquare(h).pvalue > 1e-5
    # ... and independently: the four coordinates are uncorrelated (|r| < 4.5 / sqrt(N) for each pair)
    coords = np.stack([np.concatenate(ranges), np.concatenate(vs), np.concatenate(sin_az), np.concatenate(sin_el)])
    r = np.corrcoef(coords)[np.triu_indices(4, 1)]
    assert np.all(np.abs(r) < 4.5 / math.sqrt(total)), r
    # noise above the threshold: measured SNR = threshold + Exp(1) - 1, so its mean (linear) is
    # -ln(Pfa) with standard deviation 1 (4.5 standard errors)
    snr = 10 ** (np.concatenate(snr) / 10)
    T = -math.log(cfg.false_alarm_rate)
    assert snr.min() >= T - 1 - 1e-9
    assert abs(snr.mean() - T) < 4.5 / math.sqrt(total)
    # the reported RCS is the radar equation inverted at the reported position:
    # rcs = snr_db - LoopGain_db + 40 log10 R - G_db(az, el)
    az = np.arcsin(np.concatenate(sin_az))
    el = np.arcsin(np.concatenate(sin_el))
    want = (10 * np.log10(snr) - m.loop_gain_db + 40 * np.log10(np.concatenate(ranges))
            - m.antenna.gain_db(az, el))
    np.testing.assert_allclose(np.concatenate(rcs), want, atol=1e-9)


# --- multipath ghosts -------------------------------------------------------------------------------
def _facade(y=6.0):
    return ReflectingPlane(point=np.array([0.0, y, 0.0]), normal=np.array([0.0, -1.0, 0.0]),
                           center=np.array([30.0, y, 3.0]), half_extent=np.array([25.0, 5.0]),
                           along=np.array([1.0, 0.0, 0.0]))


def test_ghosts_are_mirror_images_of_real_returns():
    """World-frame facade at y = 6 m; the radar is posed in the world, moving forward."""
    T_wr = T_from_xyz_rpy([2.0, 1.0, 0.5], [0.0, 0.0, 0.15])
    plane = _facade()
    v_radar = np.array([5.0, 0.0, 0.0])  # radar frame
    # static reflectors in the world between the radar and the facade, and two that cannot ghost
    pw = np.array([[15.0, 2.0, 0.8], [25.0, -1.0, 1.5], [10.0, 4.0, 0.2], [40.0, 3.0, 2.0],
                   [12.0, 8.0, 1.0],    # behind the facade: no ghost
                   [140.0, 0.0, 1.0]])  # the specular point lies beyond the patch (x > 55 m): no ghost
    p = apply_T(inv_T(T_wr), pw)
    u = p / np.linalg.norm(p, axis=1, keepdims=True)
    ret = make_returns(p, v_r=-u @ v_radar, cos_inc=1.0)
    cfg = replace(RadarConfig.preset("ideal"), has_ghosts=True, ghost_loss_db=10.0)
    det = RadarModel(cfg).detect(ret, np.random.default_rng(0), [plane], T_wr, radar_velocity=v_radar)
    real, ghost = det.subset(det.instance != GHOST), det.subset(det.instance == GHOST)
    assert len(real) == 6 and len(ghost) == 4
    # mirror the world points across y = 6 and bring them into the radar frame
    mw = pw[:4].copy()
    mw[:, 1] = 2 * 6.0 - mw[:, 1]
    expected = apply_T(inv_T(T_wr), mw)
    np.testing.assert_allclose(ghost.xyz, expected, atol=1e-9)
    np.testing.assert_allclose(ghost.true_xyz, expected, atol=1e-9)
    assert np.all(np.isnan(ghost.body_xyz)) and np.all(ghost.object_index == -1)
    # attenuated RCS, Doppler of the mirror path for static points: -u' . v_radar
    np.testing.assert_allclose(ghost.rcs_dbsm, real.rcs_dbsm[:4] - 10.0, atol=1e-9)
    ug = expected / np.linalg.norm(expected, axis=1, keepdims=True)
    np.testing.assert_allclose(ghost.v_r, -ug @ v_radar, atol=1e-9)


def test_a_plane_with_its_own_loss_attenuates_its_ghosts_by_it():
    """ReflectingPlane.loss_db (the road's double bounce) replaces the radar's ghost_loss_db for that
    plane: the same reflectors ghost at RCS - 6 dB across a 6 dB plane, - 10 dB across the default."""
    plane = _facade()
    own = ReflectingPlane(plane.point, plane.normal, plane.center, plane.half_extent, plane.along, loss_db=6.0)
    p = np.array([[15.0, 2.0, 0.8], [25.0, -1.0, 1.5]])
    ret = make_returns(p, cos_inc=1.0)
    cfg = replace(RadarConfig.preset("ideal"), has_ghosts=True, ghost_loss_db=10.0)
    for pl, loss in ((plane, 10.0), (own, 6.0)):
        det = RadarModel(cfg).detect(ret, np.random.default_rng(0), [pl], None, radar_velocity=np.zeros(3))
        real, ghost = det.subset(det.instance != GHOST), det.subset(det.instance == GHOST)
        assert len(ghost) == 2
        np.testing.assert_allclose(ghost.rcs_dbsm, real.rcs_dbsm - loss, atol=1e-9)


def test_compensated_velocity_relation_holds_for_every_point_of_the_vod_preset():
    """v_r - v_r_compensated = -u . v_sensor for every reported point (objects, ghosts under the road
    and behind walls, false alarms), u from its reported position, v_sensor the radar velocity the
    odometry reports (exact here): to float32 rounding of the columns (|v| < 40 m/s: ~4e-6 m/s)."""
    from radsim import Simulator

    sim = Simulator("urban", seed=1, lidar=False, odometry="none")
    kinds = set()
    for j in (10, 80, 150):
        f = sim.frame(j)
        c = f.radar.astype(np.float64)
        u = c[:, :3] / np.linalg.norm(c[:, :3], axis=1, keepdims=True)
        np.testing.assert_allclose(c[:, 4] - c[:, 5], -u @ f.truth.radar_velocity, atol=2e-5)
        kinds |= set(np.unique(f.truth.radar_instance).tolist())
    assert {STATIC, GHOST, FALSE_ALARM} <= kinds


def test_ghost_doppler_of_a_moving_target_is_the_rate_of_the_mirror_path():
    T_wr = T_from_xyz_rpy([0.0, 0.0, 0.6], [0.0, 0.0, -0.1])
    plane = _facade(5.0)
    v_radar_w = np.array([4.0, 0.5, 0.0])
    pw, vw = np.array([20.0, 1.0, 1.0]), np.array([-6.0, 2.0, 0.0])
    p, vp = apply_T(inv_T(T_wr), pw[None])[0], rotate(inv_T(T_wr), vw)
    v_radar = rotate(inv_T(T_wr), v_radar_w)
    u = p / np.linalg.norm(p)
    ret = make_returns(p[None], v_r=(vp - v_radar) @ u, instance=4, cos_inc=1.0)
    cfg = replace(RadarConfig.preset("ideal"), has_ghosts=True)
    det = RadarModel(cfg).detect(ret, np.random.default_rng(0), [plane], T_wr, radar_velocity=v_radar,
                                 point_velocity=vp[None])
    g = det.subset(det.instance == GHOST)
    assert len(g) == 1

    def ghost_range(t):  # |mirror(P(t)) - S(t)| in the world, plane fixed
        q = pw + vw * t
        q[1] = 2 * 5.0 - q[1]
        return np.linalg.norm(q - (T_wr[:3, 3] + v_radar_w * t))
    h = 1e-5
    assert g.v_r[0] == pytest.approx((ghost_range(h) - ghost_range(-h)) / (2 * h), abs=1e-6)
    # without the point velocity the model falls back to line-of-sight motion (documented approximation)
    det2 = RadarModel(cfg).detect(ret, np.random.default_rng(0), [plane], T_wr, radar_velocity=v_radar)
    assert len(det2.subset(det2.instance == GHOST)) == 1


def test_radar_velocity_fitted_from_static_returns_when_not_given():
    plane = _facade()
    rng = np.random.default_rng(2)
    p = sph(rng.uniform(5, 40, 50), rng.uniform(-20, 20, 50), rng.uniform(-5, 5, 50))
    v_radar = np.array([7.0, 0.3, 0.0])
    u = p / np.linalg.norm(p, axis=1, keepdims=True)
    ret = make_returns(p, v_r=-u @ v_radar)
    cfg = replace(RadarConfig.preset("ideal"), has_ghosts=True)
    a = RadarModel(cfg).detect(ret, np.random.default_rng(0), [plane], None, radar_velocity=v_radar)
    b = RadarModel(cfg).detect(ret, np.random.default_rng(0), [plane], None)
    np.testing.assert_allclose(a.v_r, b.v_r, atol=1e-9)


# --- report cap and the vod preset ---------------------------------------------------------------
def test_max_reports_keeps_the_strongest():
    rng = np.random.default_rng(6)
    xyz = sph(rng.uniform(3, 90, 3000), rng.uniform(-55, 55, 3000), rng.uniform(-12, 12, 3000))
    ret = make_returns(xyz, v_r=rng.uniform(-10, 10, 3000), object_index=np.arange(3000))
    full = RadarModel(clean()).detect(ret, np.random.default_rng(1))
    capped = RadarModel(clean(max_reports=50)).detect(ret, np.random.default_rng(1))
    assert len(full) > 50 and len(capped) == 50
    assert capped.snr_db.min() >= np.sort(full.snr_db)[-50] - 1e-12


def test_vod_preset_on_a_street_like_scene():
    """Sanity of the default preset: RCS spread, ranges and counts of a plausible street scan."""
    rng = np.random.default_rng(0)
    n = 8000
    # facade-like reflectors at 8 m either side plus a road patch ahead
    x = rng.uniform(2, 90, n)
    side = rng.choice([-8.0, 8.0], n)
    zz = rng.uniform(-0.7, 12, n)
    xyz = np.stack([x, side, zz], 1)
    az_ok = np.abs(np.arctan2(xyz[:, 1], xyz[:, 0])) < 60 * DEG
    xyz = xyz[az_ok]
    u = xyz / np.linalg.norm(xyz, axis=1, keepdims=True)
    ret = make_returns(xyz, v_r=-u @ np.array([5.0, 0, 0]), material=Material.CONCRETE, cos_inc=np.abs(u[:, 1]),
                       az_step=0.5 * DEG, el_step=0.5 * DEG, object_index=0)
    det = RadarModel("vod").detect(ret, np.random.default_rng(3))
    assert 30 < len(det) <= RadarConfig().max_reports
    assert np.all(np.isin(det.instance, [STATIC, FALSE_ALARM, GHOST]))
    assert isinstance(det, RadarDetections) and det.xyz.shape == (len(det), 3)


def test_vod_preset_gives_vod_like_points_per_scan_on_urban():
    """VoD's example scans hold 242, 322 and 352 points; the calibration target (issue 11) is the
    median over scans within 242-352. On urban seed 0, every 20th frame (11 scans over the 20 s
    drive) the median must lie there. Single scans vary with what the scene puts in view (a bend's
    facades, an open lot: 5-95 % of 164-378 over the 60 fidelity scans), so each is only checked
    against a factor 1.5 around the real range (161-528): a guard against a broken model."""
    from radsim import Simulator

    sim = Simulator("urban", seed=0, lidar=False)
    counts = np.array([len(sim.frame(j).radar) for j in range(0, len(sim), 20)])
    assert 242 <= np.median(counts) <= 352, counts
    assert counts.min() >= 242 / 1.5 and counts.max() <= 352 * 1.5, counts


# --- edges and measured power (each pins a behaviour a mutation run found unchecked) -------------------
def test_range_limits_are_inclusive_and_the_fov_cuts_outside_them():
    """Returns exactly at range_min_m and range_max_m are kept (the limits are the FoV's closed
    interval), 1 mm beyond either is dropped; on the x axis the range is x exactly (sqrt(x^2))."""
    cfg = RadarConfig.preset("ideal", has_fov_limits=True)
    xs = [cfg.range_min_m - 1e-3, cfg.range_min_m, 50.0, cfg.range_max_m, cfg.range_max_m + 1e-3]
    det = RadarModel(cfg).detect(make_returns([[x, 0.0, 0.0] for x in xs]), np.random.default_rng(0))
    np.testing.assert_array_equal(det.xyz[:, 0], xs[1:4])
    # azimuth and elevation limits: just inside each edge kept, just outside dropped
    inside = sph(30.0, [cfg.az_fov_deg - 0.01, -cfg.az_fov_deg + 0.01, 0.0, 0.0],
                 [0.0, 0.0, cfg.el_fov_deg - 0.01, -cfg.el_fov_deg + 0.01])
    outside = sph(30.0, [cfg.az_fov_deg + 0.01, -cfg.az_fov_deg - 0.01, 0.0, 0.0],
                  [0.0, 0.0, cfg.el_fov_deg + 0.01, -cfg.el_fov_deg - 0.01])
    det = RadarModel(cfg).detect(make_returns(np.concatenate([inside, outside])), np.random.default_rng(0))
    np.testing.assert_array_equal(det.xyz, inside)


def test_measured_snr_is_the_power_above_the_noise():
    """The reported SNR is P - N (the square-law power less the noise it holds). For a Swerling-1
    cell of expected SNR s in noise N = 1 the power is exponential with mean 1 + s, and given a
    detection (P > T = -ln Pfa) it is T + Exp(1 + s) (memoryless): E[P - N | hit] = T + s exactly,
    standard deviation 1 + s. The normalised errors of all hits, summed, are N(0, H): checked
    within 4.5 sigma; reporting P + N instead shifts each by 2 / (1 + s) (> 10 sigma here)."""
    cfg = clean(has_noise=False)
    m = RadarModel(cfg)
    r = np.geomspace(22, 60, 40)  # expected SNR ~3.3..24: Pd from ~0.02 to ~0.5
    ret = make_returns(sph(r, 0.0, 0.0), instance=np.arange(40), cos_inc=0.4, az_step=0.35 * DEG,
                       el_step=0.35 * DEG)
    s = m.loop_gain * m.ray_rcs(ret) / r ** 4
    assert s.min() < 4 and s.max() > 20
    T = -math.log(cfg.false_alarm_rate)
    rng = np.random.default_rng(12)
    z = []
    for _ in range(400):
        det = m.detect(ret, rng)
        si = s[det.instance]
        z.append((10 ** (det.snr_db / 10) - T - si) / (1 + si))
    z = np.concatenate(z)
    assert len(z) > 1500
    assert abs(z.sum()) < 4.5 * math.sqrt(len(z))


def test_a_ghost_is_thresholded_against_the_interference_where_it_appears():
    """A ghost's CFAR trains on the echoes around its own (mirrored) position: clutter put in the
    training cells of the ghost's beam raises its interference to 1 + (clutter echo) / 2N exactly
    (N = 8 training cells a side, the clutter on the far side only, as in the CFAR test above)."""
    cfg = clean(has_noise=False, has_cfar=True, has_ghosts=True, ghost_loss_db=0.0, cfar_training_cells=8,
                cfar_guard_cells=2)
    m = RadarModel(cfg)
    plane = _facade()  # y = 6 m
    target = np.array([15.0, 2.0, 0.8])
    mirror = np.array([15.0, 10.0, 0.8])
    u = mirror / np.linalg.norm(mirror)
    r_g = np.linalg.norm(mirror)
    res = cfg.range_res_m
    g_bin = int(np.floor(r_g / res))
    r_c = (np.arange(g_bin + 4, g_bin + 11) + 0.5) * res  # bins g + 4 .. g + 10: training cells, far side
    xyz = np.concatenate([target[None], r_c[:, None] * u])
    ret = make_returns(xyz, instance=[5] + [STATIC] * 7, object_index=[0] + [1] * 7, cos_inc=[1.0] + [0.15] * 7,
                       az_step=DEG, el_step=DEG)
    w = m.loop_gain * m.ray_rcs(ret) / np.linalg.norm(xyz, axis=1) ** 4
    seen = {}
    real = m._detect_cells

    def spy(cells, rng):
        seen["cells"] = cells
        return real(cells, rng)

    m._detect_cells = spy
    det = m.detect(ret, np.random.default_rng(0), [plane], None, radar_velocity=np.zeros(3))
    cells = seen["cells"]
    ghost = np.flatnonzero(cells.instance == GHOST)
    at_mirror = ghost[np.linalg.norm(cells.xyz[ghost] - mirror, axis=1) < 1e-9]
    assert len(at_mirror) == 1  # the target's ghost (the clutter behind the facade has none)
    assert cells.interference[at_mirror[0]] == pytest.approx(1.0 + w[1:].sum() / 16, rel=1e-9)
    assert isinstance(det, RadarDetections)


def test_cfar_spreads_an_oblique_return_over_its_footprint_interval():
    """A clutter return on a surface seen obliquely spreads its echo uniformly over its footprint's
    range interval [R - L/2, R + L/2] (L from footprint_extent). Centred on the far end of a
    target's training window, half of it lies in the window: the target's interference is
    1 + (echo / 2) / 2N exactly (N = 8 a side)."""
    cfg = clean(has_noise=False, has_cfar=True, cfar_training_cells=8, cfar_guard_cells=2)
    m = RadarModel(cfg)
    res = cfg.range_res_m
    u = sph(1.0, 0.3, 0.3)
    e_el = sph(1.0, 0.3, 90.3)  # the elevation direction at (0.3, 0.3) deg
    theta = 76 * DEG  # the surface normal 76 deg from the line of sight, tilted in elevation
    normal = -u * math.cos(theta) + e_el * math.sin(theta)
    r_end = 111 * res  # the target in bin 100: training bins 103..110 on the far side end at 111 res
    xyz = np.stack([100.5 * res * u, r_end * u])
    ret = make_returns(xyz, instance=[5, STATIC], object_index=[0, 1], cos_inc=[0.6, math.cos(theta)],
                       az_step=DEG, el_step=DEG)
    ret = replace(ret, normal=np.stack([-u, normal]))
    seen = m._seen(ret)
    L = seen.extent[1]
    assert seen.extent[0] < 1e-12 and 2 * res < L < 15 * res  # spread, but within the window's reach
    echo = m.loop_gain * seen.echo[1]
    cells, _ = m.grid.merge(seen, ret.body_xyz, m.loop_gain, None, None, False)
    target = np.flatnonzero(cells.instance == 5)[0]
    assert cells.interference[target] == pytest.approx(1.0 + 0.5 * echo / 16, rel=1e-9)


def test_cfar_trains_on_the_near_side_too_and_on_fewer_cells_near_the_radar():
    """The training cells r - G - N .. r - G - 1 count as the far ones do: clutter there gives
    1 + (its echo) / 2N. A cell in range bin 5 has only bins 0..2 on its near side (none below
    bin 0): it averages over 3 + N cells."""
    cfg = clean(has_noise=False, has_cfar=True, cfar_training_cells=8, cfar_guard_cells=2, range_min_m=0.0)
    m = RadarModel(cfg)
    res = cfg.range_res_m
    for t_bin, c_bins, cells_averaged in ((100, np.arange(90, 98), 16), (5, np.arange(0, 3), 11)):
        xyz = sph(np.concatenate([[t_bin + 0.5], c_bins + 0.5]) * res, 0.3, 0.3)
        k = len(c_bins)
        ret = make_returns(xyz, instance=[5] + [STATIC] * k, object_index=[0] + [1] * k,
                           cos_inc=[0.6] + [0.15] * k, az_step=DEG, el_step=DEG)
        w = m.loop_gain * m.ray_rcs(ret) / np.linalg.norm(xyz, axis=1) ** 4
        cells, _ = m.grid.merge(m._seen(ret), ret.body_xyz, m.loop_gain, None, None, False)
        target = np.flatnonzero(cells.instance == 5)[0]
        assert cells.interference[target] == pytest.approx(1.0 + w[1:].sum() / cells_averaged, rel=1e-9)


def test_ghosts_outside_the_field_of_view_are_dropped():
    """A ghost is seen in the direction of its image (the specular point lies on the line to it):
    images within the azimuth FoV (60 deg) are reported, those beyond are not. Facade y = 6 m,
    reflectors at y = 2 m, so the images lie at y = 10 m, x = 10 / tan(az)."""
    cfg = RadarConfig.preset("ideal", has_ghosts=True, has_fov_limits=True)
    plane = ReflectingPlane(point=np.array([0.0, 6.0, 0.0]), normal=np.array([0.0, -1.0, 0.0]),
                            center=np.array([30.0, 6.0, 3.0]), half_extent=np.array([29.0, 5.0]),
                            along=np.array([1.0, 0.0, 0.0]))
    az = np.array([30.0, 50.0, 54.0, 58.0, 62.0, 70.0])
    x = 10.0 / np.tan(az * DEG)
    p = np.column_stack([x, np.full(6, 2.0), np.full(6, 0.5)])
    det = RadarModel(cfg).detect(make_returns(p, cos_inc=1.0), np.random.default_rng(0), [plane], None,
                                 radar_velocity=np.zeros(3))
    ghost = det.subset(det.instance == GHOST)
    want = np.column_stack([x, np.full(6, 10.0), np.full(6, 0.5)])[az < 60]
    np.testing.assert_allclose(ghost.xyz[np.argsort(ghost.xyz[:, 0])], want[np.argsort(want[:, 0])], atol=1e-9)
    # a patch that reaches into the FoV by only 0.46 m (x in [0, 4] m; the FoV edge meets y = 6 at
    # x = 6 / tan 60 = 3.46 m) still reflects: the ghost whose specular point is at x = 3.75 m (58 deg)
    # (its `along` is given 17 deg off the plane: it is made exactly in-plane, so the patch is x in [0, 4]
    # and a specular point at x = 4.2 m, 55 deg, lies off it; a low band, z in [0, 0.6], where the
    # specular points are at z = 0.6 x 0.5 = 0.3)
    edge = ReflectingPlane(point=plane.point, normal=plane.normal, center=np.array([2.0, 6.0, 0.3]),
                           half_extent=np.array([2.0, 0.3]), along=np.array([1.0, 0.3, 0.0]))
    p58 = np.array([[10.0 / math.tan(58 * DEG), 2.0, 0.5], [10.0 / math.tan(55 * DEG), 2.0, 0.5]])
    assert 6.0 / math.tan(55 * DEG) == pytest.approx(4.2, abs=0.01)
    det = RadarModel(cfg).detect(make_returns(p58, cos_inc=1.0), np.random.default_rng(0), [edge], None,
                                 radar_velocity=np.zeros(3))
    np.testing.assert_allclose(det.subset(det.instance == GHOST).xyz, [[p58[0, 0], 10.0, 0.5]], atol=1e-9)
    # the patch's height counts too: a facade band at z in [2, 4] m reflects the path whose specular
    # point is at z = 0.6 x 5 = 3 m (lam = s0 / (s0 + sP) = 6 / 10), not the one at 0.6 x 0.5 = 0.3 m
    band = ReflectingPlane(point=plane.point, normal=plane.normal, center=np.array([30.0, 6.0, 3.0]),
                           half_extent=np.array([29.0, 1.0]), along=plane.along)
    p2 = np.array([[20.0, 2.0, 5.0], [25.0, 2.0, 0.5]])
    det = RadarModel(cfg).detect(make_returns(p2, cos_inc=1.0), np.random.default_rng(0), [band], None,
                                 radar_velocity=np.zeros(3))
    np.testing.assert_allclose(det.subset(det.instance == GHOST).xyz, [[20.0, 10.0, 5.0]], atol=1e-9)
    # a radar without FoV limits sees ghosts all round: a wall 5 m behind it (x = -5, a patch that lies
    # wholly outside +-60 deg) mirrors a reflector at x = -2 to x = -8
    behind = ReflectingPlane(point=np.array([-5.0, 0.0, 0.0]), normal=np.array([1.0, 0.0, 0.0]),
                             center=np.array([-5.0, 0.0, 2.0]), half_extent=np.array([2.0, 5.0]),
                             along=np.array([0.0, 1.0, 0.0]))
    det = RadarModel(RadarConfig.preset("ideal", has_ghosts=True)).detect(
        make_returns([[-2.0, 0.5, 0.5]], cos_inc=1.0), np.random.default_rng(0), [behind], None,
        radar_velocity=np.zeros(3))
    np.testing.assert_allclose(det.subset(det.instance == GHOST).xyz, [[-8.0, 0.5, 0.5]], atol=1e-9)
    # one model, a plane list that grows by a plane: the second scan ghosts across both (the planes are
    # stacked once per list; a longer list is a new stack). The road z = -0.5 mirrors (30, 2, 5) to z = -6.
    road = ReflectingPlane(point=np.array([0.0, 0.0, -0.5]), normal=np.array([0.0, 0.0, 1.0]),
                           center=np.array([30.0, 0.0, -0.5]), half_extent=np.array([29.0, 10.0]),
                           along=np.array([1.0, 0.0, 0.0]))
    model, one = RadarModel(cfg), make_returns([[30.0, 2.0, 5.0]], cos_inc=1.0)
    for planes, n_ghosts in (([band], 1), ([band, road], 2), ([band], 1)):
        det = model.detect(one, np.random.default_rng(0), planes, None, radar_velocity=np.zeros(3))
        assert np.sum(det.instance == GHOST) == n_ghosts, planes


def test_rcs_density_follows_the_material_formula():
    """density = 10^(d/10) cos^e(theta) + 10^(s/10) exp(-(theta / w)^2 / 2), the lobe cut beyond 6
    widths (exp(-18): documented as nothing); a material code beyond the named ones is looked up in
    the table like any other, codes nobody configured (and negative ones) get default_material;
    class_gain_db multiplies a class's density."""
    from radsim.sensors.radar.rcs import RcsModel

    mats = default_materials()
    mats[20] = MaterialRCS(-3.0, 2.0, 6.0, 5.0)  # a code past the named ones
    cfg = RadarConfig(materials=mats, class_gain_db={"Car": 3.0})
    rcs = RcsModel(cfg)
    theta = np.array([0.0, 4.0, 15.0, 29.9, 30.1, 50.0]) * DEG  # 6 widths = 30 deg
    cos = np.cos(theta)
    d = rcs.density(np.full(6, 20), cos, None)
    lobe = np.where(theta <= 30.0 * DEG, 10 ** 0.6 * np.exp(-0.5 * (theta / (5.0 * DEG)) ** 2), 0.0)
    np.testing.assert_allclose(d, 10 ** -0.3 * cos ** 2 + lobe, rtol=1e-12)
    assert d[4] == 10 ** -0.3 * cos[4] ** 2 and d[5] == 10 ** -0.3 * cos[5] ** 2  # beyond the cut: diffuse only
    default = cfg.default_material  # -10 dB, Lambert
    np.testing.assert_allclose(rcs.density(np.array([19, 21, -1]), cos[:3], None), 0.1 * cos[:3], rtol=1e-12)
    assert default == MaterialRCS(-10.0, 1.0)
    veg = rcs.density(np.full(2, Material.VEGETATION), np.array([1.0, 0.1]), np.array(["Car", ""]))
    np.testing.assert_allclose(veg, [10 ** -0.3 * 10 ** 0.3, 10 ** -0.3], rtol=1e-12)  # exponent 0; Car + 3 dB
    # the incidence cosine is taken as |cos| within [0, 1]: a normal facing away reads as facing the
    # radar (the mesh's winding is arbitrary), a rounding excess over 1 as normal incidence
    np.testing.assert_array_equal(rcs.density(np.full(3, 20), np.array([-cos[2], 1.0 + 1e-12, -1.5]), None),
                                  rcs.density(np.full(3, 20), np.array([cos[2], 1.0, 1.0]), None))


def test_square_law_power_of_steady_and_fluctuating_targets():
    """Square-law power in noise units: Swerling 1 is (1 + s) Exp(1); Swerling 0 is |sqrt(s) + n|^2
    with unit complex noise n, mean 1 + s, variance 1 + 2 s, crossing -ln Pfa with the Marcum-Q
    probability swerling0_pd. 200 000 draws: means within 4.5 standard errors, crossing counts
    within 4.5 binomial sigma. min_snr_for_pd inverts both Pd curves (0 where Pd <= Pfa)."""
    from radsim.sensors.radar.statistics import min_snr_for_pd, square_law_power, swerling0_pd

    rng = np.random.default_rng(17)
    n, pfa = 200_000, 1e-4
    T = -math.log(pfa)
    for s in (3.0, 15.0):
        snr = np.full(n, s)
        for swerling, var, pd in ((1, (1 + s) ** 2, swerling1_pd(s, pfa)), (0, 1 + 2 * s, swerling0_pd(s, pfa))):
            p = square_law_power(snr, swerling, rng)
            assert abs(p.mean() - (1 + s)) < 4.5 * math.sqrt(var / n), (s, swerling)
            assert abs(np.mean(p > T) - pd) < 4.5 * math.sqrt(pd * (1 - pd) / n), (s, swerling)
            assert p.var() == pytest.approx(var, rel=0.05)  # relative sampling error of a variance ~ 1 %
    for swerling in (0, 1):
        s = min_snr_for_pd(0.5, pfa, swerling)
        pd = swerling0_pd(s, pfa) if swerling == 0 else swerling1_pd(s, pfa)
        assert pd == pytest.approx(0.5, abs=1e-9)
        assert required_snr_db(0.5, pfa, swerling) == pytest.approx(10 * math.log10(s), abs=1e-12)
    assert min_snr_for_pd(pfa, pfa) == 0.0 and min_snr_for_pd(pfa / 2, pfa, 0) == 0.0
    # Swerling 1 (the radar's default) is the default of every helper
    from radsim.sensors.radar.statistics import detection_probability
    assert detection_probability(3.0, pfa) == swerling1_pd(3.0, pfa) != detection_probability(3.0, pfa, 0)
    assert min_snr_for_pd(0.5, pfa) == min_snr_for_pd(0.5, pfa, 1) != min_snr_for_pd(0.5, pfa, 0)
    # the loop gain: a reference target 10 dB larger needs 10 dB less gain; twice as far, 12.04 dB more
    from radsim.sensors.radar.statistics import loop_gain_db
    base = loop_gain_db(0.9, pfa, 1, 0.0, 100.0)
    assert base == pytest.approx(required_snr_db(0.9, pfa) + 80.0, abs=1e-12)
    assert loop_gain_db(0.9, pfa, 1, 10.0, 100.0) == pytest.approx(base - 10.0, abs=1e-12)
    assert loop_gain_db(0.9, pfa, 1, 0.0, 200.0) == pytest.approx(base + 40 * math.log10(2), abs=1e-12)


def test_a_scan_without_false_alarms_concatenates_an_empty_set():
    """With false alarms on but Pfa n_cells = 1.2e-6 the Poisson draw is 0 (P = 1 - 1.2e-6): the empty
    set (every field with 0 rows, positions (0, 3)) joins the real detections unchanged."""
    empty = RadarDetections.empty()
    assert len(empty) == 0 and empty.xyz.shape == empty.true_xyz.shape == empty.body_xyz.shape == (0, 3)
    assert empty.instance.dtype == empty.object_index.dtype == empty.n_returns.dtype == np.int64
    assert all(getattr(empty, k).shape == (0,) for k in ("rcs_dbsm", "v_r", "snr_db", "true_v_r", "instance"))
    m = RadarModel(clean(has_false_alarms=True, has_detection_loss=False, false_alarm_rate=1e-14))
    assert m.expected_false_alarms < 2e-6
    ret = make_returns(sph([10.0, 20.0], [0.0, 5.0], 0.0), instance=[3, 4])
    det = m.detect(ret, np.random.default_rng(0))
    assert len(det) == 2 and det.xyz.shape == (2, 3) and sorted(det.instance) == [3, 4]


@pytest.mark.parametrize("fields, problem", [
    (dict(az_fov_deg=90.5), r"^az_fov_deg: must be <= 90"),
    (dict(el_fov_deg=90.0), r"^el_fov_deg: must be < 90"),
    (dict(range_min_m=-0.1), r"^range_min_m: must be in \[0, range_max_m"),
    (dict(range_min_m=100.0), r"^range_min_m: must be in \[0, range_max_m"),
    (dict(max_reports=-1), r"^max_reports: must be >= 0 or None"),
    (dict(cfar_training_cells=0), r"^cfar_training_cells: must be an integer >= 1"),
    (dict(cfar_training_cells=2.5), r"^cfar_training_cells: must be an integer >= 1"),
    (dict(cfar_guard_cells=-1), r"^cfar_guard_cells: must be >= 0"),
    (dict(near_noise_exponent=-0.5), r"^near_noise_exponent: must be >= 0"),
    (dict(max_angles_per_rd_cell=0), r"^max_angles_per_rd_cell: must be >= 1 or None"),
    (dict(swerling=2), r"^swerling: must be 0 or 1"),
    (dict(false_alarm_rate=0.0), r"^false_alarm_rate: must be in \(0, 1\)"),
    (dict(false_alarm_rate=1.0), r"^false_alarm_rate: must be in \(0, 1\)"),
    (dict(pd_ref=1e-8), r"^pd_ref: must be in \(false_alarm_rate, 1\)"),
    (dict(default_material=3.0), r"^default_material: must be a MaterialRCS"),
    (dict(materials={-1: MaterialRCS(0.0)}), r"^materials: keys must be material codes >= 0"),
])
def test_radar_config_limits(fields, problem):
    """Each limit the docs state, just past it refused (ConfigError naming the field) and at it
    accepted: az FoV 90 deg (a half angle), range_min 0, max_reports 0, one training cell, no guard
    cell, exponent 0, one angle peak."""
    with pytest.raises(ConfigError, match=problem):
        RadarConfig(**fields)
    RadarConfig(az_fov_deg=90.0, range_min_m=0.0, max_reports=0, cfar_training_cells=1, cfar_guard_cells=0,
                near_noise_exponent=0.0, max_angles_per_rd_cell=1, swerling=0)


def test_material_rcs_is_frozen_and_checked():
    """A material is a value (frozen: one table shared by presets cannot be edited through one of
    them); its exponent >= 0 (0: a volume scatterer is allowed)."""
    import dataclasses

    m = MaterialRCS(-3.0, 0.0)
    with pytest.raises(dataclasses.FrozenInstanceError):
        m.diffuse_db = 0.0
    with pytest.raises(ConfigError, match=r"^diffuse_exponent: must be >= 0"):
        MaterialRCS(-3.0, -0.5)
    # the ideal preset is the model with every phenomenon off
    ideal = RadarConfig.preset("ideal")
    flags = {f: getattr(ideal, f) for f in ideal.to_dict() if f.startswith("has_")}
    assert flags and not any(flags.values()), flags
