"""The one writer of evaluation results, for every protocol: summary.json, frames.csv,
sequences.csv and the printed table; :func:`evaluate_into` is ``wasr evaluate``.

summary.json keeps one layout across versions (scripts read it): ``protocol``, ``frames``,
``water_edge``, ``obstacles`` (``overall``; MODS ``danger_zone``; LaRS ``fp_water_share``),
LaRS ``segmentation``, ``missing_predictions`` and, per sequence (MODS, MODD2), the same
figures under ``sequences``; ``null`` where there is nothing to score.
"""

from __future__ import annotations

import csv
import io
import json
from dataclasses import asdict
from pathlib import Path

from ..files import write_bytes_atomic
from ..outputs import OutputFolder
from ..palettes import PROTOCOL_CLASSES
from .common import EvaluationError
from .options import Protocol
from .protocol import evaluate
from .summary import Detections, Evaluation, LarsScores, ModsScores, Scores, Summary


def _detections(d: Detections, rates: bool = False) -> dict:
    figures = {"tp": d.tp, "fp": d.fp, "fn": d.fn, "f1": d.f1}
    return {**figures, "precision": d.precision, "recall": d.recall} if rates else figures


def _figures(scores: Scores) -> dict:
    """A set's or a sequence's scores as summary.json holds them."""
    if isinstance(scores, LarsScores):
        seg = scores.segmentation
        return {"frames": scores.frames, "segmentation": {"miou": seg.miou, "iou": dict(seg.iou), "q": seg.q},
                "water_edge": asdict(scores.water_edge),
                "obstacles": {"overall": _detections(scores.obstacles, rates=True),
                              "fp_water_share": scores.fp_water_share}}
    obstacles = {"overall": _detections(scores.obstacles)}
    if isinstance(scores, ModsScores):
        obstacles["danger_zone"] = _detections(scores.danger_zone)
    return {"frames": scores.frames, "water_edge": asdict(scores.water_edge), "obstacles": obstacles}


def summary_record(summary: Summary) -> dict:
    """The content of summary.json."""
    record = {"protocol": summary.protocol.value, **_figures(summary.scores), "missing_predictions": summary.missing}
    if summary.unfinished:
        record["unfinished_sources"] = summary.unfinished
    if summary.sequences:
        record["sequences"] = {name: _figures(scores) for name, scores in summary.sequences.items()}
    return record


def frame_rows(frames: list) -> list[dict]:
    """frames.csv: one row per frame result of any protocol, its boxes left out and per-class
    arrays (LaRS intersection and union) spread over one column per class."""
    rows = []
    for r in frames:
        d = asdict(r)
        for key in ("tp_boxes", "fp_boxes", "fn_boxes"):
            d.pop(key, None)
        for key in ("intersection", "union"):
            if key in d:
                for name, value in zip(PROTOCOL_CLASSES, d.pop(key)):
                    d[f"{key}_{name}"] = int(value)
        rows.append(d)
    return rows


def sequence_rows(summary: Summary) -> list[dict]:
    """sequences.csv: one row per sequence, summary.json's figures flattened (``water_edge_error_px``)."""
    return [{"sequence": name, **_flatten(_figures(scores))} for name, scores in summary.sequences.items()]


def _flatten(figures: dict, prefix: str = "") -> dict:
    """{"water_edge": {"error_px": 1}} -> {"water_edge_error_px": 1}; floats rounded for reading."""
    flat = {}
    for key, value in figures.items():
        name = f"{prefix}{key}"
        if isinstance(value, dict):
            flat.update(_flatten(value, f"{name}_"))
        else:
            flat[name] = round(value, 5) if isinstance(value, float) else value
    return flat


def _csv(rows: list[dict]) -> bytes:
    if not rows:
        return b""
    buffer = io.StringIO()
    writer = csv.DictWriter(buffer, fieldnames=list(rows[0]))
    writer.writeheader()
    writer.writerows(rows)
    return buffer.getvalue().encode()


def write_report(evaluation: Evaluation, out) -> dict[str, Path]:
    """``summary.json``, ``frames.csv`` and (MODS, MODD2) ``sequences.csv`` in ``out``; returns their paths."""
    out = Path(out)
    paths = {"summary": out / "summary.json", "frames": out / "frames.csv"}
    write_bytes_atomic(paths["summary"], json.dumps(summary_record(evaluation.summary), indent=1).encode())
    write_bytes_atomic(paths["frames"], _csv(frame_rows(evaluation.frames)))
    if not evaluation.summary.sequences:
        (out / "sequences.csv").unlink(missing_ok=True)  # an earlier evaluation's, stale now
        return paths
    paths["sequences"] = write_bytes_atomic(out / "sequences.csv", _csv(sequence_rows(evaluation.summary)))
    return paths


