"""Operations on binary masks shared by the generator, post-processing and the evaluators:
components, border-touching regions, MATLAB-style diagonal fill and speck
cleaning, polygon fill with scikit-image's pixel rule, and fast column-wise morphology; and the
one check that a mask has the size of the image it belongs to."""

from __future__ import annotations

import numpy as np

from .errors import InputError


def require_size(array: np.ndarray, shape, what: str, of: str = "its frame is", where=None, hint: str = "",
                 error: type[InputError] = InputError) -> None:
    """Refuse ``array`` (a mask, or a frame beside another) unless its height and width are ``shape``'s:
    "``where``: the ``what`` is WxH but ``of`` WxH``hint``"."""
    h, w = array.shape[:2]
    if (h, w) != tuple(shape[:2]):
        prefix = f"{where}: " if where else ""
        raise error(f"{prefix}the {what} is {w}x{h} but {of} {shape[1]}x{shape[0]}{hint}")


def largest_component(mask: np.ndarray) -> np.ndarray:
    """The largest 8-connected component of a bool mask (all False when there is none)."""
    import cv2

    count, labels, stats, _ = cv2.connectedComponentsWithStats(mask.view(np.uint8), connectivity=8)
    if count <= 1:
        return np.zeros_like(mask)
    return labels == 1 + int(np.argmax(stats[1:, cv2.CC_STAT_AREA]))


def top_rows(mask: np.ndarray) -> np.ndarray:
    """Per column, the first row where ``mask`` is set (-1 where it never is)."""
    import cv2

    columns = cv2.transpose(np.ascontiguousarray(mask, dtype=bool).view(np.uint8)).view(bool)  # one per row
    first = np.argmax(columns, axis=1)
    return np.where(columns[np.arange(first.size), first], first, -1)


def ellipse(size: int):
    """OpenCV's size x size elliptic structuring element."""
    import cv2

    return cv2.getStructuringElement(cv2.MORPH_ELLIPSE, (size, size))


def column_starts(mask: np.ndarray, top: bool = False):
    """First 1-row per column if every column is 0s then 1s (a horizon mask), else None;
    ``top``: the number of leading 1s if every column is 1s then 0s (a land mask), else None."""
    h = mask.shape[0]
    binary = mask.view(bool) if mask.dtype == np.uint8 and mask.max() <= 1 else mask.astype(bool)
    count = np.count_nonzero(binary, axis=0)
    rows = np.arange(h)[:, None]
    if top:
        return count if np.array_equal(binary, rows < count[None, :]) else None
    start = h - count
    return start if np.array_equal(binary, rows >= start[None, :]) else None


def morph_starts(start: np.ndarray, h: int, size: int, op: str) -> np.ndarray:
    """The column starts of cv2.dilate/erode (size x size ellipse, centred anchor, default
    borders) of the mask whose columns are 0s above 1s from ``start`` (h rows)."""
    w = start.size
    element = ellipse(size)
    radius = size // 2
    half = np.array([radius - np.argmax(element[:, j]) if element[:, j].any() else -1 for j in range(size)])
    big = 10 ** 9  # outside the image OpenCV ignores the neighbours (dilate) or counts them as 1 (erode)
    padded = np.full(w + 2 * radius, big if op == "dilate" else -big, np.int64)
    padded[radius:radius + w] = np.where(start == 0, -big, start) if op == "erode" else np.where(start >= h, big, start)
    best = None
    for j in range(size):
        if half[j] < 0:
            continue
        shifted = padded[j:j + w] - half[j] if op == "dilate" else padded[j:j + w] + half[j]
        best = shifted if best is None else (np.minimum(best, shifted) if op == "dilate" else np.maximum(best, shifted))
    return np.clip(best, 0, h)


def morph(mask: np.ndarray, size: int, op: str, start: np.ndarray | None = None) -> np.ndarray:
    """cv2.dilate/erode of a 0/1 uint8 mask by a size x size ellipse (centred anchor).

    For masks whose columns are 0s above 1s, as horizon masks are, or 1s above 0s, as land
    masks are, the result is computed per column from the element's half-heights (exactly
    what OpenCV computes, with its default borders); any other mask goes to OpenCV.
    ``start``: the mask's :func:`column_starts`, when the caller already has them.
    """
    import cv2

    h = mask.shape[0]
    rows = np.arange(h)[:, None]
    start = column_starts(mask) if start is None else start
    if start is not None:
        return (rows >= morph_starts(start, h, size, op)[None, :]).view(np.uint8)
    count = column_starts(mask, top=True)
    if count is not None:  # the element is symmetric: morph the mask flipped upside down
        return (rows < h - morph_starts(h - count, h, size, op)[None, :]).view(np.uint8)
    return (cv2.dilate if op == "dilate" else cv2.erode)(mask, ellipse(size))


