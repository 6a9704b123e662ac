"""What a radar scan reports: :class:`RadarDetections`, one row per detection, with its truth."""
from __future__ import annotations

from dataclasses import dataclass, fields

import numpy as np


@dataclass
class RadarDetections:
    """One radar scan's detections, radar frame. One row per detection.

    Attributes:
        xyz: (N, 3) measured position.
        rcs_dbsm: (N,) measured RCS (dBsm), from the measured power and the radar equation.
        v_r: (N,) measured radial velocity (VoD sign: negative approaching), aliased if enabled.
        instance: (N,) int64: track id >= 0, ``STATIC``, ``FALSE_ALARM`` or ``GHOST``.
        true_xyz: (N, 3) noise-free position: the power-weighted centre of the returns of the
            detection's own object in its cell (the mirror position for ghosts; NaN for false alarms).
        body_xyz: (N, 3) the same point in its object's frame (world frame for STATIC; NaN for
            false alarms and ghosts).
        snr_db: (N,) measured SNR (dB).
        true_v_r: (N,) noise-free, unaliased radial velocity of the detection's own returns
            (micro-Doppler included when on; mirror-path value for ghosts; NaN for false alarms).
        object_index: (N,) int64 row in the world's object table of the dominant return (-1 for
            false alarms and ghosts).
        n_returns: (N,) int64 number of returns merged into the detection (0 for false alarms,
            the source cell's count for ghosts).
    """

    xyz: np.ndarray
    rcs_dbsm: np.ndarray
    v_r: np.ndarray
    instance: np.ndarray
    true_xyz: np.ndarray
    body_xyz: np.ndarray
    snr_db: np.ndarray
    true_v_r: np.ndarray
    object_index: np.ndarray
    n_returns: np.ndarray

    def __len__(self) -> int:
        return len(self.v_r)

    @classmethod
    def empty(cls) -> "RadarDetections":
        z3, z = np.zeros((0, 3)), np.zeros(0)
        zi = np.zeros(0, np.int64)
        return cls(z3, z, z, zi, z3, z3, z, z, zi, zi)

    def subset(self, index: np.ndarray) -> "RadarDetections":
        """Rows selected by a boolean mask or an index array."""
        return RadarDetections(**{f.name: getattr(self, f.name)[index] for f in fields(self)})

    @staticmethod
    def concatenate(parts: list["RadarDetections"]) -> "RadarDetections":
        return RadarDetections(**{f.name: np.concatenate([getattr(p, f.name) for p in parts])
                                  for f in fields(RadarDetections)})


__all__ = ["RadarDetections"]
