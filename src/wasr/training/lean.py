"""What makes a training step cheaper without changing what it computes: channels-last
memory layout (:func:`wasr.models.memory_format.channels_last`), activation checkpointing
(:func:`checkpoint_model`: the encoder in segments, the decoder's fusions) with
large allocations given back to the system as soon as they are freed
(:func:`map_large_allocations`), a compiled graph.

``trainer.channels_last``, ``trainer.checkpointing`` (both parts of the second) and
``trainer.compile`` switch them on (benchmarks/README.md, "Training step", has what each
one measured on the CPU).
"""

from __future__ import annotations

import ctypes
import math
import os
from contextlib import contextmanager, nullcontext

import torch
from torch import nn
from torch.utils.checkpoint import checkpoint

from ..models.decoders import WaSRDecoder, WaSRIMUDecoder
from ..models.encoders import ResNetEncoder


#: glibc's ``M_MMAP_THRESHOLD`` (malloc.h) and the value :func:`map_large_allocations` fixes it at,
#: glibc's own starting one.
_M_MMAP_THRESHOLD, MMAP_THRESHOLD = -3, 128 * 1024


def map_large_allocations() -> bool:
    """Serve each allocation of :data:`MMAP_THRESHOLD` bytes or more from a memory mapping of its
    own, given back to the system when it is freed (glibc's ``mallopt(M_MMAP_THRESHOLD)``, for
    the whole process).  Left alone, glibc raises that threshold to the size of each large
    block freed (up to 32 MiB), so that a step's later activations come from heaps which keep
    the freed memory, in pieces too small for the next tensors: benchmarks/README.md, "Peak
    memory, 2026-12-21 evening", has what that adds to a step's peak.  False (and nothing
    changed) where the C library is not glibc."""
    try:
        os.confstr("CS_GNU_LIBC_VERSION")
    except (AttributeError, ValueError, OSError):
        return False
    return bool(ctypes.CDLL(None).mallopt(_M_MMAP_THRESHOLD, MMAP_THRESHOLD))


def channels_last_input(image: torch.Tensor) -> torch.Tensor:
    return image.contiguous(memory_format=torch.channels_last)


@contextmanager
def _frozen_statistics(modules: list[nn.Module]):
    """The batch norms in ``modules`` with a momentum of 0 and their batch count put back after:
    the recomputation of a checkpointed part must not count the batch twice.  (Switching
    the statistics off instead would change which tensors the recomputation saves.)"""
    norms = [(m, m.momentum, m.num_batches_tracked.clone()) for part in modules for m in part.modules()
             if isinstance(m, nn.modules.batchnorm._BatchNorm) and m.track_running_stats]
    for m, _, _ in norms:
        m.momentum = 0.0
    try:
        yield
    finally:
        for m, momentum, count in norms:
            m.momentum = momentum
            m.num_batches_tracked.copy_(count)


def _checkpointed(forward, owner: nn.Module, modules: list[nn.Module]):
    """``forward`` (which runs ``modules``), recomputed in the backward pass instead of keeping
    its activations while ``owner`` trains."""
    def run(*inputs: torch.Tensor) -> torch.Tensor:
        if not (owner.training and torch.is_grad_enabled()):
            return forward(*inputs)
        return checkpoint(forward, *inputs, use_reentrant=False,
                          context_fn=lambda: (nullcontext(), _frozen_statistics(modules)))
    return run


def _segments(stage: nn.Sequential) -> list[list[nn.Module]]:
    """``stage``'s blocks in runs of ceil(sqrt(n)) (Chen et al. 2016, "Training Deep Nets with
    Sublinear Memory Cost"): n/k segment inputs kept, k blocks' activations recomputed at once."""
    blocks = list(stage)
    size = math.isqrt(len(blocks) - 1) + 1
    return [blocks[i:i + size] for i in range(0, len(blocks), size)]


def _in_turn(blocks: list):
    """The forward of ``blocks`` (modules or functions) one after the other."""
    def forward(x: torch.Tensor) -> torch.Tensor:
        for block in blocks:
            x = block(x)
        return x
    return forward


def checkpoint_model(model: nn.Module) -> int:
    """Checkpoint ``model.backbone``, a :class:`~wasr.models.encoders.ResNetEncoder`: its stem
    (conv1 ... maxpool) and each residual stage (``layer1`` ... ``layer4``) in segments of
    consecutive blocks (:func:`_segments`), and of a WaSR decoder the stride-8 half
    (``decoder.fuse``) and the stride-4 fusion (``decoder.ffm``), so that their activations
    are not held while the ASPP classifier's backward pass takes its working memory.  Only
    each part's inputs are kept; each block is recomputed once, as when every block is its
    own segment.  The forwards are replaced on the instances, so the weights keep their
    names.  Returns how many parts are checkpointed; 0 when the backbone is no ResNet encoder."""
    backbone, decoder = model.backbone, getattr(model, "decoder", None)
    if not isinstance(backbone, ResNetEncoder):
        return 0
    stem = [backbone.conv1, backbone.bn1, backbone.relu, backbone.maxpool]
    backbone.stem = _checkpointed(backbone.stem, backbone, stem)
    parts = 1
    for name in ("layer1", "layer2", "layer3", "layer4"):
        stage = getattr(backbone, name)
        segments = [_checkpointed(_in_turn(blocks), stage, blocks) for blocks in _segments(stage)]
        stage.forward = _in_turn(segments)
        parts += len(segments)
    if isinstance(decoder, (WaSRDecoder, WaSRIMUDecoder)):
        decoder.fuse = _checkpointed(decoder.fuse, decoder, [decoder])
        decoder.ffm.forward = _checkpointed(decoder.ffm.forward, decoder.ffm, [decoder.ffm])
        parts += 2
    return parts
