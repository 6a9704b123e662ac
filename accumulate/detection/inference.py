"""Decoding the head's outputs into boxes (score threshold, direction bins, rotated NMS)."""
from __future__ import annotations

import numpy as np
import torch

from .config import DetectorConfig
from .nms import rotated_nms
from .targets import decode, limit_period


def postprocess(cfg: DetectorConfig, anchors: torch.Tensor, cls: torch.Tensor, box: torch.Tensor,
                dir_: torch.Tensor) -> list[dict]:
    """Per sample ``{"boxes" (K, 7) radar frame, "scores" (K,), "classes" (K,)}``, best first.

    As OpenPCDet's PointPillars: sigmoid scores, each anchor labelled with its best class
    (class-agnostic NMS), boxes under ``score_threshold`` dropped, the heading flipped into the
    predicted direction bin (yaw = ((yaw - offset) mod pi) + offset + pi * bin), then rotated
    BEV NMS at ``nms_threshold`` on the top ``nms_pre_max`` and at most ``nms_post_max`` kept.
    """
    out = []
    with torch.no_grad():
        prob = torch.sigmoid(cls)
        boxes = decode(box, anchors[None])
        dir_bin = dir_.argmax(-1)
        rot = limit_period(boxes[..., 6] - cfg.dir_offset, 0.0, np.pi)
        boxes[..., 6] = rot + cfg.dir_offset + np.pi * dir_bin.to(boxes.dtype)
        scores, labels = prob.max(-1)
        for b in range(cls.shape[0]):
            keep = torch.nonzero(scores[b] >= cfg.score_threshold).squeeze(1)
            bx = boxes[b, keep].double().numpy()
            sc = scores[b, keep].double().numpy()
            lb = labels[b, keep].numpy()
            k = rotated_nms(bx[:, [0, 1, 3, 4, 6]], sc, cfg.nms_threshold, cfg.nms_pre_max, cfg.nms_post_max)
            bx = bx[k]
            bx[:, 6] = limit_period(bx[:, 6], 0.5, 2 * np.pi)  # into [-pi, pi)
            out.append({"boxes": bx, "scores": sc[k], "classes": lb[k].astype(np.int64)})
    return out
