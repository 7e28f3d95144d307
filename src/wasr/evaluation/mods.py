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
from ..masks import column_starts, components, morph, polygon_mask

MIN_OVERLAP = 0.5
AREA_THRESHOLD = 25
EXPAND_LAND = 0.01
EDGE_MISS_PX = 20


@dataclass
class FrameResult:
    """The scores of one frame (the toolkit's per-frame record)."""

    sequence: str
    name: str
    edge_error: float  # mean distance (px) over the scored edge columns; 0 without an edge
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


def prepare_annotations(frame: dict) -> dict:
    """Boxes [x, y, w, h] -> rounded [x1, y1, x2, y2]; edge vertices rounded (still 1-based)."""
    obstacles = []
    for o in frame.get("obstacles", []):
        box = np.round(np.asarray(o["bbox"], float)).astype(int)
        box[2] += box[0]
        box[3] += box[1]
        obstacles.append({**o, "bbox": box})
    edges = [{"x_axis": np.round(np.asarray(e["x_axis"], float)), "y_axis": np.round(np.asarray(e["y_axis"], float))}
             for e in frame.get("water_edges", [])]
    return {**frame, "obstacles": obstacles, "water_edges": edges}


def _land_mask(edges, shape):
    land = np.zeros(shape, np.uint8)
    for e in edges:
        x, y = e["x_axis"] - 1, e["y_axis"] - 1
        if 2 <= x.size == y.size:
            land |= polygon_mask(np.concatenate(([0], y, [0])), np.concatenate(([x[0]], x, [x[-1]])), shape)
    return land


def _lower_bounds(labels: np.ndarray) -> np.ndarray:
    """The toolkit's per-column scan for the lower boundaries of predicted obstacles."""
    h, w = labels.shape
    bounds = np.zeros((h, w), bool)
    changes_y, changes_x = np.nonzero(labels[1:] != labels[:-1])
    order = np.lexsort((changes_y, changes_x))
    seen: dict[int, set] = {}
    for y, x in zip(changes_y[order], changes_x[order]):
        nxt = labels[y + 1, x]
        column = seen.setdefault(int(x), set())
        if nxt not in column:
            column.add(nxt)
        else:
            bounds[y + 1, x] = True
        if nxt == 0:
            bounds[y, x] = True
    return bounds


