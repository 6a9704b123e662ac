"""EM-DICP: Doppler-aware registration of consecutive radar scans (after Hexsel et al., RSS 2022).

Unknown: the radar's constant body twist over the scan interval, ``xi = (omega, rho)`` with
``T_prev_cur = exp(xi)`` (the pose of the current scan in the previous scan's frame; the
estimate returned is ``T_cur_prev = inv(exp(xi))``). Over an interval ``dt`` the twist maps to
the radar velocity ``v_s = rho / dt`` (constant in the body frame for a constant twist), so each
current detection ``i`` (unit line of sight ``u_i``, radial velocity ``v_r_i``) gives the Doppler
residual ``e_i = v_r_i + u_i . rho / dt`` (zero for a static target, VoD sign).

Cost, minimised over ``xi`` (and ``dt`` when it is fitted, below)::

    E = (1 - lam) sum_i rho_g(m_i^2) + lam sum_i rho_d((e_i / sigma_v)^2)
    m_i^2 = r_i^T (R C_i R^T + C_j + s N_j)^-1 r_i,   r_i = exp(xi) p_i - q_j

``q_j`` is the previous scan's nearest detection to the moved current one (``scipy.spatial.cKDTree``,
up to ``max_correspondence`` m). ``C`` is each detection's covariance from the sensor noise model
(range ``sigma_range``, azimuth ``sigma_az_deg``, elevation ``sigma_el_deg``, plus an isotropic
floor ``sigma_floor``); ``N_j`` is the covariance of ``q_j``'s ``surface_neighbors`` nearest
previous detections within ``surface_radius``, weighted by ``s = surface_weight``: spread along
the surface the detections sample, thin across it, so the term is point-to-point near isolated
targets and point-to-plane/line on walls and ground (GICP-like). Without ``N`` the fit sticks to
the sensor: a distributed surface is detected at the sensor's fixed range/azimuth cells, which
move with the radar, and the converged motion came out 8-14 % short on the simulated drives.
Both terms are whitened, so ``lam = 0.5`` weighs a geometric and a Doppler residual alike.
``rho_g``, ``rho_d``: Tukey (default) or Huber kernels on the whitened residual with thresholds
``geometry_threshold`` (Mahalanobis units) and ``doppler_threshold`` (m/s); they reject moving
objects, ghosts and false alarms. A current detection the Doppler kernel rejects (moving) carries
no geometric weight either (``doppler_gates_geometry``), and previous detections inconsistent
with the initial velocity are no targets.

Solver: iteratively reweighted Gauss-Newton with Levenberg-Marquardt damping on the twist
(vectorised numpy; Jacobian of ``exp(xi) p`` by central differences of the 4x4 exponential, twelve
exponentials per iteration, exact to ~1e-10), correspondences and weights recomputed every iteration.
Initial twist: ``em-vrr``'s (Doppler velocity, lever-arm yaw rate), so the solve starts near the
answer and geometry refines the rotation and, with ``interval="estimate"``, the interval.

Interval ``dt``: the radar capture interval when the observations expose capture stamps
(:func:`accumulate.timing.scan_interval`, as ``em-vrr``). Without stamps, ``interval="auto"``
takes the nominal 0.1 s (then the Doppler term fixes the translation to ``v dt_nominal`` and
em-dicp inherits em-vrr's timing error: 12-13 cm median on the simulated drives), while
``interval="estimate"`` (default) makes ``1/dt`` a seventh unknown, initialised at the nominal
interval and bounded to ``dt_bounds`` x nominal: the Doppler term fixes the velocity, geometry the
distance travelled (2-6 cm median, against 7-20 cm for em-g-radar; ``docs/ego_motion.md``).
Rejected (None with a reason): fewer than ``min_points`` usable detections in either scan, no
initial velocity (em-vrr failed and no previous estimate), too few static previous detections,
fewer than ``max(min_inliers, min_inlier_fraction * n)`` weighted correspondences, a singular
normal matrix or a fitted interval at its bounds.
"""
from __future__ import annotations

