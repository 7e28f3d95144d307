"""Building registered models (:mod:`.registry`): random or ImageNet backbones, checkpoints loaded strictly."""

from __future__ import annotations

import os
from dataclasses import dataclass
from functools import lru_cache
from pathlib import Path

import torch
from torch import nn

from ..errors import InputError
from .checkpoints import CheckpointError, UnreadableCheckpoint, layout_problems, load_strict, read_state_dict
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
        path, published = weights_file(name, weights), str(weights) == PUBLISHED
        try:
            load_weights(model, path, dtypes=published and config.weights.sha256 is None)
        except UnreadableCheckpoint as e:  # one that reads but does not fit is no damaged download: kept
            if not published:
                raise
            Path(path).unlink(missing_ok=True)  # our own download, cut short or damaged: never used again
            raise CheckpointError(f"{e}; it was the cached download of {name}'s published weights and is now "
                                  "deleted: run again to download it afresh") from None
    return model


def parameter_count(name: str) -> int:
    """The parameters of a registered model, counted on the meta device (no memory, no weights)."""
    with torch.device("meta"):
        return sum(p.numel() for p in build_model(name).parameters())


def describe_models(pattern: str = "*") -> str:
    """``wasr models``: a table of the cards whose names match ``pattern``; a model's name: its whole card.
    A name that is no model (no wildcard) is the error :func:`get_config` gives, with its close matches;
    a pattern that matches none is an error too."""
    import glob

    if pattern in list_models() or not glob.has_magic(pattern):
        return f"{get_config(pattern).describe()}\n  parameters    {parameter_count(pattern):,}"
    if not list_models(pattern):
        raise InputError(f"no model matches {pattern!r}; models: {', '.join(list_models())}")
    lines = [f"{'name':<24}{'encoder':<11}{'imu':<5}{'family':<15}{'classes':>7}{'size':>9}{'stride':>7}"
             f"{'parameters':>12}  weights"]
    for name in list_models(pattern):
        card = get_config(name)
        lines.append(f"{name:<24}{card.encoder:<11}{'yes' if card.imu else 'no':<5}{card.family:<15}"
                     f"{len(card.classes):>7}{card.size[0]:>5}x{card.size[1]:<3}{card.output_stride:>7}"
                     f"{parameter_count(name):>12,}  {card.weights.file_name if card.weights else '-'}")
    return "\n".join(lines)


@dataclass(frozen=True)
class CheckpointSummary:
    """What :func:`inspect_checkpoint` found in a checkpoint file."""

    path: Path
    tensors: int
    values: int
    metadata: dict[str, str]
    fits: list[str]  # the registered models it fits exactly

    def lines(self) -> list[str]:
        fits = f"fits: {', '.join(self.fits)}" if self.fits else "fits none of the registered models"
        return [f"{self.path}: {self.tensors} tensors, {self.values:,} values",
                *(f"  {key}: {value}" for key, value in self.metadata.items()), fits]


def inspect_checkpoint(path: str | os.PathLike) -> CheckpointSummary:
    """``wasr inspect``: a checkpoint's size, metadata and the registered models it fits."""
    state, metadata = read_state_dict(path)
    return CheckpointSummary(Path(path), len(state), sum(t.numel() for t in state.values()), metadata,
                             fitting_models(state))
