"""Reading prediction masks: colour PNGs in the known palettes, or label PNGs.

Palettes (WASR_SPEC.md section 1), each as (obstacle, water, sky) RGB:
``lars`` (LaRS and the PyTorch WaSR), ``mods`` (the MODS evaluator's defaults) and
``modd2`` (the TensorFlow WaSR's output).  A colour that is neither water nor sky counts
as obstacle, as the toolkits do.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np

from ..imageio import ImageError

PALETTES = {
    "lars": ((247, 195, 37), (41, 167, 224), (90, 75, 164)),
    "mods": ((0, 0, 0), (255, 0, 0), (0, 255, 0)),
    "modd2": ((246, 193, 59), (51, 168, 222), (69, 78, 161)),
}


def detect_palette(image: np.ndarray, path="") -> str:
    """The palette whose water and sky colours cover most of ``image`` (RGB)."""
    flat = image.reshape(-1, 3)
    sample = flat[:: max(1, len(flat) // 20000)]
    best, best_share = None, 0.0
    for name, (_, water, sky) in PALETTES.items():
        share = (np.all(sample == water, 1) | np.all(sample == sky, 1)).mean()
        if share > best_share:
            best, best_share = name, share
    if best is None or best_share < 0.05:
        colours = np.unique(sample, axis=0)[:6].tolist()
        raise ImageError(f"{path}: the colours of this mask match no known palette "
                         f"({', '.join(PALETTES)}); it holds e.g. {colours}. Give the palette, or label PNGs.")
    return best


def read_prediction(path, palette: str | None = "auto", unknown: int = 0) -> np.ndarray:
    """A prediction as class ids (0 obstacle, 1 water, 2 sky), uint8 (H, W).

    Single-channel files are label PNGs; colour files are decoded with ``palette`` (or the
    one detected).  Values or colours that are no class become ``unknown``: obstacle (0)
    as the MODS and MODD2 toolkits count them, or 255 (always wrong) as LaRS does.
    """
    import cv2

    from ..imageio import read_raw

    path = Path(path)
    raw = read_raw(path, cv2.IMREAD_UNCHANGED)
    if raw.ndim == 2:
        return np.where(raw <= 2, raw, unknown).astype(np.uint8)
    rgb = cv2.cvtColor(raw[..., :3], cv2.COLOR_BGR2RGB)
    name = detect_palette(rgb, path) if palette in (None, "auto") else palette
    if name not in PALETTES:
        raise ValueError(f"unknown palette {name!r}; known: {', '.join(PALETTES)}")
    key = (rgb[..., 0].astype(np.int32) << 16) | (rgb[..., 1].astype(np.int32) << 8) | rgb[..., 2]
    labels = np.full(rgb.shape[:2], unknown, np.uint8)
    for index, (r, g, b) in enumerate(PALETTES[name]):
        labels[key == (r << 16 | g << 8 | b)] = index
    return labels


def resize_nearest(labels: np.ndarray, size: tuple[int, int]) -> np.ndarray:
    """OpenCV's INTER_NEAREST (source index floor(dst * in / out)), as the toolkits resize."""
    import cv2

    if (labels.shape[1], labels.shape[0]) == tuple(size):
        return labels
    return cv2.resize(labels, size, interpolation=cv2.INTER_NEAREST)
