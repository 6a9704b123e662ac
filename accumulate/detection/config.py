"""Detector configuration and its two presets.

``vod`` is the PointPillars configuration published with the VoD devkit (OpenPCDet,
``PP-Radar.md``); ``slim`` keeps everything but the capacity and resolution so that it trains on
two CPU cores (0.32 m pillars -> 160 x 160 grid, 32/64/128 filters, 1/2/2 layers).
Distances are metres in the radar frame (x forward, y left, z up); angles radians.
"""
from __future__ import annotations

import math
from dataclasses import asdict, dataclass, fields


@dataclass
class DetectorConfig:
    name: str = "vod"
    # input
    point_range: tuple = (0.0, -25.6, -3.0, 51.2, 25.6, 2.0)  # x0, y0, z0, x1, y1, z1
    pillar_size: float = 0.16
    max_points: int = 10
    max_pillars_train: int = 16000
    max_pillars_test: int = 40000
    fov_only: bool = True  # keep only points that project into the camera image
    # network
    pfn_channels: int = 64
    bn_momentum: float = 0.01  # OpenPCDet's; tiny runs need more (running stats lag ~1/momentum steps)
    layer_nums: tuple = (3, 5, 5)
    layer_strides: tuple = (2, 2, 2)
    num_filters: tuple = (64, 128, 256)
    upsample_strides: tuple = (1, 2, 4)
    upsample_filters: tuple = (128, 128, 128)
    # anchors, per class: (l, w, h), bottom z, match / unmatch IoU (nearest-axis BEV)
    classes: tuple = ("Car", "Pedestrian", "Cyclist")
    anchor_sizes: tuple = ((3.9, 1.6, 1.56), (0.8, 0.6, 1.73), (1.76, 0.6, 1.73))
    anchor_bottoms: tuple = (-1.78, -0.6, -0.6)
    anchor_rotations: tuple = (0.0, math.pi / 2)
    matched_thresholds: tuple = (0.6, 0.5, 0.5)
    unmatched_thresholds: tuple = (0.45, 0.35, 0.35)
    dir_offset: float = math.pi / 4
    # losses
    focal_alpha: float = 0.25
    focal_gamma: float = 2.0
    smooth_l1_beta: float = 1.0 / 9.0
    w_cls: float = 1.0
    w_loc: float = 2.0
    w_dir: float = 0.2
    # post-processing
    score_threshold: float = 0.1
    nms_threshold: float = 0.01
    nms_pre_max: int = 4096
    nms_post_max: int = 500
    # optimisation (Adam one-cycle as OpenPCDet's adam_onecycle)
    lr: float = 0.003
    batch_size: int = 16
    weight_decay: float = 0.01
    pct_start: float = 0.4
    div_factor: float = 10.0
    grad_clip: float = 10.0
    # augmentation
    flip_x: bool = True  # mirror about the x axis (y -> -y), p = 0.5
    scale_range: tuple = (0.95, 1.05)

    def to_dict(self) -> dict:
        """Plain types only (lists, floats, str), as stored in checkpoints."""
        return {k: (list(map(list, v)) if k == "anchor_sizes" else list(v) if isinstance(v, tuple) else v)
                for k, v in asdict(self).items()}

    @classmethod
    def from_dict(cls, d: dict) -> "DetectorConfig":
        names = {f.name for f in fields(cls)}
        kw = {}
        for k, v in d.items():
            if k not in names:
                continue
            kw[k] = tuple(map(tuple, v)) if k == "anchor_sizes" else tuple(v) if isinstance(v, list) else v
        return cls(**kw)

    @property
    def grid(self) -> tuple[int, int]:
        """``(ny, nx)`` of the pillar grid."""
        x0, y0, _, x1, y1, _ = self.point_range
        return int(round((y1 - y0) / self.pillar_size)), int(round((x1 - x0) / self.pillar_size))

    @property
    def feature_stride(self) -> int:
        """Pillar cells per output cell (the head runs at grid / stride)."""
        return self.layer_strides[0] // self.upsample_strides[0]


PRESETS = {
    "vod": DetectorConfig(),
    "slim": DetectorConfig(name="slim", pillar_size=0.32, pfn_channels=32, layer_nums=(1, 2, 2),
                           num_filters=(32, 64, 128), upsample_filters=(64, 64, 64), batch_size=4),
}


def get_config(name: str, **overrides) -> DetectorConfig:
    """A copy of preset ``name`` (``vod`` or ``slim``) with keyword ``overrides``."""
    if name not in PRESETS:
        raise ValueError(f"unknown detector config {name!r}; choose one of {sorted(PRESETS)}")
    d = PRESETS[name].to_dict()
    d.update(overrides)
    return DetectorConfig.from_dict(d)
