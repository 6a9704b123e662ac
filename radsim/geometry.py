"""Rigid-transform helpers shared by the simulator and the methods.

Convention: ``T_a_b`` is a 4x4 float64 matrix that maps points from frame ``b`` into frame ``a``
(the VoD devkit's ``t_target_source``). Every function is vectorised over leading axes, so a
stack of poses ``(..., 4, 4)`` works wherever one pose does.

Twists (SE(3) exponential coordinates) follow ``scipy.spatial.transform.RigidTransform``:
``xi = [rotvec, rho]`` (rad, m), ``T = se3_exp(xi)``, ``xi = se3_log(T)``; a constant body twist
applied for ``f`` times as long is ``scale_motion(T, f) = se3_exp(f * se3_log(T))``.
"""
from __future__ import annotations

import numpy as np


def _transform():
    """``scipy.spatial.transform`` (imported on first use: importing ``scipy.spatial`` costs
    0.3-0.8 s, which every process importing radsim would pay even if it never rotates anything)."""
    from scipy.spatial import transform

    return transform


def make_T(R: np.ndarray | None = None, t: np.ndarray | None = None) -> np.ndarray:
    """Build ``(..., 4, 4)`` transforms from rotations ``(..., 3, 3)`` and translations ``(..., 3)``."""
    R = np.eye(3) if R is None else np.asarray(R, dtype=np.float64)
    t = np.zeros(3) if t is None else np.asarray(t, dtype=np.float64)
    shape = np.broadcast_shapes(R.shape[:-2], t.shape[:-1])
    T = np.zeros(shape + (4, 4))
    T[..., :3, :3] = R
    T[..., :3, 3] = t
    T[..., 3, 3] = 1.0
    return T


def inv_T(T: np.ndarray) -> np.ndarray:
    """Inverse of rigid transforms (uses R^T, never a general matrix inverse)."""
    T = np.asarray(T, dtype=np.float64)
    if T.shape == (4, 4):  # one pose (the common call): the same numbers without make_T's broadcasting
        Rt = T[:3, :3].T
        out = np.zeros((4, 4))
        out[:3, :3] = Rt
        out[:3, 3] = -np.einsum("ij,j->i", Rt, T[:3, 3])
        out[3, 3] = 1.0
        return out
    R = T[..., :3, :3]
    Rt = np.swapaxes(R, -1, -2)
    return make_T(Rt, -np.einsum("...ij,...j->...i", Rt, T[..., :3, 3]))


def apply_T(T: np.ndarray, points: np.ndarray) -> np.ndarray:
    """Map ``(N, 3)`` points with one ``(4, 4)`` transform (or ``(N, 4, 4)`` per-point transforms)."""
    T = np.asarray(T, dtype=np.float64)
    points = np.asarray(points, dtype=np.float64)
    if T.ndim == 2:
        return points @ T[:3, :3].T + T[:3, 3]
    return np.einsum("...ij,...j->...i", T[..., :3, :3], points) + T[..., :3, 3]


def apply_per_point(xyz: np.ndarray, transforms: np.ndarray, which: np.ndarray) -> np.ndarray:
    """``transforms[which[p]] @ xyz[p]`` for every point ``p``; ``which = -1`` leaves the point as it is."""
    out = np.array(xyz, dtype=np.float64, copy=True)
    sel = which >= 0
    if sel.any() and len(transforms):
        T = transforms[which[sel]]
        out[sel] = np.einsum("nij,nj->ni", T[:, :3, :3], out[sel]) + T[:, :3, 3]
    return out


def rotate(T: np.ndarray, vectors: np.ndarray) -> np.ndarray:
    """Rotate free vectors (velocities, normals) with the rotation part of ``T``."""
    T = np.asarray(T, dtype=np.float64)
    if T.ndim == 2:
        return np.asarray(vectors, dtype=np.float64) @ T[:3, :3].T
    return np.einsum("...ij,...j->...i", T[..., :3, :3], vectors)


def T_from_xyz_rpy(xyz, rpy) -> np.ndarray:
    """Transform from a translation and roll/pitch/yaw (extrinsic x-y-z = intrinsic z-y'-x'')."""
    R = _transform().Rotation.from_euler("ZYX", np.asarray(rpy, dtype=np.float64)[..., ::-1]).as_matrix()
    return make_T(R, xyz)


def rpy_from_R(R: np.ndarray) -> np.ndarray:
    """Roll, pitch, yaw (rad) of rotations ``(..., 3, 3)``: the inverse of :func:`T_from_xyz_rpy`'s rotation."""
    return _transform().Rotation.from_matrix(np.asarray(R, dtype=np.float64)).as_euler("ZYX")[..., ::-1]


def T_from_vec6(vec: np.ndarray) -> np.ndarray:
    """``[tx, ty, tz, rx, ry, rz]`` (translation, rotation vector) -> 4x4."""
    vec = np.asarray(vec, dtype=np.float64)
    return make_T(_transform().Rotation.from_rotvec(vec[..., 3:]).as_matrix(), vec[..., :3])


def vec6_from_T(T: np.ndarray) -> np.ndarray:
    """4x4 -> ``[tx, ty, tz, rx, ry, rz]`` (translation, rotation vector)."""
    T = np.asarray(T, dtype=np.float64)
    rv = _transform().Rotation.from_matrix(T[..., :3, :3]).as_rotvec()
    return np.concatenate([T[..., :3, 3], rv], axis=-1)


