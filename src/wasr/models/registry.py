"""One registry of model names and their cards; building them is :mod:`.building`.

Nothing here imports PyTorch: a card is looked up (:func:`get_config`) without the network's
code, which a builder named by its import path (``"module:Class"``) loads when the model is
first built.  The shipped models (:mod:`.catalog`) and the plugins' (entry points of group
``wasr.models``) are registered on the first use of the registry.
"""

from __future__ import annotations

import difflib
import fnmatch
import os
from collections.abc import Callable
from importlib import import_module

from ..errors import InputError
from .card import ModelCard

Builder = Callable[[ModelCard, bool], object]  # (card, imagenet backbone) -> an nn.Module
_REGISTRY: dict[str, tuple[ModelCard, Builder | str]] = {}
_loaded = False
PUBLISHED = "published"  # the ``weights`` value that names the card's published weights


def _load() -> None:
    """Register the shipped models, then the plugins' (once)."""
    global _loaded
    if _loaded:
        return
    _loaded = True
    from .catalog import builtin_models

    for card, builder in builtin_models():
        register_model(card, builder)
    load_plugins()


def register_model(card: ModelCard, builder: Builder | str) -> None:
    """Add a model under ``card.name``; the builder (or its import path, ``"module:attribute"``) gets
    the card and an ImageNet flag and returns an ``nn.Module`` with the card as ``.config`` and the
    encoder as ``.backbone``."""
    _load()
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
    _load()
    return [name for name in _REGISTRY if fnmatch.fnmatchcase(name, pattern)]


def get_config(name: str) -> ModelCard:
    """The card (:class:`~.card.ModelCard`) of a registered model name."""
    _load()
    if name not in _REGISTRY:
        close = difflib.get_close_matches(name, list(_REGISTRY), n=3)
        hint = f" Did you mean {', '.join(close)}?" if close else ""
        raise InputError(f"unknown model {name!r}.{hint} Models: {', '.join(_REGISTRY)}")
    return _REGISTRY[name][0]


def builder(name: str) -> Builder:
    """The builder of a registered model, imported when it was registered by its path."""
    card, found = _REGISTRY[get_config(name).name]
    if isinstance(found, str):
        module, _, attribute = found.partition(":")
        found = getattr(import_module(module), attribute)
        _REGISTRY[name] = (card, found)
    return found


def weights_file(name: str, weights: str | os.PathLike) -> str | os.PathLike:
    """The file ``weights`` names for model ``name``: ``"published"`` is the card's published
    weights (downloaded once into torch hub's cache), anything else a path."""
    if str(weights) != PUBLISHED:
        return weights
    from .hub import published_file

    return published_file(get_config(name))


def recorded_architecture(weights: str | os.PathLike) -> str | None:
    """The registered model a ``.safetensors`` file of :func:`wasr.save_weights` records, read from its
    header without PyTorch; None for other files and names the registry does not hold (ask
    :func:`.building.model_of`, which reads the tensors)."""
    from safetensors import safe_open

    try:
        with safe_open(str(weights), framework="numpy") as f:
            said = (f.metadata() or {}).get("architecture")
    except Exception:  # noqa: BLE001 -- not a readable safetensors file: model_of explains
        return None
    return said if said in list_models() else None
