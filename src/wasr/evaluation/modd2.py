"""The MODD2 protocol (the WaSR paper's Table I), following the MODD2 evaluation code.

Re-implemented from bborja/modd (postprocess_output_image.m, suppressDetections.m,
evaluate_detections_modd2.m, filter_obstacles.m, filter_sea_edge.m; minoverlap 0.15,
area threshold 25 px^2 at 1278x958, freezone 0).  MATLAB's conventions are kept: 1-based
coordinates, boxes [x1, y1, x2, y2] with the +1 overlap convention, column-major pixel
order where "the first pixel" matters.  The toolkit is MATLAB code; run in GNU Octave its
post-processing (the water mask) and TP/FP/FN equal these (tests/test_modd2_protocol.py).
Two of its library calls are approximated and may move the water-edge error: poly2mask
(pixel centres inside or on the polygon, vertices at half pixels) and imresize of the
logical water mask (OpenCV's bilinear with the same pixel-centre mapping, >= 0.5); Octave's
own versions of both differ from MATLAB's, so the edge error was not compared there.

Default (``sky_holes="toolkit"``): sky pixels count as water when their region avoids two
adjacent image borders (the toolkit's four padded hole fills); ``"enclosed"`` only fills
sky that touches no border.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import TYPE_CHECKING

import numpy as np

from ..masks import border_regions, clean_specks, components, diagonal_fill, largest_component, polygon_mask
from ..postprocess import merge_boxes

if TYPE_CHECKING:
    from .options import Modd2Options
    from .summary import Evaluation, Modd2Scores

MIN_OVERLAP = 0.15
AREA_THRESHOLD = 25
FULL_SIZE = (1278, 958)


@dataclass
class Modd2Frame:
    name: str
    rmse: float  # water-edge RMSE as a fraction of the image height
    tp: int
    fp: int
    fn: int
    detections: list = field(default_factory=list)


def sky_to_water(water: np.ndarray, sky: np.ndarray, mode: str = "toolkit") -> np.ndarray:
    """Water plus the sky pixels the toolkit's hole fills turn into water."""
    labels, t = border_regions(water)
    if mode == "toolkit":  # imfill on four paddings: regions that avoid a pair of adjacent borders
        filled = ((~t["bottom"] & ~t["right"]) | (~t["bottom"] & ~t["left"]) | (~t["top"] & ~t["right"]) |
                  (~t["top"] & ~t["left"]))
    else:
        filled = ~t["top"] & ~t["bottom"] & ~t["left"] & ~t["right"]
    filled[0] = False  # label 0 is the water itself
    return water | (filled[labels] & sky)


def _boundary_curve(water: np.ndarray, scale) -> np.ndarray:
    """The largest 8-connected set of water/non-water transition pixels, as (x, y) at full size."""
    vertical = np.zeros_like(water)
    vertical[1:] = water[1:] != water[:-1]
    horizontal = np.zeros_like(water)
    horizontal[:, 1:] = water[:, 1:] != water[:, :-1]
    curve = largest_component(vertical | horizontal)
    ys, xs = np.nonzero(curve.T)  # column-major order, as MATLAB's find
    cols, rows = ys + 1, xs + 1  # 1-based
    sx, sy = scale
    return np.stack([(cols - 1) * sx - sx / 2, rows * sy - sy / 2], 1)


def detect(labels: np.ndarray, size=FULL_SIZE, sky_holes: str = "toolkit") -> tuple[np.ndarray, np.ndarray]:
    """(navigable water at the label size, boxes [x, y, w, h] at ``size``) as the MODD2 code finds them."""
    h, w = labels.shape
    sx, sy = size[0] / w, size[1] / h
    water = sky_to_water(labels == 1, labels == 2, sky_holes)
    water = clean_specks(largest_component(diagonal_fill(water)))
    if water.all() or not water.any():
        return water, np.zeros((0, 4))
    curve = _boundary_curve(water, (sx, sy))
    blob_labels, boxes, _ = components(~water)
    candidates = []
    for i, (r0, c0, r1, c1) in enumerate(boxes, start=1):
        column = np.nonzero((blob_labels[r0, c0:c1] == i))[0]
        x_top, y_top = c0 + column[0] + 1, r0 + 1  # 1-based top pixel (first in column-major order)
        x_min, y_min = c0 + 1, r0 + 1
        x_orig = x_min if x_min == 1 else x_min - 1
        y_orig = y_min if y_min == 1 else y_min - 1
        width, height = c1 - x_orig, r1 - y_orig  # xmax - xmin_orig, 1-based xmax = c1
        edge = curve[np.argmin(np.abs(curve[:, 0] - x_top * sx))]
        if edge[1] > y_top * sy:
            continue  # the water edge in that column lies below the blob's top: not enclosed by water
        candidates.append([x_orig * sx, y_orig * sy, width * sx, height * sy])
    if not candidates:
        return water, np.zeros((0, 4))
    merged = merge_boxes(np.asarray(candidates, float))
    return water, np.array([box for box, _ in merged])


