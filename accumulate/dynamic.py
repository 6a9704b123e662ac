"""Dynamic-object correctors: move each past point of a moving object to where it is at the reference time.

The accumulator (:mod:`accumulate.accumulator`) first moves every point of a past scan ``i`` into the
newest (reference) scan's radar frame with the composed ego-motion ``T_ref_i``; a corrector then
moves the points of moving objects by the object's own motion between the two scans. Every
corrector has two calls:

- ``prepare(item, T_cur_prev, dt) -> state``: once per new scan, in order (streaming and causal).
  ``item`` is the :class:`~radsim.frame.Observation` (the :class:`~radsim.frame.Frame` for the
  oracle, the only corrector with ``reads_truth = True``), ``T_cur_prev`` the ego-motion from the
  previous scan (None at a sequence start or where the estimator gave none), ``dt`` the interval
  (s). The accumulator keeps the returned state with the scan.
- ``correct(xyz, scan, ref) -> xyz``: ``xyz`` (n, 3) float64 are scan ``scan``'s points already
  ego-compensated into ``ref``'s radar frame; returns them corrected (same frame). ``scan`` and
  ``ref`` are :class:`accumulate.accumulator.Scan` entries (``.obs``, ``.truth``, ``.state``,
  ``.time``, ``.T_ref`` = ego-motion scan -> ref).

=============  ===============================================================================
name           correction
=============  ===============================================================================
none           ego-motion only
dyn-gt         each labelled box's motion between the two frames by track id (paper's Dyn-GT),
               applied to the points inside its box enlarged by ``margin`` (0.2 m per side)
dyn-vrr        moving points (``|v_r_compensated| > threshold``) shifted along their line of
               sight by ``v_r_compensated * dt`` (the paper's Dyn-vrr)
dyn-vkf        ours: each labelled object's full velocity from the ``v_r_compensated`` of its
               points (rigid translation, ``v_rc_i = u_i . v``) fused over time by a Kalman
               filter per track id with a heading prior; displacement ``v * dt``
dyn-oracle     exact object motion from the truth (the bound; reads Truth)
=============  ===============================================================================

Times: a scan's time is its radar capture stamp when the observation exposes it
(``Observation.radar_timestamp``), else its delivery time; VoD exposes none, so there every
interval is the delivery interval (0.1 s per frame) although the scans are 77 or 154 ms apart.
"""
from __future__ import annotations

import numpy as np

from radsim.frame import Labels
from radsim.geometry import inv_T, skew

from .ego.base import retime_factor
from .registry import build


DEFAULT_MARGIN = 0.2  #: m per side: the paper's box extension


# --------------------------------------------------------------------------------------------
# box helpers (radar frame; centre = geometric box centre, yaw about radar z)
# --------------------------------------------------------------------------------------------
def box_poses(labels: Labels) -> np.ndarray:
    """(K, 4, 4) ``T_radar_box``: box frame at the geometric centre, x along the length, z = radar z."""
    k = len(labels)
    T = np.tile(np.eye(4), (k, 1, 1))
    c, s = np.cos(labels.yaw), np.sin(labels.yaw)
    T[:, 0, 0], T[:, 0, 1], T[:, 1, 0], T[:, 1, 1] = c, -s, s, c
    T[:, :3, 3] = labels.center
    return T


