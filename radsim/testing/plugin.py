"""The pytest plugin: fixtures and options for testing methods against radsim's exact truth.

Installed with radsim (entry point ``pytest11``: ``radsim = "radsim.testing.plugin"``), so any
test suite in the same environment has, with no conftest:

- ``radsim_frames``: a session-wide :class:`radsim.testing.FrameCache`; ``radsim_frames(source,
  **options)`` returns the frames of a preset or scene, simulated once per distinct spec for
  the whole run (``radsim_frames("urban", frames=40)``, ``radsim_frames(scenes.wall())``);
- ``radsim_seed``, ``radsim_preset``, ``radsim_scene``: a test that takes one runs once per
  seed (``--radsim-seeds``, default 0), scenario preset (``--radsim-presets``, default all) or
  exact-answer scene preset (default all of :meth:`radsim.testing.scenes.Scene.presets`);
- ``@pytest.mark.radsim(seeds=[...], presets=[...], scenes=[...])``: a test's own lists (scene
  entries may be preset names or :class:`~radsim.testing.scenes.Scene` objects); the command-line
  options, when given, override the marker's seeds and presets for the whole run (a nightly job:
  ``pytest --radsim-seeds 0-9``).

A run that uses none of these pays for the import of this module (pytest and ``radsim``'s
package, i.e. numpy) and a name check per test function; nothing is simulated, and neither
``accumulate`` nor torch nor gymnasium is imported.
"""
from __future__ import annotations

import pytest

MARKER = ("radsim(seeds=None, presets=None, scenes=None): the seeds, scenario presets and exact-answer "
          "scenes the radsim_seed / radsim_preset / radsim_scene fixtures run over "
          "(--radsim-seeds / --radsim-presets override the marker's seeds and presets)")


def pytest_addoption(parser):
    group = parser.getgroup("radsim", "radsim: test methods against exact truth")
    group.addoption("--radsim-seeds", default=None, metavar="SEEDS",
                    help="seeds the radsim_seed fixture runs over: '0,1,2' or '0-4' (default: the test's "
                         "@pytest.mark.radsim(seeds=...), else 0)")
    group.addoption("--radsim-presets", default=None, metavar="NAMES",
                    help="scenario presets the radsim_preset fixture runs over, comma-separated (default: the "
                         "test's @pytest.mark.radsim(presets=...), else every preset)")


def pytest_configure(config):
    config.addinivalue_line("markers", MARKER)


def parse_seeds(text: str, where: str = "--radsim-seeds") -> list[int]:
    """``"0,2,5-7"`` -> ``[0, 2, 5, 6, 7]``; a bad entry raises ``pytest.UsageError`` naming it."""
    seeds: list[int] = []
    for part in str(text).split(","):
        part = part.strip()
        lo, dash, hi = part.partition("-")
        try:
            a, b = (int(lo), int(hi)) if dash else (int(part), int(part))
        except ValueError:
            raise pytest.UsageError(f"{where}: {part!r} is not a seed (give non-negative integers: '0,1,2' "
                                    "or a range '0-4')") from None
        if a < 0 or b < a:
            raise pytest.UsageError(f"{where}: {part!r} is not a seed or an increasing range of non-negative seeds")
        seeds += [s for s in range(a, b + 1) if s not in seeds]
    return seeds


def _presets(text_or_list, where: str) -> list[str]:
    from radsim.scenario.presets import PRESETS

    names = [n.strip() for n in text_or_list.split(",")] if isinstance(text_or_list, str) else list(text_or_list)
    bad = [n for n in names if n not in PRESETS]
    if bad or not names:
        raise pytest.UsageError(f"{where}: unknown scenario preset {bad[0] if bad else '(none given)'!r}; "
                                f"choose from {', '.join(PRESETS)}")
    return names


