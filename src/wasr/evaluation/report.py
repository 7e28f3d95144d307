"""Evaluation outputs: summary.json, per-frame and per-sequence CSV, and the printed table."""

from __future__ import annotations

import csv
import io
import json
from pathlib import Path

from ..files import write_bytes_atomic


def _csv(rows: list[dict]) -> bytes:
    if not rows:
        return b""
    buffer = io.StringIO()
    writer = csv.DictWriter(buffer, fieldnames=list(rows[0]))
    writer.writeheader()
    writer.writerows(rows)
    return buffer.getvalue().encode()


def write_report(summary: dict, frames: list[dict], out) -> dict[str, Path]:
    """``summary.json``, ``frames.csv`` and (MODS) ``sequences.csv`` in ``out``; returns their paths."""
    out = Path(out)
    paths = {"summary": out / "summary.json", "frames": out / "frames.csv"}
    write_bytes_atomic(paths["summary"], json.dumps(summary, indent=1).encode())
    write_bytes_atomic(paths["frames"], _csv(frames))
    if not summary.get("sequences"):
        (out / "sequences.csv").unlink(missing_ok=True)  # an earlier evaluation's, stale now
        return paths
    paths["sequences"] = out / "sequences.csv"
    rows = [{"sequence": name, **_flatten(figures)} for name, figures in summary["sequences"].items()]
    write_bytes_atomic(paths["sequences"], _csv(rows))
    return paths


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


def percent(value: float | None, digits: int = 1, sign: str = "%") -> str:
    """A fraction as a percentage, "n/a" when it is undefined (None: nothing to score)."""
    return "n/a" if value is None else f"{100 * value:.{digits}f}{sign}"


def number(value: float | None, digits: int = 0) -> str:
    """A figure with ``digits`` decimals, "n/a" when it is undefined."""
    return "n/a" if value is None else f"{value:.{digits}f}"


def table(summary: dict) -> str:
    """The summary as a table: MODS in the layout of the WaSR paper's Table I, LaRS with its scores;
    undefined figures (nothing to score) read "n/a"."""
    if summary["protocol"] == "lars":
        seg, o = summary["segmentation"], summary["obstacles"]["overall"]
        ious = "/".join(percent(seg["iou"][c], sign="") for c in ("obstacle", "water", "sky"))
        return "\n".join([
            f"{'protocol':<10}{'frames':>8}{'mIoU':>8}{'IoU o/w/s':>18}{'WE acc':>9}{'TP':>6}{'FP':>6}{'FN':>6}"
            f"{'F1':>8}{'Q':>7}",
            f"{'lars':<10}{summary['frames']:>8}{percent(seg['miou'], sign=''):>8}{ious:>18}"
            f"{percent(summary['water_edge']['accuracy'], sign=''):>9}{o['tp']:>6}{o['fp']:>6}{o['fn']:>6}"
            f"{percent(o['f1'], sign=''):>8}{percent(seg['q'], sign=''):>7}"])
    if summary["protocol"] == "modd2":  # the paper's Table I: mu_edg (std), TP, FP, FN, F
        edge, o = summary["water_edge"], summary["obstacles"]["overall"]
        mu = f"{number(edge['error_px'], 1)} ({number(edge['std_px'], 1)})"
        return "\n".join([f"{'protocol':<10}{'frames':>8}{'mu_edg px (std)':>18}{'TP':>7}{'FP':>7}{'FN':>7}{'F':>7}",
                          f"{'modd2':<10}{summary['frames']:>8}{mu:>18}{o['tp']:>7}{o['fp']:>7}{o['fn']:>7}"
                          f"{percent(o['f1'], sign=''):>7}"])
    edge = summary["water_edge"]
    o = summary["obstacles"]["overall"]
    lines = [f"{'protocol':<10}{'frames':>8}  {'water edge':<40}{'TP':>7}{'FP':>7}{'FN':>7}{'F1':>8}"]
    if edge["error_px"] is None:
        edge_text = "n/a (no annotated water edge)"
    else:
        edge_text = (f"{edge['error_px']:.0f} px (robust {percent(edge['robustness'])}, "
                     f"+{percent(edge['overshoot'])}/-{percent(edge['undershoot'])})")
    lines.append(f"{summary['protocol']:<10}{summary['frames']:>8}  {edge_text:<40}{o['tp']:>7}{o['fp']:>7}{o['fn']:>7}"
                 f"{percent(o['f1']):>8}")
    if "danger_zone" in summary["obstacles"]:
        d = summary["obstacles"]["danger_zone"]
        lines.append(f"{'  danger zone':<58}{d['tp']:>7}{d['fp']:>7}{d['fn']:>7}{percent(d['f1']):>8}")
    return "\n".join(lines)