def assign_to_boxes(xyz: np.ndarray, labels: Labels, margin: float = DEFAULT_MARGIN) -> np.ndarray:
    """Row of the box (grown by ``margin`` per side) each point lies in, -1 for none.

    Where enlarged boxes overlap, the point goes to the box whose centre is nearest (in the box's
    own size-normalised coordinates, so a point deep inside a small box beats the edge of a big one).
    Vectorised over (points x boxes).
    """
    n, k = len(xyz), len(labels)
    if n == 0 or k == 0:
        return np.full(n, -1, np.int64)
    xyz = np.asarray(xyz, np.float64)
    c, s = np.cos(labels.yaw), np.sin(labels.yaw)
    half = labels.size / 2 + margin  # (k, 3)
    dx = xyz[:, 0:1] - labels.center[:, 0]  # (n, k)
    dy = xyz[:, 1:2] - labels.center[:, 1]
    nz = np.abs(xyz[:, 2:3] - labels.center[:, 2]) / half[:, 2]
    nx = np.abs(c * dx + s * dy) / half[:, 0]  # |local x| / half length: <= 1 inside
    ny = np.abs(c * dy - s * dx) / half[:, 1]
    score = nx * nx + ny * ny + nz * nz
    score[(nx > 1.0) | (ny > 1.0) | (nz > 1.0)] = np.inf
    best = np.argmin(score, axis=1)
    return np.where(np.isfinite(score[np.arange(n), best]), best, -1)


def apply_per_point(xyz: np.ndarray, transforms: np.ndarray, which: np.ndarray) -> np.ndarray:
    """``transforms[which[p]] @ xyz[p]`` for every point; ``which = -1`` leaves the point as it is."""
    out = np.array(xyz, dtype=np.float64, copy=True)
    sel = which >= 0
    if sel.any() and len(transforms):
        T = transforms[which[sel]]
        out[sel] = np.einsum("nij,nj->ni", T[:, :3, :3], out[sel]) + T[:, :3, 3]
    return out


def _V(w: np.ndarray) -> np.ndarray:
    """SE(3) left Jacobian ``V(w) = I + (1 - cos t)/t^2 W + (t - sin t)/t^3 W^2`` (series near 0)."""
    t = np.linalg.norm(w, axis=-1)[..., None, None]
    W = skew(w)
    small = t < 1e-4
    ts = np.where(small, 1.0, t)
    a = np.where(small, 0.5 - t ** 2 / 24, (1 - np.cos(ts)) / ts ** 2)
    b = np.where(small, 1 / 6 - t ** 2 / 120, (ts - np.sin(ts)) / ts ** 3)
    return np.eye(3) + a * W + b * (W @ W)


def scale_motions(T: np.ndarray, factor: float) -> np.ndarray:
    """``exp(factor * log(T))`` for a stack (K, 4, 4) of rigid motions with rotations below pi:
    the same constant twist applied for ``factor`` times as long (vectorised Rodrigues)."""
    R, t = T[:, :3, :3], T[:, :3, 3]
    cos = np.clip((np.trace(R, axis1=1, axis2=2) - 1) / 2, -1.0, 1.0)
    ang = np.arccos(cos)
    vee = np.stack([R[:, 2, 1] - R[:, 1, 2], R[:, 0, 2] - R[:, 2, 0], R[:, 1, 0] - R[:, 0, 1]], axis=1)
    sin = np.sin(ang)
    scale = np.where(ang < 1e-6, 0.5 + ang ** 2 / 12, ang / (2 * np.where(ang < 1e-6, 1.0, sin)))
    w = vee * scale[:, None]  # rotation vectors
    rho = np.linalg.solve(_V(w), t[..., None])[..., 0]
    w2, rho2 = w * factor, rho * factor
    a2 = np.linalg.norm(w2, axis=1)[:, None, None]
    W2 = skew(w2)
    small = a2 < 1e-8
    a2s = np.where(small, 1.0, a2)
    out = np.tile(np.eye(4), (len(T), 1, 1))
    out[:, :3, :3] = (np.eye(3) + np.where(small, 1.0, np.sin(a2s) / a2s) * W2
                      + np.where(small, 0.5, (1 - np.cos(a2s)) / a2s ** 2) * (W2 @ W2))
    out[:, :3, 3] = (_V(w2) @ rho2[..., None])[..., 0]
    return out


def camera_pose_in_radar(obs) -> np.ndarray | None:
    """``T_odom_radar`` at the delivery tick from the odometry pose, None when not finite."""
    T = getattr(obs.poses, "T_odom_camera", None) if obs.poses is not None else None
    if T is None or not np.all(np.isfinite(T)):
        return None
    return T @ obs.calib.T_camera_radar


