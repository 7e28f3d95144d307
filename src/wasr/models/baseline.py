"""What the comparison networks share: the forward of :mod:`.contract` (their cards: :mod:`.catalog.baselines`)."""

from __future__ import annotations

import torch
from torch import nn

from .card import ModelCard
from .contract import check_image


class Baseline(nn.Module):
    """An encoder (``self.backbone``) and a head; subclasses define ``decode(image, features)``.

    ``forward(image, imu_mask=None, state=None)`` ignores ``imu_mask`` (no baseline fuses IMU data)
    and ``state`` (none is temporal) and returns ``{"logits": ..., "aux": encoder layer3 features,
    "state": None}`` (``aux`` where the card says so).
    """

    def __init__(self, config: ModelCard):
        super().__init__()
        self.config = config

    def forward(self, image: torch.Tensor, imu_mask: torch.Tensor | None = None, state=None) -> dict:
        check_image(self.config, image)
        features = self.backbone(image)
        out = {"logits": self.decode(image, features), "state": None}
        if self.config.aux:
            out["aux"] = features["aux"]
        return out


def conv_bn_relu(in_channels: int, out_channels: int, kernel: int = 3, stride: int = 1) -> nn.Sequential:
    """Convolution (no bias), batch norm, ReLU."""
    return nn.Sequential(nn.Conv2d(in_channels, out_channels, kernel, stride, kernel // 2, bias=False),
                         nn.BatchNorm2d(out_channels), nn.ReLU(inplace=True))
