"""Detector configuration and its two presets.

``vod`` is the PointPillars configuration published with the VoD devkit (OpenPCDet,
``PP-Radar.md``); ``slim`` keeps everything but the capacity and resolution so that it trains on
two CPU cores (0.32 m pillars -> 160 x 160 grid, 32/64/128 filters, 1/2/2 layers).
Distances are metres in the radar frame (x forward, y left, z up); angles radians.

::

    cfg = DetectorConfig.preset("slim", batch_size=8)   # a preset with fields overridden
    DetectorConfig.presets()                             # ('vod', 'slim')
    DetectorConfig.from_dict(cfg.to_dict()) == cfg       # as stored in checkpoints
"""
from __future__ import annotations

import math
from dataclasses import dataclass

from radsim.config import Config, finite, require


@dataclass
class DetectorConfig(Config):
    """Every setting of the detector: input, network, anchors, losses, post-processing, training.

    A :class:`radsim.config.Config`: validated on construction (``ConfigError`` naming the field),
    ``preset`` / ``presets``, ``to_dict`` / ``from_dict`` (tuple fields come back as tuples).
    ``name`` is the preset it came from, recorded in checkpoints.
    """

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

    @classmethod
    def _preset_table(cls) -> dict[str, dict]:
        return {
            "vod": {},
            "slim": dict(name="slim", pillar_size=0.32, pfn_channels=32, layer_nums=(1, 2, 2),
                         num_filters=(32, 64, 128), upsample_filters=(64, 64, 64), batch_size=4),
        }

    def validate(self) -> None:
        """Raise :class:`~radsim.config.ConfigError` naming the field and what is allowed."""
        require(isinstance(self.name, str) and self.name != "", "name",
                f"must be a non-empty string, got {self.name!r}")
        pr = self.point_range
        require(_numbers(pr, 6), "point_range", f"must be 6 numbers x0, y0, z0, x1, y1, z1 (m), got {pr!r}")
        require(pr[3] > pr[0] and pr[4] > pr[1] and pr[5] > pr[2], "point_range",
                f"must have x1 > x0, y1 > y0, z1 > z0, got {tuple(pr)}")
        for name in ("pillar_size", "bn_momentum", "focal_gamma", "smooth_l1_beta", "lr", "div_factor", "grad_clip"):
            require(finite(getattr(self, name)) and getattr(self, name) > 0, name,
                    f"must be > 0, got {getattr(self, name)!r}")
        for name in ("max_points", "max_pillars_train", "max_pillars_test", "pfn_channels", "nms_pre_max",
                     "nms_post_max", "batch_size"):
            require(_whole(getattr(self, name), 1), name, f"must be a whole number >= 1, got {getattr(self, name)!r}")
        for name in ("focal_alpha", "score_threshold", "nms_threshold", "pct_start"):
            require(finite(getattr(self, name)) and 0 <= getattr(self, name) <= 1, name,
                    f"must be in [0, 1], got {getattr(self, name)!r}")
        for name in ("w_cls", "w_loc", "w_dir", "weight_decay"):
            require(finite(getattr(self, name)) and getattr(self, name) >= 0, name,
                    f"must be >= 0, got {getattr(self, name)!r}")
        require(finite(self.dir_offset), "dir_offset", f"must be a finite angle (rad), got {self.dir_offset!r}")
        for name in ("fov_only", "flip_x"):
            require(isinstance(getattr(self, name), bool), name, f"must be true or false, got {getattr(self, name)!r}")
        lo_hi = self.scale_range
        require(_numbers(lo_hi, 2) and 0 < lo_hi[0] <= lo_hi[1], "scale_range",
                f"must be two numbers 0 < low <= high, got {lo_hi!r}")
        self._validate_network()
        self._validate_anchors()

    def _validate_network(self) -> None:
        n_blocks = len(self.layer_nums) if isinstance(self.layer_nums, (tuple, list)) else 0
        require(n_blocks >= 1, "layer_nums", f"must be one whole number per backbone block, got {self.layer_nums!r}")
        for name, lo in (("layer_nums", 0), ("layer_strides", 1), ("num_filters", 1), ("upsample_strides", 1),
                         ("upsample_filters", 1)):
            v = getattr(self, name)
            require(isinstance(v, (tuple, list)) and len(v) == n_blocks and all(_whole(x, lo) for x in v), name,
                    f"must be {n_blocks} whole numbers >= {lo} (one per backbone block, as layer_nums), got {v!r}")
        # every block's output is upsampled to one size before they are concatenated, and the
        # pillar grid must divide evenly down to the coarsest block
        cumulative = [math.prod(self.layer_strides[:i + 1]) for i in range(n_blocks)]
        out = [c / u for c, u in zip(cumulative, self.upsample_strides)]
        require(len(set(out)) == 1 and out[0] >= 1 and out[0].is_integer(), "upsample_strides",
                f"must bring every block to one output stride: block strides {cumulative} / upsample_strides "
                f"{list(self.upsample_strides)} = {out}")
        ny, nx = self.grid
        require(ny % cumulative[-1] == 0 and nx % cumulative[-1] == 0, "pillar_size",
                f"{self.pillar_size} m gives a {nx} x {ny} pillar grid over point_range; both must be multiples "
                f"of the backbone's total stride {cumulative[-1]}")

    def _validate_anchors(self) -> None:
        k = len(self.classes) if isinstance(self.classes, (tuple, list)) else 0
        require(k >= 1 and all(isinstance(c, str) for c in self.classes), "classes",
                f"must be one or more class names, got {self.classes!r}")
        sizes = self.anchor_sizes
        require(isinstance(sizes, (tuple, list)) and len(sizes) == k
                and all(_numbers(s, 3) and min(s) > 0 for s in sizes), "anchor_sizes",
                f"must be {k} (l, w, h) triples > 0 m, one per class, got {sizes!r}")
        for name in ("anchor_bottoms", "matched_thresholds", "unmatched_thresholds"):
            require(_numbers(getattr(self, name), k), name,
                    f"must be {k} numbers, one per class, got {getattr(self, name)!r}")
        require(all(0 <= u <= m <= 1 for u, m in zip(self.unmatched_thresholds, self.matched_thresholds)),
                "unmatched_thresholds", f"must be <= matched_thresholds, both in [0, 1], got "
                                        f"{tuple(self.unmatched_thresholds)} and {tuple(self.matched_thresholds)}")
        rot = self.anchor_rotations
        require(isinstance(rot, (tuple, list)) and len(rot) >= 1 and all(finite(r) for r in rot), "anchor_rotations",
                f"must be one or more angles (rad), got {rot!r}")

    @property
    def grid(self) -> tuple[int, int]:
        """``(ny, nx)`` of the pillar grid."""
        x0, y0, _, x1, y1, _ = self.point_range
        return int(round((y1 - y0) / self.pillar_size)), int(round((x1 - x0) / self.pillar_size))

    @property
    def feature_stride(self) -> int:
        """Pillar cells per output cell (the head runs at grid / stride)."""
        return self.layer_strides[0] // self.upsample_strides[0]


def _numbers(value, n: int) -> bool:
    """``value`` is a sequence of ``n`` finite numbers."""
    return isinstance(value, (tuple, list)) and len(value) == n and all(finite(v) for v in value)


def _whole(value, lo: int) -> bool:
    """``value`` is a whole number >= ``lo`` (an int, or a float such as 4.0 from JSON)."""
    return finite(value) and float(value).is_integer() and value >= lo


__all__ = ["DetectorConfig"]