def _scenes(entries, where: str) -> list:
    from radsim.testing.scenes import Scene

    out = []
    for e in entries:
        if isinstance(e, Scene):
            out.append(e)
        elif isinstance(e, str) and e in Scene.presets():
            out.append(Scene.preset(e))
        else:
            raise pytest.UsageError(f"{where}: {e!r} is not a Scene or a scene preset ({', '.join(Scene.presets())})")
    return out


def _scene_id(scene) -> str:
    """A stable test id: the nearest scene preset's name and the fields that differ from it."""
    name, changes = scene.nearest_preset()
    return "-".join([name] + [f"{k}={v}".replace(" ", "") for k, v in changes.items()])


def pytest_generate_tests(metafunc):
    names = metafunc.fixturenames
    wanted = [n for n in ("radsim_seed", "radsim_preset", "radsim_scene") if n in names]
    if not wanted:
        return
    own = set()  # names the test parametrizes itself (@pytest.mark.parametrize("radsim_seed", ...)) keep its values
    for mark in metafunc.definition.iter_markers("parametrize"):
        argnames = mark.args[0] if mark.args else mark.kwargs.get("argnames", ())
        own |= {a.strip() for a in (argnames.split(",") if isinstance(argnames, str) else argnames)}
    wanted = [n for n in wanted if n not in own]
    if not wanted:
        return
    marker = metafunc.definition.get_closest_marker("radsim")
    mark = dict(marker.kwargs) if marker is not None else {}
    unknown = sorted(set(mark) - {"seeds", "presets", "scenes"})
    if unknown or (marker is not None and marker.args):
        raise pytest.UsageError(f"{metafunc.definition.nodeid}: @pytest.mark.radsim takes seeds=, presets=, scenes= "
                                f"keywords only, got {unknown or list(marker.args)}")
    where = f"{metafunc.definition.nodeid}: @pytest.mark.radsim"
    if "radsim_seed" in wanted:
        option = metafunc.config.getoption("radsim_seeds")
        if option is not None:
            seeds = parse_seeds(option)
        elif "seeds" in mark:
            seeds = parse_seeds(",".join(map(str, mark["seeds"])), f"{where}(seeds=)")
        else:
            seeds = [0]
        metafunc.parametrize("radsim_seed", seeds, ids=[f"seed{s}" for s in seeds], indirect=True)
    if "radsim_preset" in wanted:
        option = metafunc.config.getoption("radsim_presets")
        if option is not None:
            presets = _presets(option, "--radsim-presets")
        elif "presets" in mark:
            presets = _presets(mark["presets"], f"{where}(presets=)")
        else:
            from radsim.scenario.presets import PRESETS

            presets = list(PRESETS)
        metafunc.parametrize("radsim_preset", presets, ids=presets, indirect=True)
    if "radsim_scene" in wanted:
        from radsim.testing.scenes import Scene

        scenes = _scenes(mark.get("scenes", Scene.presets()), f"{where}(scenes=)")
        metafunc.parametrize("radsim_scene", scenes, ids=[_scene_id(s) for s in scenes], indirect=True)


@pytest.fixture(scope="session")
def radsim_frames():
    """``radsim_frames(source, **options)``: frames of a scenario preset or an exact-answer scene,
    simulated once per distinct (source, options) for the whole session (a
    :class:`radsim.testing.FrameCache`; a Simulator or a list of frames passes through). The
    frames are shared between tests: do not modify them."""
    from radsim.testing.sources import FrameCache

    return FrameCache()


@pytest.fixture
def radsim_seed(request):
    """A seed: the test runs once per ``--radsim-seeds`` / ``@pytest.mark.radsim(seeds=...)`` entry (default 0)."""
    return request.param


@pytest.fixture
def radsim_preset(request):
    """A scenario preset name: once per ``--radsim-presets`` / ``@pytest.mark.radsim(presets=...)`` entry
    (default every preset)."""
    return request.param


@pytest.fixture
def radsim_scene(request):
    """An exact-answer :class:`radsim.testing.scenes.Scene`: once per ``@pytest.mark.radsim(scenes=...)``
    entry (default every scene preset)."""
    return request.param
