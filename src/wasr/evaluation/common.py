"""What every protocol's dataset runner shares: its error type, the missing-file rule, and
scores that are undefined (``None``) when there is nothing to score."""

from __future__ import annotations

from pathlib import Path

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


def check_missing(absent: list[Path], found: int, missing: str, predictions: Path) -> None:
    """Stop on missing prediction files (count and first paths) unless ``missing == "skip"``."""
    if absent and missing == "error":
        listing = "\n  ".join(str(p) for p in absent[:5])
        raise EvaluationError(f"{len(absent)} of {len(absent) + found} prediction files are missing, e.g.\n  "
                              f"{listing}\nWrite them, or score the frames that have one (--skip-missing, "
                              "missing='skip').")
    if not found:
        raise EvaluationError(f"{predictions}: no prediction files for this dataset")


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
    """{group: summarise(its results) without the "protocol" entry}, groups in first-seen order."""
    groups: dict = {}
    for r in results:
        groups.setdefault(key(r), []).append(r)
    return {name: {k: v for k, v in summarise(members).items() if k != "protocol"} for name, members in groups.items()}
