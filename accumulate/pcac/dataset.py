"""Training windows: (inputs from observations, targets from truth) over generated trees or frames.

::

    ds = PcacWindows.from_trees(["data_urban", "data_intersection"], split="train", scans=5)
    ds = PcacWindows.from_sequences([frames_seq0, frames_seq1], scans=5)     # simulator frames
    inputs, targets = ds[i]

Every frame is the newest of one sample: ``scans`` consecutive frames of its sequence (fewer at
a sequence start, as the accumulator sees them there); its inputs carry
the odometry pose chain (em-p's) as ``T_given``, so training can compensate some windows with it
(``PcacConfig.given_ego_share``) and the corrector meets that kind of ego error at test time.
"""
from __future__ import annotations

from pathlib import Path

from radsim.frame import Frame

from .data import WindowInputs, odometry_chain, scan_velocity, window_ends, window_inputs
from .targets import WindowTargets, window_targets


class PcacWindows:
    """A list of ``(WindowInputs, WindowTargets)``, built once and kept in memory."""

    def __init__(self, samples: list[tuple[WindowInputs, WindowTargets]], sources: list[str] | None = None):
        self.samples = samples
        self.sources = sources or []

    def __len__(self) -> int:
        return len(self.samples)

    def __getitem__(self, i: int) -> tuple[WindowInputs, WindowTargets]:
        return self.samples[i]

    @classmethod
    def from_sequences(cls, sequences: list[list[Frame]], scans: int = 5, sources=None) -> "PcacWindows":
        """Windows of frames with truth, one list of frames per sequence (in order)."""
        samples = []
        for frames in sequences:
            velocities = [scan_velocity(f.observation) for f in frames]
            for _, j in window_ends([len(frames)], scans):
                n = min(scans, j + 1)
                win = [frames[j - s] for s in range(n)]  # newest first
                obs = [f.observation for f in win]
                inputs = window_inputs(obs, odometry_chain(obs), [velocities[j - s] for s in range(n)])
                samples.append((inputs, window_targets(win)))
        return cls(samples, sources)

    @classmethod
    def from_trees(cls, roots, split: str | None = "train", scans: int = 5, progress=None) -> "PcacWindows":
        """Windows of the ``split`` frames (``lidar/ImageSets``) of generated trees with truth."""
        from radsim.datasets.vod import VodDataset

        sequences, sources = [], []
        for root in roots:
            ds = VodDataset(root, lidar=False, split=split)
            for clip in ds.sequences():
                frames = [ds[i] for i in clip.indices]
                if any(f.truth is None for f in frames):
                    missing = next(f.observation.frame_id for f in frames if f.truth is None)
                    raise ValueError(f"{Path(root) / 'ground_truth' / (str(missing) + '.npz')}: missing; "
                                     f"training needs a tree written by radsim generate (exact truth)")
                sequences.append(frames)
                sources.append(f"{root}:{clip.sequence}")
                if progress is not None:
                    progress(len(sequences))
        return cls.from_sequences(sequences, scans, sources)


__all__ = ["PcacWindows"]
