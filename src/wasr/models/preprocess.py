"""The network's input from a frame: the one preprocessing of training, the Detector, export and benchmarks.

``Preprocess(card)`` resizes an RGB frame to the working size (OpenCV ``INTER_AREA`` when
it shrinks the width, as averaging is the filter for shrinking, else ``INTER_LINEAR``),
scales it to [0, 1] and normalises it with the card's mean and std, channels first; a
horizon mask (or label map) is resized with nearest-neighbour, so it stays 0/1 (class
ids).  The arithmetic is the same for NumPy arrays and torch tensors on any device, so
the training set and the Detector give the same tensor for the same frame.
"""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np
import torch

from .card import ModelCard


class Preprocess:
    """A card's preprocessing at its working size, or at ``size`` (width, height)."""

    def __init__(self, card: ModelCard, size: tuple[int, int] | None = None):
        self.card = card
        self.size = card.working_size(size)
        self.mean = np.asarray(card.mean, np.float32)
        self.std = np.asarray(card.std, np.float32)

    def resize(self, image: np.ndarray) -> np.ndarray:
        """An RGB uint8 frame (H x W x 3) at the working size."""
        import cv2

        width, height = self.size
        if image.shape[:2] == (height, width):
            return image
        interpolation = cv2.INTER_AREA if image.shape[1] > width else cv2.INTER_LINEAR
        return cv2.resize(image, self.size, interpolation=interpolation)

    def resize_mask(self, mask: np.ndarray | None) -> np.ndarray | None:
        """A horizon mask or a label map (H x W) at the working size, nearest-neighbour."""
        import cv2

        if mask is None or mask.shape[:2] == (self.size[1], self.size[0]):
            return mask
        return cv2.resize(mask, self.size, interpolation=cv2.INTER_NEAREST)

    def normalise(self, pixels):
        """(pixels / 255 - mean) / std of channels-last pixels (..., H, W, 3), as float32
        channels first (..., 3, H, W); a NumPy array stays one, a tensor stays on its device."""
        if isinstance(pixels, torch.Tensor):
            x = pixels.float()
            mean, std = torch.from_numpy(self.mean).to(x.device), torch.from_numpy(self.std).to(x.device)
        else:
            x, mean, std = np.asarray(pixels, np.float32), self.mean, self.std
        x = (x / 255 - mean) / std
        return x.movedim(-1, -3) if isinstance(x, torch.Tensor) else np.moveaxis(x, -1, -3)

    def images(self, frames: Sequence[np.ndarray], device=None) -> torch.Tensor:
        """RGB frames of one size as the network's B x 3 x H x W input (float32, on ``device``)."""
        pixels = torch.from_numpy(np.stack([self.resize(frame) for frame in frames])).to(device)
        return self.normalise(pixels)

    def horizons(self, masks: Sequence[np.ndarray] | None, device=None) -> torch.Tensor | None:
        """Horizon masks as the network's B x H x W uint8 input; None for a card without IMU input."""
        if not self.card.imu or masks is None:
            return None
        return torch.from_numpy(np.stack([self.resize_mask(np.asarray(m, np.uint8)) for m in masks])).to(device)

    def __call__(self, frames: Sequence[np.ndarray], masks: Sequence[np.ndarray] | None = None,
                 device=None) -> tuple[torch.Tensor, torch.Tensor | None]:
        """``(images, horizons)``: the network's inputs for a batch of frames (and their horizon masks)."""
        return self.images(frames, device), self.horizons(masks, device)
