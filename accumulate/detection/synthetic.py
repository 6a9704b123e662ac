"""A tiny synthetic VoD-layout detection dataset (tests, benchmarks, smoke runs).

Boxes of Car / Pedestrian / Cyclist stand on the ground in the camera's field of view; radar
points are sampled on each box's faces (more for bigger objects) with class-typical RCS and a
random radial velocity, plus uniform clutter. It is written with the VoD file writers, so it
reads back exactly as a real tree: ``radar/training/{velodyne,calib}``,
``lidar/training/{calib,label_2}``. It exercises the code path; it says nothing about real radar.
"""
from __future__ import annotations

from pathlib import Path

import numpy as np

from radsim.datasets.vod_files import labels_to_kitti, write_bin, write_calib, write_labels
from radsim.frame import Labels
from radsim.sensors.rig import SensorRig

SIZES = {"Car": (4.2, 1.8, 1.5), "Pedestrian": (0.7, 0.6, 1.75), "Cyclist": (1.8, 0.6, 1.7)}
RCS = {"Car": 10.0, "Pedestrian": -8.0, "Cyclist": -2.0}
POINTS = {"Car": 24, "Pedestrian": 8, "Cyclist": 10}
GROUND_Z = -0.75  # the rig's radar sits ~0.75 m above the ground


def make_frame(rng: np.random.Generator, n_objects: int = 6, n_clutter: int = 30, max_range: float = 48.0):
    """``(points (N, 7) float32 radar frame, Labels)`` of one random frame (objects within ``max_range`` m ahead)."""
    # candidate slots on a coarse grid inside the camera FoV (+-30 deg), 4 m apart (+-1 m jitter)
    xs, ys = np.meshgrid(np.arange(6.0, max_range, 4.0), np.arange(-24.0, 24.1, 4.0))
    slots = np.column_stack([xs.ravel(), ys.ravel()])
    slots = slots[np.abs(np.arctan2(slots[:, 1], slots[:, 0])) < np.radians(28)]
    pick = slots[rng.choice(len(slots), size=min(n_objects, len(slots)), replace=False)]
    pick = pick + rng.uniform(-1.0, 1.0, pick.shape)
    names = rng.choice(list(SIZES), size=len(pick))
    size = np.array([SIZES[c] for c in names]) * rng.uniform(0.95, 1.05, (len(pick), 3))
    yaw = rng.uniform(-np.pi, np.pi, len(pick))
    centre = np.column_stack([pick, GROUND_Z + size[:, 2] / 2])
    pts = []
    for c, ctr, s, y in zip(names, centre, size, yaw):
        n = POINTS[c]
        local = rng.uniform(-0.5, 0.5, (n, 3)) * s
        face = rng.integers(0, 2, n)  # snap to a length or width face
        axis = np.where(face == 0, 0, 1)
        local[np.arange(n), axis] = np.sign(local[np.arange(n), axis]) * s[axis] / 2
        cy, sy = np.cos(y), np.sin(y)
        xyz = local @ np.array([[cy, sy, 0], [-sy, cy, 0], [0, 0, 1]]) + ctr
        feat = np.column_stack([xyz, RCS[c] + rng.normal(0, 3, n), np.full(n, rng.normal(0, 3)),
                                np.full(n, rng.normal(0, 3)), -rng.integers(0, 3, n)])
        pts.append(feat)
    r = rng.uniform(3, max_range, n_clutter)
    az = rng.uniform(-0.5, 0.5, n_clutter)
    clutter = np.column_stack([r * np.cos(az), r * np.sin(az), rng.uniform(-0.7, 1.5, n_clutter),
                               rng.normal(-10, 5, n_clutter), rng.normal(0, 0.3, n_clutter),
                               rng.normal(0, 0.3, n_clutter), -rng.integers(0, 3, n_clutter)])
    points = np.concatenate(pts + [clutter]).astype(np.float32)
    labels = Labels(names.astype("<U16"), np.arange(len(pick), dtype=np.int64), centre, size, yaw,
                    np.zeros(len(pick), np.int64))
    return points, labels


def write_dataset(root, n_frames: int = 8, seed: int = 0, n_objects: int = 6, max_range: float = 48.0) -> Path:
    """Write ``n_frames`` random frames under ``root`` in the VoD layout; returns ``root``."""
    root = Path(root)
    rig = SensorRig()
    rng = np.random.default_rng(seed)
    for i in range(n_frames):
        fid = f"{i:05d}"
        points, labels = make_frame(rng, n_objects, max_range=max_range)
        write_bin(root / "radar" / "training" / "velodyne" / f"{fid}.bin", points)
        write_calib(root / "radar" / "training" / "calib" / f"{fid}.txt", rig.T_camera_radar, rig.P2)
        write_calib(root / "lidar" / "training" / "calib" / f"{fid}.txt", rig.T_camera_lidar, rig.P2)
        write_labels(root / "lidar" / "training" / "label_2" / f"{fid}.txt",
                     labels_to_kitti(labels, rig.T_camera_radar, rig.P2, T_camera_lidar=rig.T_camera_lidar))
    return root