import numpy as np
from scipy.spatial import cKDTree

from radsim.geometry import se3_exp, se3_log

from ..timing import NOMINAL_INTERVAL, scan_interval
from .base import EgoEstimate, PairwiseEstimator
from .doppler import DopplerEgo

KERNELS = ("tukey", "huber")
INTERVALS = ("auto", "estimate")


def robust_weight(r: np.ndarray, c: float, kernel: str = "tukey") -> np.ndarray:
    """IRLS weight of whitened residuals ``r`` (>= 0) for the Tukey or Huber kernel at ``c``."""
    a = np.abs(r)
    if kernel == "tukey":
        return np.where(a < c, (1.0 - (a / c) ** 2) ** 2, 0.0)
    if kernel == "huber":
        return np.where(a <= c, 1.0, c / np.maximum(a, 1e-300))
    raise ValueError(f"kernel must be one of {KERNELS}, got {kernel!r}")


def robust_cost(r: np.ndarray, c: float, kernel: str = "tukey") -> np.ndarray:
    a = np.abs(r)
    if kernel == "tukey":
        return np.where(a < c, c * c / 6.0 * (1.0 - (1.0 - (a / c) ** 2) ** 3), c * c / 6.0)
    return np.where(a <= c, 0.5 * a * a, c * (a - 0.5 * c))


def detection_covariance(xyz: np.ndarray, sigma_range: float, sigma_az: float, sigma_el: float,
                         sigma_floor: float) -> np.ndarray:
    """(N, 3, 3) position covariance of detections from range / azimuth / elevation noise (radians)."""
    r = np.linalg.norm(xyz, axis=1)
    u = xyz / r[:, None]
    az = np.arctan2(u[:, 1], u[:, 0])
    e_az = np.stack([-np.sin(az), np.cos(az), np.zeros_like(az)], axis=1)
    e_el = np.cross(u, e_az)
    B = np.stack([u, e_az, e_el], axis=2)  # columns: radial, azimuth, elevation directions
    s2 = np.stack([np.full_like(r, sigma_range ** 2), (r * sigma_az) ** 2, (r * sigma_el) ** 2], axis=1)
    C = np.einsum("nik,nk,njk->nij", B, s2, B)
    return C + sigma_floor ** 2 * np.eye(3)


def neighbourhood_covariance(xyz: np.ndarray, tree: cKDTree, k: int, radius: float) -> np.ndarray:
    """(N, 3, 3) covariance of each point's ``k`` nearest neighbours within ``radius`` (itself included).

    Spread along a surface, thin across it: added to the target covariance it lets a detection
    slide along the surface it samples, so detections tied to the sensor's resolution cells on
    walls and ground do not pull the fit towards no motion.
    """
    k = min(k, len(xyz))
    dist, idx = tree.query(xyz, k=k, distance_upper_bound=radius)
    ok = np.isfinite(dist)
    nb = xyz[np.where(ok, idx, 0)]
    w = ok.astype(float)
    cnt = w.sum(axis=1)
    mean = np.einsum("nk,nki->ni", w, nb) / cnt[:, None]
    d = (nb - mean[:, None, :]) * w[..., None]
    C = np.einsum("nki,nkj->nij", d, d) / np.maximum(cnt - 1, 1)[:, None, None]
    C[cnt < 3] = 0.0
    return C


class _Scan:
    """One scan's usable detections, preprocessed once and reused for the next pair."""

    __slots__ = ("xyz", "u", "v_r", "cov")

    def __init__(self, xyz, v_r, cov):
        self.xyz, self.v_r, self.cov = xyz, v_r, cov
        self.u = xyz / np.linalg.norm(xyz, axis=1, keepdims=True)


