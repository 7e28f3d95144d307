"""The LaRS semantic protocol, as its public evaluator (lojzezust/lars_evaluator) computes it.

Per frame, with the prediction resized to the ground truth by nearest neighbour (PIL's
rule, as the evaluator does) and colours outside the palette counted as wrong:

- IoU per class, intersection and union summed over the set (ground-truth ignore
  pixels dropped from the prediction side), mIoU their mean;
- dynamic obstacles (panoptic classes 11-19): TP when predicted obstacle pixels, minus
  the static-obstacle ground truth, inside the instance dilated 7x7 exceed 0.7 of its area;
- FP: every 8-connected blob of predicted obstacle inside the ground-truth water eroded
  21x21; F1 from the summed counts;
- water-edge accuracy: correct pixels in the band where static obstacle and water (each
  dilated 11x11) meet, away from the dilated dynamic obstacles;
- Q = mIoU x F1 / 100 (percentages).
"""

from __future__ import annotations

import json
from dataclasses import dataclass
from pathlib import Path
from typing import TYPE_CHECKING

import numpy as np

from ..masks import require_size
from ..palettes import PROTOCOL_CLASSES

if TYPE_CHECKING:
    from .options import LarsOptions
    from .summary import Evaluation, LarsScores

OBSTACLE, WATER, SKY, IGNORE = 0, 1, 2, 255
STATIC_OBSTACLE = 1
DYNAMIC_CLASSES = (11, 12, 13, 14, 15, 16, 17, 19)
MIN_COVERAGE = 0.7
WE_DILATION, FP_EROSION, OBJECT_DILATION = 11, 21, 7


@dataclass
class LarsFrame:
    name: str
    intersection: np.ndarray  # per class
    union: np.ndarray
    tp: int
    fn: int
    fp: int
    we_correct: int
    we_area: int
    fp_area: int
    water_area: int


def _dilate(mask, size):
    import cv2

    return cv2.dilate(mask, np.ones((size, size), np.uint8))


def _erode(mask, size):
    import cv2

    return cv2.erode(mask, np.ones((size, size), np.uint8))


def resize_like_pil(labels: np.ndarray, size: tuple[int, int]) -> np.ndarray:
    """Nearest-neighbour resize with PIL's rule, which the LaRS evaluator uses."""
    from PIL import Image

    if (labels.shape[1], labels.shape[0]) == tuple(size):
        return labels
    return np.array(Image.fromarray(labels).resize(size, Image.NEAREST))


def evaluate_frame(prediction: np.ndarray, semantic: np.ndarray, panoptic: np.ndarray, segments: list[dict],
                   name: str = "") -> LarsFrame:
    """``prediction``: class ids (255 for colours outside the palette) at any size;
    ``semantic``: GT 0/1/2/255; ``panoptic``: GT RGB; ``segments``: its segments_info."""
    import cv2

    from .common import EvaluationError

    h, w = semantic.shape
    require_size(panoptic, (h, w), "panoptic mask", "the semantic mask", name or "frame",
                 "; a frame's masks have one size", EvaluationError)
    if panoptic.ndim != 3:
        raise EvaluationError(f"{name or 'frame'}: the panoptic mask is not an RGB image")
    prediction = resize_like_pil(prediction, (w, h))
    valid = semantic != IGNORE
    intersection, union = np.zeros(3, np.int64), np.zeros(3, np.int64)
    for c in (OBSTACLE, WATER, SKY):
        predicted = (prediction == c) & valid
        truth = semantic == c
        intersection[c] = np.count_nonzero(predicted & truth)
        union[c] = np.count_nonzero(predicted | truth)
    water = (semantic == WATER).astype(np.uint8)
    static = (panoptic[..., 0] == STATIC_OBSTACLE).astype(np.uint8)
    predicted_obstacle = (prediction == OBSTACLE).astype(np.uint8) & ~static  # as the evaluator computes it
    ids = panoptic[..., 0].astype(np.int64) + 256 * panoptic[..., 1].astype(np.int64) + 65536 * panoptic[..., 2].astype(np.int64)
    dynamic_near = np.zeros((h, w), np.uint8)
    tp = fn = 0
    for segment in segments:
        if segment["category_id"] not in DYNAMIC_CLASSES:
            continue
        instance = (ids == segment["id"]).astype(np.uint8)
        near = _dilate(instance, OBJECT_DILATION)
        dynamic_near |= near
        if np.count_nonzero(predicted_obstacle & near) > MIN_COVERAGE * np.count_nonzero(instance):
            tp += 1
        else:
            fn += 1
    band = _dilate(static, WE_DILATION) & _dilate(water, WE_DILATION) & (static | water) & ~dynamic_near
    we_area = int(np.count_nonzero(band))
    we_correct = int(np.count_nonzero((semantic == prediction) & (band > 0)))
    water_inner = _erode(water, FP_EROSION)
    fp_mask = ((prediction == OBSTACLE) * water_inner).astype(np.uint8)
    count, _ = cv2.connectedComponents(fp_mask)
    return LarsFrame(name, intersection, union, tp, fn, count - 1, we_correct, we_area,
                     int(fp_mask.sum()), int(water_inner.sum()))


