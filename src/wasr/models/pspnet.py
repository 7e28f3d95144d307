"""PSPNet: Zhao et al., "Pyramid Scene Parsing Network", CVPR 2017.

A dilated ResNet-101 at output stride 8 and the pyramid pooling module: the features are
averaged over 1x1, 2x2, 3x3 and 6x6 bins, each reduced to a quarter of the channels by a
1x1 convolution (BN, ReLU), upsampled bilinearly and concatenated with the features; a 3x3
convolution (512, BN, ReLU), dropout 0.1 and a 1x1 convolution give the logits at stride 8.
The paper's deep-supervision classifier on layer3 is not built: layer3 is handed on as
``aux`` for the separation loss instead, as for every ResNet model here.
"""

from __future__ import annotations

import torch
import torch.nn.functional as F
from torch import nn

from .baseline import Baseline, conv_bn_relu
from .blocks import PooledBatchNorm2d, adaptive_average
from .card import ModelCard
from .encoders import ResNetEncoder

BINS = (1, 2, 3, 6)
WIDTH = 512


class PyramidPooling(nn.Module):
    """The pyramid pooling module: the input and its pooled, reduced, upsampled bins."""

    def __init__(self, channels: int, bins=BINS):
        super().__init__()
        self.bins = tuple(bins)
        reduced = channels // len(self.bins)
        self.stages = nn.ModuleList(
            nn.Sequential(nn.Conv2d(channels, reduced, 1, bias=False),
                          PooledBatchNorm2d(reduced) if b == 1 else nn.BatchNorm2d(reduced),
                          nn.ReLU(inplace=True))
            for b in self.bins)
        self.out_channels = channels + reduced * len(self.bins)

    def forward(self, x: torch.Tensor) -> torch.Tensor:
        size = x.shape[-2:]
        pooled = [F.interpolate(stage(adaptive_average(x, b, b)), size=size, mode="bilinear", align_corners=True)
                  for b, stage in zip(self.bins, self.stages)]
        return torch.cat([x, *pooled], dim=1)


class PSPNet(Baseline):
    """PSPNet on a dilated ResNet: logits at stride 8."""

    def __init__(self, config: ModelCard, imagenet: bool = False):
        super().__init__(config)
        self.backbone = ResNetEncoder(config.encoder, imagenet=imagenet, output_stride=8)
        self.pyramid = PyramidPooling(self.backbone.channels["out"])
        self.head = nn.Sequential(conv_bn_relu(self.pyramid.out_channels, WIDTH), nn.Dropout2d(0.1),
                                  nn.Conv2d(WIDTH, len(config.classes), 1))

    def decode(self, image, features):
        return self.head(self.pyramid(features["out"]))
