"""What every registered network takes and returns, and the input check they share.

``forward(image, imu_mask=None, state=None)`` takes a normalised B x 3 x H x W image and the
inputs its card names (``card.inputs``): with IMU input a B x H x W horizon mask (others ignore
``imu_mask``); a stateful model (``card.stateful``) the state of its sequence (None: the sequence
starts here; others ignore ``state``). It returns ``{"logits": B x C x h x w raw logits}`` at
the card's ``output_stride`` (the consumers upsample bilinearly to the frame), ``"aux"``: the
encoder features the separation loss uses, when the card names them (``card.aux``), and
``"state"``: the state for the sequence's next frame (None for a model without). Every model keeps its
ImageNet-initialised encoder in ``model.backbone`` (trained at the base learning rate);
everything else is the head.
"""

from __future__ import annotations

import torch

from .card import ModelCard


def check_image(card: ModelCard, image: torch.Tensor) -> None:
    """A B x 3 x H x W tensor whose H and W follow the card's size rule, else a clear error."""
    if image.ndim != 4 or image.shape[1] != 3:
        raise ValueError(f"{card.name} expects a normalised B x 3 x H x W image "
                         f"tensor, got shape {tuple(image.shape)}")
    card.check_size(image.shape[2], image.shape[3])
