"""The WaSR network: a dilated ResNet encoder and the (IMU) decoder, with input checks."""

from __future__ import annotations

import torch
from torch import nn

from .config import ModelConfig
from .contract import check_image
from .decoders import WaSRDecoder, WaSRIMUDecoder
from .encoders import ResNetEncoder

SIZE_MULTIPLE = 8
SIZE_REASON = "the stride-4 map must be twice the stride-8 map"


class WaSR(nn.Module):
    """WaSR for one ``ModelConfig``.

    ``forward(image, imu_mask=None)`` takes a normalised B x 3 x H x W image and, for the
    IMU variants, a B x H x W horizon mask (bool, uint8 or float; 1 below the horizon),
    and returns ``{"logits": B x C x H/4 x W/4 raw logits, "aux": layer3 features}``.
    Variants without IMU ignore ``imu_mask``.
    """

    size_multiple = SIZE_MULTIPLE
    size_reason = SIZE_REASON

    def __init__(self, config: ModelConfig, imagenet: bool = False):
        super().__init__()
        self.config = config
        self.backbone = ResNetEncoder(config.encoder, imagenet=imagenet)
        decoder = WaSRIMUDecoder if config.imu else WaSRDecoder
        self.decoder = decoder(self.backbone.channels, num_classes=len(config.classes))

    def _check_inputs(self, image: torch.Tensor, imu_mask: torch.Tensor | None) -> torch.Tensor | None:
        check_image(self.config.name, image, SIZE_MULTIPLE, SIZE_REASON)
        batch, _, height, width = image.shape
        if not self.config.imu:
            return None
        if imu_mask is None:
            plain = self.config.name.removesuffix("_imu")
            raise ValueError(
                f"{self.config.name} needs imu_mask, a B x H x W horizon mask (1 below the "
                f"horizon). For frames without IMU data use {plain!r}; to make masks from "
                "roll, pitch and the camera calibration use wasr.geometry.horizon_mask or "
                "`wasr horizon`.")
        if imu_mask.ndim == 4 and imu_mask.shape[1] == 1:
            imu_mask = imu_mask[:, 0]
        if tuple(imu_mask.shape) != (batch, height, width):
            raise ValueError(f"imu_mask has shape {tuple(imu_mask.shape)}; the image needs "
                             f"{(batch, height, width)} (B x H x W, the image's own size)")
        return imu_mask

    def forward(self, image: torch.Tensor, imu_mask: torch.Tensor | None = None) -> dict[str, torch.Tensor]:
        imu_mask = self._check_inputs(image, imu_mask)
        features = self.backbone(image)
        return {"logits": self.decoder(features, imu_mask), "aux": features["aux"]}


def _register_family() -> None:
    from .registry import register_model

    for encoder in ("resnet101", "resnet50", "resnet34", "resnet18"):
        for imu in (False, True):
            name = f"wasr_{encoder}" + ("_imu" if imu else "")
            published = encoder in ("resnet101", "resnet50")
            register_model(ModelConfig(name, encoder, imu, published=published), WaSR)


_register_family()