def _iou_plus_one(a, b) -> float:
    iw = min(a[2], b[2]) - max(a[0], b[0]) + 1
    ih = min(a[3], b[3]) - max(a[1], b[1]) + 1
    if iw <= 0 or ih <= 0:
        return 0.0
    union = (a[2] - a[0] + 1) * (a[3] - a[1] + 1) + (b[2] - b[0] + 1) * (b[3] - b[1] + 1) - iw * ih
    return iw * ih / union


def _first_transitions(mask: np.ndarray) -> np.ndarray:
    """find_in_columns(diff(mask)): 1-based row of the first change per column (1 when none)."""
    changes = mask[1:] != mask[:-1]
    return np.where(changes.any(0), np.argmax(changes, axis=0) + 1, 1)


def _clip_boxes(boxes, size):
    w, h = size
    r = np.round(np.asarray(boxes, float)).astype(int).reshape(-1, 4)
    r[:, [0, 2]] = np.clip(r[:, [0, 2]], 1, w)
    r[:, [1, 3]] = np.clip(r[:, [1, 3]], 1, h)
    return r


def _corner_in(mask: np.ndarray, box) -> bool:
    x1, y1, x2, y2 = box
    return bool(mask[y1 - 1, x1 - 1] or mask[y2 - 1, x2 - 1] or mask[y2 - 1, x1 - 1] or mask[y1 - 1, x2 - 1])


def _fill_holes_against(mask: np.ndarray, open_sides: tuple[str, str]) -> np.ndarray:
    """imfill(padarray(mask, 1 on two sides), 'holes'), cropped: fills background that avoids the other sides."""
    labels, t = border_regions(mask)
    keep = np.zeros(len(t["top"]), bool)
    for side in ("top", "bottom", "left", "right"):
        if side not in open_sides:
            keep |= t[side]
    fill = ~keep
    fill[0] = False
    return mask | fill[labels]


def split_obstacles(obstacles, sea_edge, size=FULL_SIZE):
    """filter_obstacles.m: boxes [x, y, w, h] -> (large, small) as [x1, y1, x2, y2], large = touching land."""
    w, h = size
    above = _polygon_centres(np.concatenate(([1], sea_edge[:, 1], [1])) - 1,
                             np.concatenate(([1], sea_edge[:, 0], [w])) - 1, (h, w))
    large, small = [], []
    for box in np.asarray(obstacles, float).reshape(-1, 4):
        x, y, bw, bh = np.round(box).astype(int)
        x = max(min(x, w), 1)
        y = max(min(y, h), 1)
        bw = min(bw, w - x)
        bh = min(bh, h - y)
        rect = [x, y, x + bw, y + bh]
        (large if above[y - 1:y + bh, x - 1:x + bw].any() else small).append(rect)
    return np.array(large, int).reshape(-1, 4), np.array(small, int).reshape(-1, 4)


def clean_sea_edge(sea_edge, size=FULL_SIZE) -> np.ndarray:
    """filter_sea_edge.m: drop non-finite vertices, clip x to the image and y to its height."""
    edge = np.asarray(sea_edge, float).reshape(-1, 2)
    edge = edge[np.isfinite(edge).all(1)]
    edge[:, 0] = np.clip(edge[:, 0], 1, size[0])
    edge[:, 1] = np.minimum(edge[:, 1], size[1])
    return edge