# --------------------------------------------------------------------------------------------
# correctors
# --------------------------------------------------------------------------------------------
class Corrector:
    """Base class: ``none`` (ego-motion only). See the module docstring for the contract."""

    name = "none"
    reads_truth = False

    def reset(self) -> None:
        """Forget the past (a new sequence, or a break in the ego-motion)."""

    def prepare(self, item, T_cur_prev: np.ndarray | None, dt: float | None):
        return None

    def correct(self, xyz: np.ndarray, scan, ref) -> np.ndarray:
        return xyz


class BoxCorrector(Corrector):
    """``dyn-gt``: each labelled object's motion from its boxes, by track id.

    Points of scan ``i`` inside a box grown by ``margin`` (assigned once, in ``prepare``) are moved by

        ``D = B_ref @ inv(B_i) @ inv(T_ref_i_tick)``

    where ``B`` are the box poses ``T_radar_box`` (:func:`box_poses`) of the same track id in the
    two frames and ``T_ref_i_tick`` the radar's motion between the two delivery ticks from the
    odometry poses (the pose chain of ``em-p``). ``D`` is the object's motion over the world between
    the ticks, expressed in the reference radar frame, so a parked car gets ``D = I`` whatever the
    ego-motion estimator (with exact odometry). Without poses, ``T_ref_i_tick`` is the accumulator's
    own ego-motion, and the correction reduces to box-to-box, ``B_ref inv(B_i) p``.

    Labels are boxed at the lidar tick, the radar captures up to 38 ms off it. When the
    observations expose the radar's capture stamps (``retime=True``), ``D`` is rescaled from the
    tick interval to the capture interval (constant object twist); otherwise a moving object keeps
    an error of its speed times (offset_ref - offset_i), up to ~77 ms of motion. Points in boxes
    whose track id is not labelled in the reference frame are left ego-compensated only.
    """

    name = "dyn-gt"

    def __init__(self, margin: float = DEFAULT_MARGIN, use_poses: bool = True, retime: bool = True):
        self.margin, self.use_poses, self.retime = float(margin), bool(use_poses), bool(retime)

    def prepare(self, obs, T_cur_prev, dt):
        labels = obs.labels
        B = box_poses(labels)
        return {"assign": assign_to_boxes(obs.radar[:, :3], labels, self.margin), "B": B,
                "B_inv": inv_T(B) if len(B) else B, "track": np.asarray(labels.track_id),
                "W": camera_pose_in_radar(obs) if self.use_poses else None}

    def motions(self, scan, ref) -> np.ndarray:
        """(K_i, 4, 4) the motion ``D`` of each of scan's boxes (identity where unmatched)."""
        s, r = scan.state, ref.state
        D = np.tile(np.eye(4), (len(s["track"]), 1, 1))
        if len(D) == 0 or len(r["track"]) == 0:
            return D
        order = np.argsort(r["track"])
        pos = np.clip(np.searchsorted(r["track"][order], s["track"]), 0, len(order) - 1)
        match = r["track"][order][pos] == s["track"]
        if not match.any():
            return D
        if s["W"] is not None and r["W"] is not None:
            T_i_ref_tick = inv_T(s["W"]) @ r["W"]
        else:
            T_i_ref_tick = inv_T(scan.T_ref)
        D[match] = r["B"][order[pos[match]]] @ s["B_inv"][match] @ T_i_ref_tick
        factor = retime_factor(scan.obs, ref.obs) if self.retime else None
        if factor is not None:  # the same constant twist for the capture interval, all boxes at once
            D[match] = scale_motions(D[match], factor)
        return D

    def correct(self, xyz, scan, ref):
        if not (scan.state["assign"] >= 0).any():
            return xyz
        return apply_per_point(xyz, self.motions(scan, ref), scan.state["assign"])


