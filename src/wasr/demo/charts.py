"""Small self-contained SVG charts for the demo report (no plotting library, no network)."""

from __future__ import annotations

import math
from html import escape

COLOURS = ("#1f77b4", "#d62728", "#2ca02c", "#9467bd", "#ff7f0e", "#8c564b")


def _ticks(low: float, high: float, count: int = 5) -> list[float]:
    """Round tick values covering [low, high]."""
    if high <= low:
        high = low + 1.0
    step = 10 ** math.floor(math.log10((high - low) / count))
    for factor in (1, 2, 5, 10):
        if (high - low) / (step * factor) <= count:
            step *= factor
            break
    first = math.floor(low / step) * step
    return [first + i * step for i in range(int(math.ceil((high - first) / step)) + 1)]


def _label(value: float) -> str:
    return f"{value:g}" if abs(value) >= 1e-3 or value == 0 else f"{value:.0e}"


def line_chart(series: dict[str, list[tuple[float, float]]], title: str, x_label: str, y_label: str,
               width: int = 520, height: int = 260) -> str:
    """An SVG line chart of named (x, y) series; series without points are left out."""
    series = {name: points for name, points in series.items() if points}
    left, right, top, bottom = 56, 12, 28, 40
    body = [f'<text x="{width / 2}" y="16" text-anchor="middle" font-weight="bold">{escape(title)}</text>']
    if not series:
        body.append(f'<text x="{width / 2}" y="{height / 2}" text-anchor="middle">no data</text>')
        return _svg(width, height, body)
    xs = [x for points in series.values() for x, _ in points]
    ys = [y for points in series.values() for _, y in points]
    x_ticks, y_ticks = _ticks(min(xs), max(xs)), _ticks(min(ys), max(ys))
    x0, x1, y0, y1 = x_ticks[0], x_ticks[-1], y_ticks[0], y_ticks[-1]
    sx = lambda x: left + (x - x0) / (x1 - x0) * (width - left - right)  # noqa: E731
    sy = lambda y: height - bottom - (y - y0) / (y1 - y0) * (height - top - bottom)  # noqa: E731
    for t in y_ticks:
        body.append(f'<line x1="{left}" x2="{width - right}" y1="{sy(t):.1f}" y2="{sy(t):.1f}" stroke="#ddd"/>'
                    f'<text x="{left - 4}" y="{sy(t) + 4:.1f}" text-anchor="end">{_label(t)}</text>')
    for t in x_ticks:
        body.append(f'<text x="{sx(t):.1f}" y="{height - bottom + 14}" text-anchor="middle">{_label(t)}</text>')
    body.append(f'<text x="{(left + width - right) / 2}" y="{height - 6}" text-anchor="middle">{escape(x_label)}</text>'
                f'<text x="12" y="{(top + height - bottom) / 2}" text-anchor="middle" '
                f'transform="rotate(-90 12 {(top + height - bottom) / 2})">{escape(y_label)}</text>')
    for k, (name, points) in enumerate(series.items()):
        colour = COLOURS[k % len(COLOURS)]
        path = " ".join(f"{sx(x):.1f},{sy(y):.1f}" for x, y in points)
        body.append(f'<polyline fill="none" stroke="{colour}" stroke-width="1.6" points="{path}"/>')
        if len(points) == 1:
            body.append(f'<circle cx="{sx(points[0][0]):.1f}" cy="{sy(points[0][1]):.1f}" r="3" fill="{colour}"/>')
        body.append(f'<text x="{width - right - 4}" y="{top + 14 * (k + 1)}" text-anchor="end" '
                    f'fill="{colour}">{escape(name)}</text>')
    return _svg(width, height, body)


def bar_chart(groups: dict[str, dict[str, float | None]], title: str, y_label: str, width: int = 520,
              height: int = 260) -> str:
    """Grouped bars: ``{group: {series: value}}`` (e.g. per sequence, per model); a value of None
    (nothing to score) gets no bar but an "n/a" label in its place."""
    left, right, top, bottom = 56, 12, 28, 56
    body = [f'<text x="{width / 2}" y="16" text-anchor="middle" font-weight="bold">{escape(title)}</text>']
    names = list(dict.fromkeys(s for values in groups.values() for s in values))
    values = [v for vs in groups.values() for v in vs.values() if v is not None]
    if not values and not names:
        body.append(f'<text x="{width / 2}" y="{height / 2}" text-anchor="middle">no data</text>')
        return _svg(width, height, body)
    ticks = _ticks(min([0.0, *values]), max([0.0, *values]))
    low, high = ticks[0], ticks[-1]
    sy = lambda y: height - bottom - (y - low) / (high - low) * (height - top - bottom)  # noqa: E731
    for t in ticks:
        body.append(f'<line x1="{left}" x2="{width - right}" y1="{sy(t):.1f}" y2="{sy(t):.1f}" stroke="#ddd"/>'
                    f'<text x="{left - 4}" y="{sy(t) + 4:.1f}" text-anchor="end">{_label(t)}</text>')
    slot = (width - left - right) / len(groups)
    bar = slot * 0.8 / max(len(names), 1)
    for g, (group, vs) in enumerate(groups.items()):
        for k, name in enumerate(names):
            if name not in vs:
                continue
            x = left + g * slot + slot * 0.1 + k * bar
            if vs[name] is None:
                body.append(f'<text x="{x + bar / 2:.1f}" y="{sy(low) - 4:.1f}" text-anchor="middle" '
                            f'fill="{COLOURS[k % len(COLOURS)]}"><title>{escape(name)}: nothing to score</title>'
                            'n/a</text>')
                continue
            y = sy(max(vs[name], low))
            body.append(f'<rect x="{x:.1f}" y="{y:.1f}" width="{bar:.1f}" height="{sy(low) - y:.1f}" '
                        f'fill="{COLOURS[k % len(COLOURS)]}"><title>{escape(name)}: {vs[name]:.3g}</title></rect>')
        body.append(f'<text x="{left + (g + 0.5) * slot:.1f}" y="{height - bottom + 14}" text-anchor="middle">'
                    f'{escape(group[:18])}</text>')
    for k, name in enumerate(names):
        body.append(f'<text x="{left + 8 + 110 * k}" y="{height - 8}" fill="{COLOURS[k % len(COLOURS)]}">'
                    f'{escape(name)}</text>')
    body.append(f'<text x="12" y="{(top + height - bottom) / 2}" text-anchor="middle" '
                f'transform="rotate(-90 12 {(top + height - bottom) / 2})">{escape(y_label)}</text>')
    return _svg(width, height, body)


def _svg(width: int, height: int, body: list[str]) -> str:
    return (f'<svg xmlns="http://www.w3.org/2000/svg" width="{width}" height="{height}" '
            f'viewBox="0 0 {width} {height}" font-family="sans-serif" font-size="11">'
            + "".join(body) + "</svg>")
