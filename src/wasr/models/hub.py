"""Published weights: downloaded once into torch hub's cache and checked before they are used (an entry of
:mod:`wasr.inference.cache`, listed, cleared and capped with the rest).

``build_model(name, weights="published")`` loads the weights the card names.  The file is
kept as ``$TORCH_HOME/hub/checkpoints/<file name>`` (``torch.hub.get_dir()``) and reused;
when the card knows the file's SHA-256 the download (and a cached copy) must match it,
else the file is deleted and the error names both digests.  Without a digest (the
publisher gives none) the file is held to its layout instead: every key, shape and dtype
of the model, strictly, when it is loaded.
"""

from __future__ import annotations

import logging
import os
from pathlib import Path

from ..files import sha256
from .card import ModelCard
from .checkpoints import CheckpointError

log = logging.getLogger(__name__)


def cache_path(card: ModelCard) -> Path:
    """Where the card's published weights are kept: torch hub's checkpoint cache."""
    import torch

    return Path(torch.hub.get_dir()) / "checkpoints" / card.weights.file_name


def _check_digest(path: Path, card: ModelCard, what: str) -> None:
    expected = card.weights.sha256
    if expected is None:
        return
    found = sha256(path)
    if found != expected.lower():
        path.unlink(missing_ok=True)
        raise CheckpointError(f"{what} {path} (from {card.weights.url}) has SHA-256 {found}, but the card of "
                              f"{card.name} says {expected}: the file was deleted; download it again, or give "
                              "a file you trust as weights=PATH")


def published_file(card: ModelCard, progress: bool = True) -> Path:
    """The local file of ``card``'s published weights, downloaded into the hub cache when absent."""
    import torch

    if card.weights is None:
        raise CheckpointError(f"{card.name} has no published weights (models with them: "
                              "wasr.list_models() whose card has weights; `wasr models`)")
    target = cache_path(card)
    if target.is_file():
        _check_digest(target, card, "the cached file")
        return target
    target.parent.mkdir(parents=True, exist_ok=True)
    partial = target.with_name(f".{target.name}.partial-{os.getpid()}")
    log.info("downloading %s to %s", card.weights.url, target)
    try:
        torch.hub.download_url_to_file(card.weights.url, str(partial), progress=progress)
    except OSError as e:  # URLError, HTTPError and socket errors are OSErrors
        partial.unlink(missing_ok=True)
        raise ConnectionError(f"could not download the published weights of {card.name} from {card.weights.url} "
                              f"({e}); download the file yourself and give its path as weights=PATH "
                              f"(or put it at {target})") from None
    _check_digest(partial, card, "the download")
    os.replace(partial, target)
    if card.weights.sha256 is None:
        log.warning("%s: the publisher gives no SHA-256 for %s; its layout is checked strictly instead",
                    target, card.name)
    return target
