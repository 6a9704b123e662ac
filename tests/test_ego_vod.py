"""EM-vrr on the three real VoD scans: the radar velocity found from ``v_r`` alone agrees with the
one VoD used for ``v_r_compensated`` (fitted from ``v_r - v_r_compensated = -u . v_sensor``)."""
from __future__ import annotations

import numpy as np
import pytest

from accumulate.ego import fit_radar_velocity
from radsim.geometry import unit

FRAMES = ("00549", "01047", "01201")


def read_radar(root, frame):
    try:
        from radsim.datasets.vod_files import read_bin
    except ImportError:  # the per-file readers are another issue's; the format is simple
        return np.fromfile(root / "radar" / "training" / "velodyne" / f"{frame}.bin", "<f4").reshape(-1, 7)
    return read_bin(root / "radar" / "training" / "velodyne" / f"{frame}.bin", 7)


@pytest.mark.parametrize("frame", FRAMES)
def test_vrr_matches_vod_compensation_velocity(vod_example, frame):
    r = read_radar(vod_example, frame).astype(np.float64)
    d = r[:, 4] - r[:, 5]
    v_vod, *_ = np.linalg.lstsq(-unit(r[:, :3]), d, rcond=None)
    assert np.sqrt(np.mean((-unit(r[:, :3]) @ v_vod - d) ** 2)) < 0.02  # VoD's relation holds (~0.01 RMS)
    fit = fit_radar_velocity(r[:, :3], r[:, 4], model="3d")
    assert fit.ok, fit.reason
    assert fit.inliers.mean() > 0.6  # ~80 % of VoD points are static
    # Agreement within the fit's own 4-sigma bound plus VoD's 0.01 m/s compensation residual.
    bound = 4 * np.sqrt(np.diag(fit.cov)) + 0.01
    assert np.all(np.abs(fit.velocity - v_vod) < bound), (fit.velocity, v_vod, bound)
    assert abs(np.linalg.norm(fit.velocity) - np.linalg.norm(v_vod)) < 0.01
