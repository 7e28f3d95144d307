"""The WaSR network: a dilated ResNet encoder and the (IMU) decoder, with input checks."""

from __future__ import annotations

import torch
from torch import nn

from .card import ModelCard
from .contract import check_image
from .decoders import WaSRDecoder, WaSRIMUDecoder
from .encoders import ResNetEncoder


class WaSR(nn.Module):
    """WaSR for one ``ModelCard``.

    ``forward(image, imu_mask=None, state=None)`` (:mod:`.contract`) takes a normalised B x 3 x H x W
    image and, for the IMU variants, a B x H x W horizon mask (bool, uint8 or float; 1 below the
    horizon), and returns ``{"logits": B x C x H/4 x W/4 raw logits, "aux": layer3 features,
    "state": None}``.  Variants without IMU ignore ``imu_mask``; every variant ignores ``state``.
    """

    def __init__(self, config: ModelCard, imagenet: bool = False):
        super().__init__()
        self.config = config
        self.backbone, self.decoder = self._parts(config, imagenet)

    @staticmethod
    def _parts(config: ModelCard, imagenet: bool) -> tuple[nn.Module, nn.Module]:
        """The encoder and the decoder for ``config`` (a subclass with other parts overrides this)."""
        backbone = ResNetEncoder(config.encoder, imagenet=imagenet)
        decoder = WaSRIMUDecoder if config.imu else WaSRDecoder
        return backbone, decoder(backbone.channels, num_classes=len(config.classes))

    def _check_inputs(self, image: torch.Tensor, imu_mask: torch.Tensor | None) -> torch.Tensor | None:
        check_image(self.config, image)
        batch, _, height, width = image.shape
        if not self.config.imu:
            return None
        if imu_mask is None:
            raise ValueError(
                f"{self.config.name} needs imu_mask, a B x H x W horizon mask (1 below the "
                f"horizon). For frames without IMU data use {self.config.pair!r}; to make masks from "
                "roll, pitch and the camera calibration use wasr.geometry.horizon_mask or "
                "`wasr horizon`.")
        if imu_mask.ndim == 4 and imu_mask.shape[1] == 1:
            imu_mask = imu_mask[:, 0]
        if tuple(imu_mask.shape) != (batch, height, width):
            raise ValueError(f"imu_mask has shape {tuple(imu_mask.shape)}; the image needs "
                             f"{(batch, height, width)} (B x H x W, the image's own size)")
        return imu_mask

    def forward(self, image: torch.Tensor, imu_mask: torch.Tensor | None = None, state=None) -> dict:
        imu_mask = self._check_inputs(image, imu_mask)
        features = self.backbone(image)
        return {"logits": self.decoder(features, imu_mask), "aux": features["aux"], "state": None}
