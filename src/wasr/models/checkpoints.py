"""Reading and writing weights safely, and explaining checkpoints that do not fit.

Reads: a published ``.pth`` (a state dict, or a dict with it under ``model``), a
Lightning checkpoint (``state_dict`` with the network under ``model.``), and the
``.safetensors`` files :func:`save_weights` writes. ``.pth`` files are opened with
``torch.load(weights_only=True)``: nothing but tensors and plain containers is
unpickled.
"""

from __future__ import annotations

import json
import os
import pickle
import re
import zipfile
from collections.abc import Callable, Mapping
from pathlib import Path

import torch
from safetensors import safe_open
from safetensors.torch import save
from torch import nn

from ..errors import InputError
from ..files import write_bytes_atomic
from .card import ModelCard
from .described import TRAINING_SIZE

_PREFIXES = ("module.", "model.")  # DDP wrappers, the LightningModule's attribute
_LISTED = 6  # how many keys an explanation names per kind of problem


class CheckpointError(InputError):
    """A checkpoint file cannot be read, or does not fit the model it is loaded into."""


class UnreadableCheckpoint(CheckpointError):
    """A file that is no checkpoint at all (cut short, damaged, of another format)."""


def _check_file(path: Path) -> None:
    if path.is_dir():
        raise CheckpointError(f"{path}: a folder, not a checkpoint file")
    if not path.is_file():
        raise FileNotFoundError(f"{path}: checkpoint file not found")


def _is_safetensors(path: Path) -> bool:
    with open(path, "rb") as f:
        head = f.read(9)
    return len(head) == 9 and head[8:9] == b"{"


def _is_torch_file(path: Path) -> bool:
    """A ``torch.save`` file: a zip archive, or the legacy format (a pickle, protocol 2+)."""
    with open(path, "rb") as f:
        head = f.read(2)
    return zipfile.is_zipfile(path) or head[:1] == b"\x80"


def _strip_prefixes(state: dict[str, torch.Tensor]) -> dict[str, torch.Tensor]:
    stripped = True
    while stripped and state:
        stripped = False
        for prefix in _PREFIXES:
            if all(k.startswith(prefix) for k in state):
                state = {k[len(prefix):]: v for k, v in state.items()}
                stripped = True
    return state


def _kind(value: object) -> str:
    """What a value is, for an error: 'a dict', 'an int', 'a tensor'."""
    if value is None:
        return "None"
    name = "tensor" if isinstance(value, torch.Tensor) else type(value).__name__
    return f"{'an' if name[0].lower() in 'aeiou' else 'a'} {name}"


def _unwrap(obj: object, path: Path) -> dict[str, torch.Tensor]:
    if isinstance(obj, Mapping):
        for key in ("state_dict", "model"):  # Lightning, then published/torchvision recipes
            if isinstance(obj.get(key), Mapping):
                obj = obj[key]
                break
    if not isinstance(obj, Mapping) or not obj:
        found = "an empty mapping" if isinstance(obj, Mapping) else _kind(obj)
        raise CheckpointError(f"{path}: holds {found}, not a state dict (expected a mapping of "
                              "parameter names to tensors, or one under 'model' or 'state_dict')")
    names = [k for k in obj if not isinstance(k, str)]
    if names:
        listed = ", ".join(f"{k!r} ({_kind(k)})" for k in names[:_LISTED])
        raise CheckpointError(f"{path}: a state dict is keyed by parameter names (text); "
                              f"{len(names)} key(s) are not: {listed}")
    bad = [f"{k} ({_kind(v)})" for k, v in obj.items() if not isinstance(v, torch.Tensor)]
    if bad:
        raise CheckpointError(f"{path}: entries that are not tensors: {', '.join(bad[:_LISTED])}")
    return _strip_prefixes(dict(obj))


def load_untrusted(path: str | os.PathLike, mmap: bool = False) -> object:
    """``torch.load`` of a file from anywhere: tensors and plain containers only (``weights_only=True``).

    Explicit, because PyTorch before 2.6 (and Lightning 2.5 on any PyTorch) default to
    unpickling everything, which runs whatever code a planted file names.  ``mmap``
    maps the tensors instead of reading them (zip-format files only): cheap for reading
    a large checkpoint's bookkeeping.
    """
    path = Path(path)
    _check_file(path)
    try:
        return torch.load(path, map_location="cpu", weights_only=True, mmap=mmap)
    except pickle.UnpicklingError as e:
        named = re.search(r"GLOBAL (\S+)", str(e))
        raise CheckpointError(
            f"{path}: refused to load: the file holds Python objects besides tensors"
            f"{f' ({named.group(1)})' if named else ''}, and unpickling an untrusted file can run "
            "code") from None
    except Exception as e:  # torch raises RuntimeError, EOFError, zipfile errors ... on damaged files
        raise UnreadableCheckpoint(f"{path}: not a readable PyTorch or safetensors checkpoint ({e})") from None


