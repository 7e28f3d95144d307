"""What ``backend="auto"`` measured, kept on disk so that the next start-up reuses it.

The cache folder (:func:`.cache.cache_folder`) holds:

- ``backends/<key digest>.json``: the backend ``auto`` chose and its trials, under a key of
  everything the choice depends on (:func:`choice_key`): the CPU model, its core count, the
  cores this process may use and the thread counts the environment sets (``OMP_NUM_THREADS``
  and the like: a choice measured on one thread does not stand for four), the device, the installed versions of wasr (and of its conversions), torch, onnxruntime and openvino, the backends
  that were candidates, the model, the weights' SHA-256 (``"random"`` for random weights:
  timings do not depend on the values, so one random draw's choice stands for every
  draw's) and the working size.  A file whose key differs (a hash collision, a copied
  folder), or that cannot be read as an entry, is ignored and replaced by the next
  measurement.
- ``converted/<model>-<W>x<H>-<key digest>.onnx`` and ``.xml``/``.bin``: the network as ONNX Runtime and
  OpenVINO load it, for weights files (never random weights), so that a start-up on
  these backends skips the export or conversion.  Keyed by the same versions, the model,
  the weights' digest and the working size.

Every file is written under a temporary name and renamed; a reader never sees half of one.  The
entries are listed, cleared and held under a size cap by :mod:`.cache`.
"""

from __future__ import annotations

import hashlib
import json
import logging
import os
import platform
from importlib import metadata
from pathlib import Path

from .. import __version__
from . import cache
from .cache import cache_folder
from ..files import write_bytes_atomic

log = logging.getLogger(__name__)
PACKAGES = ("torch", "onnxruntime", "openvino")
#: What sets the thread count of PyTorch, ONNX Runtime and OpenVINO from the environment.
THREAD_VARIABLES = ("OMP_NUM_THREADS", "MKL_NUM_THREADS")


def cpu_model() -> str:
    """The CPU's model name (Linux: /proc/cpuinfo), else what the platform says."""
    try:
        for line in Path("/proc/cpuinfo").read_text().splitlines():
            if line.lower().startswith("model name"):
                return line.partition(":")[2].strip()
    except OSError:
        pass
    return platform.processor() or platform.machine()


#: The revision of how networks are converted for OpenVINO and ONNX Runtime (:mod:`.backends`): raised when a
#: conversion's graph changes, so that conversions and choices kept from before are made again.
#: 2: the sizes fixed at conversion folded to constants (:func:`.backends.fold_fixed_sizes`).
CONVERSION = 2


def versions() -> dict[str, str | None]:
    """The installed versions of wasr (with its :data:`CONVERSION`) and its backends' packages (None: not
    installed), without importing them."""
    found = {"wasr": __version__, "conversion": str(CONVERSION)}
    for package in PACKAGES:
        try:
            found[package] = metadata.version(package)
        except metadata.PackageNotFoundError:
            found[package] = None
    return found


def _digest(key: dict) -> str:
    return hashlib.sha256(json.dumps(key, sort_keys=True).encode()).hexdigest()[:32]


def choice_key(model: str, weights_digest: str | None, size: tuple[int, int], device: str,
               candidates) -> dict:
    """Everything ``auto``'s choice depends on (see the module notes)."""
    return {"cpu": cpu_model(), "cores": os.cpu_count(), "usable_cores": len(os.sched_getaffinity(0)),
            "threads": {name: os.environ.get(name) for name in THREAD_VARIABLES}, "device": device,
            "versions": versions(), "candidates": list(candidates), "model": model, "weights": weights_digest or "random",
            "size": list(size)}


def _choice_file(key: dict) -> Path:
    return cache_folder() / "backends" / f"{_digest(key)}.json"


def load_choice(key: dict) -> dict | None:
    """The entry stored under ``key``: ``{"backend", "agreement", "trials": [{"backend", "median_s",
    "agreement"}]}``; None when there is none, or it is unreadable or another key's."""
    path = _choice_file(key)
    try:
        entry = json.loads(path.read_text())
    except FileNotFoundError:
        return None
    except (OSError, ValueError) as e:
        log.info("ignoring the backend cache file %s: %s", path, e)
        return None
    try:
        trials = [{"backend": str(t["backend"]), "median_s": float(t["median_s"]),
                   "agreement": None if t["agreement"] is None else float(t["agreement"])} for t in entry["trials"]]
        names = {candidate.split()[0] for candidate in key["candidates"]}  # "openvino-int8 <its source>"
        ok = entry["key"] == key and entry["backend"] in names and {t["backend"] for t in trials} == names
        choice = {"backend": entry["backend"], "agreement": float(entry["agreement"]), "trials": trials}
    except (KeyError, TypeError, ValueError):
        ok = False
    if not ok:
        log.info("ignoring the backend cache file %s: not an entry for this machine and model", path)
        return None
    cache.used(path)
    return choice


def store_choice(key: dict, backend: str, agreement: float, trials: list[dict]) -> Path | None:
    """Keep ``auto``'s choice under ``key`` (atomically); None when the cache folder cannot be written."""
    entry = {"key": key, "backend": backend, "agreement": agreement, "trials": trials}
    try:
        path = write_bytes_atomic(_choice_file(key), json.dumps(entry, indent=1).encode())
        cache.added(path)
        return path
    except OSError as e:
        log.warning("could not keep the backend choice in %s: %s", cache_folder(), e)
        return None


def converted_file(model: str, weights_digest: str | None, size: tuple[int, int], suffix: str) -> Path | None:
    """Where the network converted for a backend (``suffix`` ``.onnx`` or ``.xml``) is kept; None for random
    weights (each draw is another network)."""
    if weights_digest is None:
        return None
    key = {"versions": versions(), "model": model, "weights": weights_digest, "size": list(size)}
    return cache_folder() / "converted" / f"{model}-{size[0]}x{size[1]}-{_digest(key)}{suffix}"
