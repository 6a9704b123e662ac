"""One convention for every configuration object: validated on construction, named presets,
plain-dict round trips.

Every ``XConfig`` dataclass of radsim derives from :class:`Config`::

    cfg = RadarConfig.preset("vod", az_fov_deg=30.0)   # a preset, with fields overridden
    RadarConfig.presets()                               # ('vod', 'ideal')
    d = cfg.to_dict()                                   # JSON-able plain data (radsim.json, spec files)
    RadarConfig.from_dict({"preset": "vod", "az_fov_deg": 30.0}) == cfg
    RadarConfig.coerce(value, "radar")                  # None, a preset name, a dict or an instance

Problems are raised as :class:`ConfigError` (a ``ValueError``) naming the key path, e.g.
``radar.az_fov_deg: must be > 0, got -3``: ``from_dict`` prefixes the path of nested tables, so a
spec file's check reports where in the file the problem is.

A subclass declares its presets by overriding :meth:`Config._preset_table` (name -> field
overrides of the defaults) and its checks in :meth:`Config.validate` with :func:`require` (and
:func:`finite` for numbers).
"""
from __future__ import annotations

import dataclasses
from typing import Any

import numpy as np


class ConfigError(ValueError):
    """A bad configuration value; ``key`` is its dotted path (``"radar.az_fov_deg"``)."""

    def __init__(self, key: str, problem: str):
        self.key, self.problem = key, problem
        super().__init__(f"{key}: {problem}" if key else problem)

    def __reduce__(self):  # picklable (worker processes, Ray tasks): rebuilt from (key, problem)
        return type(self), (self.key, self.problem)

    def under(self, prefix: str) -> "ConfigError":
        """The same problem, its key path prefixed (``prefix.key``)."""
        if not prefix:
            return self
        return ConfigError(f"{prefix}.{self.key}" if self.key else prefix, self.problem)


def unknown_key(name: str, allowed) -> str:
    """The problem of a key no table has: the keys it takes, and the nearest to a misspelling."""
    import difflib

    allowed = list(allowed)
    near = difflib.get_close_matches(str(name), allowed, n=1, cutoff=0.6)
    hint = f"; did you mean {near[0]}?" if near else ""
    return f"unknown key; allowed: {', '.join(allowed)}{hint}"


def require(ok: bool, key: str, problem: str) -> None:
    """Raise :class:`ConfigError` ``key: problem`` unless ``ok``."""
    if not ok:
        raise ConfigError(key, problem)


def finite(value) -> bool:
    """Whether ``value`` is a real, finite number (a bool, a string or None is not)."""
    return (isinstance(value, (int, float, np.integer, np.floating)) and not isinstance(value, (bool, np.bool_))
            and bool(np.isfinite(value)))


def require_matrix(value, key: str, shape: tuple[int, int], rigid: bool = False) -> None:
    """Raise :class:`ConfigError` unless ``value`` is a finite array of ``shape``; with ``rigid``,
    a rigid transform too (rotation block orthonormal to 1e-5, as VoD prints them, det > 0, last row
    0 0 0 1): poses are inverted with ``R^T``, which is only right for rigid ones."""
    arr = np.asarray(value)
    require(arr.shape == shape, key, f"must have shape {shape}, got {arr.shape}")
    require(arr.dtype.kind in "iuf" and bool(np.all(np.isfinite(arr))), key, "must hold finite numbers")
    if rigid:
        R = arr[:3, :3]
        err = float(np.abs(R @ R.T - np.eye(3)).max())
        require(err <= 1e-5 and np.linalg.det(R) > 0, key,
                f"rotation part is not a rotation (|R R^T - I| = {err:.2g}, det = {np.linalg.det(R):.3g})")
        require(bool(np.all(arr[3] == (0, 0, 0, 1))), key, f"last row must be 0 0 0 1, got {arr[3].tolist()}")


def plain(obj: Any) -> Any:
    """JSON-able plain data of configs, dicts, arrays, tuples and numpy scalars (recursively).

    Dataclasses become dicts of their fields in declaration order, arrays and tuples lists. The
    result is what ``radsim.json`` records, so its form is part of a dataset's bytes.
    """
    if dataclasses.is_dataclass(obj) and not isinstance(obj, type):
        return {f.name: plain(getattr(obj, f.name)) for f in dataclasses.fields(obj)}
    if isinstance(obj, dict):
        return {k: plain(v) for k, v in obj.items()}
    if isinstance(obj, np.ndarray):
        return obj.tolist()
    if isinstance(obj, (tuple, list)):
        return [plain(v) for v in obj]
    if isinstance(obj, (np.floating, np.integer, np.bool_)):
        return obj.item()
    return obj


