"""One registry of model names and one way to build them: :func:`build_model`."""

from __future__ import annotations

import difflib
import fnmatch
import os
from collections.abc import Callable
from functools import lru_cache

import torch
from torch import nn

from ..errors import InputError
from .card import ModelCard
from .checkpoints import CheckpointError, layout_problems, load_strict, read_state_dict
from .encoders import PRETRAINED, pretrained_state_dict, pretrained_weights
from .hub import PUBLISHED, published_file

Builder = Callable[[ModelCard, bool], nn.Module]  # (card, imagenet backbone) -> model
_REGISTRY: dict[str, tuple[ModelCard, Builder]] = {}


def register_model(card: ModelCard, builder: Builder) -> None:
    """Add a model under ``card.name``; the builder gets the card and an ImageNet flag and
    returns an ``nn.Module`` with the card as ``.config`` and the encoder as ``.backbone``."""
    if card.name in _REGISTRY:
        raise ValueError(f"model {card.name!r} is registered already")
    _REGISTRY[card.name] = (card, builder)


def load_plugins() -> None:
    """Import the modules other packages name under the entry-point group ``wasr.models``: each
    registers its models (:func:`register_model`) on import, so every ``wasr`` command knows them."""
    from importlib.metadata import entry_points

    for point in entry_points(group="wasr.models"):
        try:
            point.load()
        except Exception as e:
            raise InputError(f"the model plugin {point.name!r} ({point.value}, entry point group wasr.models) "
                             f"failed to load: {type(e).__name__}: {e}") from e


def list_models(pattern: str = "*") -> list[str]:
    """Names of the registered models matching a shell-style ``pattern``, in order."""
    return [name for name in _REGISTRY if fnmatch.fnmatchcase(name, pattern)]


def get_config(name: str) -> ModelCard:
    """The card (:class:`~.card.ModelCard`) of a registered model name."""
    if name not in _REGISTRY:
        close = difflib.get_close_matches(name, list(_REGISTRY), n=3)
        hint = f" Did you mean {', '.join(close)}?" if close else ""
        raise ValueError(f"unknown model {name!r}.{hint} Models: {', '.join(_REGISTRY)}")
    return _REGISTRY[name][0]


@lru_cache(maxsize=None)
def _layout(name: str) -> dict[str, torch.Tensor]:
    """The state dict of a model built on the meta device (shapes only, no memory)."""
    config, builder = _REGISTRY[name]
    with torch.device("meta"):
        return builder(config, False).state_dict()


def fitting_models(state: dict[str, torch.Tensor]) -> list[str]:
    """Registered models whose keys and shapes ``state`` matches exactly."""
    keys = set(state)
    return [name for name in _REGISTRY
            if set(_layout(name)) == keys and not layout_problems(_layout(name), state)]


def model_of(weights: os.PathLike | str) -> str:
    """The registered model a checkpoint holds: the architecture its file records, else the one it fits."""
    if str(weights) == PUBLISHED:
        raise InputError("weights 'published' are the published weights of a model: name the model (--model)")
    state, metadata = read_state_dict(weights)
    said = metadata.get("architecture")
    if said in _REGISTRY:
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


def weights_file(name: str, weights: str | os.PathLike) -> str | os.PathLike:
    """The file ``weights`` names for model ``name``: ``"published"`` is the card's published
    weights (downloaded once into torch hub's cache), anything else a path."""
    return published_file(get_config(name)) if str(weights) == PUBLISHED else weights


def load_backbone_weights(backbone: nn.Module, path: str | os.PathLike) -> None:
    """Load encoder weights: a torchvision ResNet or VGG file (its classifier, ``fc`` or
    ``classifier``, is dropped) or ``backbone.*`` keys."""
    state, _ = read_state_dict(path)
    if any(k.startswith("backbone.") for k in state):
        state = {k[len("backbone."):]: v for k, v in state.items() if k.startswith("backbone.")}
    state = {k: v for k, v in state.items() if not k.startswith(("fc.", "classifier."))}
    load_strict(backbone, state, str(path), f"the {backbone.arch} encoder")


def build_model(name: str, weights: str | os.PathLike | None = None,
                backbone_weights: str | os.PathLike | None = None) -> nn.Module:
    """Build a registered model, optionally loading a checkpoint or encoder weights.

    ``weights``: a published ``.pth``, a Lightning checkpoint of this project, or a
    ``.safetensors`` file from :func:`wasr.save_weights`; loading is strict.  ``"published"``
    downloads the weights the card names into torch hub's cache (once; see :mod:`.hub`).
    ``backbone_weights``: ``"imagenet"`` or ``"coco"`` (torchvision's weights API: the
    ImageNet classifier, or the backbone of DeepLabV3 trained on COCO, as the published
    recipe starts), or a local file (a torchvision ResNet/VGG or a DeepLabV3 state dict).
    The model is returned in train mode, as PyTorch builds it; call ``.eval()`` to predict.
    """
    config = get_config(name)
    if weights is not None and backbone_weights is not None:
        raise ValueError("give weights (a whole checkpoint) or backbone_weights, not both")
    coco = backbone_weights == "coco"
    if coco:
        pretrained_weights(config.encoder, "coco", name)  # refused before anything is built
    model = _REGISTRY[name][1](config, backbone_weights == "imagenet")
    if coco:
        load_strict(model.backbone, pretrained_state_dict(config.encoder, "coco"),
                    PRETRAINED["coco"][config.encoder], f"the {config.encoder} encoder")
    elif backbone_weights is not None and backbone_weights != "imagenet":
        load_backbone_weights(model.backbone, backbone_weights)
    if weights is not None:
        load_weights(model, weights_file(name, weights),
                     dtypes=str(weights) == PUBLISHED and config.weights.sha256 is None)
    return model


__all__ = ["CheckpointError", "build_model", "fitting_models", "get_config", "list_models",
           "load_weights", "model_of", "register_model", "weights_file"]
