"""eWaSR (Teršek, Žust & Kristan, Sensors 2023): WaSR for embedded devices.

A plain ResNet-18 (stride 32) feeds four maps (layer4, layer3, layer2, layer1) to a
TopFormer-style decoder: the maps are average-pooled to one grid of tokens (half of
layer4's size), mixed by six MetaFormer blocks (``CCCCSS``), and each map is fused with
its slice of the tokens by a semantic injection module (SIM); layer2 is enriched by two
spatial-attention blocks (``SS``) first.  The four fused maps, resized to layer1's
(stride 4), are summed, the IMU variant appends the horizon mask, and a 1x1 head gives
the logits.  Module names are those of the published code (GitHub tersekmatija/eWaSR,
``wasr/models.py``, ``wasr/decoders.py``, ``wasr/layers.py``), so its released weights
load strictly.

Every resize is a plain one (bilinear for upsampling, legacy nearest for the tokens and
the mask) and the pooling is :func:`adaptive_average`, so the network exports to ONNX at
any size; the published code's ``TF.resize`` upsampling is antialiased, which is the same
function when it enlarges (what it does here) but no standard ONNX operator.
"""

from __future__ import annotations

import torch
import torch.nn.functional as F
from torch import nn

from .blocks import adaptive_average
from .card import ModelCard
from .encoders import ResNetEncoder
from .metaformer import metaformer_stack
from .wasr import WaSR

FEATURES = ("out", "aux", "skip2", "skip1")  # layer4, layer3, layer2, layer1: the published order of the tokens


def resize(x: torch.Tensor, like: torch.Tensor, mode: str) -> torch.Tensor:
    """``x`` at ``like``'s height and width: ``bilinear`` (half-pixel centres) or legacy ``nearest``."""
    if mode == "bilinear":
        return F.interpolate(x, size=like.shape[-2:], mode="bilinear", align_corners=False)
    return F.interpolate(x, size=like.shape[-2:], mode="nearest")


class SemanticInjection(nn.Module):
    """SIM (TopFormer): ``BN(conv(local)) * sigmoid(BN(conv(g))) + BN(conv(g))``, ``g`` the tokens
    resized (nearest) to the local map."""

    def __init__(self, in_channels: int, out_channels: int):
        super().__init__()
        for name in ("lc", "gc", "gc1"):
            setattr(self, f"conv_{name}", nn.Conv2d(in_channels, out_channels, 1))
            setattr(self, f"bn_{name}", nn.BatchNorm2d(out_channels))

    def forward(self, local: torch.Tensor, tokens: torch.Tensor) -> torch.Tensor:
        tokens = resize(tokens, local, "nearest")
        gate = torch.sigmoid(self.bn_gc(self.conv_gc(tokens)))
        return self.bn_lc(self.conv_lc(local)) * gate + self.bn_gc1(self.conv_gc1(tokens))


class SegHead(nn.Module):
    """``conv1(ReLU6(BN(conv(x))))``: 1x1 convolutions to the class logits."""

    def __init__(self, channels: int, num_classes: int):
        super().__init__()
        self.conv = nn.Conv2d(channels, channels, 1)
        self.bn = nn.BatchNorm2d(channels)
        self.conv1 = nn.Conv2d(channels, num_classes, 1)

    def forward(self, x: torch.Tensor) -> torch.Tensor:
        return self.conv1(F.relu6(self.bn(self.conv(x))))


class EWaSRDecoder(nn.Module):
    """The published ``EWaSRDecoder`` with its defaults: mixer ``CCCCSS``, enricher ``SS``,
    256 channels out of each SIM, no projection, tokens pooled to half of layer4's size."""

    token_stride = 2

    def __init__(self, channels: dict[str, int], num_classes: int, imu: bool, mixer: str = "CCCCSS",
                 enricher: str = "SS", sim_channels: int = 256):
        super().__init__()
        self.widths = [channels[name] for name in FEATURES]
        self.imu = imu
        self.metaformers = metaformer_stack(sum(self.widths), mixer)
        self.metaformers_skip2 = metaformer_stack(channels["skip2"], enricher)
        for index, width in enumerate(self.widths, start=1):
            setattr(self, f"sim{index}", SemanticInjection(width, sim_channels))
        self.seg_head = SegHead(sim_channels + int(imu), num_classes)

    def forward(self, features: dict[str, torch.Tensor], imu_mask: torch.Tensor | None) -> torch.Tensor:
        out = features["out"]
        height = (out.shape[2] - 1) // self.token_stride + 1
        width = (out.shape[3] - 1) // self.token_stride + 1
        tokens = torch.cat([adaptive_average(features[name], height, width) for name in FEATURES], dim=1)
        tokens = self.metaformers(tokens)
        maps = dict(features, skip2=self.metaformers_skip2(features["skip2"]))
        slices = torch.split(tokens, self.widths, dim=1)
        fused = [getattr(self, f"sim{i}")(maps[name], part) for i, (name, part) in enumerate(zip(FEATURES, slices), 1)]
        x = fused[-1]
        for f in fused[:-1]:
            x = x + resize(f, x, "bilinear")
        if self.imu:
            x = torch.cat([x, resize(imu_mask.float().unsqueeze(1), x, "nearest")], dim=1)
        return self.seg_head(x)


class EWaSR(WaSR):
    """eWaSR for one ``ModelCard``: :class:`~.wasr.WaSR`'s forward and input checks over eWaSR's
    parts; ``aux`` is layer3 (256 channels, stride 16), as the published model returns it."""

    @staticmethod
    def _parts(config: ModelCard, imagenet: bool) -> tuple[nn.Module, nn.Module]:
        backbone = ResNetEncoder(config.encoder, imagenet=imagenet, output_stride=32)
        return backbone, EWaSRDecoder(backbone.channels, len(config.classes), config.imu)