def relative_pose_error(T_est: np.ndarray, T_gt: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Translation (m) and rotation (rad) of ``inv(T_gt) @ T_est`` (KITTI-style RPE)."""
    E = inv_T(T_gt) @ np.asarray(T_est, dtype=np.float64)
    trans = np.linalg.norm(E[..., :3, 3], axis=-1)
    # the rotation angle via the rotation vector: arccos((trace - 1) / 2) cannot resolve angles
    # below ~1e-8 rad in float64
    return trans, _transform().Rotation.from_matrix(E[..., :3, :3]).magnitude()


def unit(v: np.ndarray) -> np.ndarray:
    """Normalise vectors along the last axis (zero vectors stay zero)."""
    n = np.linalg.norm(v, axis=-1, keepdims=True)
    return np.divide(v, n, out=np.zeros_like(v, dtype=np.float64), where=n > 0)


def spherical_from_xyz(xyz: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Range, azimuth (about z, from x towards y) and elevation (from the x-y plane) of points."""
    xyz = np.asarray(xyz, dtype=np.float64)
    rng = np.linalg.norm(xyz, axis=-1)
    az = np.arctan2(xyz[..., 1], xyz[..., 0])
    el = np.arcsin(np.divide(xyz[..., 2], rng, out=np.zeros_like(rng), where=rng > 0))
    return rng, az, el


def xyz_from_spherical(rng, az, el) -> np.ndarray:
    """Inverse of :func:`spherical_from_xyz`."""
    rng, az, el = (np.asarray(a, dtype=np.float64) for a in (rng, az, el))
    ce = np.cos(el)
    return np.stack([rng * ce * np.cos(az), rng * ce * np.sin(az), rng * np.sin(el)], axis=-1)


def skew(w: np.ndarray) -> np.ndarray:
    """``(..., 3, 3)`` cross-product matrices of ``(..., 3)`` vectors: ``skew(w) @ x == np.cross(w, x)``."""
    w = np.asarray(w, dtype=np.float64)
    W = np.zeros(w.shape[:-1] + (3, 3))
    W[..., 0, 1], W[..., 0, 2], W[..., 1, 2] = -w[..., 2], w[..., 1], -w[..., 0]
    W[..., 1, 0], W[..., 2, 0], W[..., 2, 1] = w[..., 2], -w[..., 1], w[..., 0]
    return W


def se3_exp(xi: np.ndarray) -> np.ndarray:
    """``(..., 4, 4)`` rigid motions of twists ``xi = [rotvec, rho]`` ``(..., 6)`` (closed form).

    Equal to ``RigidTransform.from_exp_coords(xi).as_matrix()`` to rounding, without its per-call
    overhead (em-dicp evaluates a dozen exponentials per solver iteration). Below ``|rotvec|^2 =
    1e-12`` the coefficients are Taylor series (error O(theta^4)).
    """
    xi = np.asarray(xi, dtype=np.float64)
    w, rho = xi[..., :3], xi[..., 3:]
    th2 = (w[..., None, :] @ w[..., :, None])[..., 0, 0]  # matmul: the same rounding for one twist or a stack
    K = skew(w)
    K2 = K @ K
    small = th2 < 1e-12
    th2s = np.where(small, 1.0, th2)
    th = np.sqrt(th2s)
    sin, cos = np.sin(th), np.cos(th)
    a = np.where(small, 1.0 - th2 / 6.0, sin / th)[..., None, None]
    b = np.where(small, 0.5 - th2 / 24.0, (1.0 - cos) / th2s)[..., None, None]
    c = np.where(small, 1.0 / 6.0 - th2 / 120.0, (th - sin) / (th2s * th))[..., None, None]
    eye = np.eye(3)
    return make_T(eye + a * K + b * K2, ((eye + b * K + c * K2) @ rho[..., None])[..., 0])


def se3_log(T: np.ndarray) -> np.ndarray:
    """``(..., 6)`` twists ``[rotvec, rho]`` of rigid motions ``(..., 4, 4)`` (inverse of :func:`se3_exp`)."""
    T = np.asarray(T, dtype=np.float64)
    if T.ndim == 3 and len(T) == 0:
        return np.zeros((0, 6))
    return _transform().RigidTransform.from_matrix(T).as_exp_coords()


def scale_motion(T: np.ndarray, factor: float) -> np.ndarray:
    """``exp(factor * log(T))`` of rigid motions ``(..., 4, 4)``: the same constant twist for ``factor`` times as long.

    Motion measured between two delivery ticks becomes the motion between two radar captures
    with ``factor = capture interval / tick interval``.
    """
    T = np.asarray(T, dtype=np.float64)
    if T.ndim == 3 and len(T) == 0:
        return T.copy()
    return _transform().RigidTransform.from_exp_coords(se3_log(T) * factor).as_matrix()


def point_velocity(v_origin: np.ndarray, omega: np.ndarray, origin: np.ndarray, points: np.ndarray) -> np.ndarray:
    """Rigid-body velocity of ``points``: ``v_origin + omega x (p - origin)`` (all in one frame)."""
    return v_origin + np.cross(omega, np.asarray(points, dtype=np.float64) - origin)
