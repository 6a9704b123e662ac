"""EM-vrr: instantaneous ego-motion from the radial velocities of one radar scan (Kellner et al. 2013).

A static target seen along the unit line of sight ``d`` has ``v_r = -d . v_s`` (VoD sign), ``v_s``
the radar's velocity in its own frame. RANSAC separates the static detections from moving ones,
then least squares on the inliers gives ``v_s``. Models (``model=``):

- ``"3d"``: the full velocity vector, ``H = -d`` (three unknowns; needs elevation spread).
- ``"2d"``: Kellner's planar model on azimuth only, ``H = -[cos az, sin az]``.
- ``"angle"``: the paper's variant: speed along boresight from the observation angle
  ``phi = acos(cos az cos el)``, ``v_r = -v cos(phi)`` (one unknown; no lateral motion, no yaw).

Yaw rate (``yaw_rate=True``) follows from the single-track constraint: no lateral slip at the
rear axle, so the radar's lateral velocity in the vehicle frame is ``w * x_s`` (lever arm ``x_s``).
The same constraint in the vertical (``pitch_rate=True``, 3D model only, off by default): if the
rear axle moved along the vehicle's x axis, the radar's vertical velocity would be ``-q * x_s``
(pitch rate ``q``). It does not hold on the simulated urban drive (the rear axle has up to
0.05 m/s vertical velocity over grade changes), where it doubles the rotation error; without it
the pitch rate (<= 0.014 rad/s there, <= 0.12 deg per scan interval) is unobservable from one radar.
Translation over the scan interval integrates the twist (``integrate="trapezoid"`` averages this
scan's twist with the previous one's; ``"current"`` uses this scan's only, as the paper).
The interval is the radar capture interval when the observation exposes capture stamps, else
the nominal 0.1 s delivery interval.

RANSAC is vectorised: all hypotheses are drawn, solved (batched ``solve``) and scored (MSAC, one
matrix product) at once; about 0.1-0.2 ms for a 300-point scan.
"""
from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from ..timing import NOMINAL_INTERVAL, scan_interval
from .base import EgoEstimate, PairwiseEstimator, default_T_ego_radar, motion_from_twist, sensor_in_vehicle

MODELS = ("3d", "2d", "angle")


@dataclass
class VelocityFit:
    """Result of :func:`fit_radar_velocity`. ``velocity`` is (3,) radar frame, or None with ``reason``."""

    velocity: np.ndarray | None
    reason: str | None = None
    cov: np.ndarray | None = None  # (p, p) covariance of the fitted parameters
    inliers: np.ndarray = field(default_factory=lambda: np.zeros(0, bool))  # over all input points
    sigma: float = float("nan")  # residual standard deviation on the inliers (m/s)

    @property
    def ok(self) -> bool:
        return self.velocity is not None


def design_matrix(xyz: np.ndarray, model: str) -> np.ndarray:
    """Rows ``h`` with ``v_r = h . params`` for static targets (see the module docstring)."""
    d = xyz / np.linalg.norm(xyz, axis=1, keepdims=True)
    if model == "3d":
        return -d
    if model == "2d":
        az = np.arctan2(d[:, 1], d[:, 0])
        return -np.stack([np.cos(az), np.sin(az)], axis=1)
    if model == "angle":
        return -d[:, :1]  # cos(phi) = cos(az) cos(el) = d_x
    raise ValueError(f"model must be one of {MODELS}, got {model!r}")


