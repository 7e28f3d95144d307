"""From a segmentation to the navigable water, its edge and the obstacles in it.

The rules are those of the MODD2 evaluation code (bborja/modd, postprocess_output_image.m
and suppressDetections.m), re-implemented:

1. water = the water class; sky enclosed by water becomes water;
2. diagonal fill (no 8-connected background through a water corner), keep the largest
   8-connected water region, and turn isolated one-pixel specks inside it to water;
3. the water edge is the first water row of each column;
4. every 8-connected non-water blob whose topmost pixel lies below the water edge of its
   column (so, enclosed by water) is an obstacle;
5. boxes are merged greedily, largest first, while their centre distance normalised by
   (w + 5, h + 5) is at most 1; boxes smaller than ``min_area`` are dropped.

Each obstacle also gets its water ``contact`` (:func:`wasr.geometry.ranging.water_contact`)
and, with the camera's geometry (:meth:`Scene.locate`), its range, bearing and range
error; the water edge then gets a range per vertex.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from .geometry.ranging import WaterPlane, bottom_profile, output_pixels, water_contact
from .masks import diagonal_fill, largest_component, top_rows

OBSTACLE, WATER, SKY = 0, 1, 2
EDGE_TOLERANCE = 1.0  # pixels: the water edge of every prediction output (jsonl, bags, topics) unless told
MIN_AREA = 25.0  # output pixels: smaller obstacle boxes are dropped


@dataclass
class Obstacle:
    """A detection: box [x, y, w, h] in output pixels, its area, its pixel count and its water
    contact [x, y] in output pixels; its ``confidence`` (the mean obstacle probability over the box,
    once :meth:`Scene.score` gave it); in metres (None: not known, or the contact is at or above
    the horizon) once the scene is located (:meth:`Scene.locate`)."""

    bbox: list[float]
    area: float
    pixels: int
    parts: int = 1
    contact: list[float] | None = None
    confidence: float | None = None
    range_m: float | None = None
    bearing_deg: float | None = None
    range_error_m: float | None = None
    bottom: np.ndarray | None = field(default=None, repr=False, compare=False)  # label-map pixels

    def to_dict(self, located: bool = False) -> dict:
        """The JSON record; the metre keys only for a located scene (``located``), null where unknown."""
        record = {"bbox": [round(v, 2) for v in self.bbox], "area": round(self.area, 2), "pixels": self.pixels,
                  "parts": self.parts}
        if self.contact is not None:
            record["contact"] = self.contact
        if self.confidence is not None:
            record["confidence"] = round(self.confidence, 4)
        if located:
            record |= {"range_m": _rounded(self.range_m), "bearing_deg": _rounded(self.bearing_deg),
                       "range_error_m": _rounded(self.range_error_m)}
        return record


def _rounded(value: float | None) -> float | None:
    return None if value is None else round(value, 3)


def _contact(bottom: np.ndarray, scale, down=(0.0, 1.0)) -> list[float]:
    """The water contact in output pixels of an obstacle's bottom profile (label-map pixels)."""
    return [round(float(v), 2) for v in output_pixels(water_contact(bottom, down), scale)]


def _known(values: np.ndarray) -> list[float | None]:
    return [None if v != v else v for v in values.tolist()]  # NaN -> None