def summarise(frames: list[LarsFrame]) -> LarsScores:
    """The evaluator's totals; IoU, F1 and Q as fractions (the evaluator prints percentages).

    A figure with nothing to measure is None: a class IoU with an empty union (mIoU is the
    mean of the others), precision, recall and F1 without obstacles annotated or predicted,
    water-edge accuracy without a water edge, and Q when mIoU or F1 is None."""
    from .common import ratio
    from .summary import Detections, LarsEdge, LarsScores, Segmentation

    intersection = sum(f.intersection for f in frames)
    union = sum(f.union for f in frames)
    iou = {name: ratio(float(intersection[c]), float(union[c])) for c, name in enumerate(PROTOCOL_CLASSES)}
    defined = [v for v in iou.values() if v is not None]
    miou = float(np.mean(defined)) if defined else None
    detections = Detections(*(sum(getattr(f, k) for f in frames) for k in ("tp", "fp", "fn")))
    f1 = detections.f1
    return LarsScores(len(frames), Segmentation(iou, miou, None if miou is None or f1 is None else miou * f1),
                      LarsEdge(ratio(sum(f.we_correct for f in frames), sum(f.we_area for f in frames))),
                      detections, ratio(sum(f.fp_area for f in frames), sum(f.water_area for f in frames)))


def _score(task: tuple, root: Path, palette: str) -> LarsFrame:
    """``task``: (frame name, prediction file, its segments_info)."""
    from ..imageio import read_image, read_mask
    from .predictions import read_prediction

    name, prediction, segments = task
    semantic = read_mask(root / "semantic_masks" / f"{name}.png")
    panoptic = read_image(root / "panoptic_masks" / f"{name}.png")
    return evaluate_frame(read_prediction(prediction, palette, outside="wrong"), semantic, panoptic, segments, name)


def read_panoptic_annotations(path: Path) -> dict[str, list[dict]]:
    """{frame name: its segments_info} from panoptic_annotations.json, every entry checked: images with
    ``id`` and a ``file_name`` inside the split, annotations with a known ``image_id`` and segments
    with integer ``id`` and ``category_id``."""
    from ..files import inside
    from .common import EvaluationError

    def fail(what: str):
        raise EvaluationError(f"{path}: not a LaRS panoptic annotation file ({what})")

    try:
        data = json.loads(path.read_text(errors="replace"))
    except json.JSONDecodeError as e:
        fail(f"not JSON: {e}")
    if not isinstance(data, dict) or not isinstance(data.get("images"), list) or not isinstance(
            data.get("annotations"), list):
        fail("expected an object with the lists images and annotations")
    names = {}
    for k, image in enumerate(data["images"]):
        if not isinstance(image, dict) or "id" not in image or not isinstance(image.get("file_name"), str):
            fail(f"images[{k}]: expected id and file_name")
        names[image["id"]] = Path(inside(path.parent, image["file_name"], f"{path}: images[{k}].file_name")).stem
    annotations = {}
    for k, annotation in enumerate(data["annotations"]):
        where = f"annotations[{k}]"
        if not isinstance(annotation, dict) or annotation.get("image_id") not in names:
            fail(f"{where}: expected the image_id of one of the images")
        if "file_name" in annotation:
            inside(path.parent, str(annotation["file_name"]), f"{path}: {where}.file_name")
        segments = annotation.get("segments_info")
        if not isinstance(segments, list):
            fail(f"{where}: segments_info is missing or not a list")
        for j, segment in enumerate(segments):
            if not (isinstance(segment, dict) and all(isinstance(segment.get(key), int) and not isinstance(
                    segment.get(key), bool) for key in ("id", "category_id"))):
                fail(f"{where}.segments_info[{j}]: expected integers id and category_id, got {segment!r}")
        annotations[names[annotation["image_id"]]] = segments
    return annotations


def evaluate_lars(dataset, predictions, options: LarsOptions, progress=None) -> Evaluation:
    """Score ``predictions/<name>.png`` against a LaRS split folder: what
    :func:`wasr.evaluation.evaluate` runs for ``"lars"``."""
    from functools import partial

    from ..data.datasets import read_image_list
    from .common import EvaluationError, check_missing, not_a_dataset, run_frames
    from .options import Protocol
    from .predictions import PredictionFiles
    from .summary import Evaluation, Summary

    root, predictions = Path(dataset), PredictionFiles(predictions)
    listed, annotations_path = root / "image_list.txt", root / "panoptic_annotations.json"
    for path in (listed, annotations_path):
        if not path.is_file():
            raise not_a_dataset(root, "lars", path.name)
    annotations = read_panoptic_annotations(annotations_path)
    frames_list = read_image_list(listed)
    present = [n for n in frames_list if predictions.path(f"{n}.png").is_file()]
    absent = [predictions.path(f"{n}.png") for n in frames_list if n not in set(present)]
    check_missing(absent, len(present), options.missing.value, predictions)
    unannotated = [n for n in present if n not in annotations]
    if unannotated:
        raise EvaluationError(f"{annotations_path}: no panoptic annotation for {unannotated[0]}")
    tasks = [(n, predictions.path(f"{n}.png"), annotations[n]) for n in present]
    results = run_frames(partial(_score, root=root, palette=options.palette.value), tasks, options.workers, progress)
    return Evaluation(Summary(Protocol.LARS, summarise(results), {}, len(absent), predictions.unfinished), results)
