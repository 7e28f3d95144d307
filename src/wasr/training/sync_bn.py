"""Batch norm synchronised across DDP ranks, on GPUs and on CPUs alike.

PyTorch's ``SyncBatchNorm`` refuses CPU modules, so CPU (gloo) runs use
:class:`AllReduceBatchNorm2d`: batch statistics are the sums of every rank's sums and sums
of squares, reduced with an autograd-aware all-reduce.  GPU runs use ``SyncBatchNorm``.
"""

from __future__ import annotations

import torch
import torch.distributed as dist
from torch import nn


class AllReduceBatchNorm2d(nn.BatchNorm2d):
    """``BatchNorm2d`` whose training statistics cover the whole global batch."""

    def forward(self, x: torch.Tensor) -> torch.Tensor:
        if not (self.training and dist.is_available() and dist.is_initialized() and dist.get_world_size() > 1):
            return super().forward(x)
        from torch.distributed.nn.functional import all_reduce

        channels = x.shape[1]
        count = torch.tensor([x.numel() / channels], dtype=x.dtype, device=x.device)
        packed = all_reduce(torch.cat([x.sum((0, 2, 3)), (x * x).sum((0, 2, 3)), count]))
        total = packed[-1]
        mean = packed[:channels] / total
        var = (packed[channels:2 * channels] / total - mean * mean).clamp(min=0)
        with torch.no_grad():
            m = self.momentum if self.momentum is not None else 1.0 / float(self.num_batches_tracked + 1)
            self.running_mean.mul_(1 - m).add_(mean.detach(), alpha=m)
            self.running_var.mul_(1 - m).add_(var.detach() * total / (total - 1).clamp(min=1), alpha=m)
            self.num_batches_tracked += 1
        shape = (1, channels, 1, 1)
        y = (x - mean.view(shape)) * torch.rsqrt(var.view(shape) + self.eps)
        return y * self.weight.view(shape) + self.bias.view(shape) if self.affine else y


def _replace(module: nn.Module) -> nn.Module:
    for name, child in module.named_children():
        if type(child) is nn.BatchNorm2d:
            new = AllReduceBatchNorm2d(child.num_features, child.eps, child.momentum, child.affine,
                                       child.track_running_stats)
            new.load_state_dict(child.state_dict())
            new.train(child.training)
            setattr(module, name, new)
        else:
            _replace(child)
    return module


def synchronise_batch_norm(model: nn.Module, on_cpu: bool) -> nn.Module:
    """Every ``BatchNorm2d`` of ``model`` made to share statistics across DDP ranks (in place)."""
    return _replace(model) if on_cpu else nn.SyncBatchNorm.convert_sync_batchnorm(model)