class RadialVelocityCorrector(Corrector):
    """``dyn-vrr``: each moving point shifted along its line of sight by ``v_r_compensated * dt``.

    Moving points: ``|v_r_compensated| > threshold`` (default 0.5 m/s, about 3 sigma of VoD's
    velocity noise plus ego-velocity error; the paper names no value). The shift is
    ``u_i * v_rc_i * (t_ref - t_i)`` with ``u_i`` the unit vector from the radar to the point in
    scan i's frame, rotated into the reference frame. Exact for objects moving along the line of
    sight, blind to the tangential part of the motion.
    """

    name = "dyn-vrr"

    def __init__(self, threshold: float = 0.5):
        self.threshold = float(threshold)

    def prepare(self, obs, T_cur_prev, dt):
        xyz = obs.radar[:, :3].astype(np.float64)
        vrc = obs.radar[:, 5].astype(np.float64)
        r = np.linalg.norm(xyz, axis=1)
        moving = (np.abs(vrc) > self.threshold) & (r > 0)
        idx = np.flatnonzero(moving)
        return {"idx": idx, "vel": xyz[idx] / r[idx, None] * vrc[idx, None]}  # LOS velocity, scan frame

    def correct(self, xyz, scan, ref):
        s = scan.state
        if len(s["idx"]) == 0:
            return xyz
        out = xyz.copy()
        out[s["idx"]] += (s["vel"] @ scan.T_ref[:3, :3].T) * (ref.time - scan.time)
        return out


class OracleCorrector(Corrector):
    """``dyn-oracle``: the exact object motion between the two radar captures (reads Truth).

    For a point of object k (``Truth.radar_instance == k``, labelled objects only; static
    environment, false alarms and ghosts are left alone)::

        D_k = inv(T_world_radar(ref)) @ T_world_object_k(ref) @ inv(T_world_object_k(i)) @ T_world_radar(ref)

    With ``em-oracle`` the corrected point is exactly ``inv(T_world_radar(ref)) T_world_obj(ref)
    inv(T_world_obj(i)) T_world_radar(i) p``, the scoring target.
    """

    name = "dyn-oracle"
    reads_truth = True

    def prepare(self, frame, T_cur_prev, dt):
        truth = getattr(frame, "truth", None)
        if truth is None:
            raise TypeError("dyn-oracle reads the truth: give the accumulator Frames with .truth (simulated data)")
        return None

    def correct(self, xyz, scan, ref):
        ts, tr = scan.truth, ref.truth
        inst = ts.radar_instance
        hit, which = np.unique(np.where(inst >= 0, inst, -1), return_inverse=True)
        if hit[-1] < 0:
            return xyz
        if hit[0] < 0:  # the non-object points map to no transform
            hit, which = hit[1:], which - 1
        row_s, row_r = ts.objects.index_of(hit), tr.objects.index_of(hit)
        ok = (row_s >= 0) & (row_r >= 0)
        D = np.tile(np.eye(4), (len(hit), 1, 1))
        Twr = tr.T_world_radar
        D[ok] = (inv_T(Twr) @ tr.objects.T_world_object[row_r[ok]] @ inv_T(ts.objects.T_world_object[row_s[ok]])
                 @ Twr)
        return apply_per_point(xyz, D, which)