def gt_water_mask(sea_edge, size=FULL_SIZE) -> np.ndarray:
    """build_gt_segmentation_mask: the polygon under the sea edge, down to the bottom corners."""
    w, h = size
    hor = sea_edge[(sea_edge[:, 0] >= 0) & (sea_edge[:, 0] <= w)].copy()
    hor[0, 0], hor[-1, 0] = 0.5, w + 0.5
    polygon = np.vstack([hor, [[w + 0.5, h], [0.5, h]]])
    # MATLAB pixel (r, c) has its centre at (c, r); the polygon is in those coordinates
    return _polygon_centres(polygon[:, 1] - 1, polygon[:, 0] - 1, (h, w))


def _polygon_centres(rows, cols, shape) -> np.ndarray:
    """Pixels whose centre lies inside the (real-valued) polygon or on it."""
    scale = 2  # vertices at half pixels become integers at double resolution
    r = np.round(np.asarray(rows) * scale).astype(int)
    c = np.round(np.asarray(cols) * scale).astype(int)
    big = polygon_mask(r, c, (shape[0] * scale, shape[1] * scale))
    return big[::scale, ::scale]


def evaluate_frame(labels: np.ndarray, sea_edge, obstacles, size=FULL_SIZE, boat_mask=None, name: str = "",
                   sky_holes: str = "toolkit") -> Modd2Frame:
    """Score one frame: ``labels`` at any size, ``sea_edge`` N x 2 (x, y) and ``obstacles`` M x 4
    (x, y, w, h) at ``size`` in MATLAB's 1-based pixel coordinates."""
    import cv2

    from .common import EvaluationError

    w, h = size
    obstacles = np.asarray(obstacles, float).reshape(-1, 4)
    far = np.array([w, h, w, h]) * 2  # no annotation reaches a frame's size beyond the frame: a wrong file
    if not (np.isfinite(obstacles).all() and (np.abs(obstacles) <= far).all()):
        raise EvaluationError(f"{name or 'frame'}: obstacle boxes must be finite numbers [x, y, w, h] on the "
                              f"{w}x{h} frame")
    sea_edge = clean_sea_edge(sea_edge, size)
    if len(sea_edge) < 2 or (sea_edge[:, 1] < -h).any():
        raise EvaluationError(f"{name or 'frame'}: the sea edge needs at least 2 finite vertices on the {w}x{h} "
                              f"frame, it has {len(sea_edge)}{' and some far above it' if len(sea_edge) else ''}")
    labels = labels.copy()
    if boat_mask is not None:  # parts of the boat in view count as water
        parts = cv2.resize(boat_mask.astype(np.uint8), (labels.shape[1], labels.shape[0]),
                           interpolation=cv2.INTER_NEAREST) > 0
        labels[parts] = 1
    large, small = split_obstacles(obstacles, sea_edge, size)
    water, detections = detect(labels, size, sky_holes)
    segmentation = cv2.resize(water.astype(np.float32), (w, h), interpolation=cv2.INTER_LINEAR) >= 0.5
    gt = gt_water_mask(sea_edge, size)
    free = np.arange(h)[:, None] < _first_transitions(gt)[None, :]  # freezone 0: rows above the edge
    for x1, y1, x2, y2 in _clip_boxes(large, size):
        gt[y1 - 1:y2, x1 - 1:x2] = False
    removed, kept_gt = [], []
    for raw, box in zip(small, _clip_boxes(small, size)):
        x1, y1, x2, y2 = box
        if abs(x2 - x1) * abs(y2 - y1) < AREA_THRESHOLD or _corner_in(free, box):
            removed.append(raw)
        else:
            gt[y1 - 1:y2, x1 - 1:x2] = False
            kept_gt.append(raw)
    objs = np.array([[x, y, x + bw, y + bh] for x, y, bw, bh in detections], float).reshape(-1, 4)
    kept_det = []
    for raw, box in zip(objs, _clip_boxes(objs, size)):
        too_small = abs(raw[2] - raw[0]) * abs(raw[3] - raw[1]) < AREA_THRESHOLD
        overlaps_removed = any(_iou_plus_one(raw, g) > MIN_OVERLAP for g in removed)
        if not (too_small or _corner_in(free, box) or overlaps_removed):
            x1, y1, x2, y2 = box
            segmentation[y1 - 1:y2, x1 - 1:x2] = False
            kept_det.append(raw)
    rmse = float(np.sqrt(np.mean(((_first_transitions(segmentation) - _first_transitions(gt)) / h) ** 2)))
    tp, assigned_gt, assigned_det = _match(kept_det, kept_gt, large, segmentation, gt)
    fn = len(kept_gt) - int(assigned_gt.sum())
    fp = len(kept_det) - int(assigned_det.sum())
    return Modd2Frame(name, rmse, tp, fp, fn, [list(map(float, d)) for d in kept_det])


