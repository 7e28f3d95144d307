"""The two WaSR decoders (WASR_SPEC.md sections 4 and 5).

Widths follow the encoder: the fused width is half of ``out``'s channels (1024 for
ResNet-50/101, 256 for ResNet-18/34) and the IMU branch's ASPP has width/32 channels
(32 for the published models). Module order and names give the published state-dict
layout.
"""

from __future__ import annotations

import torch
import torch.nn.functional as F
from torch import nn

from .blocks import ASPPv2, AttentionRefinementModule, FeatureFusionModule

CLASSIFIER_RATES = (6, 12, 18, 24)
IMU_BRANCH_RATES = (6, 12, 18)


class WaSRDecoder(nn.Module):
    """Decoder without IMU: ARM(out) + ARM_last(skip2), fused with skip1, ASPP classifier."""

    def __init__(self, channels: dict[str, int], num_classes: int):
        super().__init__()
        out, skip1, skip2 = channels["out"], channels["skip1"], channels["skip2"]
        width = out // 2
        self.arm1 = AttentionRefinementModule(out)
        self.arm2 = nn.Sequential(AttentionRefinementModule(skip2, last=True),
                                  nn.Conv2d(skip2, out, 1))
        self.ffm = FeatureFusionModule(skip1, out, width)
        self.aspp = ASPPv2(width, CLASSIFIER_RATES, num_classes)

    def fuse(self, out: torch.Tensor, skip2: torch.Tensor) -> torch.Tensor:
        """The stride-8 half: ARM(out) + ARM_last(skip2)."""
        return self.arm1(out) + self.arm2(skip2)

    def forward(self, features: dict[str, torch.Tensor], imu_mask=None) -> torch.Tensor:
        return self.aspp(self.ffm(features["skip1"], self.fuse(features["out"], features["skip2"])))


def _resize_mask(mask: torch.Tensor, like: torch.Tensor) -> torch.Tensor:
    """B x 1 x H x W float mask resized with legacy nearest to ``like``'s spatial size."""
    return F.interpolate(mask, size=like.shape[-2:], mode="nearest")


class WaSRIMUDecoder(nn.Module):
    """Decoder that appends the horizon mask as the last channel at strides 8 and 4."""

    def __init__(self, channels: dict[str, int], num_classes: int):
        super().__init__()
        out, skip1, skip2 = channels["out"], channels["skip1"], channels["skip2"]
        width = out // 2
        branch = width // 32
        self.arm1 = AttentionRefinementModule(out + 1)
        self.aspp1 = ASPPv2(out, IMU_BRANCH_RATES, branch)
        self.ffm1 = FeatureFusionModule(out + 1, branch, width)
        self.arm2 = nn.Sequential(AttentionRefinementModule(skip2 + 1, last=True),
                                  nn.Conv2d(skip2 + 1, width, 1, bias=False))
        self.ffm = FeatureFusionModule(skip1 + 1, width, width)
        self.aspp = ASPPv2(width, CLASSIFIER_RATES, num_classes)

    def fuse(self, out: torch.Tensor, skip2: torch.Tensor, m8: torch.Tensor) -> torch.Tensor:
        """The stride-8 half: FFM1(ARM(out + mask), ASPP1(out)) + ARM_last(skip2 + mask)."""
        f1 = self.ffm1(self.arm1(torch.cat([out, m8], dim=1)), self.aspp1(out))
        return f1 + self.arm2(torch.cat([skip2, m8], dim=1))

    def forward(self, features: dict[str, torch.Tensor], imu_mask: torch.Tensor) -> torch.Tensor:
        out, skip1, skip2 = features["out"], features["skip1"], features["skip2"]
        mask = imu_mask.to(out.dtype).unsqueeze(1)
        m8, m4 = _resize_mask(mask, out), _resize_mask(mask, skip1)
        return self.aspp(self.ffm(torch.cat([skip1, m4], dim=1), self.fuse(out, skip2, m8)))
