"""Reading prediction masks: colour PNGs in the known palettes, or label PNGs.

Palettes: :data:`wasr.palettes.PALETTES` (``lars``, ``mods``, ``modd2``).

Every file is checked against the palette, given or detected: the MODS and MODD2 toolkits
count any other colour (or label value) as obstacle, which turns a mask in the wrong
palette into a silently inflated score, so such a file is an error that names it, the
colours found and the palettes that would fit.  The LaRS evaluator counts other colours as
wrong; that is kept for a few odd pixels, and a file that is mostly other colours, or
wholly in another palette, is an error there too.  16-bit PNGs are read exactly: label
values as they are, colours that are 8-bit colours scaled by 257; anything else is refused.

Where the files are (:class:`PredictionFiles`): a folder, or a tree that ``wasr predict SOURCE...``
wrote, one folder per source, of which only the finished sources are read.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np

from ..imageio import ImageError
from ..outputs import read_manifest, read_sources
from .common import EvaluationError
from ..palettes import PALETTES

CLASSES = "0 obstacle, 1 water, 2 sky"
WRONG = 255  # the label of a pixel counted as wrong (LaRS), never a class

MIN_SHARE = 0.05  # of the pixels in a palette's water and sky colours, for that palette to fit


class PredictionFiles:
    """The prediction files of a set: those below the folder ``root``, or, when ``root`` is a tree of
    runs that ``wasr predict SOURCE...`` wrote (its ``.wasr-sources.json``), the PNGs that the
    sources' finished runs list in their manifests, by their paths below their run's folder (below their
    whole source's, for a MODS sequence's run);
    ``unfinished`` names the sources whose run did not finish (their files are not read)."""

    def __init__(self, root):
        self.root, self.unfinished, self._index = Path(root), [], None
        listed = read_sources(self.root)
        if listed is None:
            return
        (sources, folders), self._index, owners = listed, {}, {}
        for name in sources:
            manifest = read_manifest(self.root / name)
            if manifest is None or manifest.get("complete") is not True:
                self.unfinished.append(name)
                continue
            within = f"{folders[name]}/" if name in folders else ""
            for file in (f for f in manifest["files"] if f.endswith(".png")):
                key = within + file
                if key in self._index:
                    raise EvaluationError(f"{self.root}: the sources {owners[key]} and {name} both hold {key}; "
                                          "score each source's folder alone")
                self._index[key], owners[key] = self.root / name / file, name

    def path(self, relative: str) -> Path:
        """The file of ``relative`` (``<sequence>/<frame>.png``); where a folder would hold it when there is none."""
        return self.root / relative if self._index is None else self._index.get(relative, self.root / relative)

    def entries(self) -> list[str]:
        """The names at the top of the set (a folder's entries, the tree's first path components)."""
        if self._index is None:
            return sorted(p.name for p in self.root.iterdir()) if self.root.is_dir() else []
        return sorted({file.split("/")[0] for file in self._index})


def _decode(path) -> np.ndarray:
    """A prediction file as uint8: labels (H, W) or RGB (H, W, 3); 16-bit files exactly or refused."""
    import cv2

    from ..imageio import read_raw

    raw = read_raw(path, cv2.IMREAD_UNCHANGED)
    if raw.ndim == 3 and raw.shape[2] not in (3, 4):
        raise ImageError(f"{path}: a prediction has 1 (labels), 3 or 4 (colour) channels, this one {raw.shape[2]}")
    if raw.dtype == np.uint16:
        if raw.ndim == 2:
            if raw.max() > 255:
                values = np.unique(raw)
                raise ImageError(f"{path}: a 16-bit label PNG with values {_listing(values[values > 255])}; "
                                 f"class ids are {CLASSES}")
        elif np.any(raw % 257):
            raise ImageError(f"{path}: a 16-bit colour PNG whose colours are not 8-bit colours scaled by 257; "
                             "write predictions as 8-bit PNGs in a palette, or as label PNGs")
        else:
            raw = raw // 257
        raw = raw.astype(np.uint8)
    elif raw.dtype != np.uint8:
        raise ImageError(f"{path}: a prediction PNG has 8 or 16 bits per channel, this one holds {raw.dtype}")
    if raw.ndim == 2:
        return raw
    return cv2.cvtColor(np.ascontiguousarray(raw[..., :3]), cv2.COLOR_BGR2RGB)


def _keys(rgb: np.ndarray) -> np.ndarray:
    """One uint32 per pixel (R, G, B, 0 in memory order), to compare colours at once."""
    packed = np.zeros((*rgb.shape[:2], 4), np.uint8)
    packed[..., :3] = rgb
    return packed.view(np.uint32)[..., 0]


def _key(colour) -> np.uint32:
    return np.array([*colour, 0], np.uint8).view(np.uint32)[0]


def _colour(key) -> tuple[int, int, int]:
    return tuple(int(v) for v in np.array([key], np.uint32).view(np.uint8)[:3])


def _listing(values, counts=None, limit: int = 5) -> str:
    """'a (n px), b (m px), ...': the most frequent first when counts are given."""
    values = list(values)
    order = np.argsort(-np.asarray(counts), kind="stable")[:limit] if counts is not None else range(min(limit, len(values)))
    text = ", ".join(str(values[i]) + (f" ({int(counts[i])} px)" if counts is not None else "") for i in order)
    return text + (f" and {len(values) - limit} more" if len(values) > limit else "")


def fitting_palettes(rgb: np.ndarray) -> list[str]:
    """The palettes that hold every colour of ``rgb`` (RGB)."""
    found = set(np.unique(_keys(rgb)).tolist())
    return [name for name, colours in PALETTES.items() if found <= {int(_key(c)) for c in colours}]


def detect_palette(image: np.ndarray, path="") -> str:
    """The palette of ``image`` (RGB): the one holding all its colours, else the one whose water and
    sky colours cover most of it (at least ``MIN_SHARE``)."""
    fits = fitting_palettes(image)
    if fits:
        return fits[0]
    keys = _keys(image).reshape(-1)
    best, best_share = None, 0.0
    for name, (_, water, sky) in PALETTES.items():
        share = np.count_nonzero((keys == _key(water)) | (keys == _key(sky))) / keys.size
        if share > best_share:
            best, best_share = name, share
    if best is None or best_share < MIN_SHARE:
        values, counts = np.unique(keys, return_counts=True)
        raise ImageError(f"{path}: the colours of this mask match no known palette ({', '.join(PALETTES)}); "
                         f"it holds {_listing([_colour(v) for v in values], counts)}. "
                         "Give the palette, or label PNGs.")
    return best


def set_palette(paths, palette: str | None = "auto") -> tuple[str | None, Path | None]:
    """The palette of a set of predictions, (name, the file it was detected from): ``palette``
    when given; else detected from the first colour PNG of ``paths`` (label PNGs need none).
    Each file is checked against it as it is read (:func:`read_prediction`)."""
    if palette not in (None, "auto"):
        if palette not in PALETTES:
            raise ImageError(f"unknown palette {palette!r}; known: {', '.join(PALETTES)} (or auto)")
        return palette, None
    for path in paths:
        image = _decode(path)
        if image.ndim == 3:
            return detect_palette(image, path), Path(path)
    return palette, None


def read_prediction(path, palette: str | None = "auto", outside: str = "error", detected_from=None) -> np.ndarray:
    """A prediction as class ids (0 obstacle, 1 water, 2 sky), uint8 (H, W).

    Single-channel files are label PNGs; colour files are decoded with ``palette`` (or the
    one detected).  Values or colours that are no class are an error naming the file, what
    was found and the palettes that would fit (``outside="error"``, for MODS and MODD2,
    whose toolkits would count them as obstacle), or become ``WRONG`` (255, always wrong)
    as the LaRS evaluator counts them (``outside="wrong"``) unless they cover most of the
    file or the file is wholly in another palette.  ``detected_from``: the file ``palette``
    was detected from (:func:`set_palette`), named in the error.
    """
    path = Path(path)
    image = _decode(path)
    if image.ndim == 2:
        known = image <= 2
        if not known.all():
            values, counts = np.unique(image[~known], return_counts=True)
            if outside == "error" or 2 * counts.sum() > image.size:
                raise ImageError(f"{path}: label values {_listing(values.tolist(), counts)} are no class "
                                 f"(class ids are {CLASSES}); the toolkits would count them as "
                                 f"{'obstacle' if outside == 'error' else 'wrong'}")
        return np.where(known, image, WRONG if outside == "wrong" else 0).astype(np.uint8)
    name = detect_palette(image, path) if palette in (None, "auto") else palette
    if name not in PALETTES:
        raise ImageError(f"unknown palette {name!r}; known: {', '.join(PALETTES)}")
    keys = _keys(image)
    labels = np.full(keys.shape, WRONG, np.uint8)
    for index, colour in enumerate(PALETTES[name]):
        np.putmask(labels, keys == _key(colour), index)
    unmatched = np.count_nonzero(labels == WRONG)
    if unmatched:
        fits = [n for n in fitting_palettes(image) if n != name]
        if outside == "error" or fits or 2 * unmatched > keys.size:
            raise ImageError(_outside_message(path, image, labels, name, detected_from, fits, unmatched, outside))
    return labels


def _outside_message(path, image, labels, name, detected_from, fits, unmatched, outside) -> str:
    chosen = f"the set's, detected from {detected_from}" if detected_from is not None else "given"
    if fits and detected_from is not None:
        return (f"{path}: its colours are the {fits[0]} palette, but the set's are {name} (detected from "
                f"{detected_from}); a set must use one palette")
    if fits:
        return f"{path}: its colours are the {fits[0]} palette, but the {name} palette was given; give {fits[0]}"
    values, counts = np.unique(_keys(image)[labels == WRONG], return_counts=True)
    counted = "obstacle" if outside == "error" else "wrong"
    return (f"{path}: {unmatched} of {labels.size} pixels have colours outside the {name} palette ({chosen}): "
            f"{_listing([_colour(v) for v in values], counts)}; the file's colours match no known palette "
            f"({', '.join(PALETTES)}) as a whole, and the toolkit would count those pixels as {counted}. "
            "Write the predictions in one palette, or as label PNGs.")


def resize_nearest(labels: np.ndarray, size: tuple[int, int]) -> np.ndarray:
    """OpenCV's INTER_NEAREST (source index floor(dst * in / out)), as the toolkits resize."""
    import cv2

    if (labels.shape[1], labels.shape[0]) == tuple(size):
        return labels
    return cv2.resize(labels, size, interpolation=cv2.INTER_NEAREST)