def _match(detections, gts, large, segmentation, gt_mask):
    tp = 0
    assigned_gt = np.zeros(len(gts), bool)
    assigned_det = np.zeros(len(detections), bool)
    for d, det in enumerate(detections):
        for j, g in enumerate(gts):
            if _iou_plus_one(det, g) >= MIN_OVERLAP:
                if not assigned_gt[j]:
                    tp += 1
                    assigned_gt[j] = True
                assigned_det[d] = True  # a second detection of a matched obstacle is no FP
    if len(gts) or len(detections):  # indirect detections: the obstacle dents the predicted water
        indirect = (_fill_holes_against(segmentation, ("bottom", "right")) |
                    _fill_holes_against(segmentation, ("bottom", "left")))
        for j, g in enumerate(gts):
            if not assigned_gt[j]:
                x1, y1, x2, y2 = (int(v) for v in g)
                box = indirect[y1 - 1:y2, x1 - 1:x2]
                if np.count_nonzero(box) < (1 - MIN_OVERLAP) * box.size:
                    tp += 1
                    assigned_gt[j] = True
    for d, det in enumerate(detections):  # detections on large obstacles are ignored
        if not assigned_det[d]:
            size = (det[2] - det[0] + 1) * (det[3] - det[1] + 1)
            for big in large:
                iw = min(det[2], big[2]) - max(det[0], big[0]) + 1
                ih = min(det[3], big[3]) - max(det[1], big[1]) + 1
                if iw > 0 and ih > 0 and iw * ih >= MIN_OVERLAP * size:
                    assigned_det[d] = True
    for d, det in enumerate(detections):  # detections mostly above the annotated edge are ignored
        if not assigned_det[d]:
            x1, y1, x2, y2 = np.round(det).astype(int)
            box = gt_mask[y1 - 1:y2, x1 - 1:x2]
            if box.sum() < (1 - MIN_OVERLAP) * (y2 - y1 + 1) * (x2 - x1 + 1):
                assigned_det[d] = True
    return tp, assigned_gt, assigned_det


def summarise(frames: list[Modd2Frame], height: int = FULL_SIZE[1]) -> Modd2Scores:
    """mu_edg (std) in pixels, TP, FP, FN and F, as the MODD2 script prints them (F as a fraction);
    F is None with TP + FP + FN = 0, the std None for fewer than two frames."""
    from .summary import Detections, Modd2Edge, Modd2Scores

    rmse = np.array([f.rmse for f in frames])
    tp, fp, fn = (sum(getattr(f, k) for f in frames) for k in ("tp", "fp", "fn"))
    edge = Modd2Edge(float(rmse.mean() * height) if len(rmse) else None,
                     float(rmse.std(ddof=1) * height) if len(rmse) > 1 else None)
    return Modd2Scores(len(frames), edge, Detections(tp, fp, fn))


#: The 28 MODD2 sequences in the toolkit's order (get_seq_details.m): seqNN is the 1-based index.
SEQUENCES = (
    "kope67-00-00004500-00005050", "kope67-00-00025200-00025670", "kope67-00-00027400-00027650",
    "kope67-00-00040950-00041190", "kope67-00-00060561-00061461", "kope67-00-00061851-00062671",
    "kope67-00-00062671-00063461", "kope67-00-00067272-00067942", "kope67-00-00074432-00074612",
    "kope71-01-00011210-00011320", "kope71-01-00011520-00011800", "kope71-01-00011800-00012000",
    "kope71-01-00014337-00014547", "kope71-01-00017650-00017825", "kope75-00-00013780-00014195",
    "kope75-00-00021500-00022160", "kope75-00-00037550-00037860", "kope75-00-00062200-00062500",
    "kope81-00-00000560-00001080", "kope81-00-00004330-00004850", "kope81-00-00006800-00007095",
    "kope81-00-00010940-00011100", "kope81-00-00015980-00016270", "kope81-00-00019370-00019710",
    "kope81-00-00021520-00022080", "kope81-00-00022350-00022520", "kope82-00-00011177-00011797",
    "kope82-00-00012030-00012700",
)


