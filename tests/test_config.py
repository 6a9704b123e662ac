"""The configuration convention of radsim.config: presets, validation, plain-dict round trips."""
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
