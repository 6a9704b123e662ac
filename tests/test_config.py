"""The configuration convention of radsim.config: presets, validation, plain-dict round trips."""
import re
from dataclasses import dataclass, field

import numpy as np
import pytest

from radsim.config import Config, ConfigError, plain, require


@dataclass
class _Inner(Config):
    gain_db: float = 1.0

    def validate(self):
        require(self.gain_db <= 10, "gain_db", f"must be <= 10, got {self.gain_db}")


@dataclass
class _Outer(Config):
    rate_hz: float = 10.0
    pose: np.ndarray = field(default_factory=lambda: np.eye(2))
    angles: tuple = (1.0, 2.0)
    inner: _Inner = field(default_factory=_Inner)

    @classmethod
    def _preset_table(cls):
        return {"default": {}, "fast": {"rate_hz": 20.0}}

    def validate(self):
        require(self.rate_hz > 0, "rate_hz", f"must be > 0, got {self.rate_hz}")


def test_validated_on_construction_with_the_key():
    with pytest.raises(ConfigError, match=r"^rate_hz: must be > 0, got -1"):
        _Outer(rate_hz=-1)


def test_presets_and_overrides():
    assert _Outer.presets() == ("default", "fast")
    assert _Outer.preset("fast").rate_hz == 20.0
    assert _Outer.preset("fast", rate_hz=5.0).rate_hz == 5.0
    with pytest.raises(ConfigError, match="unknown _Outer preset 'slow'; choose from default, fast"):
        _Outer.preset("slow")


def test_round_trip_through_plain_data():
    cfg = _Outer.preset("fast", angles=(3.0,), inner=_Inner(gain_db=2.0))
    d = cfg.to_dict()
    assert d == {"rate_hz": 20.0, "pose": [[1.0, 0.0], [0.0, 1.0]], "angles": [3.0], "inner": {"gain_db": 2.0}}
    back = _Outer.from_dict(d)
    assert back.rate_hz == 20.0 and back.angles == (3.0,) and back.inner == _Inner(2.0)
    assert isinstance(back.pose, np.ndarray) and back.pose.shape == (2, 2)
    assert _Outer.from_dict({"preset": "fast"}).rate_hz == 20.0


def test_errors_name_the_key_path():
    with pytest.raises(ConfigError, match=r"^radar\.inner\.gain_db: must be <= 10, got 11"):
        _Outer.from_dict({"inner": {"gain_db": 11}}, "radar")
    with pytest.raises(ConfigError, match=r"^radar\.rte_hz: unknown key; allowed: rate_hz, pose, angles, inner"):
        _Outer.from_dict({"rte_hz": 1}, "radar")
    with pytest.raises(ConfigError, match=r"^radar\.pose: must have shape \(2, 2\), got \(3,\)"):
        _Outer.from_dict({"pose": [1, 2, 3]}, "radar")
    with pytest.raises(ConfigError, match=r"^radar\.preset: unknown preset 'x'"):
        _Outer.from_dict({"preset": "x"}, "radar")
    with pytest.raises(ConfigError, match=r"^radar: must be a preset name \(default, fast\)"):
        _Outer.coerce(3, "radar")


def test_coerce_accepts_every_form():
    assert _Outer.coerce(None, "x").to_dict() == _Outer().to_dict()
    assert _Outer.coerce("fast", "x").rate_hz == 20.0
    assert _Outer.coerce({"rate_hz": 3.0}, "x").rate_hz == 3.0
    cfg = _Outer()
    assert _Outer.coerce(cfg, "x") is cfg


def test_plain_converts_numpy_scalars_and_nesting():
    assert plain({"a": np.float32(1.5), "b": (np.int64(2), [np.bool_(True)])}) == {"a": 1.5, "b": [2, [True]]}


# --- the configuration objects outside the radar ---------------------------------------------
from accumulate.detection.config import DetectorConfig  # noqa: E402
from radsim.sensors.labels import LabelConfig  # noqa: E402
from radsim.sensors.lidar import LidarConfig  # noqa: E402
from radsim.sensors.odometry import OdometryConfig  # noqa: E402
from radsim.sensors.rig import SensorRig  # noqa: E402
from radsim.sensors.timing import TimingConfig  # noqa: E402

CONFIGS = (TimingConfig, LidarConfig, OdometryConfig, LabelConfig, SensorRig, DetectorConfig)


@pytest.mark.parametrize("cls", CONFIGS)
def test_every_config_follows_the_convention(cls):
    assert issubclass(cls, Config) and issubclass(ConfigError, ValueError)
    for name in cls.presets():
        cfg = cls.preset(name)
        d = cfg.to_dict()
        back = cls.from_dict(d)
        assert back == cfg and back.to_dict() == d  # value equality, arrays included
        for f in cfg.__dataclass_fields__:  # arrays come back as arrays, tuples as tuples
            assert type(getattr(back, f)) is type(getattr(cfg, f)), f
    assert cls.from_dict({}) == cls.preset(cls.presets()[0])
    with pytest.raises(ConfigError, match=r"^det\.nope: unknown key"):
        cls.from_dict({"nope": 1}, "det")


