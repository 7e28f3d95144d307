"""The demo's report: one self-contained HTML page (inline PNGs and SVG) and a terminal table."""

from __future__ import annotations

import base64
from html import escape
from pathlib import Path

from ..files import write_bytes_atomic
from ..palettes import PROTOCOL_CLASSES
from .charts import bar_chart, line_chart

STYLE = """
body{font-family:sans-serif;max-width:1100px;margin:2em auto;padding:0 1em;color:#222}
table{border-collapse:collapse;margin:1em 0}th,td{border:1px solid #ccc;padding:4px 8px;text-align:right}
th:first-child,td:first-child{text-align:left}thead{background:#f0f0f0}
.gallery{display:grid;grid-template-columns:repeat(auto-fill,minmax(320px,1fr));gap:12px}
figure{margin:0}figure img{width:100%}figcaption{font-size:12px;color:#555}
.charts{display:flex;flex-wrap:wrap;gap:12px}.note{color:#555;font-size:13px}
.tp{color:#28c828}.fp{color:#ff9600}.fn{color:#e61414}.edge{color:#ff40c8}
"""
COLUMNS = (("model", "model", "{}"), ("network", "network", "{}"), ("imu", "IMU", "{}"), ("separation", "sep. loss", "{}"),
           ("steps", "steps", "{}"), ("edge_px", "edge error px", "{:.1f}"), ("robustness", "robustness", "{:.1%}"),
           ("tp", "TP", "{}"), ("fp", "FP", "{}"), ("fn", "FN", "{}"), ("f1", "F1", "{:.1%}"),
           ("f1_danger", "F1 danger zone", "{:.1%}"))


def _cell(fmt: str, value) -> str:
    """``value`` in ``fmt``; a score that is undefined (None: nothing to score) reads "n/a"."""
    return "n/a" if value is None else fmt.format(value)


def summary_table(rows: list[dict]) -> str:
    """The metrics as fixed-width text (printed at the end of ``wasr demo``)."""
    widths = [max(len(title), *(len(_cell(fmt, r[key])) for r in rows)) + 2 for key, title, fmt in COLUMNS]
    lines = ["".join(title.rjust(w) if i else title.ljust(w) for i, ((_, title, _), w) in enumerate(zip(COLUMNS, widths)))]
    for r in rows:
        lines.append("".join(_cell(fmt, r[key]).rjust(w) if i else _cell(fmt, r[key]).ljust(w)
                             for i, ((key, _, fmt), w) in enumerate(zip(COLUMNS, widths))))
    return "\n".join(lines)


def _png(path: Path) -> str:
    return "data:image/png;base64," + base64.b64encode(path.read_bytes()).decode()


def _table(header: list[str], rows: list[list[str]]) -> str:
    head = "".join(f"<th>{escape(h)}</th>" for h in header)
    body = "".join("<tr>" + "".join(f"<td>{escape(c)}</td>" for c in row) + "</tr>" for row in rows)
    return f"<table><thead><tr>{head}</tr></thead><tbody>{body}</tbody></table>"


def _figures(items: list[dict], out: Path, caption) -> str:
    return '<div class="gallery">' + "".join(
        f'<figure><img alt="{escape(item["file"])}" src="{_png(out / item["file"])}">'
        f"<figcaption>{caption(item)}</figcaption></figure>" for item in items) + "</div>"


def _agreement(agreement: dict, out: Path, minutes: float, steps: int, seconds: float) -> str:
    """The section on the real frames of ``tf_outputs``: the sheet, IoU per class and mIoU, what they mean."""
    if "skipped" in agreement:
        return f'<p class="note">Skipped: {escape(agreement["skipped"])}.</p>'
    scores = _table(["class", "IoU"], [[c, _cell("{:.3f}", v)] for c, v in agreement["iou"].items()]
                    + [["mIoU", f"{agreement['miou']:.3f}"]])
    w, h = agreement["size"]
    return (f'<p class="note">The trained model at its training size ({w}x{h}) on the real frames of '
            f'{escape(agreement["source"])}: a column per frame: the frame (top), the TF WaSR\'s mask of it, ours (bottom).</p>'
            f'<figure><img alt="{escape(agreement["file"])}" src="{_png(out / agreement["file"])}"></figure>'
            f"{scores}"
            f'<p class="note">The masks are another model\'s (the original TensorFlow WaSR) on '
            f"{len(agreement['frames'])} frames, so this is agreement with it, not accuracy; the goal of issue 29 is "
            f"mIoU &ge; 0.80 after the recipe's 30 minutes of training (benchmarks/sim2real.py), and this demo "
            f"trains its own shorter budget ({minutes:g} minutes; this run: {steps} steps in {seconds / 60:.1f} "
            "minutes).</p>")