def evaluate_into(out, protocol, dataset, predictions, options=None, progress=None) -> tuple[Evaluation, dict]:
    """``wasr evaluate``: :func:`~.protocol.evaluate`, then :func:`write_report` into the folder ``out``
    (an :class:`~wasr.outputs.OutputFolder`; an earlier evaluation's files there are replaced, kept if
    this one fails); returns the evaluation and the report's paths.  A file where the folder would be
    is refused before anything is scored."""
    out = Path(out)
    existing = next(p for p in (out, *out.parents) if p.exists() or p == p.parent)
    if not existing.is_dir():
        raise EvaluationError(f"--out {out}: {existing} is a file; give a folder for summary.json, frames.csv and "
                              "sequences.csv")
    with OutputFolder(out, "evaluate", overwrite=True, rewrites=True):
        evaluation = evaluate(protocol, dataset, predictions, options, progress)
        return evaluation, write_report(evaluation, out)


def report_text(evaluation: Evaluation, paths: dict[str, Path]) -> str:
    """The :func:`table`, how many frames had no prediction, and the files written (``wasr evaluate`` prints it)."""
    lines = [table(evaluation.summary)]
    if evaluation.summary.missing:
        lines.append(f"{evaluation.summary.missing} frames had no prediction and were not scored")
    if evaluation.summary.unfinished:
        lines.append(f"sources not finished (not read): {', '.join(evaluation.summary.unfinished)}")
    written = ", ".join(p.name for key, p in paths.items() if key != "summary")
    return "\n".join([*lines, f"wrote {paths['summary']}, {written}"])


def percent(value: float | None, digits: int = 1, sign: str = "%") -> str:
    """A fraction as a percentage, "n/a" when it is undefined (None: nothing to score)."""
    return "n/a" if value is None else f"{100 * value:.{digits}f}{sign}"


def number(value: float | None, digits: int = 0) -> str:
    """A figure with ``digits`` decimals, "n/a" when it is undefined."""
    return "n/a" if value is None else f"{value:.{digits}f}"


def table(summary: Summary) -> str:
    """The summary as a table: MODS in the layout of the WaSR paper's Table I, MODD2 as its Table I
    (mu_edg (std), TP, FP, FN, F), LaRS with its scores; undefined figures read "n/a"."""
    s, o = summary.scores, summary.scores.obstacles
    if summary.protocol is Protocol.LARS:
        seg = s.segmentation
        ious = "/".join(percent(seg.iou[c], sign="") for c in PROTOCOL_CLASSES)
        return "\n".join([
            f"{'protocol':<10}{'frames':>8}{'mIoU':>8}{'IoU o/w/s':>18}{'WE acc':>9}{'TP':>6}{'FP':>6}{'FN':>6}"
            f"{'F1':>8}{'Q':>7}",
            f"{'lars':<10}{s.frames:>8}{percent(seg.miou, sign=''):>8}{ious:>18}"
            f"{percent(s.water_edge.accuracy, sign=''):>9}{o.tp:>6}{o.fp:>6}{o.fn:>6}"
            f"{percent(o.f1, sign=''):>8}{percent(seg.q, sign=''):>7}"])
    if summary.protocol is Protocol.MODD2:
        mu = f"{number(s.water_edge.error_px, 1)} ({number(s.water_edge.std_px, 1)})"
        return "\n".join([f"{'protocol':<10}{'frames':>8}{'mu_edg px (std)':>18}{'TP':>7}{'FP':>7}{'FN':>7}{'F':>7}",
                          f"{'modd2':<10}{s.frames:>8}{mu:>18}{o.tp:>7}{o.fp:>7}{o.fn:>7}{percent(o.f1, sign=''):>7}"])
    edge, d = s.water_edge, s.danger_zone
    if edge.error_px is None:
        edge_text = "n/a (no annotated water edge)"
    else:
        edge_text = (f"{edge.error_px:.0f} px (robust {percent(edge.robustness)}, "
                     f"+{percent(edge.overshoot)}/-{percent(edge.undershoot)})")
    return "\n".join([f"{'protocol':<10}{'frames':>8}  {'water edge':<40}{'TP':>7}{'FP':>7}{'FN':>7}{'F1':>8}",
                      f"{'mods':<10}{s.frames:>8}  {edge_text:<40}{o.tp:>7}{o.fp:>7}{o.fn:>7}{percent(o.f1):>8}",
                      f"{'  danger zone':<58}{d.tp:>7}{d.fp:>7}{d.fn:>7}{percent(d.f1):>8}"])