def evaluate_water_edge(gt: dict, obstacle_labels: np.ndarray, horizon: np.ndarray, overshoot: str = "toolkit",
                        edge_reference: str = "toolkit", horizon_start: np.ndarray | None = None):
    """Edge error, hits/misses, the over/undershoot mask, the land mask and the ignore-above mask.

    ``horizon_start``: the horizon mask's column starts, when already known."""
    import cv2
    from scipy import ndimage

    h, w = obstacle_labels.shape
    land = _land_mask(gt["water_edges"], (h, w))
    land_orig = land.copy()
    boxes_mask = np.zeros((h, w), np.uint8)
    keep_cols = np.ones(w, bool)
    for o in gt["obstacles"]:
        x1, y1, x2, y2 = (int(v) for v in o["bbox"])
        patch = land[y1:y2, x1:x2]
        boxes_mask[y1:y2, x1:x2] = 1
        if o["area"] != patch.sum() > 0:  # straddles the edge: that stretch of edge is not scored
            land[:, x1:x2] = 0
            keep_cols[x1:x2] = False
            land_orig[0:y2, x1:x2] = 1
    above = ~morph(horizon, 5, "erode", horizon_start).astype(bool) & boxes_mask.astype(bool)
    top = above.argmax(0)
    ignore_above = np.arange(h)[:, None] < np.where(top > 0, top, 0)[None, :]
    under_edge = boxes_mask.astype(bool) & ~land.astype(bool)
    labels = obstacle_labels * keep_cols[None, :]
    first_water = np.argmax(land == 0, axis=0)
    rows = np.arange(h, dtype=np.int32)[:, None]
    g = first_water.astype(np.int32)[None, :]
    scored = g > 0
    at_edge = labels[first_water, np.arange(w)][None, :]
    # undershoot: from the true edge down to where the predicted obstacle ends, unless a GT box comes first
    stop = labels == 0
    stop[-1] = True
    below = rows >= g
    first_stop = np.argmax(stop & below, axis=0)[None, :]
    hits = under_edge & below
    first_hit = np.where(hits.any(0), np.argmax(hits, axis=0), h)[None, :]
    under = scored & (at_edge > 0) & (first_hit > first_stop) & below & (rows < first_stop)
    # overshoot: from the nearest obstacle above (the blob labelled 1 in the toolkit) down to the true edge
    ends = (labels == 1) if overshoot == "toolkit" else (labels > 0)
    ends &= (rows >= 1) & (rows <= g)
    start = np.where(ends.any(0), h - 1 - np.argmax(ends[::-1], axis=0), 1)[None, :]
    over = scored & (at_edge == 0) & (rows >= start) & (rows < g)
    ou = (under.view(np.uint8) << 1) | over.view(np.uint8)  # disjoint: the edge pixel is obstacle or not
    bounds = _lower_bounds(labels)
    scored = first_water[first_water > 0]
    top = 0
    if len(scored):  # only distances up to EDGE_MISS_PX matter: a band around the edge suffices
        top = max(int(scored.min()) - EDGE_MISS_PX - 1, 0)
        bottom = min(int(scored.max()) + EDGE_MISS_PX + 2, h)
        band = ndimage.distance_transform_edt(~bounds[top:bottom])
    errors, hits, misses = [], 0, 0
    for e in gt["water_edges"]:
        if e["x_axis"].size > 1:
            lo = int(max(np.min(np.round(e["x_axis"])), 0))
            hi = int(min(np.max(np.round(e["x_axis"])), w))
            for x in range(lo, hi):
                g = first_water[x]
                if g != 0:
                    d = band[(g if edge_reference == "toolkit" else g - 1) - top, x]
                    if d > EDGE_MISS_PX:
                        errors.append(float(g))
                        misses += 1
                    else:
                        errors.append(float(d))
                        hits += 1
    return (float(np.mean(errors)) if errors else 0.0), hits, misses, ou, land_orig, ignore_above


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


def check_false_positives(mask, gt_list, gt_mask, gt_above, horizon, danger, horizon_test="toolkit"):
    detections = mask.copy()
    detections[gt_mask > 0] = 0
    labels, regions, areas = components(detections)
    sky = 1 - horizon
    fps, fps_d, boxes = 0, 0, []
    for label, (r0, c0, r1, c1), area in zip(range(1, len(areas) + 1), regions, areas):
        if horizon_test == "toolkit":
            sky_pixels = sky[c0:c1, r0:c1].sum()
            below_gt = gt_above[c1:, r0:r1].sum()
        else:
            sky_pixels = sky[r0:r1, c0:c1].sum()
            below_gt = gt_above[r1:, c0:c1].sum()
        if not (area > AREA_THRESHOLD and ((sky_pixels > 0 and below_gt == 0) or sky_pixels == 0)):
            continue
        blob = labels[r0:r1, c0:c1] == label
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