def render(record: dict, out: Path) -> str:
    """The report's HTML for a demo record (``demo.json``) whose images lie under ``out``."""
    s, rows = record["settings"], record["rows"]
    metrics = _table([title for _, title, _ in COLUMNS],
                     [[_cell(fmt, r[key]) for key, _, fmt in COLUMNS] for r in rows])
    curves = record["curves"]
    loss = line_chart({v: c.get("train/loss", []) for v, c in curves.items()}, "training loss", "step", "loss")
    iou = line_chart({f"{v} {cls}": c.get(f"val/iou_{cls}", []) for v, c in curves.items()
                      for cls in PROTOCOL_CLASSES}, "validation IoU (per epoch)", "step", "IoU")
    sequences = record["sequences"]
    names = list(next(iter(sequences.values())))
    per_seq = _table(["sequence"] + [f"{m} {what}" for m in sequences for what in ("F1", "edge px")],
                     [[name] + [text for m in sequences for text in (
                         _cell("{:.1%}", sequences[m][name]["f1"]),
                         _cell("{:.1f}", sequences[m][name]["edge_px"]))] for name in names])
    short = {name: name.split("-")[0] for name in names}  # MODS folders: <name>-<first>-<last>
    if len(set(short.values())) < len(names):
        short = {name: name for name in names}
    f1_bars = bar_chart({short[name]: {m: sequences[m][name]["f1"] for m in sequences}
                         for name in names}, "obstacle F1 per sequence", "F1")
    edge_bars = bar_chart({short[name]: {m: sequences[m][name]["edge_px"] for m in sequences}
                           for name in names}, "water-edge error per sequence", "px")
    gallery = _figures(record["gallery"], out, lambda i: escape(
        f"{i['sequence']} / {i['frame']}: TP {i['tp']}, FP {i['fp']}, FN {i['fn']}, "
        f"edge {_cell('{:.1f} px', i['edge_px'])}"))
    samples = record["samples"]
    if "skipped" in samples:
        real = f'<p class="note">Skipped: {escape(samples["skipped"])}.</p>'
    else:
        real = (f'<p class="note">From {escape(samples["source"])}; no ground truth, so boxes are the '
                "detections (yellow).</p>" + _figures(samples["items"], out, lambda i: escape(
                    f"{i['frame']}: {i['obstacles']} obstacles")))
    main = next(r for r in rows if r["run"] == record["main"])
    agreement = _agreement(record["agreement"], out, s["minutes"], main["steps"],
                           record["train_seconds"][record["main"]])
    timings = _table(["stage", "seconds"], [[k, f"{v:.0f}"] for k, v in record["timings"].items()])
    m = record["machine"]
    per_epoch = s["samples_per_epoch"] or s["train_frames"]
    what = (f"The {s['recipe']} recipe: {s['model']} from random weights on synthetic frames drawn as they are "
            f"read ({per_epoch} per epoch at {s['train_size'][0]}x{s['train_size'][1]}), {s['minutes']:g} minutes "
            f"of training per model on the CPU, in "
            f"{'bfloat16 mixed precision' if s['precision'] == 'bf16-mixed' else 'float32'}; "
            f"{s['test_sequences']} test sequences x {s['test_frames']} frames at "
            f"{s['test_size'][0]}x{s['test_size'][1]}.")
    return f"""<!DOCTYPE html>
<html lang="en"><head><meta charset="utf-8"><title>wasr demo report</title><style>{STYLE}</style></head>
<body>
<h1>wasr demo report</h1>
<p>{escape(what)}</p>
<p class="note">Machine: {escape(m['processor'])}, {m['cores']} cores, {escape(m['platform'])}, PyTorch
{escape(m['torch'])}.</p>
<h2>Scores on the synthetic test set (MODS protocol)</h2>
{metrics}
<p class="note">Edge error: mean distance of the predicted water edge from the annotated one; robustness: share of
edge points within 20 px; TP/FP/FN and F1 over all obstacles and inside the danger zone (15 m), as the MODS toolkit
counts them; n/a where there is nothing to score (no obstacle annotated or detected, no annotated water edge).
The untrained row is the recipe's model before training: the floor.</p>
<h2>Training</h2>
<div class="charts">{loss}{iou}</div>
<h2>Per sequence</h2>
{per_seq}
<div class="charts">{f1_bars}{edge_bars}</div>
<h2>Test frames</h2>
<p class="note">Prediction tinted (obstacle yellow, water blue, sky purple), predicted water edge
<span class="edge">pink</span>; boxes:
<span class="tp">true positive</span>, <span class="fp">false positive</span>, <span class="fn">missed</span>.</p>
{gallery}
<h2>Real frames</h2>
{real}
<h2>Real frames against the TF WaSR</h2>
{agreement}
<h2>Stages</h2>
{timings}
</body></html>
"""


def write_demo_report(record: dict, out) -> Path:
    """``out/report.html`` for a demo record."""
    out = Path(out)
    return write_bytes_atomic(out / "report.html", render(record, out).encode())
