"""Pictures for people: overlays of horizon lines and masks on frames."""

from __future__ import annotations

import numpy as np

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
