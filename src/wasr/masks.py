"""Small operations on binary masks shared by the generator, post-processing and evaluation."""

from __future__ import annotations

import numpy as np


def largest_component(mask: np.ndarray) -> np.ndarray:
    """The largest 8-connected component of a bool mask (all False when there is none)."""
    import cv2

    count, labels, stats, _ = cv2.connectedComponentsWithStats(mask.view(np.uint8), connectivity=8)
    if count <= 1:
        return np.zeros_like(mask)
    return labels == 1 + int(np.argmax(stats[1:, cv2.CC_STAT_AREA]))


def top_rows(mask: np.ndarray) -> np.ndarray:
    """Per column, the first row where ``mask`` is set (-1 where it never is)."""
    return np.where(mask.any(axis=0), np.argmax(mask, axis=0), -1)