class Config:
    """Mixin of the configuration dataclasses (see the module docstring)."""

    def __post_init__(self) -> None:
        self.validate()

    def validate(self) -> None:
        """Raise :class:`ConfigError` naming the field and what is allowed (override)."""

    # --- presets --------------------------------------------------------------------------------
    @classmethod
    def _preset_table(cls) -> dict[str, dict]:
        """``{preset name: field overrides of the defaults}``; the first is the default preset."""
        return {"default": {}}

    @classmethod
    def presets(cls) -> tuple[str, ...]:
        """Names of the presets, the default first."""
        return tuple(cls._preset_table())

    @classmethod
    def preset(cls, name: str, **overrides):
        """A fresh config of preset ``name`` with ``overrides`` applied."""
        table = cls._preset_table()
        if name not in table:
            raise ConfigError("preset", f"unknown {cls.__name__} preset {name!r}; choose from {', '.join(table)}")
        return cls._build({**table[name], **overrides}, "")

    # --- plain data -------------------------------------------------------------------------------
    def to_dict(self) -> dict:
        """Plain data of every field (:func:`plain`); ``from_dict(to_dict())`` gives an equal config."""
        return plain(self)

    @classmethod
    def from_dict(cls, data: dict, path: str = ""):
        """A config from plain data: an optional ``"preset"`` key (default: the default preset)
        plus any fields. Unknown keys and bad values raise :class:`ConfigError` with their path
        below ``path``."""
        if not isinstance(data, dict):
            raise ConfigError(path, f"must be a table of {cls.__name__} fields, got {type(data).__name__}")
        data = dict(data)
        name = data.pop("preset", cls.presets()[0])
        table = cls._preset_table()
        if name not in table:
            raise ConfigError(_join(path, "preset"), f"unknown preset {name!r}; choose from {', '.join(table)}")
        return cls._build({**table[name], **data}, path)

    @classmethod
    def coerce(cls, value, path: str):
        """``value`` as a config: None (the default preset), an instance, a preset name or a dict."""
        if value is None:
            return cls.preset(cls.presets()[0])
        if isinstance(value, cls):
            return value
        if isinstance(value, str):
            try:
                return cls.preset(value)
            except ConfigError as err:
                raise ConfigError(path, err.problem) from None
        if isinstance(value, dict):
            return cls.from_dict(value, path)
        raise ConfigError(path, f"must be a preset name ({', '.join(cls.presets())}), a dict of "
                                f"{cls.__name__} fields or a {cls.__name__}, got {type(value).__name__}")

    def __eq__(self, other):
        """Equality by value of the plain data. Dataclasses generate their own ``__eq__``, which
        compares array fields element-wise and fails; configs holding arrays are declared
        ``@dataclass(eq=False)`` and so compare with this one."""
        if type(other) is not type(self):
            return NotImplemented
        return self.to_dict() == other.to_dict()

    __hash__ = None  # mutable, like every non-frozen dataclass

    def replace(self, **changes):
        """A copy with ``changes`` (validated)."""
        return dataclasses.replace(self, **changes)

    @classmethod
    def _build(cls, values: dict, path: str):
        names = {f.name: f for f in dataclasses.fields(cls) if f.init}
        unknown = [k for k in values if k not in names]
        if unknown:
            raise ConfigError(_join(path, unknown[0]), unknown_key(unknown[0], names))
        kwargs = {k: cls._field_from_plain(k, v, _join(path, k)) for k, v in values.items()}
        try:
            return cls(**kwargs)
        except ConfigError as err:
            raise err.under(path) from None

    @classmethod
    def _field_from_plain(cls, name: str, value, path: str):
        """Convert a plain value to the type of field ``name`` (override for special fields).

        Nested configs come from dicts, arrays from lists (shaped like the default), tuples from
        lists (nested lists as nested tuples); everything else is taken as given and checked by
        :meth:`validate`.
        """
        default = _default_of(cls, name)
        if isinstance(default, Config) and isinstance(value, dict):
            return type(default).from_dict(value, path)
        if isinstance(default, np.ndarray) and not isinstance(value, np.ndarray):
            arr = np.asarray(value, dtype=default.dtype)
            if arr.shape != default.shape:
                raise ConfigError(path, f"must have shape {default.shape}, got {arr.shape}")
            return arr
        if isinstance(default, tuple) and isinstance(value, list):
            return _tuples(value)
        return value


def _tuples(value):
    """Lists as tuples, nested ones too (``[[3.9, 1.6], [0.8, 0.6]]`` -> a tuple of tuples)."""
    return tuple(_tuples(v) if isinstance(v, list) else v for v in value)


def _join(path: str, key: str) -> str:
    return f"{path}.{key}" if path else key


_MISSING = object()


def _default_of(cls, name: str):
    f = next(f for f in dataclasses.fields(cls) if f.name == name)
    if f.default is not dataclasses.MISSING:
        return f.default
    if f.default_factory is not dataclasses.MISSING:
        return f.default_factory()
    return _MISSING


__all__ = ["Config", "ConfigError", "finite", "plain", "require", "require_matrix"]
