"""Building registered models (:mod:`.registry`): random or ImageNet backbones, checkpoints loaded strictly."""

from __future__ import annotations

import os
from functools import lru_cache

import torch
from torch import nn

from ..errors import InputError
from .checkpoints import CheckpointError, layout_problems, load_strict, read_state_dict
from .encoders import PRETRAINED, pretrained_state_dict, pretrained_weights
from .registry import PUBLISHED, builder, get_config, list_models, weights_file


@lru_cache(maxsize=None)
def _layout(name: str) -> dict[str, torch.Tensor]:
    """The state dict of a model built on the meta device (shapes only, no memory)."""
    with torch.device("meta"):
        return builder(name)(get_config(name), False).state_dict()


def fitting_models(state: dict[str, torch.Tensor]) -> list[str]:
    """Registered models whose keys and shapes ``state`` matches exactly."""
    keys = set(state)
    return [name for name in list_models()
            if set(_layout(name)) == keys and not layout_problems(_layout(name), state)]


def model_of(weights: os.PathLike | str) -> str:
    """The registered model a checkpoint holds: the architecture its file records, else the one it fits."""
    if str(weights) == PUBLISHED:
        raise InputError("weights 'published' are the published weights of a model: name the model (--model)")
    state, metadata = read_state_dict(weights)
    said = metadata.get("architecture")
    if said in list_models():
        return said
    fits = fitting_models(state)
    if len(fits) == 1:
        return fits[0]
    found = f"it fits {', '.join(fits)}" if fits else "it fits none of the registered models"
    raise CheckpointError(f"{weights}: the file records no architecture and {found}; give the model's name "
                          "(--model)")


def _fit_hint(path: os.PathLike | str, state: dict[str, torch.Tensor], metadata: dict[str, str]) -> str:
    fits = fitting_models(state)
    said = metadata.get("architecture")
    lines = [f"The file says it holds {said!r}."] if said else []
    if fits:
        lines.append(f"The file fits {', '.join(fits)}: build_model({fits[0]!r}, weights={str(path)!r}).")
    else:
        lines.append("The file fits none of the registered models (wasr.list_models()).")
    return "\n".join(lines)


def load_weights(model: nn.Module, path: str | os.PathLike, dtypes: bool = False) -> dict[str, str]:
    """Load a checkpoint into a registry model, strictly (with ``dtypes`` the tensors' dtypes
    too); return the file's metadata."""
    state, metadata = read_state_dict(path)
    load_strict(model, state, str(path), model.config.name,
                hint=lambda: _fit_hint(path, state, metadata), dtypes=dtypes)
    return metadata


def load_backbone_weights(backbone: nn.Module, path: str | os.PathLike) -> None:
    """Load encoder weights: a torchvision ResNet or VGG file (its classifier, ``fc`` or
    ``classifier``, is dropped) or ``backbone.*`` keys."""
    state, _ = read_state_dict(path)
    if any(k.startswith("backbone.") for k in state):
        state = {k[len("backbone."):]: v for k, v in state.items() if k.startswith("backbone.")}
    state = {k: v for k, v in state.items() if not k.startswith(("fc.", "classifier."))}
    load_strict(backbone, state, str(path), f"the {backbone.arch} encoder")


def build_model(name: str, weights: str | os.PathLike | None = None,
                backbone_weights: str | os.PathLike | None = None, **options) -> nn.Module:
    """Build a registered model, optionally loading a checkpoint or encoder weights.

    ``weights``: a published ``.pth``, a Lightning checkpoint of this project, or a
    ``.safetensors`` file from :func:`wasr.save_weights`; loading is strict.  ``"published"``
    downloads the weights the card names into torch hub's cache (once; see :mod:`.hub`).
    ``backbone_weights``: ``"imagenet"`` or ``"coco"`` (torchvision's weights API: the
    ImageNet classifier, or the backbone of DeepLabV3 trained on COCO, as the published
    recipe starts), or a local file (a torchvision ResNet/VGG or a DeepLabV3 state dict).
    ``options``: the builder's own arguments (WaSR-T: ``backbone_grad_steps``); one that is None
    keeps the builder's default.  The model is returned in train mode, as PyTorch builds it; call
    ``.eval()`` to predict.
    """
    config = get_config(name)
    if weights is not None and backbone_weights is not None:
        raise ValueError("give weights (a whole checkpoint) or backbone_weights, not both")
    coco = backbone_weights == "coco"
    if coco:
        pretrained_weights(config.encoder, "coco", name)  # refused before anything is built
    model = builder(name)(config, backbone_weights == "imagenet", **{k: v for k, v in options.items() if v is not None})
    if coco:
        load_strict(model.backbone, pretrained_state_dict(config.encoder, "coco"),
                    PRETRAINED["coco"][config.encoder], f"the {config.encoder} encoder")
    elif backbone_weights is not None and backbone_weights != "imagenet":
        load_backbone_weights(model.backbone, backbone_weights)
    if weights is not None:
        load_weights(model, weights_file(name, weights),
                     dtypes=str(weights) == PUBLISHED and config.weights.sha256 is None)
    return model