def evaluate_frame(prediction: np.ndarray, gt_frame: dict, coverage, horizon: np.ndarray, roll: float, pitch: float,
                   K, dist, exhaustive: bool, ignore_mask: np.ndarray | None = None, sequence: str = "",
                   name: str = "", horizon_test: str = "toolkit", overshoot: str = "toolkit",
                   edge_reference: str = "toolkit") -> FrameResult:
    """Score one frame.  ``prediction``: class ids at the image size; ``roll``/``pitch``:
    IMU angles with the mounting offsets already subtracted; ``horizon``: the 0/1 IMU mask."""
    import cv2

    h, w = prediction.shape
    gt = prepare_annotations(gt_frame)
    danger = danger_zone_mask(roll, pitch, K, (w, h), dist, camera_height=1.0, range_m=15.0)
    horizon = horizon.astype(np.uint8).copy()
    obstacle = (prediction == 0).view(np.uint8)
    for o in gt["obstacles"]:
        if o["type"] == "negative":
            x1, y1, x2, y2 = (int(v) for v in o["bbox"])
            obstacle[y1 - 10:min(h, y2 + 10), x1 - 10:x2 + 10] = 0
    if ignore_mask is not None:
        obstacle = obstacle & (ignore_mask == 0)
    labels, regions, areas = components(obstacle > 0)
    _erase_boxes((labels, obstacle), regions[areas < AREA_THRESHOLD])  # blobs under the threshold: their whole box is zeroed
    start = column_starts(horizon)  # once per frame for the three morphologies of the horizon
    error, hits, misses, ou, land, ignore_above = evaluate_water_edge(gt, labels, horizon, overshoot, edge_reference,
                                                                      start)
    gt_mask = (land.astype(bool) | (ou == 2)).astype(np.uint8)
    amount = int(np.ceil(EXPAND_LAND * w))
    gt_mask = morph(gt_mask, 2 * amount + 1, "dilate")
    tp, fn, tp_d, fn_d = check_true_positives(gt, coverage, obstacle, danger)
    fps = fps_d = 0
    fp_boxes = []
    if exhaustive:
        horizon[:, 0] = horizon[:, 1]
        if start is not None:
            start = start.copy()
            start[0] = start[1]
        near_horizon = morph(horizon, 101, "dilate", start)
        boxes = np.zeros((h, w), np.uint8)
        for g in tp + fn:
            x1, y1, x2, y2 = g["bbox"]
            boxes[y1:y2, x1:x2] = 1
        gt_above = boxes & (1 - morph(horizon, 101, "erode", start))
        candidates = (obstacle & near_horizon & ~ignore_above).view(np.uint8)
        fps, fps_d, fp_boxes = check_false_positives(candidates, tp + fn, gt_mask, gt_above,
                                                     horizon, danger, horizon_test)
    return FrameResult(sequence, name, error, hits, misses, int((ou == 1).sum()), int((ou == 2).sum()),
                       len(tp), fps, len(fn), len(tp_d), fps_d, len(fn_d), tp, fp_boxes, fn)


def summarise(frames: list[FrameResult]) -> dict:
    """The toolkit's totals: edge error (ceil of the mean per-frame error), robustness,
    over/undershoot shares, TP/FP/FN and F1 overall and inside the danger zone."""
    def f1(tp, fp, fn):
        return 2 * tp / (2 * tp + fp + fn) if (2 * tp + fp + fn) else 1.0

    over = sum(f.overshoot_px for f in frames)
    under = sum(f.undershoot_px for f in frames)
    hits = sum(f.edge_hits for f in frames)
    misses = sum(f.edge_misses for f in frames)
    totals = {k: sum(getattr(f, k) for f in frames) for k in ("tp", "fp", "fn", "tp_danger", "fp_danger", "fn_danger")}
    mean_error = float(np.mean([f.edge_error for f in frames])) if frames else 0.0
    return {
        "protocol": "mods",
        "frames": len(frames),
        "water_edge": {"error_px": float(np.ceil(mean_error)), "mean_error_px": mean_error,
                       "robustness": hits / (hits + misses) if hits + misses else 1.0,
                       "overshoot": over / (over + under) if over + under else 0.0,
                       "undershoot": under / (over + under) if over + under else 0.0},
        "obstacles": {
            "overall": {"tp": totals["tp"], "fp": totals["fp"], "fn": totals["fn"],
                        "f1": f1(totals["tp"], totals["fp"], totals["fn"])},
            "danger_zone": {"tp": totals["tp_danger"], "fp": totals["fp_danger"], "fn": totals["fn_danger"],
                            "f1": f1(totals["tp_danger"], totals["fp_danger"], totals["fn_danger"])},
        },
    }