def fit_radar_velocity(xyz: np.ndarray, v_r: np.ndarray, model: str = "3d", threshold: float = 0.15,
                       iterations: int = 64, min_inliers: int = 6, min_inlier_fraction: float = 0.25,
                       max_cond: float = 1e3, min_range: float = 0.5, refine: int = 2,
                       rng: np.random.Generator | None = None) -> VelocityFit:
    """Radar velocity (radar frame) from one scan's positions and radial velocities.

    ``threshold``: inlier bound on |residual| (m/s). ``iterations``: RANSAC hypotheses (64 covers
    a 50 % outlier share with probability > 0.9999 for three-point samples). Rejected (velocity
    None, with a reason) when fewer than three usable points, fewer than ``min_inliers`` or
    ``min_inlier_fraction`` static inliers, or ``cond(H^T H) > max_cond``.
    """
    xyz = np.asarray(xyz, dtype=np.float64).reshape(-1, 3)
    v_r = np.asarray(v_r, dtype=np.float64).reshape(-1)
    n_all = len(v_r)
    inliers = np.zeros(n_all, bool)
    rng_ = np.linalg.norm(xyz, axis=1)
    usable = np.isfinite(v_r) & np.isfinite(rng_) & (rng_ > min_range)
    idx_usable = np.flatnonzero(usable)
    H, b = design_matrix(xyz[usable], model), v_r[usable]
    n, p = H.shape
    if n < max(3, p):
        return VelocityFit(None, f"too few points ({n})", inliers=inliers)

    # All hypotheses at once: K minimal samples of p points, solved in one batched call.
    rng = np.random.default_rng(0) if rng is None else rng
    sample = rng.integers(0, n, size=(iterations, p))
    A, y = H[sample], b[sample]
    degenerate = np.abs(np.linalg.det(A)) < 1e-6
    A[degenerate] = np.eye(p)
    V = np.linalg.solve(A, y[..., None])[..., 0]  # (K, p)
    R = H @ V.T - b[:, None]  # (n, K) residuals of every point under every hypothesis
    loss = np.minimum(R * R, threshold * threshold).sum(axis=0)  # MSAC
    loss[degenerate] = np.inf
    inl = np.abs(R[:, int(np.argmin(loss))]) < threshold

    for it in range(refine + 1):
        n_in = int(inl.sum())
        if n_in < max(min_inliers, p + 1) or n_in < min_inlier_fraction * n:
            return VelocityFit(None, f"too few static points ({n_in} of {n})", inliers=inliers)
        Hi = H[inl]
        HtH = Hi.T @ Hi
        eig = np.linalg.eigvalsh(HtH)  # symmetric: cond = max / min eigenvalue
        if not eig[0] > 0 or eig[-1] / eig[0] > max_cond:
            return VelocityFit(None, "ill-conditioned geometry", inliers=inliers)
        params = np.linalg.solve(HtH, Hi.T @ b[inl])
        new = np.abs(H @ params - b) < threshold
        if it == refine or np.array_equal(new, inl):
            break
        inl = new

    e = Hi @ params - b[inl]
    dof = max(n_in - p, 1)
    sigma2 = float(e @ e) / dof
    cov = sigma2 * np.linalg.inv(HtH)
    velocity = np.zeros(3)
    velocity[:p] = params
    inliers[idx_usable[inl]] = True
    return VelocityFit(velocity, None, cov, inliers, float(np.sqrt(sigma2)))


def rates_from_lever_arm(v_radar: np.ndarray, T_ego_radar: np.ndarray, pitch: bool = False):
    """Vehicle speed ``v`` (rear axle), pitch rate ``q`` and yaw rate ``w`` from the radar velocity.

    Rear axle velocity ``(v, 0, 0)`` in the vehicle frame, angular velocity ``(0, q, w)``:
    ``v_s^V = R v_s^S = [v + q z_s - w y_s, w x_s, -q x_s]`` -> ``w = v_sy^V / x_s``,
    ``q = -v_sz^V / x_s`` (0 unless ``pitch``), ``v = v_sx^V + w y_s - q z_s``.
    """
    R, r = sensor_in_vehicle(T_ego_radar)
    v_vehicle = R @ v_radar
    w = v_vehicle[1] / r[0]
    q = -v_vehicle[2] / r[0] if pitch else 0.0
    return float(v_vehicle[0] + w * r[1] - q * r[2]), float(q), float(w)


