"""Dilated ResNet encoders (torchvision layout) with output stride 8.

The encoder hands on four feature maps: ``skip1`` (layer1, stride 4), ``skip2``
(layer2, stride 8), ``aux`` (layer3, stride 8, used by the separation loss) and
``out`` (layer4, stride 8). The baselines also use stride 16 (DeepLabv3+) and 32 (BiSeNet).
"""

from __future__ import annotations

import torch
import torchvision
from torch import nn
from torchvision.models.resnet import BasicBlock

from ..errors import InputError

RESNETS = ("resnet18", "resnet34", "resnet50", "resnet101")

#: torchvision's weights an encoder can start from (``backbone_weights``), by source and encoder.
#: ImageNet V1 is what ``pretrained=True`` gave when the published WaSR was trained.  COCO is
#: the backbone of torchvision's DeepLabV3 trained on COCO with the 20 VOC classes: what the
#: published PyTorch WaSR's ``pretrained=True`` loads over the ImageNet ResNet-101
#: (``deeplabv3_resnet101_coco-586e9e4e.pth``, its ``backbone.*`` keys).
PRETRAINED = {
    "imagenet": {
        "resnet18": "ResNet18_Weights.IMAGENET1K_V1",
        "resnet34": "ResNet34_Weights.IMAGENET1K_V1",
        "resnet50": "ResNet50_Weights.IMAGENET1K_V1",
        "resnet101": "ResNet101_Weights.IMAGENET1K_V1",
        "vgg16_bn": "VGG16_BN_Weights.IMAGENET1K_V1",  # SegNet's encoder
        "mobilenet_v3_large": "MobileNet_V3_Large_Weights.IMAGENET1K_V1",  # the mobile WaSR-T's
    },
    "coco": {
        "resnet50": "DeepLabV3_ResNet50_Weights.COCO_WITH_VOC_LABELS_V1",
        "resnet101": "DeepLabV3_ResNet101_Weights.COCO_WITH_VOC_LABELS_V1",
        "mobilenet_v3_large": "LRASPP_MobileNet_V3_Large_Weights.COCO_WITH_VOC_LABELS_V1",  # the mobile WaSR-T's
    },
}
_SOURCE_NAMES = {"imagenet": "ImageNet", "coco": "COCO (DeepLabV3)"}

_STAGES = ("conv1", "bn1", "relu", "maxpool", "layer1", "layer2", "layer3", "layer4")


def _dilate_basic_stage(stage: nn.Sequential, previous: int, dilation: int) -> None:
    """Turn a strided stage of BasicBlocks into a dilated one, in place.

    torchvision's ``replace_stride_with_dilation`` only supports Bottleneck; this
    applies the same rule to BasicBlocks: the first block keeps the previous dilation
    (with stride 1), the following blocks use the new one.
    """
    for index, block in enumerate(stage):
        d = previous if index == 0 else dilation
        for conv in (block.conv1, block.conv2):
            conv.stride, conv.dilation, conv.padding = (1, 1), (d, d), (d, d)
        if block.downsample is not None:
            block.downsample[0].stride = (1, 1)


def pretrained_weights(arch: str, source: str, model: str | None = None) -> str:
    """The name of torchvision's ``source`` weights ("imagenet" or "coco") for encoder ``arch``.

    Raises :class:`InputError` when torchvision has none (``PRETRAINED`` lists the encoders of each source).
    """
    names = PRETRAINED[source]
    if arch not in names:
        whose = f"{model}'s encoder is {arch}" if model else f"the encoder is {arch}"
        instead = ", ".join([s for s in PRETRAINED if arch in PRETRAINED[s]] + ["a local file"])
        raise InputError(f"model.backbone_weights: torchvision has {_SOURCE_NAMES[source]} weights for the "
                         f"{', '.join(names)} encoders only, and {whose}; use {instead} or null")
    return names[arch]


def pretrained_state_dict(arch: str, source: str = "imagenet") -> dict[str, torch.Tensor]:
    """torchvision's ``source`` weights for encoder ``arch``: downloaded once, hash-checked, loaded safely.

    torchvision's builders would unpickle the file fully; here it is read with
    ``weights_only=True``. The file is cached under ``$TORCH_HOME/hub/checkpoints``.
    ImageNet gives the whole classifier network's state; COCO gives the DeepLabV3
    backbone's keys without their ``backbone.`` prefix (the encoder's own names).
    """
    weights = torchvision.models.get_weight(pretrained_weights(arch, source))
    try:
        state = weights.get_state_dict(progress=True, check_hash=True, weights_only=True)
    except OSError as e:  # URLError and socket errors are OSErrors
        raise ConnectionError(
            f"could not download torchvision's {_SOURCE_NAMES[source]} weights for {arch} ({weights.url}: {e}). "
            "Give backbone_weights a local file (a torchvision ResNet state dict, or a DeepLabV3 one with "
            "backbone.* keys; in a training config: model.backbone_weights: PATH) or None to start from "
            "random weights.") from None
    if source == "coco":
        state = {k.removeprefix("backbone."): v for k, v in state.items() if k.startswith("backbone.")}
    return state


OUTPUT_STRIDES = (8, 16, 32)


def _torchvision_resnet(arch: str, imagenet: bool, output_stride: int = 8) -> nn.Module:
    if arch not in RESNETS:
        raise ValueError(f"unknown encoder {arch!r}; choose one of {', '.join(RESNETS)}")
    if output_stride not in OUTPUT_STRIDES:
        raise ValueError(f"output_stride must be one of {OUTPUT_STRIDES}, got {output_stride!r}")
    builder = getattr(torchvision.models, arch)
    dilate = [False, output_stride == 8, output_stride < 32]  # layer2, layer3, layer4
    if arch in ("resnet18", "resnet34"):
        net = builder(weights=None)
        if dilate[1]:
            _dilate_basic_stage(net.layer3, previous=1, dilation=2)
        if dilate[2]:
            previous = 2 if dilate[1] else 1
            _dilate_basic_stage(net.layer4, previous=previous, dilation=2 * previous)
    else:
        net = builder(weights=None, replace_stride_with_dilation=dilate)
    if imagenet:
        net.load_state_dict(pretrained_state_dict(arch))
    return net


class ResNetEncoder(nn.Module):
    """A torchvision ResNet without its classifier, dilated to ``output_stride`` (8, 16 or 32)."""

    def __init__(self, arch: str, imagenet: bool = False, output_stride: int = 8):
        super().__init__()
        net = _torchvision_resnet(arch, imagenet, output_stride)
        for name in _STAGES:
            setattr(self, name, getattr(net, name))
        self.arch = arch
        wide = 1 if isinstance(net.layer1[0], BasicBlock) else 4
        self.channels = {"skip1": 64 * wide, "skip2": 128 * wide,
                         "aux": 256 * wide, "out": 512 * wide}

    def stem(self, x: torch.Tensor) -> torch.Tensor:
        """conv1, bn1, relu and maxpool: the input of ``layer1``, at stride 4."""
        return self.maxpool(self.relu(self.bn1(self.conv1(x))))

    def forward(self, x: torch.Tensor) -> dict[str, torch.Tensor]:
        skip1 = self.layer1(self.stem(x))
        skip2 = self.layer2(skip1)
        aux = self.layer3(skip2)
        out = self.layer4(aux)
        return {"skip1": skip1, "skip2": skip2, "aux": aux, "out": out}