@dataclass
class Scene:
    """The post-processed frame: water mask, edge row per column (-1: no water), obstacles."""

    water: np.ndarray = field(repr=False)
    water_edge: np.ndarray = field(repr=False)
    obstacles: list[Obstacle]
    scale: tuple[float, float] = (1.0, 1.0)
    edge_distance_m: list[float | None] | None = None  # per vertex of edge_polyline, once located

    def edge_polyline(self, tolerance: float = 0.0) -> list[list[float]]:
        """The water edge as [x, y] vertices in output pixels: one per column that has water, or with
        ``tolerance`` (pixels) only those :func:`edge_vertices` keeps."""
        points, kept = self._edge(tolerance)
        return [points[i] for i in kept]

    def _edge(self, tolerance: float) -> tuple[list[list[float]], list[int]]:
        """Every column's edge vertex, and the indices of those kept at ``tolerance``."""
        cols = np.nonzero(self.water_edge >= 0)[0]
        sx, sy = self.scale
        if (sx, sy) == (1.0, 1.0):  # whole pixels: what rounding each to 0.01 gives, at a fraction of its time
            points = np.stack([cols, self.water_edge[cols]], 1).astype(float).tolist()
        else:
            points = [[round(float(x * sx), 2), round(float(self.water_edge[x] * sy), 2)] for x in cols]
        return points, edge_vertices(points, cols, tolerance)

    def to_dict(self, edge_tolerance: float = 0.0) -> dict:
        """JSON-serialisable summary (masks left out); the water edge simplified to ``edge_tolerance`` pixels
        (0: a vertex per column), its ranges those of the vertices kept."""
        located = self.edge_distance_m is not None
        points, kept = self._edge(edge_tolerance)
        record = {"size": [int(self.water.shape[1] * self.scale[0]), int(self.water.shape[0] * self.scale[1])],
                  "water_fraction": round(float(self.water.mean()), 5), "water_edge": [points[i] for i in kept],
                  "obstacles": [o.to_dict(located) for o in self.obstacles]}
        if located:
            record["edge_distance_m"] = [_rounded(self.edge_distance_m[i]) for i in kept]
        return record

    def score(self, obstacle_probability: np.ndarray) -> "Scene":
        """Give each obstacle its ``confidence``: the mean of ``obstacle_probability`` (the label map's size)
        over its box's pixels (the box in output pixels, scaled back).  Returns the scene itself."""
        if self.obstacles:
            import cv2

            h, w = obstacle_probability.shape
            sums = cv2.integral(np.ascontiguousarray(obstacle_probability, np.float64))
            sx, sy = self.scale
            for o in self.obstacles:
                x0, y0 = min(int(round(o.bbox[0] / sx)), w - 1), min(int(round(o.bbox[1] / sy)), h - 1)
                x1 = min(max(int(round((o.bbox[0] + o.bbox[2]) / sx)), x0 + 1), w)
                y1 = min(max(int(round((o.bbox[1] + o.bbox[3]) / sy)), y0 + 1), h)
                total = sums[y1, x1] - sums[y0, x1] - sums[y1, x0] + sums[y0, x0]
                o.confidence = float(total / ((x1 - x0) * (y1 - y0)))
        return self

    def locate(self, plane: WaterPlane) -> "Scene":
        """Fill in the metres: each obstacle's contact, found again across the horizon toward the
        water (:func:`~wasr.geometry.ranging.water_contact`), gives its range, bearing and range
        error; the water edge gets a range per vertex (at the upper side of its first water
        pixel, y - 0.5 at scale 1).  ``plane`` is the camera for the output size.  Returns the
        scene itself.
        """
        if self.obstacles:
            down = plane.down() * np.asarray(self.scale)  # the direction in label-map pixels
            for o in self.obstacles:
                if o.bottom is not None:
                    o.contact = _contact(o.bottom, self.scale, down / np.hypot(*down))
            ranges, bearings, errors = plane.locate(np.array([o.contact for o in self.obstacles]))
            for o, r, b, e in zip(self.obstacles, _known(ranges), _known(bearings), _known(errors)):
                o.range_m, o.bearing_deg, o.range_error_m = r, b, e
        cols = np.nonzero(self.water_edge >= 0)[0]
        edge = np.stack([cols, self.water_edge[cols] - 0.5], 1).astype(np.float64)
        self.edge_distance_m = _known(np.hypot(*plane.ground(output_pixels(edge, self.scale)).T))
        return self


