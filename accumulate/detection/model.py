"""PointPillars in plain torch: pillar feature net, scatter to BEV, 2D backbone, anchor head.

Tensor shapes (B = batch, P = pillars in the batch, M = points per pillar, C = channels,
ny x nx = pillar grid, H x W = head grid = grid / feature stride, A = anchors per cell =
classes x rotations, K = classes):

* ``features (P, M, 13)``, ``mask (P, M)``, ``coords (P, 3)`` = ``(batch index, iy, ix)``
* PillarFeatureNet -> ``(P, C)``; scatter -> ``(B, C, ny, nx)``; backbone -> ``(B, 3 * U, H, W)``
* head -> ``cls (B, H*W*A, K)`` logits, ``box (B, H*W*A, 7)`` residuals, ``dir (B, H*W*A, 2)``
  logits, flattened in the anchor order of :func:`accumulate.detection.targets.make_anchors`.
"""
from __future__ import annotations

import math

import torch
from torch import nn

from .config import DetectorConfig
from .pillars import NUM_PILLAR_FEATURES


class PillarFeatureNet(nn.Module):
    """Linear + BatchNorm + ReLU per point (real points only), max over each pillar's points."""

    def __init__(self, out_channels: int, in_channels: int = NUM_PILLAR_FEATURES, bn_momentum: float = 0.01):
        super().__init__()
        self.linear = nn.Linear(in_channels, out_channels, bias=False)
        self.norm = nn.BatchNorm1d(out_channels, eps=1e-3, momentum=bn_momentum)

    def forward(self, features: torch.Tensor, mask: torch.Tensor) -> torch.Tensor:
        x = torch.relu(self.norm(self.linear(features[mask])))  # (n_points, C)
        out = features.new_zeros(mask.shape + (x.shape[1],))
        out[mask] = x
        return out.max(dim=1).values  # ReLU >= 0, so empty slots (0) never win over real points


def scatter(pillar_features: torch.Tensor, coords: torch.Tensor, batch_size: int, grid: tuple[int, int]) -> torch.Tensor:
    """Pillar features ``(P, C)`` at ``coords (P, 3)`` -> BEV canvas ``(B, C, ny, nx)``."""
    ny, nx = grid
    C = pillar_features.shape[1]
    canvas = pillar_features.new_zeros(batch_size * ny * nx, C)
    flat = coords[:, 0] * (ny * nx) + coords[:, 1] * nx + coords[:, 2]
    canvas[flat] = pillar_features
    return canvas.view(batch_size, ny, nx, C).permute(0, 3, 1, 2).contiguous()


def _conv_bn_relu(cin: int, cout: int, stride: int = 1, bn_momentum: float = 0.01) -> list[nn.Module]:
    return [nn.Conv2d(cin, cout, 3, stride=stride, padding=1, bias=False),
            nn.BatchNorm2d(cout, eps=1e-3, momentum=bn_momentum), nn.ReLU()]


class Backbone2D(nn.Module):
    """OpenPCDet's ``BaseBEVBackbone``: strided blocks, each upsampled to a common size, concatenated."""

    def __init__(self, cfg: DetectorConfig, in_channels: int):
        super().__init__()
        self.blocks = nn.ModuleList()
        self.deblocks = nn.ModuleList()
        cin = in_channels
        for n, stride, cout, up, uout in zip(cfg.layer_nums, cfg.layer_strides, cfg.num_filters,
                                             cfg.upsample_strides, cfg.upsample_filters):
            m = cfg.bn_momentum
            layers = _conv_bn_relu(cin, cout, stride, m)
            for _ in range(n):
                layers += _conv_bn_relu(cout, cout, 1, m)
            self.blocks.append(nn.Sequential(*layers))
            self.deblocks.append(nn.Sequential(
                nn.ConvTranspose2d(cout, uout, up, stride=up, bias=False),
                nn.BatchNorm2d(uout, eps=1e-3, momentum=m), nn.ReLU()))
            cin = cout
        self.out_channels = sum(cfg.upsample_filters)

    def forward(self, x: torch.Tensor) -> torch.Tensor:
        ups = []
        for block, deblock in zip(self.blocks, self.deblocks):
            x = block(x)
            ups.append(deblock(x))
        return torch.cat(ups, dim=1)


class AnchorHead(nn.Module):
    """1x1 convolutions: class logits, 7 box residuals and 2 direction-bin logits per anchor."""

    def __init__(self, in_channels: int, num_anchors: int, num_classes: int, prior: float = 0.01):
        super().__init__()
        self.A, self.K = num_anchors, num_classes
        self.cls = nn.Conv2d(in_channels, num_anchors * num_classes, 1)
        self.box = nn.Conv2d(in_channels, num_anchors * 7, 1)
        self.dir = nn.Conv2d(in_channels, num_anchors * 2, 1)
        nn.init.constant_(self.cls.bias, -math.log((1 - prior) / prior))
        nn.init.normal_(self.box.weight, std=0.001)
        nn.init.zeros_(self.box.bias)

    def _flat(self, x: torch.Tensor, k: int) -> torch.Tensor:
        B, _, H, W = x.shape
        return x.view(B, self.A, k, H, W).permute(0, 3, 4, 1, 2).reshape(B, H * W * self.A, k)

    def forward(self, x: torch.Tensor):
        return self._flat(self.cls(x), self.K), self._flat(self.box(x), 7), self._flat(self.dir(x), 2)


class PointPillars(nn.Module):
    """The whole network; ``forward`` takes a collated batch (see :func:`.data.collate`)."""

    def __init__(self, cfg: DetectorConfig):
        super().__init__()
        self.cfg = cfg
        self.pfn = PillarFeatureNet(cfg.pfn_channels, bn_momentum=cfg.bn_momentum)
        self.backbone = Backbone2D(cfg, cfg.pfn_channels)
        self.head = AnchorHead(self.backbone.out_channels, len(cfg.classes) * len(cfg.anchor_rotations),
                               len(cfg.classes))

    def forward(self, features: torch.Tensor, mask: torch.Tensor, coords: torch.Tensor, batch_size: int):
        x = self.pfn(features, mask)
        x = scatter(x, coords, batch_size, self.cfg.grid)
        return self.head(self.backbone(x))


def count_parameters(model: nn.Module) -> int:
    return sum(p.numel() for p in model.parameters())