def read_annotation(path) -> tuple[np.ndarray, np.ndarray]:
    """(sea_edge N x 2, obstacles M x 4) from a MODD2 ground-truth .mat file."""
    from scipy.io import loadmat
    from scipy.io.matlab import MatReadError

    from .common import EvaluationError

    try:
        annotations = loadmat(path, simplify_cells=True)["annotations"]
        edge = np.asarray(annotations["sea_edge"], float).reshape(-1, 2)
        obstacles = np.asarray(annotations.get("obstacles", []), float).reshape(-1, 4)
    except (OSError, ValueError, KeyError, TypeError, IndexError, MatReadError) as e:  # scipy versions differ
        raise EvaluationError(f"{path}: not a MODD2 annotation file ({type(e).__name__}: {e})") from None
    if len(clean_sea_edge(edge)) < 2:
        raise EvaluationError(f"{path}: the sea edge has {len(clean_sea_edge(edge))} finite vertices; "
                              "at least 2 are needed")
    if not np.isfinite(obstacles).all():
        raise EvaluationError(f"{path}: annotations.obstacles holds values that are not finite numbers")
    return edge, obstacles


def _score(task: tuple, palette: tuple, sky_holes: str) -> Modd2Frame:
    """``task``: (sequence, annotation .mat, prediction, boat mask or None); ``palette``: (name, the
    file it was detected from), :func:`set_palette`'s answer for the set."""
    from ..imageio import read_mask
    from .predictions import read_prediction

    sequence, mat, prediction, boat = task
    edge, obstacles = read_annotation(mat)
    return evaluate_frame(read_prediction(prediction, palette[0], detected_from=palette[1]), edge, obstacles,
                          boat_mask=read_mask(boat) if boat else None, name=f"{sequence}/{mat.stem}",
                          sky_holes=sky_holes)


def evaluate_modd2(dataset, predictions, options: Modd2Options, progress=None) -> Evaluation:
    """Score ``predictions/seqNN[/method]/%08dL_pred.png`` against MODD2 ``annotationsV2`` (or
    ``_rectified``): what :func:`wasr.evaluation.evaluate` runs for ``"modd2"``."""
    from functools import partial
    from pathlib import Path

    from ..files import inside
    from .common import EvaluationError, check_missing, group_by, not_a_dataset, run_frames
    from .options import Protocol
    from .predictions import PredictionFiles, set_palette
    from .summary import Evaluation, Summary

    root, predictions = Path(dataset), PredictionFiles(predictions)
    annotations = root / ("annotationsV2_rectified" if options.rectified else "annotationsV2")
    if not annotations.is_dir():
        raise not_a_dataset(root, "modd2", f"{annotations.name}/")
    tasks, absent = [], []
    for number, sequence in enumerate(SEQUENCES, start=1):
        truth = annotations / sequence / "ground_truth"
        if not truth.is_dir():
            continue
        folder = f"seq{number:02d}"
        if options.method:
            inside(predictions.root, f"{folder}/{options.method}", "method")  # refused when it leaves the folder
            folder = f"{folder}/{options.method}"
        boat = root / "USV_parts_masks" / f"{sequence.split('-')[0]}_L.png"
        for mat in sorted(truth.glob("*.mat")):
            prediction = predictions.path(f"{folder}/{mat.stem}_pred.png")
            if prediction.is_file():
                tasks.append((sequence, mat, prediction, boat if boat.is_file() else None))
            else:
                absent.append(prediction)
    if not tasks and not absent:
        raise EvaluationError(f"{annotations}: no ground-truth .mat files of the MODD2 sequences")
    check_missing(absent, len(tasks), options.missing.value, predictions)
    palette = set_palette((t[2] for t in tasks), options.palette.value)  # once; each frame checked against it
    results = run_frames(partial(_score, palette=palette, sky_holes=options.sky_holes.value), tasks,
                         options.workers, progress)
    summary = Summary(Protocol.MODD2, summarise(results), group_by(results, lambda r: r.name.split("/")[0],
                                                                   summarise), len(absent), predictions.unfinished)
    return Evaluation(summary, results)