def edge_vertices(points: list[list[float]], cols: np.ndarray, tolerance: float) -> list[int]:
    """The indices of the water edge's vertices kept at ``tolerance`` pixels: Douglas-Peucker
    (``cv2.approxPolyDP``) on each run of adjacent columns (a column without water ends a run, so no
    simplified segment crosses a gap); every index when ``tolerance`` is 0."""
    import cv2

    if tolerance <= 0 or len(points) < 3:
        return list(range(len(points)))
    kept = []
    for run in np.split(np.arange(len(cols)), np.flatnonzero(np.diff(cols) > 1) + 1):
        curve = np.asarray([points[i] for i in run], np.float32).reshape(-1, 1, 2)
        simple = cv2.approxPolyDP(curve, tolerance, closed=False).reshape(-1, 2)
        kept += [int(run[0]) + int(i) for i in np.searchsorted(curve[:, 0, 0], simple[:, 0])]
    return kept


def _largest(water: np.ndarray) -> np.ndarray:
    """:func:`largest_component` of ``water``, by one flood fill when the component under a
    bottom-row seed holds most of the water (as it does in a maritime frame)."""
    import cv2

    rows = np.flatnonzero(water.any(1))
    seed = (int(np.argmax(water[rows[-1]])), int(rows[-1]))
    filled = water.view(np.uint8).copy()
    area = cv2.floodFill(filled, None, seed, 2, flags=8)[0]
    if 2 * area > cv2.countNonZero(filled):
        return filled == 2
    return largest_component(water)  # no majority component: OpenCV's choice, ties included


def _specks_on_top(water: np.ndarray) -> np.ndarray:
    """Columns of the first row whose pixel is non-water with only water around it (outside
    counts as water): the one place a speck can touch the region above the water edge."""
    h, w = water.shape
    p = np.ones((3, w + 2), bool)
    p[1:1 + min(h, 2), 1:-1] = water[:2]
    return ~p[1, 1:-1] & p[1, :-2] & p[1, 2:] & p[2, :-2] & p[2, 1:-1] & p[2, 2:]


@dataclass
class Blobs:
    """The obstacle blobs :func:`_segment` finds: ``stats`` their (x, y, w, h, pixels) rows;
    ``components`` the label map's connected components they are (0 elsewhere), ``all_stats``
    the rows of every component by id, ``ids`` each blob's id (for
    :func:`~wasr.geometry.ranging.bottom_profile`)."""

    stats: np.ndarray
    components: np.ndarray | None = None
    all_stats: np.ndarray | None = None
    ids: np.ndarray = field(default_factory=lambda: np.zeros(0, np.int64))


def _segment(labels: np.ndarray) -> tuple[np.ndarray, Blobs]:
    """Steps 1, 2 and 4: the water mask and the obstacle blobs (:class:`Blobs`).

    The rules read as the MODD2 code applies them: the speck cleaning turns the one-pixel
    non-water components to water, and a non-water blob lies below the water edge of its
    top pixel's column exactly when it does not reach the first row.  Everything above the
    first water row is non-water, so the work is done on the rows from there (started at an
    even row, which keeps OpenCV's 2x2-block labelling and so the blob order as it is on
    the whole frame)."""
    import cv2

    h, w = labels.shape
    water = labels == WATER
    rows = np.flatnonzero(water.any(1))
    if not rows.size:
        return np.full((h, w), h == w == 1), Blobs(np.zeros((0, 5), np.int64))  # a lone pixel is a speck
    top = max(int(rows[0]) - 1, 0) & ~1
    region, part = water[top:], labels[top:]
    sky = part == SKY
    if sky.any():  # sky enclosed by water, i.e. not 4-connected to the border through non-water
        outside = np.ones((h - top + 2, w + 2), np.uint8)
        np.logical_not(region, out=outside[1:-1, 1:-1].view(bool))
        cv2.floodFill(outside, None, (0, 0), 0, flags=4)
        region = region | (outside[1:-1, 1:-1].view(bool) & sky)
    region = _largest(diagonal_fill(region))
    rest = np.empty((h - top + 1, w), np.uint8)  # non-water under a non-water row that joins all reaching the top
    rest[0] = 1
    np.logical_not(region, out=rest[1:].view(bool))
    cv2.floodFill(rest, None, (0, 0), 0, flags=8)
    blobs = Blobs(np.zeros((0, 5), np.int64))
    inside = rest[1:]
    found = np.flatnonzero(inside.any(1))
    if found.size:
        r0 = int(found[0]) & ~1
        r1 = int(found[-1]) + 1
        cols = np.flatnonzero(inside[r0:r1].any(0))
        c0, c1 = int(cols[0]) & ~1, int(cols[-1]) + 1
        _, window, stats, _ = cv2.connectedComponentsWithStats(inside[r0:r1, c0:c1], connectivity=8)
        stats = stats.astype(np.int64) + [c0, r0 + top, 0, 0, 0]
        specks = stats[:, 4] == 1
        specks[0] = False  # the background
        region[stats[specks, 1] - top, stats[specks, 0]] = True
        components = np.zeros((h, w), np.int32)
        components[r0 + top:r1 + top, c0:c1] = window
        ids = np.flatnonzero(~specks)[1:]
        blobs = Blobs(stats[ids], components, stats, ids)
    water = np.zeros((h, w), bool)
    water[top:] = region
    if top == 0:
        water[0] |= _specks_on_top(region)
    return water, blobs


