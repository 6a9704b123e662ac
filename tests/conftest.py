"""Shared test fixtures."""
import os
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]
#: where the three real VoD example frames (00549, 01047, 01201) are looked for: this variable,
#: else ../shared/vod_example beside the project (the development checkout's layout)
VOD_EXAMPLE_VARIABLE = "RADSIM_VOD_EXAMPLE"
SHARED_VOD_EXAMPLE = ROOT.parent / "shared" / "vod_example"


def vod_example_path() -> Path:
    """The folder the real VoD example frames are read from (it may not exist)."""
    given = os.environ.get(VOD_EXAMPLE_VARIABLE)
    return Path(given).expanduser() if given else SHARED_VOD_EXAMPLE


@pytest.fixture(scope="session")
def vod_example() -> Path:
    """The three real VoD frames (skipped where they are absent, as in a user's clone).

    A folder named by ``RADSIM_VOD_EXAMPLE`` that is not a VoD tree fails the tests instead: the
    user asked for them to run.
    """
    root = vod_example_path()
    if not (root / "radar" / "training" / "velodyne").is_dir():
        if os.environ.get(VOD_EXAMPLE_VARIABLE):
            pytest.fail(f"{VOD_EXAMPLE_VARIABLE}={root}: no radar/training/velodyne there; point it at a folder "
                        f"holding the VoD example frames 00549, 01047, 01201 in VoD's layout (lidar/, radar/)")
        pytest.skip(f"real VoD example frames not found: set {VOD_EXAMPLE_VARIABLE} to a folder holding VoD "
                    f"frames 00549, 01047, 01201 (lidar/, radar/), or place them at {SHARED_VOD_EXAMPLE}")
    return root


@pytest.fixture(scope="session")
def ray_local():
    """A local Ray instance for the whole session (2 CPUs, no dashboard, a small object store);
    the Ray engine uses an initialised Ray as it is. Skipped where Ray is not installed."""
    import os

    try:
        import ray
    except ImportError:
        pytest.skip("Ray is not installed (pip install -e '.[ray]'): the Ray engine tests need it")
    os.environ.setdefault("RAY_USAGE_STATS_ENABLED", "0")
    ray.init(address="local", num_cpus=2, include_dashboard=False, object_store_memory=100 * 1024 ** 2,
             log_to_driver=False, logging_level="warning")
    yield ray
    ray.shutdown()