def components(mask, ordered: bool = True):
    """(labels, boxes (N x 4: r0, c0, r1, c1), areas) of the 8-connected components.

    ``ordered``: labels numbered in raster order of each component's first pixel, as
    skimage.measure.label numbers them (OpenCV's SAUF scan; equality is tested); otherwise
    in the order of OpenCV's faster block scan (BBDT).
    """
    import cv2

    count, labels, stats, _ = cv2.connectedComponentsWithStatsWithAlgorithm(
        np.ascontiguousarray(mask, dtype=np.uint8), 8, cv2.CV_32S, cv2.CCL_SAUF if ordered else cv2.CCL_BBDT)
    x, y, w, h, area = stats[1:].T
    return labels, np.stack([y, x, y + h, x + w], 1), area


def polygon_mask(rows, cols, shape) -> np.ndarray:
    """Pixels inside a polygon or on its boundary, as skimage.draw.polygon (>= 0.18) selects them
    (O'Rourke's crossing test), computed exactly for integer vertices and row by row."""
    h, w = shape
    r = np.round(np.asarray(rows, float)).astype(np.int64)
    c = np.round(np.asarray(cols, float)).astype(np.int64)
    mask = np.zeros(shape, bool)
    r0, r1 = max(0, int(r.min())), min(h - 1, int(r.max()))
    if r1 < r0 or int(c.max()) < 0 or int(c.min()) > w - 1:
        return mask
    yi, xi = r[None, :], c[None, :]
    yj, xj = np.roll(r, 1)[None, :], np.roll(c, 1)[None, :]  # edge (i - 1, i)
    y = np.arange(r0, r1 + 1, dtype=np.int64)[:, None]
    dy = yj - yi
    numerator = (xi * yj - xj * yi) + y * (xj - xi)  # the crossing is at column numerator / dy
    sign = np.where(dy >= 0, 1, -1)
    p, q = numerator * sign, np.abs(dy)
    q_safe = np.where(q == 0, 1, q)
    right = (yi > y) != (yj > y)
    left = (yi < y) != (yj < y)
    n = r1 - r0 + 1
    k_right = np.clip(np.floor_divide(p - 1, q_safe), -1, w - 1) + 1  # crossing for columns <= k - 1
    k_left = np.clip(np.floor_divide(p, q_safe) + 1, 0, w)  # crossing for columns >= k
    line = np.arange(n)[:, None].repeat(r.size, 1)
    parity = []  # per row and column: is the number of crossings right of (left of) it odd?
    for hit, k in ((right, k_right), (left, k_left)):
        counts = np.zeros((w + 1, n), np.uint8)  # crossings per column position and row, mod 256
        np.add.at(counts, (k[hit], line[hit]), 1)
        parity.append(np.cumsum(counts, axis=0, dtype=np.uint8))
    count_right = parity[0][-1:] - parity[0][:w]  # crossings at positions > column
    mask[r0:r1 + 1] = ((count_right | parity[1][:w]) & 1).view(bool).T
    inside = (r >= 0) & (r < h) & (c >= 0) & (c < w)
    mask[r[inside], c[inside]] = True  # vertices
    return mask


def border_regions(mask: np.ndarray):
    """(4-connected background labels, {side: per-label flag of touching that image border}); label 0 is ``mask``."""
    import cv2

    count, labels = cv2.connectedComponents((~mask).view(np.uint8), connectivity=4)
    touches = {side: np.unique(edge) for side, edge in
               (("top", labels[0]), ("bottom", labels[-1]), ("left", labels[:, 0]), ("right", labels[:, -1]))}
    flags = {side: np.isin(np.arange(count), ids) for side, ids in touches.items()}
    return labels, flags


def diagonal_fill(mask: np.ndarray) -> np.ndarray:
    """MATLAB's bwmorph 'diag': set a background pixel whose two 4-neighbours at a corner are
    foreground while the pixel between them, diagonally, is background, i.e. fill the
    background pixels of every 2x2 window that holds foreground on one diagonal only."""
    a, b, c, d = mask[:-1, :-1], mask[:-1, 1:], mask[1:, :-1], mask[1:, 1:]
    window = (a ^ b) & (a ^ c) & ~(a ^ d)  # a == d != b == c
    if not window.any():
        return mask.copy()
    spread = np.zeros(mask.shape, bool)  # pixels in some such window
    spread[:-1, :-1] = window
    spread[:-1, 1:] |= window
    spread[1:, :-1] |= window
    spread[1:, 1:] |= window
    return mask | spread


def clean_specks(mask: np.ndarray) -> np.ndarray:
    """MATLAB's bwmorph(~mask, 'clean'): non-water pixels with no non-water neighbour (outside
    the image counts as water) become water."""
    import cv2

    others = cv2.filter2D((~mask).view(np.uint8), -1, np.ones((3, 3), np.float32), borderType=cv2.BORDER_CONSTANT)
    return mask | ((~mask) & (others == 1))