def read_state_dict(path: str | os.PathLike) -> tuple[dict[str, torch.Tensor], dict[str, str]]:
    """Return ``(state_dict, metadata)`` of a checkpoint file; metadata is empty for ``.pth``."""
    path = Path(path)
    _check_file(path)
    if _is_safetensors(path):
        try:
            with safe_open(str(path), framework="pt", device="cpu") as f:
                metadata = dict(f.metadata() or {})
                state = {k: f.get_tensor(k) for k in f.keys()}
        except Exception as e:  # safetensors raises its own error types
            raise UnreadableCheckpoint(f"{path}: not a readable safetensors file ({e})") from e
        return _unwrap(state, path), metadata
    if not _is_torch_file(path):
        raise UnreadableCheckpoint(f"{path}: not a readable PyTorch or safetensors checkpoint "
                                   "(neither a torch.save zip archive nor a safetensors file)")
    obj = load_untrusted(path)
    return _unwrap(obj, path), {}


def _shape(t: torch.Tensor) -> str:
    return "x".join(map(str, t.shape)) or "scalar"


def layout_problems(expected: Mapping[str, torch.Tensor], found: Mapping[str, torch.Tensor],
                    dtypes: bool = False) -> list[str]:
    """Describe how ``found`` differs from ``expected`` in keys and shapes (and with ``dtypes``
    the tensors' dtypes); empty when it fits."""
    missing = [k for k in expected if k not in found]
    unexpected = [k for k in found if k not in expected]
    shapes = [f"{k}: file {_shape(found[k])}, model {_shape(v)}"
              for k, v in expected.items() if k in found and found[k].shape != v.shape]
    types = [f"{k}: file {found[k].dtype}, model {v.dtype}"
             for k, v in expected.items() if dtypes and k in found and found[k].dtype != v.dtype]
    problems = []
    for label, items in (("missing keys", missing), ("unexpected keys", unexpected),
                         ("shape mismatches", shapes), ("dtype mismatches", types)):
        if items:
            more = f", ... ({len(items) - _LISTED} more)" if len(items) > _LISTED else ""
            problems.append(f"{label} ({len(items)}): {'; '.join(items[:_LISTED])}{more}")
    return problems


def load_strict(module: nn.Module, state: Mapping[str, torch.Tensor], source: str,
                target: str, hint: Callable[[], str] | None = None, dtypes: bool = False) -> None:
    """Load ``state`` into ``module`` only if every key and shape (with ``dtypes`` every dtype
    too) matches, else explain.

    ``hint`` is called on a mismatch only, for advice appended to the error.
    """
    problems = layout_problems(module.state_dict(), state, dtypes)
    if problems:
        lines = [f"{source} does not fit {target}:"] + [f"  {p}" for p in problems]
        raise CheckpointError("\n".join(lines + ([hint()] if hint else [])))
    module.load_state_dict(state, strict=True)


def save_weights(model: nn.Module, path: str | os.PathLike, training_size: tuple[int, int] | None = None) -> Path:
    """Write ``model``'s weights and metadata as safetensors, atomically; return the path.  ``training_size``
    (W, H): the size it was trained at, which inference then takes as its working size."""
    config = getattr(model, "config", None)
    if not isinstance(config, ModelCard):
        raise TypeError("save_weights needs a model made by wasr.build_model (it carries the "
                        "architecture name and preprocessing written into the file)")
    path = Path(path)
    state = {k: v.detach().cpu().contiguous() for k, v in model.state_dict().items()}
    metadata = {"format": "wasr", "format_version": "1", "architecture": config.name}
    metadata.update({k: json.dumps(v) for k, v in config.metadata().items()})
    if training_size is not None:
        metadata[TRAINING_SIZE] = json.dumps([int(v) for v in training_size])
    return write_bytes_atomic(path, save(state, metadata=metadata))
