"""What the comparison networks share: the forward of :mod:`.contract` and their registration."""

from __future__ import annotations

import torch
from torch import nn

from .card import ModelCard, Reported
from .contract import check_image

#: Light encoders of the ResNet baselines for CPU work; the plain names are the paper's networks.
LIGHT_ENCODER = "resnet18"


class Baseline(nn.Module):
    """An encoder (``self.backbone``) and a head; subclasses define ``decode(image, features)``.

    ``forward(image, imu_mask=None)`` ignores ``imu_mask`` (no baseline fuses IMU data) and
    returns ``{"logits": ..., "aux": encoder layer3 features}`` (``aux`` where
    the card says so).
    """

    def __init__(self, config: ModelCard):
        super().__init__()
        self.config = config

    def forward(self, image: torch.Tensor, imu_mask: torch.Tensor | None = None) -> dict[str, torch.Tensor]:
        check_image(self.config, image)
        features = self.backbone(image)
        out = {"logits": self.decode(image, features)}
        if self.config.aux:
            out["aux"] = features["aux"]
        return out


def conv_bn_relu(in_channels: int, out_channels: int, kernel: int = 3, stride: int = 1) -> nn.Sequential:
    """Convolution (no bias), batch norm, ReLU."""
    return nn.Sequential(nn.Conv2d(in_channels, out_channels, kernel, stride, kernel // 2, bias=False),
                         nn.BatchNorm2d(out_channels), nn.ReLU(inplace=True))


def register_baseline(name: str, cls: type[Baseline], encoder: str, output_stride: int, light: bool = True,
                      reported: tuple[Reported, ...] = (), **card) -> None:
    """Register ``name`` (the paper's encoder) and, with ``light``, ``name_resnet18``.

    ``card``: further :class:`~.card.ModelCard` fields (``size_multiple``, ``size_reason``, ``aux``).
    """
    from .registry import register_model

    origin = "a comparison network of the WaSR paper (its Table I), written here"
    register_model(ModelCard(name, name, encoder, output_stride=output_stride, origin=origin, reported=reported,
                             **card), cls)
    if light:
        register_model(ModelCard(f"{name}_{LIGHT_ENCODER}", name, LIGHT_ENCODER, output_stride=output_stride,
                                 origin=f"{name} on a {LIGHT_ENCODER} encoder, for CPU work and the tests", **card),
                       cls)
