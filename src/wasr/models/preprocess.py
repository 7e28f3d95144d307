"""The network's input from a frame: the one preprocessing of training, the Detector, export and benchmarks.

``Preprocess(card)`` resizes an RGB frame to the working size (OpenCV ``INTER_AREA`` when
it shrinks the width, as averaging is the filter for shrinking, else ``INTER_LINEAR``),
scales it to [0, 1] and normalises it with the card's mean and std, channels first; a
horizon mask (or label map) is resized with nearest-neighbour, so it stays 0/1 (class
ids).  It is computed in NumPy alone (:meth:`Preprocess.arrays`, :meth:`Preprocess.masks`:
no PyTorch needed), so the training set and the Detector give the same input for the same
frame; :meth:`Preprocess.images` and :meth:`Preprocess.horizons` are those as tensors.
:meth:`Preprocess.inputs` builds exactly the inputs the card names (``card.inputs``), and
:meth:`Preprocess.horizon` a frame's horizon mask where the card takes one (or says it needs it).
"""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np

from ..errors import InputError
from ..geometry import Calibration, horizon_mask
from .card import ModelCard


def camera_for(calibration, frame_size: tuple[int, int]) -> Calibration:
    """A calibration for frames of ``frame_size`` (W, H) (see :meth:`Calibration.for_size`), or a bare K:
    the camera of frames of that size as they are."""
    if not isinstance(calibration, Calibration):
        return Calibration(np.asarray(calibration), size=tuple(frame_size))
    return calibration.for_size(frame_size)


class Preprocess:
    """A card's preprocessing at its working size, or at ``size`` (width, height)."""

    def __init__(self, card: ModelCard, size: tuple[int, int] | None = None):
        self.card = card
        self.size = card.working_size(size)
        self.mean = np.asarray(card.mean, np.float32)
        self.std = np.asarray(card.std, np.float32)
        self._table = self.normalise(np.arange(256, dtype=np.uint8)[:, None, None].repeat(3, 2))[:, :, 0]  # 3 x 256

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
        x = (np.asarray(pixels, np.float32) / 255 - self.mean) / self.std
        return np.moveaxis(x, -1, -3)

    def arrays(self, frames: Sequence[np.ndarray]) -> np.ndarray:
        """RGB frames of one size as the network's B x 3 x H x W input, a float32 NumPy array: :meth:`normalise`'s
        values, looked up in a table of each channel's 256 (a fifth of its time)."""
        pixels = np.stack([self.resize(frame) for frame in frames])
        x = np.empty((len(pixels), 3) + pixels.shape[1:3], np.float32)
        for c in range(3):
            np.take(self._table[c], pixels[..., c], out=x[:, c], mode="clip")
        return x

    def masks(self, masks: Sequence[np.ndarray] | None) -> np.ndarray | None:
        """Horizon masks as the network's B x H x W uint8 input; None for a card without IMU input."""
        if "imu_mask" not in self.card.inputs or masks is None:
            return None
        return np.stack([self.resize_mask(np.asarray(m, np.uint8)) for m in masks])

    def inputs(self, frames: Sequence[np.ndarray], masks: Sequence[np.ndarray] | None = None):
        """``(x, imu)``: the network's inputs as NumPy arrays, the horizon masks None for a card without IMU input."""
        return self.arrays(frames), self.masks(masks)

    def horizon(self, frame_size: tuple[int, int], imu_mask=None, roll=None, pitch=None,
                calibration=None) -> np.ndarray | None:
        """The 0/1 uint8 horizon mask of a frame of ``frame_size`` (W, H) for a card with IMU input (None for
        others): ``imu_mask`` as given (the frame's size), or made from ``roll``, ``pitch`` (degrees) and a
        ``calibration`` (:func:`camera_for`)."""
        if "imu_mask" not in self.card.inputs:
            return None
        if imu_mask is None:
            if roll is None or pitch is None or calibration is None:
                raise InputError(f"{self.card.name} needs a horizon mask: give imu_mask, or roll, pitch and a "
                                 f"calibration (or use {self.card.pair!r})")
            camera = camera_for(calibration, frame_size)
            imu_mask = horizon_mask(roll, pitch, camera.K, frame_size, camera.dist)
        imu_mask = np.asarray(imu_mask)
        if imu_mask.shape != (frame_size[1], frame_size[0]):
            raise InputError(f"the horizon mask is {imu_mask.shape[1]}x{imu_mask.shape[0]} but the frame is "
                             f"{frame_size[0]}x{frame_size[1]}")
        return (imu_mask > 0).astype(np.uint8) if imu_mask.dtype != np.uint8 else np.minimum(imu_mask, 1)

    def images(self, frames: Sequence[np.ndarray], device=None):
        """:meth:`arrays` as a torch tensor on ``device``, channels-last in memory (a view of the pixels, as
        PyTorch's convolutions got them in training)."""
        import torch

        return torch.from_numpy(self.normalise(np.stack([self.resize(frame) for frame in frames]))).to(device)

    def horizons(self, masks: Sequence[np.ndarray] | None, device=None):
        """:meth:`masks` as a torch tensor on ``device`` (None for a card without IMU input)."""
        import torch

        found = self.masks(masks)
        return None if found is None else torch.from_numpy(found).to(device)

    def __call__(self, frames: Sequence[np.ndarray], masks: Sequence[np.ndarray] | None = None, device=None):
        """``(images, horizons)``: the network's inputs for a batch of frames (and their horizon masks)."""
        return self.images(frames, device), self.horizons(masks, device)
