"""``--coco FILE``: the run's obstacles as a COCO detection file, written whole when the run commits.

The file is a COCO dataset (the layout ``pycocotools.coco.COCO(FILE)`` reads): ``images`` (``id`` from 1
in detections.jsonl's order, ``file_name``: an image's path below the source, a video's frame as
``VIDEO/00012``, a bag's as ``00012``; ``width``, ``height``, ``frame`` the jsonl's name), ``categories`` (one: 1
``obstacle``) and ``annotations``, an obstacle each: ``id``, ``image_id``, ``category_id`` 1, ``bbox``
[x, y, w, h] in frame pixels, ``area`` (the box's), ``score`` (its confidence: the mean obstacle
probability over the box), ``iscrowd`` 0.  Its ``annotations`` are thus also a detection results list
(``COCO(ground_truth).loadRes(dataset["annotations"])``).

It is made from detections.jsonl as committed (so a resumed run's file holds every frame, those of
the earlier run too) and written atomically: a killed run leaves the previous file as it was.
"""

from __future__ import annotations

import json
from pathlib import Path

from ... import __version__
from ...files import write_bytes_atomic
from ..loop import Sink
from .base import Target

CATEGORIES = [{"id": 1, "name": "obstacle", "supercategory": "obstacle"}]


def coco_dataset(records: list[dict], file_names: dict[str, str] | None = None) -> dict:
    """The COCO dataset of detections.jsonl ``records`` (see the module notes); ``file_names``: {frame: its
    file name} (default: the frame's name)."""
    names = file_names or {}
    images, annotations = [], []
    for image_id, record in enumerate(records, start=1):
        frame = record["frame"]
        width, height = record["size"]
        images.append({"id": image_id, "file_name": names.get(frame, frame), "width": width, "height": height,
                       "frame": frame})
        for obstacle in record["obstacles"]:
            x, y, w, h = obstacle["bbox"]
            annotations.append({"id": len(annotations) + 1, "image_id": image_id, "category_id": 1,
                                "bbox": [x, y, w, h], "area": round(w * h, 2),
                                "score": obstacle.get("confidence", 1.0), "iscrowd": 0})
    return {"info": {"description": "wasr predict obstacles", "version": __version__}, "images": images,
            "categories": CATEGORIES, "annotations": annotations}


class Coco(Sink):
    """The sink of ``PredictSpec.coco`` (not in the registry: it needs the file's path), after detections.jsonl's."""

    def __init__(self, target: Target):
        self.path, self.jsonl, self.names = Path(target.coco), target.out / "detections.jsonl", {}

    def done(self, frame) -> bool:
        return self.path.is_file() if frame is None else True  # a frame's part is its line in detections.jsonl

    def _remember(self, frame) -> None:
        suffix = Path(frame.files[0]).suffix if frame.files else ""
        self.names[frame.name] = f"{frame.path}{suffix}"

    def begin(self, kept) -> None:
        for frame in kept:
            self._remember(frame)

    def write(self, frame, detection) -> None:
        self._remember(frame)

    def commit(self) -> None:
        records = [json.loads(line) for line in self.jsonl.read_text().splitlines() if line.strip()]
        self.path.parent.mkdir(parents=True, exist_ok=True)
        write_bytes_atomic(self.path, json.dumps(coco_dataset(records, self.names)).encode())