def water_region(labels: np.ndarray) -> np.ndarray:
    """Steps 1 and 2: the navigable water as a bool mask."""
    return _segment(labels)[0]


def merge_boxes(boxes: np.ndarray, max_distance: float = 1.0) -> list[tuple[np.ndarray, list[int]]]:
    """Greedy proximity merge of [x, y, w, h] boxes (largest first); returns (box, members)."""
    order = list(np.argsort(-(boxes[:, 2] * boxes[:, 3]), kind="stable"))
    merged = []
    while order:
        current = boxes[order]
        centres = current[:, :2] + current[:, 2:] / 2
        spread = (current[:, 2:] + 5) ** 2
        ratio = np.sqrt((((centres[0] - centres) ** 2) / (spread[0] + spread)).sum(1))
        take = ratio <= max_distance
        group = current[take]
        lo = (group[:, :2]).min(0)
        hi = (group[:, :2] + group[:, 2:]).max(0)
        merged.append((np.concatenate([lo, hi - lo]), [order[i] for i in np.nonzero(take)[0]]))
        order = [order[i] for i in np.nonzero(~take)[0]]
    return merged


def postprocess(labels: np.ndarray, output_size: tuple[int, int] | None = None, min_area: float = MIN_AREA,
                merge: bool = True) -> Scene:
    """Water region, water edge and obstacles of a label map (0 obstacle, 1 water, 2 sky).

    ``output_size`` (W, H) scales boxes and the edge polyline, e.g. 512x384 predictions
    reported at 1278x958 as MODD2 does; ``min_area`` is a box area in output pixels.
    """
    h, w = labels.shape
    sx, sy = (output_size[0] / w, output_size[1] / h) if output_size else (1.0, 1.0)
    water, blobs = _segment(labels)
    edge = top_rows(water)
    candidates = [[x * sx, y * sy, bw * sx, bh * sy] for x, y, bw, bh, _ in blobs.stats.tolist()]
    pixels = blobs.stats[:, 4].tolist()
    obstacles = []
    if candidates:
        boxes = np.asarray(candidates, np.float64)
        groups = merge_boxes(boxes) if merge else [(b, [i]) for i, b in enumerate(boxes)]
        for box, members in groups:
            area = float(box[2] * box[3])
            if area >= min_area:
                bottom = bottom_profile(blobs.components, blobs.all_stats, blobs.ids[members])
                obstacles.append(Obstacle([float(v) for v in box], area, sum(pixels[m] for m in members),
                                          len(members), _contact(bottom, (sx, sy)), bottom=bottom))
    return Scene(water, edge, obstacles, (sx, sy))
