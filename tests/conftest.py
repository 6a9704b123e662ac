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