def yaw_rate_from_lever_arm(v_radar: np.ndarray, T_ego_radar: np.ndarray) -> tuple[float, float]:
    """Vehicle speed ``v`` (rear axle) and yaw rate ``w`` (single track, Kellner's 2D form)."""
    v, _, w = rates_from_lever_arm(v_radar, T_ego_radar)
    return v, w


class DopplerEgo(PairwiseEstimator):
    """``em-vrr``: RANSAC + least squares on the radial velocities of each scan.

    Options: ``model`` ("3d", "2d", "angle"), ``yaw_rate`` (lever-arm yaw, not with "angle"),
    ``pitch_rate`` (lever-arm pitch, "3d" only),
    ``T_ego_radar`` (radar mounting on the vehicle; default the VoD rig), ``integrate``
    ("trapezoid" or "current"), ``nominal_interval`` (s), ``seed``, and the RANSAC options of
    :func:`fit_radar_velocity` (``threshold``, ``iterations``, ``min_inliers``, ...).
    """

    name = "em-vrr"

    def __init__(self, model: str = "3d", yaw_rate: bool = True, pitch_rate: bool = False,
                 T_ego_radar: np.ndarray | None = None,
                 integrate: str = "trapezoid", nominal_interval: float = NOMINAL_INTERVAL, seed: int = 0,
                 **fit_options) -> None:
        if model not in MODELS:
            raise ValueError(f"model must be one of {MODELS}, got {model!r}")
        if integrate not in ("trapezoid", "current"):
            raise ValueError("integrate must be 'trapezoid' or 'current'")
        self.model = model
        self.yaw_rate = yaw_rate and model != "angle"
        self.pitch_rate = pitch_rate and self.yaw_rate and model == "3d"
        self.T_ego_radar = default_T_ego_radar() if T_ego_radar is None else np.asarray(T_ego_radar, float)
        self.integrate = integrate
        self.nominal_interval = nominal_interval
        self.seed = seed
        self.fit_options = fit_options
        super().__init__()

    def twist(self, velocity: np.ndarray) -> tuple[np.ndarray, np.ndarray, float]:
        """Radar body twist (linear, angular, radar frame) and the yaw rate implied by ``velocity``."""
        if not self.yaw_rate:
            return velocity, np.zeros(3), 0.0
        _, q, w = rates_from_lever_arm(velocity, self.T_ego_radar, self.pitch_rate)
        return velocity, self.T_ego_radar[:3, :3].T @ np.array([0.0, q, w]), w

    def prepare(self, obs):
        radar = obs.radar
        rng = np.random.default_rng((self.seed, max(obs.sequence, 0), max(obs.index, 0)))
        fit = fit_radar_velocity(radar[:, :3], radar[:, 4], self.model, rng=rng, **self.fit_options)
        return (fit, self.twist(fit.velocity)) if fit.ok else (fit, None)

    def first_frame(self, obs, state):
        fit, _ = state
        return EgoEstimate(None, "first frame", fit.velocity, self._info(fit))

    def _info(self, fit: VelocityFit) -> dict:
        return {"n_inliers": int(fit.inliers.sum()), "sigma": fit.sigma, "velocity_cov": fit.cov,
                "static_mask": fit.inliers}

    def estimate(self, prev, cur, prev_state, cur_state) -> EgoEstimate:
        fit, twist = cur_state
        info = self._info(fit)
        if twist is None:
            return EgoEstimate(None, fit.reason, None, info)
        v, w, yaw = twist
        prev_twist = prev_state[1]
        if self.integrate == "trapezoid" and prev_twist is not None:
            v, w = 0.5 * (v + prev_twist[0]), 0.5 * (w + prev_twist[1])
        dt, source = scan_interval(prev, cur, self.nominal_interval)
        info.update(dt=dt, dt_source=source, yaw_rate=yaw)
        return EgoEstimate(motion_from_twist(v, w, dt), None, fit.velocity.copy(), info)
