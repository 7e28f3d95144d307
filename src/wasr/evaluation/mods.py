"""The MODS protocol (Bovcon et al., MODS benchmark), as its public toolkit computes it.

Re-implemented from the behaviour of bborja/mods_evaluation (modb_evaluation.py,
core/detect_wateredge.py, core/detect_obstacles.py, utils/utils.py; settings of
configs/config.py): coverage 0.5, area threshold 25, expand_land 0.01, danger zone 15 m
at 1.0 m camera height.  Two of the toolkit's quirks change numbers; both are
reproduced by default and corrected by a named option:

- ``horizon_test="toolkit"``: the FP horizon test indexes the blob box as
  [x1:x2, y1:x2] (rows by columns); ``"corrected"`` uses [y1:y2, x1:x2];
- ``overshoot="toolkit"``: an overshoot ends at the blob labelled 1 (the first
  connected component in raster order); ``"corrected"`` ends at any predicted obstacle;
- ``edge_reference="toolkit"``: the edge distance is measured from the first row below
  the annotated land to the last predicted obstacle row, so a pixel-perfect prediction
  scores 1 px; ``"corrected"`` measures from the last land row (a perfect prediction: 0).
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np

from ..geometry import danger_zone_mask
from ..masks import column_starts, components, morph, morph_starts, polygon_mask
from .common import EvaluationError, f1_score, ratio

MIN_OVERLAP = 0.5
AREA_THRESHOLD = 25
EXPAND_LAND = 0.01
EDGE_MISS_PX = 20


@dataclass
class FrameResult:
    """The scores of one frame (the toolkit's per-frame record)."""

    sequence: str
    name: str
    edge_error: float | None  # mean distance (px) over the scored edge columns; None: no edge to score
    edge_hits: int
    edge_misses: int
    overshoot_px: int
    undershoot_px: int
    tp: int
    fp: int
    fn: int
    tp_danger: int
    fp_danger: int
    fn_danger: int
    tp_boxes: list = field(default_factory=list)
    fp_boxes: list = field(default_factory=list)
    fn_boxes: list = field(default_factory=list)


def _erase_boxes(arrays, boxes) -> None:
    """Zero every box (r0, c0, r1, c1) in each array: one-pixel boxes at once, the rest one by one."""
    single = (boxes[:, 2] - boxes[:, 0] == 1) & (boxes[:, 3] - boxes[:, 1] == 1)
    for a in arrays:
        a[boxes[single, 0], boxes[single, 1]] = 0
        for r0, c0, r1, c1 in boxes[~single]:
            a[r0:r1, c0:c1] = 0


def prepare_annotations(frame: dict, size: tuple[int, int] | None = None) -> dict:
    """Boxes [x, y, w, h] -> rounded [x1, y1, x2, y2]; edge vertices rounded (still 1-based).

    A box that is not 4 finite numbers >= 0, or an edge that is not finite, is an
    EvaluationError; so is, given the frame's ``size`` (W, H), one that reaches more than a
    frame's width or height beyond its borders (no annotation does: it is a wrong file)."""
    w, h = size or (math.inf, math.inf)
    obstacles = []
    for o in frame.get("obstacles", []):
        box = np.asarray(o["bbox"], float).reshape(-1)
        if (box.size != 4 or not np.isfinite(box).all() or (box < 0).any() or not np.isfinite(o["area"])
                or box[0] + box[2] > 2 * w or box[1] + box[3] > 2 * h):
            raise EvaluationError(f"obstacle {o.get('id')}: bbox {o['bbox']} and area {o['area']} must be "
                                  "finite, the box [x, y, w, h] on the image")
        box = np.round(box).astype(int)
        box[2] += box[0]
        box[3] += box[1]
        obstacles.append({**o, "bbox": box})
    edges = [{"x_axis": np.asarray(e["x_axis"], float), "y_axis": np.asarray(e["y_axis"], float)}
             for e in frame.get("water_edges", [])]
    for e in edges:
        x, y = e["x_axis"], e["y_axis"]
        if not (x.shape == y.shape and x.ndim == 1 and np.isfinite(x).all() and np.isfinite(y).all()
                and (np.abs(x - w / 2) <= 1.5 * w).all() and (np.abs(y - h / 2) <= 1.5 * h).all()):
            raise EvaluationError("a water edge's x_axis and y_axis must be finite numbers, as many of each, "
                                  "on the image")
        e["x_axis"], e["y_axis"] = np.round(x), np.round(y)
    return {**frame, "obstacles": obstacles, "water_edges": edges}


def _land_mask(edges, shape):
    land = np.zeros(shape, np.uint8)
    for e in edges:
        x, y = e["x_axis"] - 1, e["y_axis"] - 1
        if 2 <= x.size == y.size:
            land |= polygon_mask(np.concatenate(([0], y, [0])), np.concatenate(([x[0]], x, [x[-1]])), shape)
    return land


def _column_transitions(obstacle: np.ndarray, keep_cols: np.ndarray):
    """(rows y, columns x) where the obstacle mask differs between rows y and y + 1, in kept
    columns, ordered by column then row."""
    ys, xs = np.nonzero(obstacle[1:] != obstacle[:-1])
    keep = keep_cols[xs]
    ys, xs = ys[keep], xs[keep]
    order = np.lexsort((ys, xs))
    return ys[order], xs[order]


def _lower_bounds(ys, xs, entered):
    """The toolkit's per-column scan for the lower boundaries of predicted obstacles, from the
    column transitions and the label each enters (0: leaving an obstacle): (rows, cols).

    A row where a column re-enters a label it entered before is a boundary, and so is the
    last row of every obstacle run."""
    key = xs * (int(entered.max(initial=0)) + 1) + entered
    order = np.argsort(key, kind="stable")  # within a (column, label) group: top to bottom
    repeat = np.zeros(key.size, bool)
    repeat[order[1:]] = key[order[1:]] == key[order[:-1]]
    leaving = entered == 0
    return np.concatenate((ys[repeat] + 1, ys[leaving])), np.concatenate((xs[repeat], xs[leaving]))


def _horizon_morph(horizon, size, op, start):
    """:func:`morph` of the horizon mask as a function of a box (y1, y2, x1, x2) to its bool
    sub-mask (numpy slicing): computed per box from the column starts when there are some."""
    if start is None:
        full = morph(horizon, size, op).view(bool)
        return lambda y1, y2, x1, x2: full[y1:y2, x1:x2]
    h, w = horizon.shape
    start = morph_starts(start, h, size, op)
    rows, cols = np.arange(h), np.arange(w)
    return lambda y1, y2, x1, x2: rows[y1:y2, None] >= start[None, cols[x1:x2]]


def _first_rows(mask, rows, cols, h):
    """Per column of a box's sub-mask, its first set row (``h`` where none)."""
    return np.where(mask.any(0), rows[np.argmax(mask, axis=0)], h) if mask.size else np.full(cols.size, h)


@dataclass
class WaterEdge:
    """The water-edge stage of one frame: its scores and what the FP stage needs."""

    error: float | None  # mean distance (px) over the scored edge columns; None: no edge to score
    hits: int
    misses: int
    overshoot_px: int
    undershoot_px: int
    undershoot: tuple  # (columns, first rows, end rows) of the undershoot runs
    land: np.ndarray  # land above the edges, and above boxes that straddle it (uint8)
    ignore_top: np.ndarray  # per column: rows above it lie above a straddling box (0: none)


def evaluate_water_edge(gt: dict, obstacle: np.ndarray, labels: np.ndarray, first: int, horizon: np.ndarray,
                        overshoot: str = "toolkit", edge_reference: str = "toolkit",
                        horizon_start: np.ndarray | None = None) -> WaterEdge:
    """Edge error, hits/misses and over/undershoot of one frame, column by column.

    ``obstacle``: the 0/1 obstacle mask with the small blobs erased; ``labels``: its
    8-connected components (before the erasing, any numbering); ``first``: the label of the
    component that comes first in raster order (the toolkit's blob 1; 0: none);
    ``horizon_start``: the horizon mask's column starts, when already known."""
    from scipy import ndimage

    h, w = obstacle.shape
    land = _land_mask(gt["water_edges"], (h, w))
    land_orig = land.copy()
    keep_cols = np.ones(w, bool)
    boxes = []
    for o in gt["obstacles"]:
        x1, y1, x2, y2 = (int(v) for v in o["bbox"])
        boxes.append((y1, y2, x1, x2))
        if o["area"] != land[y1:y2, x1:x2].sum() > 0:  # straddles the edge: that stretch of edge is not scored
            land[:, x1:x2] = 0
            keep_cols[x1:x2] = False
            land_orig[0:y2, x1:x2] = 1
    g = np.argmin(land.view(bool), axis=0)  # the first water row; 0: the column is not scored
    row_index, col_index = np.arange(h), np.arange(w)
    # per column, the first row of a GT box above the eroded horizon, and of a GT box below the edge
    eroded = _horizon_morph(horizon, 5, "erode", horizon_start)
    above_top = np.full(w, h)
    first_hit = np.full(w, h)
    for y1, y2, x1, x2 in boxes:
        rows, cols = row_index[y1:y2], col_index[x1:x2]
        above = ~eroded(y1, y2, x1, x2)
        above_top[cols] = np.minimum(above_top[cols], _first_rows(above, rows, cols, h))
        below = (land[y1:y2, x1:x2] == 0) & (rows[:, None] >= g[cols][None, :])
        first_hit[cols] = np.minimum(first_hit[cols], _first_rows(below, rows, cols, h))
    ignore_top = np.where(above_top < h, above_top, 0)

    ys, xs = _column_transitions(obstacle, keep_cols)
    key = xs * h + ys  # sorted
    scored = np.flatnonzero(g > 0)
    at_edge = obstacle[g[scored], scored] > 0
    # undershoot: from the true edge down to where the predicted obstacle ends, unless a GT box comes first
    cols, top = scored[at_edge], g[scored[at_edge]]
    i = np.searchsorted(key, cols * h + top)  # the run's end: its first transition at or below the edge
    found = i < key.size
    found[found] &= xs[i[found]] == cols[found]
    stop = np.full(cols.size, h)
    stop[found] = ys[i[found]] + 1
    stop = np.minimum(stop, h - 1)
    under = first_hit[cols] > stop
    undershoot = (cols[under], top[under], stop[under])
    # overshoot: from the nearest obstacle above (the blob labelled 1 in the toolkit) down to the true edge
    cur = labels[ys, xs] * obstacle[ys, xs]  # the label a transition leaves (0: entering)
    ends = ((cur == first) if overshoot == "toolkit" else np.ones(cur.size, bool)) & (cur > 0) & (ys >= 1)
    cols, bottom = scored[~at_edge], g[scored[~at_edge]]
    end_keys, end_xs, end_ys = key[ends], xs[ends], ys[ends]
    i = np.searchsorted(end_keys, cols * h + bottom) - 1  # the last run end above the edge
    found = i >= 0
    found[found] &= end_xs[i[found]] == cols[found]
    start = np.ones(cols.size, int)
    start[found] = end_ys[i[found]]
    overshoot_px = int(np.maximum(bottom - start, 0).sum())

    errors, hits, misses = [], 0, 0
    if scored.size:  # only distances up to EDGE_MISS_PX matter: a band around the edge suffices
        band_top = max(int(g[scored].min()) - EDGE_MISS_PX - 1, 0)
        band_bottom = min(int(g[scored].max()) + EDGE_MISS_PX + 2, h)
        rows, cols = _lower_bounds(ys, xs, labels[ys + 1, xs] * obstacle[ys + 1, xs])
        inside = (rows >= band_top) & (rows < band_bottom)
        band = np.ones((band_bottom - band_top, w), bool)
        band[rows[inside] - band_top, cols[inside]] = False
        distance = ndimage.distance_transform_edt(band)
        for e in gt["water_edges"]:
            if e["x_axis"].size > 1:
                lo = int(max(np.min(np.round(e["x_axis"])), 0))
                hi = int(min(np.max(np.round(e["x_axis"])), w))
                x = np.arange(lo, hi)
                x = x[g[x] != 0]
                d = distance[g[x] - (0 if edge_reference == "toolkit" else 1) - band_top, x]
                miss = d > EDGE_MISS_PX
                errors.append(np.where(miss, g[x], d))
                misses += int(miss.sum())
                hits += int((~miss).sum())
    errors = np.concatenate(errors) if errors else np.zeros(0)
    return WaterEdge(float(np.mean(errors)) if errors.size else None, hits, misses, overshoot_px,
                     int((undershoot[2] - undershoot[1]).sum()), undershoot, land_orig, ignore_top)


def _coverage_of(o, coverage):
    for c in coverage or []:
        if c["id"] == o.get("id"):
            return c
    return None


def check_true_positives(gt: dict, coverage, obstacle_mask, danger):
    tp, fn, tp_d, fn_d = [], [], [], []
    for o in gt["obstacles"]:
        area = o["area"]
        if not (area >= AREA_THRESHOLD and o["type"] != "negative"):
            continue
        x1, y1, x2, y2 = (int(v) for v in o["bbox"])
        detected = obstacle_mask[y1:y2, x1:x2].sum()
        in_danger = danger[y1:y2, x1:x2].sum() > 0
        c = _coverage_of(o, coverage)
        if c is not None and c["p_above_water_edge"] < 0.8 and area > 250:
            covered = min(detected / (area * c["expected_coverage"] + 1e-9), 1)
        else:
            covered = detected / area
        record = {"bbox": [x1, y1, x2, y2], "type": o["type"], "area": int(area), "coverage": int(covered * 100)}
        if covered >= MIN_OVERLAP:
            tp.append(record)
            tp_d += [record] if in_danger else []
        else:
            fn.append(record)
            fn_d += [record] if in_danger else []
    return tp, fn, tp_d, fn_d


def check_false_positives(candidates, offset, gt_list, gt_above, horizon, danger, horizon_test="toolkit"):
    """FPs among the candidate obstacle pixels (rows ``offset`` on of the frame, land and
    undershoot already removed): (count, count in the danger zone, boxes)."""
    if not candidates.size:
        return 0, 0, []
    labels, regions, areas = components(candidates, ordered=False)
    first = [c0 + np.argmax(labels[r0, c0:c1] == label) for label, (r0, c0, _, c1) in enumerate(regions, start=1)]
    order = np.lexsort((first, regions[:, 0]))  # the raster order of their first pixels, as the toolkit's
    regions[:, [0, 2]] += offset
    fps, fps_d, boxes = 0, 0, []
    for label, (r0, c0, r1, c1), area in zip(order + 1, regions[order], areas[order]):
        if horizon_test == "toolkit":
            sky = horizon[c0:c1, r0:c1]
            below_gt = gt_above[c1:, r0:r1].sum()
        else:
            sky = horizon[r0:r1, c0:c1]
            below_gt = gt_above[r1:, c0:c1].sum()
        sky_pixels = sky.size - int(sky.sum())
        if not (area > AREA_THRESHOLD and ((sky_pixels > 0 and below_gt == 0) or sky_pixels == 0)):
            continue
        blob = labels[r0 - offset:r1 - offset, c0:c1] == label
        in_danger = danger[r0:r1, c0:c1].sum() > 0
        width, assigned, partial, widest = c1 - c0, 0, 0, 0
        for g in gt_list:
            x1, y1, x2, y2 = g["bbox"]
            covered = blob[max(y1 - r0, 0):max(y2 - r0, 0), max(x1 - c0, 0):max(x2 - c0, 0)].sum()
            if covered / g["area"] > MIN_OVERLAP:
                width -= x2 - x1
                widest = max(widest, x2 - x1)
                assigned += 1
            elif covered / area > MIN_OVERLAP:
                partial += 1
        triggers = 0
        if assigned:
            factor = width / (1.1 * widest)
            if factor >= 2:
                triggers = int(math.floor(factor) - 1)
        elif not partial:
            triggers = 1
        if triggers:
            fps += triggers
            fps_d += triggers if in_danger else 0
            boxes.append({"bbox": [c0, r0, c1, r1], "area": area, "num_triggers": triggers})
    return fps, fps_d, boxes


def _false_positive_candidates(obstacle, edge: WaterEdge, horizon, start, w):
    """The obstacle pixels the FP stage labels, as (rows from ``offset`` down, offset): near
    the horizon, not above straddling boxes, not on the (dilated) land and undershoot."""
    h = obstacle.shape[0]
    rows = np.arange(h)[:, None]
    if start is not None:
        lower = np.maximum(morph_starts(start, h, 101, "dilate"), edge.ignore_top)
        offset = int(lower.min())
        candidates = obstacle[offset:] & (rows[offset:] >= lower[None, :])
    else:
        offset = 0
        candidates = obstacle & morph(horizon, 101, "dilate") & (rows >= edge.ignore_top[None, :])
    amount = int(np.ceil(EXPAND_LAND * w))
    top = max(offset - amount, 0)  # the dilation reaches ``amount`` rows: the rows above do not matter
    excluded = edge.land[top:].copy()
    cols, first, end = edge.undershoot
    if cols.size:
        run = (rows[top:] >= first[None, :]) & (rows[top:] < end[None, :])
        excluded[:, cols] |= run.view(np.uint8)
    candidates &= 1 - morph(excluded, 2 * amount + 1, "dilate")[offset - top:]
    filled = np.flatnonzero(candidates.any(axis=1))
    if not filled.size:
        return candidates[:0], offset
    return candidates[filled[0]:filled[-1] + 1], offset + int(filled[0])


def evaluate_frame(prediction: np.ndarray, gt_frame: dict, coverage, horizon: np.ndarray, roll: float, pitch: float,
                   K, dist, exhaustive: bool, ignore_mask: np.ndarray | None = None, sequence: str = "",
                   name: str = "", horizon_test: str = "toolkit", overshoot: str = "toolkit",
                   edge_reference: str = "toolkit") -> FrameResult:
    """Score one frame.  ``prediction``: class ids at the image size; ``roll``/``pitch``:
    IMU angles with the mounting offsets already subtracted; ``horizon``: the 0/1 IMU mask."""
    h, w = prediction.shape
    for what, mask in (("horizon", horizon), ("ignore mask", ignore_mask)):
        if mask is not None and mask.shape != (h, w):
            raise EvaluationError(f"{'/'.join(filter(None, (sequence, name))) or 'frame'}: the {what} is {mask.shape[1]}x{mask.shape[0]} but the "
                                  f"prediction {w}x{h}; both must be at the frame's size")
    gt = prepare_annotations(gt_frame, (w, h))
    danger = danger_zone_mask(roll, pitch, K, (w, h), dist, camera_height=1.0, range_m=15.0)
    horizon = horizon.astype(np.uint8)  # a copy: its first column changes below
    obstacle = (prediction == 0).view(np.uint8)
    for o in gt["obstacles"]:
        if o["type"] == "negative":
            x1, y1, x2, y2 = (int(v) for v in o["bbox"])
            obstacle[y1 - 10:min(h, y2 + 10), x1 - 10:x2 + 10] = 0
    if ignore_mask is not None:
        obstacle = obstacle & (ignore_mask == 0)
    labels, regions, areas = components(obstacle, ordered=False)
    first = int(labels.reshape(-1)[np.argmax(obstacle.reshape(-1).view(bool))])  # the toolkit's label 1
    _erase_boxes((obstacle,), regions[areas < AREA_THRESHOLD])  # blobs under the threshold: their whole box is zeroed
    start = column_starts(horizon)  # once per frame for the three morphologies of the horizon
    edge = evaluate_water_edge(gt, obstacle, labels, first, horizon, overshoot, edge_reference, start)
    tp, fn, tp_d, fn_d = check_true_positives(gt, coverage, obstacle, danger)
    fps = fps_d = 0
    fp_boxes = []
    if exhaustive:
        if w > 1:  # the toolkit's copy of column 1 into column 0; a frame 1 px wide has only column 0
            horizon[:, 0] = horizon[:, 1]
            if start is not None:
                start = start.copy()
                start[0] = start[1]
        eroded = _horizon_morph(horizon, 101, "erode", start)
        gt_above = np.zeros((h, w), np.uint8)
        for g in tp + fn:
            x1, y1, x2, y2 = g["bbox"]
            gt_above[y1:y2, x1:x2] = ~eroded(y1, y2, x1, x2)
        candidates, offset = _false_positive_candidates(obstacle, edge, horizon, start, w)
        fps, fps_d, fp_boxes = check_false_positives(candidates, offset, tp + fn, gt_above, horizon, danger,
                                                     horizon_test)
    return FrameResult(sequence, name, edge.error, edge.hits, edge.misses, edge.overshoot_px, edge.undershoot_px,
                       len(tp), fps, len(fn), len(tp_d), fps_d, len(fn_d), tp, fp_boxes, fn)


def summarise(frames: list[FrameResult]) -> dict:
    """The toolkit's totals: edge error (ceil of the mean per-frame error), robustness,
    over/undershoot shares, TP/FP/FN and F1 overall and inside the danger zone.

    The toolkit averages the edge error over every frame, a frame without an annotated edge
    counting 0; with no edge in any of ``frames`` the error is None, as are robustness and
    the shares without anything to divide, and F1 with TP + FP + FN = 0."""
    over = sum(f.overshoot_px for f in frames)
    under = sum(f.undershoot_px for f in frames)
    hits = sum(f.edge_hits for f in frames)
    misses = sum(f.edge_misses for f in frames)
    totals = {k: sum(getattr(f, k) for f in frames) for k in ("tp", "fp", "fn", "tp_danger", "fp_danger", "fn_danger")}
    errors = [f.edge_error for f in frames]
    mean_error = (float(np.mean([0.0 if e is None else e for e in errors]))
                  if any(e is not None for e in errors) else None)
    return {
        "protocol": "mods",
        "frames": len(frames),
        "water_edge": {"error_px": None if mean_error is None else float(np.ceil(mean_error)),
                       "mean_error_px": mean_error, "robustness": ratio(hits, hits + misses),
                       "overshoot": ratio(over, over + under), "undershoot": ratio(under, over + under)},
        "obstacles": {
            "overall": {"tp": totals["tp"], "fp": totals["fp"], "fn": totals["fn"],
                        "f1": f1_score(totals["tp"], totals["fp"], totals["fn"])},
            "danger_zone": {"tp": totals["tp_danger"], "fp": totals["fp_danger"], "fn": totals["fn_danger"],
                            "f1": f1_score(totals["tp_danger"], totals["fp_danger"], totals["fn_danger"])},
        },
    }
