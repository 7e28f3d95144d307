"""What every protocol's dataset runner shares: its error type, the missing-file rule, and
scores that are undefined (``None``) when there is nothing to score."""

from __future__ import annotations

from pathlib import Path

from ..data.mods import ANNOTATIONS
from ..errors import InputError


class EvaluationError(InputError):
    """Inputs an evaluation cannot score, with what is wrong."""


def ratio(numerator, denominator) -> float | None:
    """``numerator / denominator``, or None when the denominator is 0: nothing to measure is no score
    (``null`` in summary.json, empty in the CSVs, "n/a" in the tables), never a perfect one."""
    return numerator / denominator if denominator else None


def f1_score(tp: int, fp: int, fn: int) -> float | None:
    """F1 = 2TP / (2TP + FP + FN); None when TP + FP + FN = 0 (no obstacle annotated, none detected)."""
    return ratio(2 * tp, 2 * tp + fp + fn)


#: What marks each protocol's dataset folder, to tell a user who gave the wrong one.
LAYOUTS = {"mods": ANNOTATIONS, "lars": "image_list.txt", "modd2": "annotationsV2"}


def not_a_dataset(root: Path, protocol: str, missing: str) -> EvaluationError:
    """The error for a ``root`` that is no dataset of ``protocol``, saying which protocol's it looks like."""
    hint = ""
    for other, marker in LAYOUTS.items():
        if other != protocol and (root / marker).exists():
            hint = f"; it has {marker}: a {other.upper() if other != 'lars' else 'LaRS'} folder (--protocol {other})"
        elif other == protocol and (root.parent / marker).exists():
            hint = f"; its parent {root.parent} has {marker}"
    return EvaluationError(f"{root}: not a {protocol.upper() if protocol != 'lars' else 'LaRS split'} folder "
                           f"(no {missing}){hint}")


def unfinished_note(predictions) -> str:
    """What a tree of runs (:class:`~.predictions.PredictionFiles`) says of its sources that did not finish."""
    names = predictions.unfinished
    if not names:
        return ""
    listed = ", ".join(names[:8]) + (f", ... ({len(names) - 8} more)" if len(names) > 8 else "")
    return (f"{predictions.root}: {len(names)} sources did not finish, their predictions are not read: {listed} "
            "(rerun the same wasr predict to finish them)")


def check_missing(absent: list[Path], found: int, missing: str, predictions, strays: list[str] = ()) -> None:
    """Stop on missing prediction files (count and first paths, and the sources of a tree that did not
    finish) unless ``missing == "skip"``; ``predictions``: a :class:`~.predictions.PredictionFiles`;
    ``strays``: its entries that belong to no frame (a misspelt sequence folder), named in the error."""
    if not predictions.root.is_dir():
        raise EvaluationError(f"{predictions.root}: the predictions folder does not exist")
    if absent and missing == "error":
        listing = "\n  ".join(str(p) for p in absent[:5])
        extra = (f"\n{predictions.root} holds {', '.join(strays[:5])}{', ...' if len(strays) > 5 else ''}, which "
                 "belong to no frame of the dataset (a misspelt name?)") if strays else ""
        extra += f"\n{unfinished_note(predictions)}" if predictions.unfinished else ""
        raise EvaluationError(f"{len(absent)} of {len(absent) + found} prediction files are missing, e.g.\n  "
                              f"{listing}{extra}\nWrite them, or score the frames that have one (--skip-missing, "
                              "missing='skip').")
    if not found:
        raise EvaluationError(f"{predictions.root}: no prediction files for this dataset"
                              + (f"\n{unfinished_note(predictions)}" if predictions.unfinished else ""))


def run_frames(score, tasks: list, workers: int = 1, progress=None) -> list:
    """``score(task)`` for every task, in order, on ``workers`` processes; ``progress(done, total)``."""
    from concurrent.futures import ProcessPoolExecutor

    import cv2

    results = []
    if workers > 1 and len(tasks) > 1:
        threads = cv2.getNumThreads()
        cv2.setNumThreads(1)  # the workers inherit it (set in a forked worker, it can hang): they fill the cores
        try:
            with ProcessPoolExecutor(workers) as pool:
                for done, result in enumerate(pool.map(score, tasks, chunksize=4), start=1):
                    results.append(result)
                    if progress:
                        progress(done, len(tasks))
        finally:
            cv2.setNumThreads(threads)
        return results
    for done, task in enumerate(tasks, start=1):
        results.append(score(task))
        if progress:
            progress(done, len(tasks))
    return results


def group_by(results: list, key, summarise) -> dict:
    """{group: summarise(its results)}, groups in first-seen order."""
    groups: dict = {}
    for r in results:
        groups.setdefault(key(r), []).append(r)
    return {name: summarise(members) for name, members in groups.items()}
