"""A checkpoint planted by someone else: unpickling it would run code (it creates a marker file)."""

from pathlib import Path

import torch


class _Payload:
    def __init__(self, marker: Path):
        self.marker = marker

    def __reduce__(self):  # unpickling this calls open(marker, "w")
        return (open, (str(self.marker), "w"))


def plant(path: Path, marker: Path, **entries) -> Path:
    """torch.save ``entries`` and the payload to ``path``; ``marker`` appears if the file is ever unpickled."""
    torch.save({**entries, "trap": _Payload(marker)}, path)
    return path
