"""Bytes per frame of detections.jsonl by the water edge's tolerance (``--edge-tolerance``).

The frames are the original TensorFlow WaSR's predictions of five real 512x384 frames (the sample
folder ``../shared/samples/tf_outputs/masks``, see /work/shared/samples/README.md), post-processed as
``wasr predict`` does and written as its detections.jsonl lines; the same label maps resized
(nearest) to 1920x1440 give the full-HD figure.  The last column: the largest distance of a
per-column edge vertex from the kept polyline.

    python benchmarks/detections_size.py [MASK_FOLDER]
"""

from __future__ import annotations

import json
import sys
from pathlib import Path

import cv2
import numpy as np

from wasr.postprocess import postprocess

COLOURS = {(246, 193, 59): 0, (51, 168, 222): 1, (69, 78, 161): 2}  # TF WaSR: obstacle, water, sky (RGB)
TOLERANCES = (0.0, 0.5, 1.0, 2.0, 3.0)


def labels_of(path: Path) -> np.ndarray:
    rgb = cv2.imread(str(path))[..., ::-1]
    labels = np.full(rgb.shape[:2], 255, np.uint8)
    for colour, label in COLOURS.items():
        labels[(rgb == colour).all(2)] = label
    return labels


def deviation(full: list, kept: list) -> float:
    """The largest distance of a per-column edge vertex from the kept segment over its column (what
    Douglas-Peucker bounds by the tolerance)."""
    xs = np.array([p[0] for p in kept])
    worst = 0.0
    for x, y in full:
        i = min(max(int(np.searchsorted(xs, x)), 1), len(kept) - 1)
        (x0, y0), (x1, y1) = kept[i - 1], kept[i]
        length = np.hypot(x1 - x0, y1 - y0)
        worst = max(worst, abs((x1 - x0) * (y0 - y) - (x0 - x) * (y1 - y0)) / length if length else 0.0)
    return worst


def main(folder: Path) -> None:
    masks = sorted(folder.glob("*.png"))
    print(f"{len(masks)} frames of {folder}")
    print("| width | tolerance (px) | bytes per frame | edge vertices per frame | largest deviation (px) |")
    print("|---|---|---|---|---|")
    for width in (512, 1920):
        scenes = []
        for path in masks:
            labels = labels_of(path)
            if width != labels.shape[1]:
                labels = cv2.resize(labels, (width, width * 3 // 4), interpolation=cv2.INTER_NEAREST)
            scenes.append((path.stem, postprocess(labels)))
        for tolerance in TOLERANCES:
            sizes, vertices, worst = [], [], 0.0
            for index, (name, scene) in enumerate(scenes):
                record = {"frame": name, "index": index, "time": None} | scene.to_dict(tolerance)
                sizes.append(len(json.dumps(record)) + 1)
                vertices.append(len(record["water_edge"]))
                worst = max(worst, deviation(scene.edge_polyline(), record["water_edge"]))
            print(f"| {width} | {tolerance:g} | {np.mean(sizes):,.0f} | {np.mean(vertices):.0f} | {worst:.2f} |")


if __name__ == "__main__":
    main(Path(sys.argv[1]) if len(sys.argv) > 1 else Path(__file__).parents[1] / ".." / "shared" / "samples" /
         "tf_outputs" / "masks")
