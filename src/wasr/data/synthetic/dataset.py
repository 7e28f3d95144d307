"""The generator as a training set: frame i drawn from (seed, i) when it is read, nothing on disk."""

from __future__ import annotations

import numpy as np

from .scene import IGNORE, generate_scenes

IGNORE_INDEX = 255  # the training sets' "do not learn from" (wasr.data.datasets)


class SyntheticScenes:
    """``frames`` independent scenes of ``wasr synth --layout mastr`` (the same frames, before their JPEG
    files), at ``size`` (width, height); items as the datasets on disk give them (:mod:`wasr.data.datasets`):
    labels with the ignore band as ``IGNORE_INDEX``, the horizon mask when ``imu``, ``context`` frames
    before each image.  Nothing can be bad, so nothing is checked up front (``generated``)."""

    generated = True

    def __init__(self, frames: int, seed: int, size: tuple[int, int], imu: bool = False, context: int = 0):
        self.frames, self.seed, self.size, self.imu, self.context = frames, seed, tuple(size), imu, context
        self.root = f"synthetic scenes (seed {seed}, {frames} frames at {size[0]}x{size[1]})"

    def __len__(self) -> int:
        return self.frames

    def __getitem__(self, index: int) -> dict:
        if not 0 <= index < self.frames:
            raise IndexError(index)
        frame = next(generate_scenes(self.seed, 1, self.size, start=index, context=self.context))
        labels = np.where(frame.labels == IGNORE, IGNORE_INDEX, frame.labels).astype(np.uint8)
        item = {"name": frame.name, "image": frame.image, "labels": labels,
                "imu": frame.horizon.astype(np.uint8) if self.imu else None}
        if self.context:
            item["context"] = list(frame.context)
        return item