class DopplerIcpEgo(PairwiseEstimator):
    """``em-dicp``: Doppler-ICP on consecutive radar scans (see the module docstring).

    Options: ``lam`` (Doppler share of the cost), ``kernel`` ("tukey", "huber"),
    ``geometry_threshold`` (Mahalanobis), ``doppler_threshold`` (m/s), ``sigma_v`` (m/s),
    ``sigma_range`` (m), ``sigma_az_deg``, ``sigma_el_deg``, ``sigma_floor`` (m),
    ``max_correspondence`` (m), ``max_iterations``, ``tolerance`` (step norm), ``interval``
    ("auto": capture stamps or nominal; "estimate": fit the interval when there are no stamps),
    ``dt_bounds``, ``nominal_interval`` (s), ``min_range`` (m), ``min_points``, ``min_inliers``,
    ``min_inlier_fraction``, ``doppler_gates_geometry``, ``surface_neighbors`` (0: off),
    ``surface_radius`` (m), ``surface_weight``, ``T_ego_radar``, ``seed`` and
    ``vrr_options`` (passed to the em-vrr initialiser).
    """

    name = "em-dicp"

    def __init__(self, lam: float = 0.5, kernel: str = "tukey", geometry_threshold: float = 3.0,
                 doppler_threshold: float = 0.3, sigma_v: float = 0.05, sigma_range: float = 0.15,
                 sigma_az_deg: float = 1.0, sigma_el_deg: float = 2.0, sigma_floor: float = 0.1,
                 max_correspondence: float = 1.0, max_iterations: int = 100, tolerance: float = 1e-6,
                 interval: str = "estimate", dt_bounds: tuple[float, float] = (0.3, 3.0),
                 nominal_interval: float = NOMINAL_INTERVAL, min_range: float = 0.5, min_points: int = 10,
                 min_inliers: int = 10, min_inlier_fraction: float = 0.1, doppler_gates_geometry: bool = True,
                 surface_neighbors: int = 8, surface_radius: float = 2.0, surface_weight: float = 10.0,
                 T_ego_radar: np.ndarray | None = None, seed: int = 0, vrr_options: dict | None = None) -> None:
        if kernel not in KERNELS:
            raise ValueError(f"kernel must be one of {KERNELS}, got {kernel!r}")
        if interval not in INTERVALS:
            raise ValueError(f"interval must be one of {INTERVALS}, got {interval!r}")
        if not 0.0 <= lam <= 1.0:
            raise ValueError(f"lam must be in [0, 1], got {lam!r}")
        if int(max_iterations) != max_iterations or max_iterations < 1:
            raise ValueError(f"max_iterations must be an integer >= 1, got {max_iterations!r}")
        self.lam, self.kernel = float(lam), kernel
        self.geometry_threshold, self.doppler_threshold = float(geometry_threshold), float(doppler_threshold)
        self.sigma_v = float(sigma_v)
        self.sigmas = (float(sigma_range), np.deg2rad(sigma_az_deg), np.deg2rad(sigma_el_deg), float(sigma_floor))
        self.max_correspondence = float(max_correspondence)
        self.max_iterations, self.tolerance = int(max_iterations), float(tolerance)
        self.interval, self.dt_bounds, self.nominal_interval = interval, tuple(dt_bounds), float(nominal_interval)
        self.min_range, self.min_points = float(min_range), int(min_points)
        self.min_inliers, self.min_inlier_fraction = int(min_inliers), float(min_inlier_fraction)
        self.doppler_gates_geometry = bool(doppler_gates_geometry)
        self.surface_neighbors, self.surface_radius = int(surface_neighbors), float(surface_radius)
        self.surface_weight = float(surface_weight)
        self.vrr = DopplerEgo(model="3d", T_ego_radar=T_ego_radar, nominal_interval=nominal_interval, seed=seed,
                              **(vrr_options or {}))
        super().__init__()

    def reset(self) -> None:
        super().reset()
        self._last = None  # last estimated (xi, dt): the fallback initial guess

    # --- per scan ---------------------------------------------------------------------------------
    def prepare(self, obs):
        radar = obs.radar
        vrr_state = self.vrr.prepare(obs)
        if radar is None or len(radar) == 0:
            return None, vrr_state
        xyz = np.asarray(radar[:, :3], dtype=np.float64)
        v_r = np.asarray(radar[:, 4], dtype=np.float64)
        r = np.linalg.norm(xyz, axis=1)
        ok = np.isfinite(r) & np.isfinite(v_r) & (r > self.min_range)
        xyz, v_r = xyz[ok], v_r[ok]
        return _Scan(xyz, v_r, detection_covariance(xyz, *self.sigmas)), vrr_state

    def first_frame(self, obs, state):
        _, vrr_state = state
        return self.vrr.first_frame(obs, vrr_state)

    # --- pair -----------------------------------------------------------------------------------------
    def estimate(self, prev, cur, prev_state, cur_state) -> EgoEstimate:
        (src_prev, vrr_prev), (src_cur, vrr_cur) = prev_state, cur_state
        for scan, which in ((src_prev, "previous"), (src_cur, "current")):
            n = 0 if scan is None else len(scan.xyz)
            if n < self.min_points:
                self._last = None
                return EgoEstimate(None, f"too few points in the {which} scan ({n} < {self.min_points})")
        dt, source = scan_interval(prev, cur, self.nominal_interval)
        init = self.vrr.estimate(prev, cur, vrr_prev, vrr_cur)
        if init.ok:
            xi0 = se3_log(np.linalg.inv(init.T_cur_prev))
            xi0 *= dt / init.info["dt"]  # same twist, this estimator's interval (identical by construction)
            init_source = "em-vrr"
        elif self._last is not None:
            xi0, dt_last = self._last
            xi0 = xi0 * dt / dt_last
            init_source = "previous"
        else:
            return EgoEstimate(None, f"no initial velocity (em-vrr: {init.reason})")
        fit_dt = self.interval == "estimate" and source == "nominal"
        result = self._solve(src_prev, src_cur, xi0, dt, fit_dt)
        info = {"dt_source": source, "init": init_source, **result["info"]}
        if result["reason"] is not None:
            self._last = None
            return EgoEstimate(None, result["reason"], None, info)
        xi, dt_est = result["xi"], result["dt"]
        self._last = (xi, dt_est)
        info["dt"] = dt_est
        velocity = xi[3:] / dt_est
        return EgoEstimate(np.linalg.inv(se3_exp(xi)), None, velocity, info)

    def _solve(self, prev: _Scan, cur: _Scan, xi0: np.ndarray, dt: float, fit_dt: bool) -> dict:
        lam, kern = self.lam, self.kernel
        cg, cd = self.geometry_threshold, self.doppler_threshold / self.sigma_v
        nominal = dt
        k = 1.0 / dt
        xi = np.asarray(xi0, float).copy()
        # targets: previous detections consistent with the initial velocity (same body twist)
        v0 = xi[3:] * k
        static_prev = np.abs(prev.v_r + prev.u @ v0) < self.doppler_threshold
        if static_prev.sum() < self.min_points:
            return {"reason": f"too few static points in the previous scan ({int(static_prev.sum())})", "info": {}}
        q_all, Cq_all = prev.xyz[static_prev], prev.cov[static_prev]
        tree = cKDTree(q_all)
        if self.surface_neighbors > 1:
            Cq_all = Cq_all + self.surface_weight * neighbourhood_covariance(q_all, tree, self.surface_neighbors,
                                                                              self.surface_radius)
        p, Cp, u, vr = cur.xyz, cur.cov, cur.u, cur.v_r
        n = len(p)
        n_par = 7 if fit_dt else 6
        mu = 1e-4
        h = 1e-6
        it = 0
        n_geo = 0
        for it in range(1, self.max_iterations + 1):
            T = se3_exp(xi)
            R = T[:3, :3]
            x = p @ R.T + T[:3, 3]
            dist, j = tree.query(x, distance_upper_bound=self.max_correspondence)
            has = np.isfinite(dist)
            jj = np.where(has, j, 0)
            q, Cq = q_all[jj], Cq_all[jj]
            Cinv = np.linalg.inv(np.einsum("ij,njk,lk->nil", R, Cp, R) + Cq)
            # Jacobians of x = exp(xi) p by central differences of the exponential
            Jg = np.empty((n, 3, n_par))
            for a in range(6):
                d = np.zeros(6)
                d[a] = h
                dT = (se3_exp(xi + d) - se3_exp(xi - d)) / (2 * h)
                Jg[:, :, a] = p @ dT[:3, :3].T + dT[:3, 3]
            if fit_dt:
                Jg[:, :, 6] = 0.0
            Jd = np.zeros((n, n_par))
            Jd[:, 3:6] = k * u / self.sigma_v
            if fit_dt:
                Jd[:, 6] = (u @ xi[3:]) / self.sigma_v

            def residuals(xi_, k_):
                T_ = se3_exp(xi_)
                rg = p @ T_[:3, :3].T + T_[:3, 3] - q
                m = np.sqrt(np.maximum(np.einsum("ni,nij,nj->n", rg, Cinv, rg), 0.0))
                ed = (vr + k_ * (u @ xi_[3:])) / self.sigma_v
                return rg, m, ed

            rg, m, ed = residuals(xi, k)
            wd = robust_weight(ed, cd, kern)
            wg = np.where(has, robust_weight(m, cg, kern), 0.0)
            if self.doppler_gates_geometry:
                wg = np.where(wd > 0, wg, 0.0)
            n_geo = int((wg > 0).sum())

            def cost(m_, ed_):
                return (1 - lam) * np.sum(np.where(has, robust_cost(m_, cg, kern), 0.0)) \
                    + lam * np.sum(robust_cost(ed_, cd, kern))

            WJ = np.einsum("n,nij,njk->nik", wg, Cinv, Jg)  # (n, 3, p)
            H = (1 - lam) * np.einsum("nip,niq->pq", Jg, WJ) + lam * (Jd * wd[:, None]).T @ Jd
            g = (1 - lam) * np.einsum("nip,ni->p", WJ, rg) + lam * (Jd * wd[:, None]).T @ ed
            if not np.all(np.isfinite(H)) or np.linalg.cond(H) > 1e12:
                return {"reason": "singular normal equations", "info": {"iterations": it}}
            c0 = cost(m, ed)
            D = np.diag(np.diag(H))
            accepted = False
            for _ in range(8):
                step = np.linalg.solve(H + mu * D, -g)
                xi_n = xi + step[:6]
                k_n = k + step[6] if fit_dt else k
                if k_n <= 0:
                    mu *= 10
                    continue
                _, m_n, ed_n = residuals(xi_n, k_n)
                if cost(m_n, ed_n) <= c0:
                    accepted = True
                    mu = max(mu / 10, 1e-8)
                    break
                mu *= 10
            if not accepted:
                break
            xi, k = xi_n, k_n
            if np.linalg.norm(step) < self.tolerance:
                break
        dt_est = 1.0 / k
        info = {"iterations": it, "n_geometric": n_geo, "n_doppler": int((wd > 0).sum()), "n": n}
        need = max(self.min_inliers, self.min_inlier_fraction * n)
        if n_geo < need:
            return {"reason": f"too few geometric inliers ({n_geo} < {need:.0f})", "info": info}
        lo, hi = self.dt_bounds
        if fit_dt and not (lo * nominal < dt_est < hi * nominal):
            return {"reason": f"interval out of bounds ({dt_est:.3f} s)", "info": info}
        return {"reason": None, "xi": xi, "dt": dt_est, "info": info}

