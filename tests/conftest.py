"""Shared test fixtures."""
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]
VOD_EXAMPLE = ROOT.parent / "shared" / "vod_example"


@pytest.fixture(scope="session")
def vod_example() -> Path:
    """The three real VoD frames in ../shared/vod_example (skipped where that folder is absent)."""
    if not (VOD_EXAMPLE / "radar" / "training" / "velodyne").is_dir():
        pytest.skip(f"real VoD example frames not found at {VOD_EXAMPLE} (a user's clone has no ../shared)")
    return VOD_EXAMPLE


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