@pytest.mark.parametrize("cls, field_, value, message", [
    (TimingConfig, "radar_rate_hz", -1, "radar_rate_hz: must be a positive finite rate in Hz, got -1"),
    (TimingConfig, "pose_timing", "gps", "pose_timing: must be one of delivery, radar, lidar, odometry, got 'gps'"),
    (TimingConfig, "tolerance_s", 0.02, "tolerance_s: 0.02 s is impossible for radar 13.333333333333334 Hz"),
    (TimingConfig, "radar_jitter_s", float("nan"), "radar_jitter_s: must be >= 0 s, got nan"),
    (LidarConfig, "azimuth_step_deg", 0, "azimuth_step_deg: must be in (0, 10] deg, got 0"),
    (LidarConfig, "elevations_deg", (1.0, 95.0), "elevations_deg: beam angles must lie in (-90, 90) deg, got 95.0"),
    (LidarConfig, "max_range_m", 0.5, "max_range_m: must be > min_range_m (1.0 m), got 0.5"),
    (LidarConfig, "sweep", "spin", "sweep: must be 'deskewed' or 'rolling', got 'spin'"),
    (OdometryConfig, "white_rot_deg", -0.1, "white_rot_deg: must be a noise level >= 0, got -0.1"),
    (OdometryConfig, "T_map_odom", np.eye(3), "T_map_odom: must have shape (4, 4), got (3, 3)"),
    (OdometryConfig, "T_utm_map", 2 * np.eye(4), "T_utm_map: rotation part is not a rotation"),
    (LabelConfig, "drop_probability", 1.5, "drop_probability: must be in [0, 1], got 1.5"),
    (LabelConfig, "max_distance_m", 0, "max_distance_m: must be > 0 m, got 0"),
    (SensorRig, "P2", np.eye(4), "P2: must have shape (3, 4), got (4, 4)"),
    (SensorRig, "image_size", (1936,), "image_size: must be (width, height) in whole pixels > 0"),
    (DetectorConfig, "batch_size", 0, "batch_size: must be a whole number >= 1, got 0"),
    (DetectorConfig, "point_range", (0, 0, 0, 1, 1), "point_range: must be 6 numbers"),
    (DetectorConfig, "anchor_bottoms", (-1.78, -0.6), "anchor_bottoms: must be 3 numbers, one per class"),
    # 51.2 m / 0.3 m = 171 pillars: the three stride-2 blocks need a multiple of 8
    (DetectorConfig, "pillar_size", 0.3, "pillar_size: 0.3 m gives a 171 x 171 pillar grid"),
    (DetectorConfig, "upsample_strides", (1, 2, 2), "upsample_strides: must bring every block to one output stride"),
])
def test_bad_values_name_the_field(cls, field_, value, message):
    with pytest.raises(ConfigError, match="^" + re.escape(message)):
        cls(**{field_: value})
    with pytest.raises(ConfigError, match=r"^cfg\." + re.escape(message)):  # from_dict prefixes the path
        cls.from_dict({field_: plain(value)}, "cfg")


def test_presets_of_odometry_and_the_detector():
    assert OdometryConfig.presets() == ("default", "none")
    none = OdometryConfig.preset("none")
    assert (none.white_trans_m, none.white_rot_deg, none.drift_trans_m_per_sqrt_s, none.drift_rot_deg_per_sqrt_s,
            none.velocity_noise_mps) == (0.0,) * 5
    np.testing.assert_array_equal(none.T_map_odom, OdometryConfig().T_map_odom)  # only the noise is off
    assert DetectorConfig.presets() == ("vod", "slim")
    slim = DetectorConfig.preset("slim", batch_size=8)
    assert (slim.name, slim.pillar_size, slim.grid, slim.batch_size) == ("slim", 0.32, (160, 160), 8)
    assert DetectorConfig.preset("vod").grid == (320, 320)
    with pytest.raises(ConfigError, match="unknown DetectorConfig preset 'tiny'; choose from vod, slim"):
        DetectorConfig.preset("tiny")


def test_detector_checkpoint_form_is_plain_lists():
    """Checkpoints store to_dict(): lists of numbers (anchor_sizes a list of lists), read back as tuples."""
    d = DetectorConfig.preset("slim").to_dict()
    assert d["anchor_sizes"] == [[3.9, 1.6, 1.56], [0.8, 0.6, 1.73], [1.76, 0.6, 1.73]]
    assert d["point_range"] == [0.0, -25.6, -3.0, 51.2, 25.6, 2.0] and d["name"] == "slim"
    back = DetectorConfig.from_dict(d)
    assert back.anchor_sizes == ((3.9, 1.6, 1.56), (0.8, 0.6, 1.73), (1.76, 0.6, 1.73))
    assert back == DetectorConfig.preset("slim")


def test_simulator_records_each_config_as_its_plain_dict():
    """radsim.json's per-sequence config holds exactly to_dict() of the configs the simulator used."""
    from radsim import Simulator

    timing = TimingConfig(radar_jitter_s=0.001)
    sim = Simulator("straight", seed=0, frames=2, lidar=False, timing=timing, odometry="none",
                    labels={"center_sigma_m": 0.1})
    assert sim.config["timing"] == timing.to_dict()
    assert sim.config["odometry"] == OdometryConfig.preset("none").to_dict()
    assert sim.config["labels"] == LabelConfig(center_sigma_m=0.1).to_dict()
    assert sim.config["lidar_config"] == LidarConfig().to_dict()
    assert sim.config["timing"]["radar_jitter_s"] == 0.001 and len(sim.config["lidar_config"]["elevations_deg"]) == 64


def test_config_errors_survive_pickling():
    """Errors raised in worker processes and Ray tasks reach the command line as themselves."""
    import pickle

    err = pickle.loads(pickle.dumps(ConfigError("radar.az_fov_deg", "must be > 0, got -3")))
    assert isinstance(err, ConfigError) and str(err) == "radar.az_fov_deg: must be > 0, got -3"
    assert err.key == "radar.az_fov_deg" and err.problem == "must be > 0, got -3"
