"""The MODS annotation file (``mods.json``): reading it, and naming its sequences."""

from __future__ import annotations

import json
from pathlib import Path


def read_mods_json(path, error: type[Exception] = ValueError) -> list[dict]:
    """The ``dataset.sequences`` list of a mods.json; ``error`` is raised, naming the file, when unreadable."""
    path = Path(path)
    if not path.is_file():
        raise FileNotFoundError(f"{path}: mods.json not found")
    try:
        sequences = json.loads(path.read_text())["dataset"]["sequences"]
    except (json.JSONDecodeError, KeyError, TypeError) as e:
        raise error(f"{path}: not a MODS annotation file (expected dataset.sequences; {type(e).__name__}: {e})") from None
    if not isinstance(sequences, list):
        raise error(f"{path}: not a MODS annotation file (dataset.sequences is not a list)")
    return sequences


def sequence_folder(sequence: dict) -> str:
    """The folder of a sequence entry: its ``path`` is ``/<folder>/frames/``."""
    return sequence["path"].strip("/").split("/")[0]
