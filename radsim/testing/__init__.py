"""radsim in your own test suite: exact-truth accuracy checks of ego-motion estimators and
dynamic correctors, as functions, exact-answer scenes, a pytest plugin and hypothesis strategies.

::

    from radsim.testing import assert_ego_accuracy, ego_errors, scenes

    assert_ego_accuracy("my_pkg.methods:MyEgo", scenes.reflectors(), trans_m=1e-6, rot_deg=1e-6, stat="max")
    errs = ego_errors(MyEgo(), "urban", frames=40, seed=1)        # per-frame errors and summaries
    errs.median.translation, errs.max.rotation, print(errs.report())

- :func:`ego_errors`, :func:`accumulation_errors` (:mod:`.accuracy`): a method's errors per frame
  and per point, with summaries, computed by the functions behind ``radsim score-ego`` and
  ``radsim score-accumulation``;
- :func:`assert_ego_accuracy`, :func:`assert_accumulation_accuracy` (:mod:`.assertions`): the
  same as assertions whose failure names the frames, shows estimate and truth side by side and
  prints the command that reproduces it;
- :mod:`.scenes`: small scenes whose right answers follow in closed form (``scene.expected_T_cur_prev(j)``);
- :mod:`.sources`: presets, scenes, Simulators or frames as the ``source`` of a check; :class:`FrameCache`;
- :mod:`.plugin`: the pytest plugin (fixtures ``radsim_frames``, ``radsim_seed``,
  ``radsim_preset``, ``radsim_scene``; ``--radsim-seeds``, ``--radsim-presets``;
  ``@pytest.mark.radsim(...)``), registered through the ``pytest11`` entry point;
- :mod:`.strategies`: hypothesis strategies of valid micro-scenes (needs ``hypothesis``).

Layering: ``radsim.testing`` sits above both halves of the project, like the command line:
it calls the method side (``accumulate``) to run and score methods, but imports it only inside
the functions that do, so importing ``radsim.testing``, :mod:`.scenes` or the plugin imports
neither ``accumulate`` nor torch nor gymnasium (``accumulate`` never imports ``radsim.testing``).
The names below are loaded on first use.
"""
from __future__ import annotations

import importlib

_EXPORTS = {
    "ego_errors": "accuracy", "accumulation_errors": "accuracy", "EgoErrors": "accuracy",
    "AccumulationErrors": "accuracy", "Stats": "accuracy", "PointStats": "accuracy",
    "assert_ego_accuracy": "assertions", "assert_accumulation_accuracy": "assertions",
    "FrameCache": "sources", "Frames": "sources", "load_frames": "sources",
    "Scene": "scenes",
}
_SUBMODULES = ("accuracy", "assertions", "plugin", "scenes", "sources", "strategies")


def __getattr__(name):
    if name in _EXPORTS:
        return getattr(importlib.import_module(f".{_EXPORTS[name]}", __name__), name)
    if name in _SUBMODULES:
        return importlib.import_module(f".{name}", __name__)
    raise AttributeError(f"module 'radsim.testing' has no attribute {name!r}")


def __dir__():
    return sorted(list(globals()) + list(_EXPORTS) + list(_SUBMODULES))


__all__ = sorted(_EXPORTS)
