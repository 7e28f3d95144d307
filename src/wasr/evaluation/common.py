"""What every protocol's dataset runner shares: its error type and the missing-file rule."""

from __future__ import annotations

from pathlib import Path


class EvaluationError(ValueError):
    """Inputs an evaluation cannot score, with what is wrong."""


def check_missing(absent: list[Path], found: int, missing: str, predictions: Path) -> None:
    """Stop on missing prediction files (count and first paths) unless ``missing == "skip"``."""
    if absent and missing == "error":
        listing = "\n  ".join(str(p) for p in absent[:5])
        raise EvaluationError(f"{len(absent)} of {len(absent) + found} prediction files are missing, e.g.\n  "
                              f"{listing}\nWrite them, or score the frames that have one (--skip-missing, "
                              "missing='skip').")
    if not found:
        raise EvaluationError(f"{predictions}: no prediction files for this dataset")
