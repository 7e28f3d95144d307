"""What every registered network takes and returns, and the input checks they share.

``forward(image, imu_mask=None)`` takes a normalised B x 3 x H x W image and, for models
whose config has ``imu``, a B x H x W horizon mask; others ignore ``imu_mask``. It returns
``{"logits": B x C x h x w raw logits}`` at the model's own output stride (the consumers
upsample bilinearly to the frame), plus ``"aux"``: the encoder features the separation
loss uses, when the config names them (``config.aux``). Every model keeps its
ImageNet-initialised encoder in ``model.backbone`` (trained at the base learning rate);
everything else is the head.
"""

from __future__ import annotations

import torch

from ..errors import InputError


def check_size(height: int, width: int, multiple: int, why: str) -> None:
    """Raise an InputError naming sizes that work when H or W is not a multiple of ``multiple``."""
    if height <= 0 or width <= 0:
        raise InputError(f"input size {int(height)}x{int(width)} (H x W): height and width must be positive")
    if height % multiple == 0 and width % multiple == 0:
        return
    height, width = int(height), int(width)  # tensors while tracing

    def near(n: int) -> str:
        low = n // multiple * multiple
        if n == low:
            return str(n)
        return f"{low} or {low + multiple}" if low else str(multiple)

    raise InputError(
        f"input size {height}x{width} (H x W) does not work: height and width must be "
        f"multiples of {multiple} ({why}); use a height of {near(height)} and a width of "
        f"{near(width)} (the working size is 384x512): resize or pad the image first.")


def check_image(name: str, image: torch.Tensor, multiple: int, why: str) -> None:
    """A B x 3 x H x W tensor whose H and W are multiples of ``multiple``, else a clear error."""
    if image.ndim != 4 or image.shape[1] != 3:
        raise ValueError(f"{name} expects a normalised B x 3 x H x W image "
                         f"tensor, got shape {tuple(image.shape)}")
    check_size(image.shape[2], image.shape[3], multiple, why)
