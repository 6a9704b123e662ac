"""The one configuration object of the PCAc model, its training and its inference.

Presets: ``default`` (with Doppler), ``no-doppler`` (geometry only, as PCAc was run on VoD by the
seed paper) and ``tiny`` (a few hundred parameters' worth of channels, for the tests). Units are
in the comments: metres, seconds, m/s. Stored in every checkpoint as ``to_dict()``.
"""
from __future__ import annotations

from dataclasses import dataclass

from radsim.config import Config, require


@dataclass
class PcacConfig(Config):
    # --- input --------------------------------------------------------------------------------
    scans: int = 5  # scans per window (the newest is the reference)
    doppler: bool = True  # read v_r (False: x, y, z, RCS and scan age only)
    nominal_interval: float = 0.1  # s, delivery period; the start of the interval fit
    # --- per-scan encoder (k-NN edge convolutions) ---------------------------------------------
    enc_channels: int = 32
    enc_k: int = 12  # neighbours per point within its scan
    desc_dim: int = 16  # matching descriptor
    # --- ego head ------------------------------------------------------------------------------
    doppler_irls: int = 3  # reweighting passes of the Doppler least squares
    doppler_cauchy: float = 0.2  # m/s, scale of the Cauchy reweighting
    match_sigmas: tuple = (1.0, 0.6, 0.4, 0.3)  # m, soft-matching kernel per outer iteration
    match_sigmas_geometry: tuple = (3.0, 2.0, 1.2, 0.8, 0.5, 0.3)  # m, without Doppler (from identity)
    match_sigma_z: float = 1.5  # m, the radar's elevation is coarse: a loose vertical kernel
    sinkhorn_iters: int = 3
    match_points: int = 128  # per scan: the most reliable static points take part in the matching
    # --- spatio-temporal module ----------------------------------------------------------------
    st_channels: int = 48
    st_k: int = 12  # neighbours over the ego-compensated window
    # --- instances (test time) -----------------------------------------------------------------
    dynamic_threshold: float = 0.5  # probability of the dynamic class
    cluster_radius: float = 0.8  # m, BEV link distance of offset-shifted points
    cluster_min_points: int = 2
    # --- per-instance motion -------------------------------------------------------------------
    motion_channels: int = 32
    doppler_sigma: float = 0.15  # m/s, radial-velocity noise of one detection (Doppler rows)
    trail_sigma: float = 0.5  # m, scatter of one detection around its scan's object centroid (trail rows)
    # --- losses (each term is in metres or m/s; weights are unitless) --------------------------
    w_doppler: float = 1.0
    w_static: float = 0.5
    w_ego: float = 2.0
    w_seg: float = 1.0
    w_offset: float = 0.5
    w_velocity: float = 0.3
    w_motion: float = 1.0
    dynamic_class_weight: float = 3.0  # cross-entropy weight of the (rare) dynamic class
    # --- optimisation --------------------------------------------------------------------------
    lr: float = 2e-3
    lr_decay: float = 0.94  # per epoch (exponential)
    weight_decay: float = 1e-4
    batch_size: int = 4  # windows per step
    grad_clip: float = 5.0
    given_ego_share: float = 0.5  # share of training windows compensated by the odometry chain (em-p)

    @classmethod
    def _preset_table(cls) -> dict[str, dict]:
        return {"default": {}, "no-doppler": {"doppler": False},
                "tiny": {"enc_channels": 8, "desc_dim": 4, "st_channels": 8, "motion_channels": 8,
                         "enc_k": 4, "st_k": 6}}

    def validate(self) -> None:
        require(isinstance(self.scans, int) and self.scans >= 2, "scans", f"must be an integer >= 2, got {self.scans!r}")
        for key in ("enc_channels", "enc_k", "desc_dim", "st_channels", "st_k", "motion_channels",
                    "batch_size", "cluster_min_points", "sinkhorn_iters", "match_points"):
            v = getattr(self, key)
            require(isinstance(v, int) and v >= 1, key, f"must be an integer >= 1, got {v!r}")
        for key in ("nominal_interval", "doppler_cauchy", "match_sigma_z", "cluster_radius", "doppler_sigma",
                    "trail_sigma", "lr"):
            require(float(getattr(self, key)) > 0, key, f"must be > 0, got {getattr(self, key)!r}")
        for key in ("match_sigmas", "match_sigmas_geometry"):
            v = getattr(self, key)
            require(len(v) >= 1 and all(float(s) > 0 for s in v), key, f"must be a non-empty list of sigmas > 0, got {v!r}")
        require(0.0 < self.dynamic_threshold < 1.0, "dynamic_threshold", f"must lie in (0, 1), got {self.dynamic_threshold!r}")
        require(0.0 <= self.given_ego_share <= 1.0, "given_ego_share", f"must lie in [0, 1], got {self.given_ego_share!r}")
        require(0.0 < self.lr_decay <= 1.0, "lr_decay", f"must lie in (0, 1], got {self.lr_decay!r}")

    @property
    def sigmas(self) -> tuple:
        """The matching schedule this variant uses (m)."""
        return tuple(self.match_sigmas if self.doppler else self.match_sigmas_geometry)


__all__ = ["PcacConfig"]
