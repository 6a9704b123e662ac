"""Rigid-transform helpers shared by the simulator and the methods.

Convention: ``T_a_b`` is a 4x4 float64 matrix that maps points from frame ``b`` into frame ``a``
(the VoD devkit's ``t_target_source``). Every function is vectorised over leading axes, so a
stack of poses ``(..., 4, 4)`` works wherever one pose does.
"""
from __future__ import annotations

import numpy as np
from scipy.spatial.transform import Rotation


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


def rotate(T: np.ndarray, vectors: np.ndarray) -> np.ndarray:
    """Rotate free vectors (velocities, normals) with the rotation part of ``T``."""
    T = np.asarray(T, dtype=np.float64)
    if T.ndim == 2:
        return np.asarray(vectors, dtype=np.float64) @ T[:3, :3].T
    return np.einsum("...ij,...j->...i", T[..., :3, :3], vectors)


def T_from_xyz_rpy(xyz, rpy) -> np.ndarray:
    """Transform from a translation and roll/pitch/yaw (extrinsic x-y-z = intrinsic z-y'-x'')."""
    R = Rotation.from_euler("ZYX", np.asarray(rpy, dtype=np.float64)[..., ::-1]).as_matrix()
    return make_T(R, xyz)


def T_from_vec6(vec: np.ndarray) -> np.ndarray:
    """``[tx, ty, tz, rx, ry, rz]`` (translation, rotation vector) -> 4x4."""
    vec = np.asarray(vec, dtype=np.float64)
    return make_T(Rotation.from_rotvec(vec[..., 3:]).as_matrix(), vec[..., :3])


def vec6_from_T(T: np.ndarray) -> np.ndarray:
    """4x4 -> ``[tx, ty, tz, rx, ry, rz]`` (translation, rotation vector)."""
    T = np.asarray(T, dtype=np.float64)
    rv = Rotation.from_matrix(T[..., :3, :3]).as_rotvec()
    return np.concatenate([T[..., :3, 3], rv], axis=-1)


def relative_pose_error(T_est: np.ndarray, T_gt: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Translation (m) and rotation (rad) of ``inv(T_gt) @ T_est`` (KITTI-style RPE)."""
    E = inv_T(T_gt) @ np.asarray(T_est, dtype=np.float64)
    trans = np.linalg.norm(E[..., :3, 3], axis=-1)
    # the rotation angle via the rotation vector: arccos((trace - 1) / 2) cannot resolve angles
    # below ~1e-8 rad in float64
    return trans, Rotation.from_matrix(E[..., :3, :3]).magnitude()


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


def point_velocity(v_origin: np.ndarray, omega: np.ndarray, origin: np.ndarray, points: np.ndarray) -> np.ndarray:
    """Rigid-body velocity of ``points``: ``v_origin + omega x (p - origin)`` (all in one frame)."""
    return v_origin + np.cross(omega, np.asarray(points, dtype=np.float64) - origin)
