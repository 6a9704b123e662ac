"""Dynamic-object correctors: move each past point of a moving object to where it is at the reference time.

The accumulator (:mod:`accumulate.accumulator`) first moves every point of a past scan ``i`` into the
newest (reference) scan's radar frame with the composed ego-motion ``T_ref_i``; a corrector then
moves the points of moving objects by the object's own motion between the two scans. The contract
is :class:`Corrector` (write a plug-in against it, ``docs/plugins.md``).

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

Times: :func:`accumulate.timing.scan_time` (the radar capture stamp when the observation
exposes it, else the delivery time; VoD exposes none, so there every interval is the delivery
interval, 0.1 s per frame, although the scans are 75 or 150 ms apart).
"""
from __future__ import annotations

import abc

import numpy as np

from radsim.boxes import assign_to_boxes, box_poses
from radsim.geometry import apply_per_point, inv_T, scale_motion

from .registry import Capabilities
from .timing import retime_factor


DEFAULT_MARGIN = 0.2  #: m per side: the paper's box extension


def camera_pose_in_radar(obs) -> np.ndarray | None:
    """``T_odom_radar`` at the delivery tick from the odometry pose, None when not finite."""
    T = getattr(obs.poses, "T_odom_camera", None) if obs.poses is not None else None
    if T is None or not np.all(np.isfinite(T)):
        return None
    return T @ obs.calib.T_camera_radar


# --------------------------------------------------------------------------------------------
# correctors
# --------------------------------------------------------------------------------------------
class Corrector(Capabilities, abc.ABC):
    """A dynamic-object corrector: the accumulator's second step, after the ego-motion.

    Two calls, both in radar frames, metres and seconds:

    - ``prepare(item, T_cur_prev, dt) -> state``: once per new scan, in order (streaming and
      causal). ``item`` is the scan's :class:`radsim.frame.Observation` (a whole
      :class:`radsim.frame.Frame` with ``.truth`` for ``reads_truth = True`` correctors), with the
      radar scan (``radar``: (N, 7) float32 VoD columns x, y, z, RCS, ``v_r``,
      ``v_r_compensated``, time) and the ``labels`` (boxes in the radar frame); ``T_cur_prev``
      the estimated ego-motion (4, 4) from the previous scan's radar frame into this one's (None
      at a sequence start or where the estimator gave none); ``dt`` the time since the previous
      scan (:func:`accumulate.timing.scan_time`; None at a start). The accumulator keeps the
      returned state with the scan.
    - ``correct(xyz, scan, ref) -> xyz``: ``xyz`` (n, 3) float64 are the points of the past scan
      ``scan`` already moved into the newest scan ``ref``'s radar frame by the ego-motion; return
      them corrected, same shape and frame. ``scan`` and ``ref`` are
      :class:`accumulate.accumulator.Scan` entries: ``.obs``, ``.truth`` (truth readers only),
      ``.state`` (what ``prepare`` returned), ``.time`` (s), ``.T_ref`` (scan -> ref ego-motion).

    :meth:`reset` forgets the past (a new sequence, or a break in the ego-motion).
    Capabilities (:class:`accumulate.registry.Capabilities`): ``name``, ``needs_lidar``,
    ``reads_truth`` (then it gets Frames; refused on real data) and ``causal`` (the accumulator
    streams, so it accepts causal correctors only).
    """

    def reset(self) -> None:
        """Forget the past (a new sequence, or a break in the ego-motion)."""

    def prepare(self, item, T_cur_prev: np.ndarray | None, dt: float | None):
        """Per-scan work, kept with the scan as ``scan.state`` (default None)."""
        return None

    @abc.abstractmethod
    def correct(self, xyz: np.ndarray, scan, ref) -> np.ndarray:
        """The points of ``scan`` (already ego-compensated into ``ref``'s radar frame), corrected."""


class NoCorrection(Corrector):
    """``none``: ego-motion only."""

    name = "none"

    def correct(self, xyz, scan, ref):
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

    Labels are boxed at the lidar tick, the radar captures up to 25 ms off it. When the
    observations expose the radar's capture stamps (``retime=True``), ``D`` is rescaled from the
    tick interval to the capture interval (constant object twist); otherwise a moving object keeps
    an error of its speed times (offset_ref - offset_i), up to ~50 ms of motion. Points in boxes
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
            D[match] = scale_motion(D[match], factor)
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
            raise ValueError("dyn-oracle reads the truth: give the accumulator Frames with .truth (simulated data)")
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


__all__ = ["BoxCorrector", "Corrector", "DopplerTrackCorrector", "NoCorrection", "OracleCorrector",
           "RadialVelocityCorrector"]
