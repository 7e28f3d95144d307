"""WaSR-T: WaSR with temporal context (Žust & Kristan, IROS 2022, arXiv 2203.05352; the published
PyTorch code is GitHub lojzezust/WaSR-T, MIT).

A shared encoder runs on the frame and on each of its T past frames; the temporal context
module (:mod:`.temporal`) turns the embedded deepest features of all T + 1 into the input
of WaSR's decoder (no IMU input).  It runs as every network does, ``model(image, imu_mask=None,
state=None)`` (:mod:`.contract`), the state the sequence so far, in either of two forms with one
set of weights:

- the memory (B x T x C x h x w, the embeddings of the last T frames, :meth:`WaSRT.memory_shape`),
  as the previous frame's output ``"state"`` gives it: one frame per call (the published
  sequential mode, also :meth:`WaSRT.step`); ``None`` starts a sequence (filled with copies of
  the frame's own embedding);
- the T frames before ``image`` (B x T x 3 x H x W, oldest first): training unrolls the
  sequence (the published ``forward_unrolled``, also ``model(image, context=past)``).

Over a sequence the memory gives what the frames give with the sequence's first frame repeated
before its start.
"""

from __future__ import annotations

import contextlib

import torch
from torch import nn

from .blocks import ASPPv2, AttentionRefinementModule, FeatureFusionModule
from .card import ModelCard
from .contract import check_image
from .decoders import CLASSIFIER_RATES
from .encoders import ResNetEncoder
from .mobilenet import MobileNetV3Encoder
from .temporal import TemporalContextModule


class WaSRTDecoder(nn.Module):
    """WaSR's decoder without IMU, its deepest input replaced by the temporal context.

    ``temporal``: the embedding width (the context module gives twice that); ``width``: the
    fused width; ``skip2_stride``: the stride of ``arm2``'s 1x1 convolution (2 when ``out`` is
    at half of ``skip2``'s resolution, as in the mobile encoder).
    """

    def __init__(self, channels: dict[str, int], num_classes: int, context: int, temporal: int, width: int,
                 skip2_stride: int = 1):
        super().__init__()
        self.arm1 = AttentionRefinementModule(2 * temporal)
        self.arm2 = nn.Sequential(AttentionRefinementModule(channels["skip2"], last=True),
                                  nn.Conv2d(channels["skip2"], 2 * temporal, 1, skip2_stride))
        self.tcm = TemporalContextModule(channels["out"], temporal, context)
        self.ffm = FeatureFusionModule(channels["skip1"], 2 * temporal, width)
        self.aspp = ASPPv2(width, CLASSIFIER_RATES, num_classes)

    def forward(self, features: dict[str, torch.Tensor], volume: torch.Tensor) -> torch.Tensor:
        fused = self.arm1(self.tcm(volume)) + self.arm2(features["skip2"])
        return self.aspp(self.ffm(features["skip1"], fused))


class WaSRT(nn.Module):
    """WaSR-T for one ``ModelCard`` (``card.context`` past frames).

    ``backbone_grad_steps``: in training, gradients reach the encoder through the frame and
    its ``backbone_grad_steps - 1`` most recent past frames only (published default 2).
    """

    def __init__(self, config: ModelCard, imagenet: bool = False, backbone_grad_steps: int = 2):
        super().__init__()
        self.config = config
        self.backbone_grad_steps = backbone_grad_steps
        if config.encoder == "mobilenet_v3_large":
            self.backbone = MobileNetV3Encoder(imagenet)
            out = self.backbone.channels["out"]
            temporal, width, stride = out // 8, 128, 2
        else:
            self.backbone = ResNetEncoder(config.encoder, imagenet=imagenet)
            out = self.backbone.channels["out"]
            temporal, width, stride = out // 2, out // 2, 1
        self.decoder = WaSRTDecoder(self.backbone.channels, len(config.classes), config.context, temporal, width,
                                    stride)

    @property
    def context(self) -> int:
        return self.config.context

    def memory_shape(self, batch: int, height: int, width: int) -> tuple[int, ...]:
        """The shape of :meth:`step`'s memory for B x 3 x ``height`` x ``width`` frames."""
        stride = 16 if isinstance(self.backbone, MobileNetV3Encoder) else 8
        return (batch, self.context, self.decoder.tcm.conv_in.out_channels, -(-height // stride),
                -(-width // stride))

    def _past(self, frame: torch.Tensor, index: int) -> torch.Tensor:
        """A past frame's embedding; the encoder gets no gradient from the older ones (training)."""
        grad = index >= self.context - self.backbone_grad_steps + 1
        with contextlib.nullcontext() if grad else torch.no_grad():
            out = self.backbone(frame)["out"]
        return self.decoder.tcm.embed(out)

    def _memory(self, image: torch.Tensor, embedding: torch.Tensor, state, start) -> torch.Tensor:
        """The embeddings of the T frames before ``image`` from ``state`` (see the module notes)."""
        fresh = self.decoder.tcm.fresh_memory(embedding)
        if state is None:
            return fresh
        if tuple(state.shape[2:]) == tuple(image.shape[1:]):  # the past frames themselves
            if tuple(state.shape[:2]) != (image.shape[0], self.context):
                raise ValueError(f"{self.config.name} takes context of shape B x T x 3 x H x W = "
                                 f"{(image.shape[0], self.context, *image.shape[1:])} (the {self.context} frames "
                                 f"before the image, oldest first), got {tuple(state.shape)}")
            return torch.stack([self._past(state[:, i], i) for i in range(self.context)], dim=1)
        if tuple(state.shape) != tuple(fresh.shape):
            raise ValueError(f"{self.config.name}: memory of shape {tuple(state.shape)} does not belong to "
                             f"frames of shape {tuple(image.shape)} (it needs "
                             f"{self.memory_shape(image.shape[0], *image.shape[2:])})")
        if start is None:
            return state
        return torch.where(start.view(-1, 1, 1, 1, 1), fresh, state.to(fresh.dtype))

    def forward(self, image: torch.Tensor, imu_mask: torch.Tensor | None = None, state: torch.Tensor | None = None, *,
                start: torch.Tensor | None = None, context: torch.Tensor | None = None) -> dict[str, torch.Tensor]:
        """``{"logits", "aux", "state"}`` of ``image`` given its sequence's ``state`` (the module notes;
        ``context``: the published unrolled mode's name for the past frames), ``state`` the memory for
        the next frame.  ``start`` (B bool) marks the batch entries whose sequence starts here, their
        memory ignored (how the exported graph takes a reset).  ``imu_mask`` is ignored (no IMU input)."""
        check_image(self.config, image)
        features = self.backbone(image)
        embedding = self.decoder.tcm.embed(features["out"])
        past = self._memory(image, embedding, state if context is None else context, start)
        volume = torch.cat([past, embedding.unsqueeze(1)], dim=1)
        return {"logits": self.decoder(features, volume), "aux": features["aux"], "state": volume[:, 1:]}

    def step(self, image: torch.Tensor, memory: torch.Tensor | None = None,
             start: torch.Tensor | None = None) -> dict[str, torch.Tensor]:
        """The published sequential mode: :meth:`forward` with the memory as state, also under ``"memory"``."""
        out = self(image, None, memory, start=start)
        return {**out, "memory": out["state"]}
