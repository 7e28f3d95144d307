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


def _draw_edge(out: np.ndarray, scene) -> None:
    import cv2

    edge = np.array(scene.edge_polyline(), np.float64)
    if len(edge) > 1:
        cv2.polylines(out, [np.round(edge).astype(np.int32).reshape(-1, 1, 2)], False, (255, 64, 200), 2)


def detection_overlay(image: np.ndarray, labels: np.ndarray, scene, alpha: float = 0.35) -> np.ndarray:
    """The paper's look: water tinted, the water edge in pink, obstacle boxes in yellow."""
    import cv2

    out = image.copy()
    water = scene.water if scene.water.shape == labels.shape else labels == 1
    out[water] = (out[water] * (1 - alpha) + np.array([30, 144, 255]) * alpha).astype(np.uint8)
    _draw_edge(out, scene)
    for o in scene.obstacles:
        x, y, w, h = (int(round(v)) for v in o.bbox)
        cv2.rectangle(out, (x, y), (x + w - 1, y + h - 1), (255, 220, 0), 2)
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

