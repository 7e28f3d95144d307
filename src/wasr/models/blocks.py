"""Building blocks of WaSR (attention refinement, feature fusion, ASPPv2) and eWaSR and PSPNet's adaptive
average pooling, shared with the baselines.

Attribute names (``conv1``, ``bn1``, ``convs``...) are those of the published
PyTorch WaSR, so state dicts load without key mapping.
"""

from __future__ import annotations

from collections.abc import Sequence

import torch
import torch.nn.functional as F
from torch import nn


def _bin_weights(length, bins: int, like: torch.Tensor) -> torch.Tensor:
    """``bins`` x ``length``: row i averages the elements of adaptive average pooling's bin i (floor(i L/b) to
    ceil((i+1) L/b)).  Made of comparisons multiplied (not and-ed), which a converter that knows the size
    folds to a constant (OpenVINO: then int8 reaches the layers that share the pooled map)."""
    i = torch.arange(bins, device=like.device)
    start = torch.div(i * length, bins, rounding_mode="floor")
    end = torch.div((i + 1) * length + bins - 1, bins, rounding_mode="floor")
    j = torch.arange(length, device=like.device)
    inside = (j[None, :] >= start[:, None]).to(like.dtype) * (j[None, :] < end[:, None]).to(like.dtype)
    return inside / (end - start)[:, None].to(like.dtype)


def adaptive_average(x: torch.Tensor, height, width) -> torch.Tensor:
    """``F.adaptive_avg_pool2d(x, (height, width))`` as two averaging matrices (the same bins).

    The ONNX exporter refuses adaptive pooling whose output size does not divide its input
    size (the stride-8 map of 512x384, 64x48, for 3 and 6 bins); matrix products export at
    any size, and with the sizes traced, dynamic ones too.
    """
    return _bin_weights(x.shape[-2], height, x) @ x @ _bin_weights(x.shape[-1], width, x).transpose(0, 1)


def _with_running_stats(bn: nn.BatchNorm2d, x: torch.Tensor) -> bool:
    """In train mode a single value per channel has no batch statistics: use the running ones."""
    return bn.training and x.shape[0] * x.shape[2] * x.shape[3] == 1


def _running_batch_norm(bn: nn.BatchNorm2d, x: torch.Tensor) -> torch.Tensor:
    return F.batch_norm(x, bn.running_mean, bn.running_var, bn.weight, bn.bias, training=False, eps=bn.eps)


def _batch_norm(bn: nn.BatchNorm2d, x: torch.Tensor) -> torch.Tensor:
    """Apply ``bn``; in train mode a single pooled value per channel uses the running stats.

    A 1 x C x 1 x 1 tensor has one value per channel, so batch statistics do not exist
    (PyTorch raises "Expected more than 1 value per channel"). Training with batch size
    1 then normalises with the running statistics and leaves them unchanged.
    """
    return _running_batch_norm(bn, x) if _with_running_stats(bn, x) else bn(x)


class PooledBatchNorm2d(nn.BatchNorm2d):
    """``nn.BatchNorm2d`` after a global pooling, safe at batch size 1 (see :func:`_batch_norm`).

    Same parameters and state-dict keys as ``nn.BatchNorm2d``.
    """

    def forward(self, x: torch.Tensor) -> torch.Tensor:
        return _running_batch_norm(self, x) if _with_running_stats(self, x) else super().forward(x)


class AttentionRefinementModule(nn.Module):
    """ARM: ``x * sigmoid(BN(conv1x1(GAP(x))))``; the ``last`` variant rescales by its GAP."""

    def __init__(self, channels: int, last: bool = False):
        super().__init__()
        self.last = last
        self.conv1 = nn.Conv2d(channels, channels, 1)
        self.bn1 = nn.BatchNorm2d(channels)

    def forward(self, x: torch.Tensor) -> torch.Tensor:
        weights = self.conv1(F.adaptive_avg_pool2d(x, 1))
        y = x * torch.sigmoid(_batch_norm(self.bn1, weights))
        if self.last:
            y = F.adaptive_avg_pool2d(y, 1) * y
        return y


class FeatureFusionModule(nn.Module):
    """FFM: fuse a high-resolution map with a (possibly half-resolution) deeper one.

    ``u = ReLU(BN(conv3x3(cat[big, up2(small)])))``, ``y = u + u * sigmoid(conv(conv(GAP(u))))``.
    """

    def __init__(self, big_channels: int, small_channels: int, out_channels: int):
        super().__init__()
        self.conv1 = nn.Conv2d(big_channels + small_channels, out_channels, 3, padding=1)
        self.bn1 = nn.BatchNorm2d(out_channels)
        self.conv2 = nn.Conv2d(out_channels, out_channels, 1)
        self.conv3 = nn.Conv2d(out_channels, out_channels, 1)

    def forward(self, big: torch.Tensor, small: torch.Tensor) -> torch.Tensor:
        if small.shape[-2:] != big.shape[-2:]:
            # Legacy nearest ("nearest", not "nearest-exact"), as the published network.
            small = F.interpolate(small, size=big.shape[-2:], mode="nearest")
        u = F.relu(self.bn1(self.conv1(torch.cat([big, small], dim=1))))
        w = torch.sigmoid(self.conv3(self.conv2(F.adaptive_avg_pool2d(u, 1))))
        return u + u * w


class ASPPv2(nn.Module):
    """DeepLab-v2 classifier: parallel dilated 3x3 convolutions whose outputs are summed."""

    def __init__(self, in_channels: int, rates: Sequence[int], out_channels: int):
        super().__init__()
        self.convs = nn.ModuleList(
            nn.Sequential(nn.Conv2d(in_channels, out_channels, 3, padding=r, dilation=r))
            for r in rates
        )

    def forward(self, x: torch.Tensor) -> torch.Tensor:
        out = self.convs[0](x)
        for conv in self.convs[1:]:
            out = out + conv(x)
        return out
