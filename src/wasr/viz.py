"""Pictures for people: overlays of horizon lines and masks on frames."""

from __future__ import annotations

from typing import TYPE_CHECKING

import numpy as np

from .palettes import PALETTES

if TYPE_CHECKING:
    from .geometry.horizon import HorizonLine


def horizon_overlay(image: np.ndarray, line: HorizonLine, mask: np.ndarray | None = None,
                    color=(255, 40, 40), tint=(40, 120, 255), alpha: float = 0.3) -> np.ndarray:
    """``image`` (RGB) with the water side of ``mask`` tinted and ``line`` drawn across it."""
    import cv2

    h, w = image.shape[:2]
    out = image.copy()
    if mask is not None:
        water = mask.astype(bool)
        out[water] = (out[water] * (1 - alpha) + np.asarray(tint) * alpha).astype(np.uint8)
    segment = line.segment((w, h))
    if segment is not None:
        (x0, y0), (x1, y1) = segment
        thickness = max(1, round(min(w, h) / 250))
        cv2.line(out, (round(x0), round(y0)), (round(x1), round(y1)), color, thickness, cv2.LINE_AA)
    return out


def colorize(labels: np.ndarray, colours=PALETTES["lars"], ignore=(255, 255, 255)) -> np.ndarray:
    """Class ids as an RGB picture: id i in ``colours[i]`` (a model card's ``colours(palette)``;
    default obstacle, water, sky in the LaRS colours), any other value in ``ignore``."""
    colours = np.asarray(colours, np.uint8)
    lut = np.tile(np.asarray(ignore, np.uint8), (256, 1))
    lut[:len(colours)] = colours
    return lut[labels]


def draw_truth(picture: np.ndarray, boxes, edges, box_color=(230, 20, 20), edge_color=(20, 200, 40)) -> np.ndarray:
    """Boxes [x, y, w, h] and water-edge polylines (N x 2) drawn on a copy of ``picture``."""
    import cv2

    out = picture.copy()
    for x, y, w, h in boxes:
        cv2.rectangle(out, (int(x), int(y)), (int(x + w - 1), int(y + h - 1)), box_color, 1)
    for edge in edges:
        cv2.polylines(out, [np.round(edge).astype(np.int32).reshape(-1, 1, 2)], False, edge_color, 2)
    return out


def contact_sheet(pairs: list[tuple[np.ndarray, np.ndarray]], columns: int = 2, width: int = 256) -> np.ndarray:
    """Side-by-side (frame, label picture) pairs, ``columns`` pairs per row, each scaled to ``width``."""
    import cv2

    tiles = []
    for image, labels in pairs:
        h = round(image.shape[0] * width / image.shape[1])
        tiles.append(np.concatenate([cv2.resize(p, (width, h), interpolation=cv2.INTER_AREA) for p in (image, labels)], 1))
    blank = np.full_like(tiles[0], 255)
    rows = [np.concatenate(tiles[i:i + columns] + [blank] * (columns - len(tiles[i:i + columns])), 1)
            for i in range(0, len(tiles), columns)]
    return np.concatenate(rows, 0)


WATER_TINT, EDGE_COLOUR, BOX_COLOUR = (30, 144, 255), (255, 64, 200), (255, 220, 0)
#: What :func:`detection_overlay` draws, as its legend names it.
OVERLAY_LEGEND = (("water", WATER_TINT), ("water edge", EDGE_COLOUR), ("obstacle", BOX_COLOUR))


def _draw_edge(out: np.ndarray, scene) -> None:
    import cv2

    edge = np.array(scene.edge_polyline(), np.float64)
    if len(edge) > 1:
        cv2.polylines(out, [np.round(edge).astype(np.int32).reshape(-1, 1, 2)], False, EDGE_COLOUR, 2)


def _label(out: np.ndarray, text: str, origin: tuple[int, int], scale: float, swatch=None) -> int:
    """``text`` (white on a dark box, after a colour ``swatch``) with its top left at ``origin``; its height."""
    import cv2

    thickness = max(1, round(scale * 2))
    (tw, th), base = cv2.getTextSize(text, cv2.FONT_HERSHEY_SIMPLEX, scale, thickness)
    pad, x, y = max(2, round(th / 3)), *origin
    inset = th + pad if swatch is not None else 0
    h, w = out.shape[:2]
    x1, y1 = min(w, x + inset + tw + 2 * pad), min(h, y + th + base + 2 * pad)
    out[y:y1, x:x1] = (out[y:y1, x:x1] * 0.4).astype(np.uint8)
    if swatch is not None:
        cv2.rectangle(out, (x + pad, y + pad), (x + pad + th - 1, y + pad + th - 1), swatch, -1)
    cv2.putText(out, text, (x + inset + pad, y + pad + th), cv2.FONT_HERSHEY_SIMPLEX, scale, (255, 255, 255),
                thickness, cv2.LINE_AA)
    return y1 - y


def detection_overlay(image: np.ndarray, labels: np.ndarray, scene, alpha: float = 0.35,
                      caption: str | None = None) -> np.ndarray:
    """The paper's look: water tinted, the water edge in pink, obstacle boxes in yellow; a small legend
    of these colours in the top left corner and ``caption`` (e.g. the frame's time) in the bottom left."""
    import cv2

    water = scene.water if scene.water.shape == labels.shape else labels == 1
    tint = (np.arange(256)[:, None] * (1 - alpha) + np.array(WATER_TINT) * alpha).astype(np.uint8)  # 256 x 3
    image = np.ascontiguousarray(image)
    out = cv2.copyTo(cv2.LUT(image, tint.reshape(256, 1, 3)), water.astype(np.uint8), image.copy())  # tinted water
    _draw_edge(out, scene)
    for o in scene.obstacles:
        x, y, w, h = (int(round(v)) for v in o.bbox)
        cv2.rectangle(out, (x, y), (x + w - 1, y + h - 1), BOX_COLOUR, 2)
    scale = max(0.3, min(out.shape[:2]) / 900)
    top = 0
    for name, colour in OVERLAY_LEGEND:
        top += _label(out, name, (0, top), scale, colour)
    if caption:
        (_, th), base = cv2.getTextSize(caption, cv2.FONT_HERSHEY_SIMPLEX, scale, max(1, round(scale * 2)))
        _label(out, caption, (0, max(0, out.shape[0] - th - base - 2 * max(2, round(th / 3)))), scale)
    return out


SCORED_COLOURS = {"tp": (40, 200, 40), "fp": (255, 150, 0), "fn": (230, 20, 20)}  # the paper's green/orange/red


def scored_overlay(image: np.ndarray, labels: np.ndarray, scene, tp, fp, fn) -> np.ndarray:
    """A scored frame: the segmentation tinted in the LaRS colours, the predicted water edge in pink, and
    the evaluation's boxes ``[x1, y1, x2, y2]`` (end-exclusive): true positives green, false positives
    orange, misses red."""
    import cv2

    out = (image * 0.6 + colorize(labels) * 0.4).astype(np.uint8)
    _draw_edge(out, scene)
    for kind, boxes in (("tp", tp), ("fn", fn), ("fp", fp)):
        for x1, y1, x2, y2 in boxes:
            cv2.rectangle(out, (int(x1), int(y1)), (int(x2) - 1, int(y2) - 1), SCORED_COLOURS[kind], 2)
    return out