class DopplerTrackCorrector(Corrector):
    """``dyn-vkf`` (ours): full object velocity from the ``v_r`` of its points, Kalman-tracked per track id.

    A rigid object translating with velocity ``v`` gives each of its points
    ``v_r_compensated_i = u_i . v`` (``u_i`` the line of sight): one scan sees ``v`` from several
    directions, and the directions change from scan to scan. Road users move on the ground, so the
    state is the horizontal velocity ``v = (vx, vy)`` in the current radar frame (radar x-y plane,
    the radar is mounted level) with covariance ``P``, one filter per labelled track id (points
    assigned to the box grown by ``margin``):

    - new track: ``v = 0``, ``P = R_h diag(sigma_along^2, sigma_lateral^2) R_h^T`` about the box
      heading (vehicles move along their heading; ``sigma_lateral`` larger for pedestrians);
    - predict: rotate by the ego rotation ``R_cur_prev`` and add ``(accel_sigma dt)^2 I``;
    - update (information form, all points at once): ``P+ = inv(inv(P) + U^T U / s^2 + n n^T / s_lat^2)``,
      ``v+ = P+ (inv(P) v + U^T v_rc / s^2)`` with ``U`` the points' horizontal line-of-sight
      components and ``n`` the box's lateral direction (a pseudo-measurement ``n . v = 0``: no
      side-slip). Points whose residual exceeds ``gate`` (m/s) against the prediction (once the
      track is established) and then against the first fit are left out (ground returns inside
      the enlarged box, wheels, multipath).

    Correction of a point of track k in scan i: ``+ v_k(ref) * (t_ref - t_i)`` when
    ``|v_k| > min_speed`` (translation only, the track's filtered velocity at the reference scan).
    Needs labels (track ids, headings); on unlabelled data it leaves points ego-compensated only.
    Tracks unseen for ``max_age`` scans are dropped; a break in the ego-motion resets all tracks.
    """

    name = "dyn-vkf"

    def __init__(self, margin: float = DEFAULT_MARGIN, sigma_vr: float = 0.15, sigma_along: float = 10.0,
                 sigma_lateral: float = 0.3, sigma_lateral_pedestrian: float = 1.0, accel_sigma: float = 3.0,
                 gate: float = 1.0, min_speed: float = 0.3, max_age: int = 10):
        self.margin, self.sigma_vr, self.gate = float(margin), float(sigma_vr), float(gate)
        self.sigma_along, self.sigma_lateral = float(sigma_along), float(sigma_lateral)
        self.sigma_ped, self.accel_sigma = float(sigma_lateral_pedestrian), float(accel_sigma)
        self.min_speed, self.max_age = float(min_speed), int(max_age)
        self.reset()

    def reset(self) -> None:
        self.tracks: dict[int, list] = {}  # track id -> [v (2,), P (2, 2), scans since last update, updates]

    def _lateral_sigma(self, cls: str) -> float:
        return self.sigma_ped if str(cls).lower().startswith("ped") else self.sigma_lateral

    def _prior(self, yaw: float, cls: str) -> np.ndarray:
        c, s = np.cos(yaw), np.sin(yaw)
        R = np.array([[c, -s], [s, c]])
        return R @ np.diag([self.sigma_along ** 2, self._lateral_sigma(cls) ** 2]) @ R.T

    def _update(self, v, P, U, z, n_lat, s_lat):
        """Information-form update with the points' ``u_i . v = v_rc_i`` and the heading pseudo-row."""
        info = _inv2(P)
        w = 1.0 / self.sigma_vr ** 2
        P_new = _inv2(info + w * (U.T @ U) + np.outer(n_lat, n_lat) / s_lat ** 2)
        return P_new @ (info @ v + w * (U.T @ z)), P_new

    def prepare(self, obs, T_cur_prev, dt):
        if T_cur_prev is None:
            self.reset()
        else:
            R = T_cur_prev[:2, :2]
            q = (self.accel_sigma * (dt or 0.1)) ** 2 * np.eye(2)
            for tr in self.tracks.values():
                tr[0], tr[1], tr[2] = R @ tr[0], R @ tr[1] @ R.T + q, tr[2] + 1
        labels = obs.labels
        xyz = obs.radar[:, :3].astype(np.float64)
        assign = assign_to_boxes(xyz, labels, self.margin)
        r = np.linalg.norm(xyz, axis=1)
        u = np.divide(xyz[:, :2], r[:, None], out=np.zeros((len(xyz), 2)), where=r[:, None] > 0)
        vrc = obs.radar[:, 5].astype(np.float64)
        order = np.argsort(assign, kind="stable")
        bounds = np.searchsorted(assign[order], np.arange(len(labels) + 1))
        for k, tid in enumerate(np.asarray(labels.track_id).tolist()):
            pts = order[bounds[k]:bounds[k + 1]]
            tr = self.tracks.get(tid)
            if tr is None:
                tr = self.tracks[tid] = [np.zeros(2), self._prior(labels.yaw[k], labels.cls[k]), 0, 0]
            if len(pts) == 0:
                continue
            n_lat, s_lat = np.array([-np.sin(labels.yaw[k]), np.cos(labels.yaw[k])]), self._lateral_sigma(labels.cls[k])
            if tr[3] > 0:  # established: gate against the prediction first
                res = np.abs(vrc[pts] - u[pts] @ tr[0])
                tol = self.gate + 3 * np.sqrt(np.einsum("ni,ij,nj->n", u[pts], tr[1], u[pts]))
                if (res <= tol).any():
                    pts = pts[res <= tol]
            v, P = self._update(tr[0], tr[1], u[pts], vrc[pts], n_lat, s_lat)
            keep = np.abs(vrc[pts] - u[pts] @ v) <= self.gate
            if 0 < keep.sum() < len(pts):
                v, P = self._update(tr[0], tr[1], u[pts[keep]], vrc[pts[keep]], n_lat, s_lat)
            tr[0], tr[1], tr[2], tr[3] = v, P, 0, tr[3] + 1
        self.tracks = {t: tr for t, tr in self.tracks.items() if tr[2] <= self.max_age}
        ids = np.array(sorted(self.tracks), np.int64)
        vel = np.zeros((len(ids), 3))
        if len(ids):
            vel[:, :2] = [self.tracks[t][0] for t in ids.tolist()]
        track = np.asarray(labels.track_id, np.int64)
        track_of_point = track[np.maximum(assign, 0)] if len(track) else np.zeros(len(assign), np.int64)
        return {"track_of_point": np.where(assign >= 0, track_of_point, -1), "ids": ids, "vel": vel}

    def correct(self, xyz, scan, ref):
        tp = scan.state["track_of_point"]
        ids, vel = ref.state["ids"], ref.state["vel"]
        if len(ids) == 0 or not (tp >= 0).any():
            return xyz
        pos = np.clip(np.searchsorted(ids, tp), 0, len(ids) - 1)
        ok = (tp >= 0) & (ids[pos] == tp)
        ok &= (np.linalg.norm(vel, axis=1) > self.min_speed)[pos]
        out = xyz.copy()
        out[ok] += vel[pos[ok]] * (ref.time - scan.time)
        return out


def _inv2(A: np.ndarray) -> np.ndarray:
    """Inverse of a 2 x 2 matrix in closed form (np.linalg.inv's overhead dominates at this size)."""
    a, b, c, d = A[0, 0], A[0, 1], A[1, 0], A[1, 1]
    return np.array([[d, -b], [-c, a]]) / (a * d - b * c)


CORRECTORS = {
    "none": Corrector,
    "dyn-gt": BoxCorrector,
    "dyn-vrr": RadialVelocityCorrector,
    "dyn-vkf": DopplerTrackCorrector,
    "dyn-oracle": OracleCorrector,
    "dyn-pcac": __import__("accumulate.pcac", fromlist=["dyn_pcac"]).dyn_pcac,  # lazy: torch loads when built
}


def make_corrector(name: str, **options) -> Corrector:
    """The corrector registered as ``name`` with keyword ``options`` (e.g. ``margin=0.3``)."""
    return build(CORRECTORS, name, "dynamic corrector", **options)


__all__ = ["CORRECTORS", "Corrector", "BoxCorrector", "RadialVelocityCorrector", "OracleCorrector",
           "DopplerTrackCorrector", "make_corrector", "assign_to_boxes", "box_poses", "apply_per_point"]
