"""A small synthetic MODS set with imperfect predictions, for the MODS evaluator's tests."""

import json
from pathlib import Path

import cv2
import numpy as np

from wasr.data.synthetic import generate_sequence
from wasr.data.synthetic.writers import write_mods
from wasr.imageio import write_image

MODS_COLOURS = np.array([[0, 0, 0], [255, 0, 0], [0, 255, 0]], np.uint8)


def perturbed(frame, rng, speckle: float = 0.002) -> np.ndarray:
    """The true labels with a shifted shore, dropped obstacles, false blobs and speckle."""
    pred = frame.semantic.copy()
    h, w = pred.shape
    shift = int(rng.integers(-6, 7))
    land = (pred == 0) & (frame.instances == 0)
    if shift > 0:
        grown = np.zeros_like(land)
        grown[shift:] = land[:-shift]
        pred[grown & (pred == 1)] = 0
    elif shift < 0:
        shrunk = np.zeros_like(land)
        shrunk[:shift] = land[-shift:]
        pred[land & ~shrunk & (frame.semantic == 0)] = 1
    for o in frame.obstacles:
        if rng.random() < 0.3:
            pred[frame.instances == o.id] = 1
    for _ in range(rng.integers(0, 4)):
        y, x = int(rng.integers(int(h * 0.55), h - 10)), int(rng.integers(0, w - 20))
        bw, bh = int(rng.integers(3, 25)), int(rng.integers(3, 12))
        patch = pred[y:y + bh, x:x + bw]
        patch[patch == 1] = 0
    pred[(rng.random(pred.shape) < speckle) & (pred == 1)] = 0
    return pred


def make_mods_case(root, sequences=3, frames=6, size=(256, 192), seed=0, speckle=0.002,
                   prediction_size=None) -> tuple[Path, Path]:
    """(dataset folder, predictions folder) with non-exhaustive frames, negative boxes and an ignore mask;
    ``prediction_size`` (W, H) writes the predictions smaller, as WaSR writes 512x384 masks."""
    root = Path(root)
    facings = ["coast", "harbour", "open sea"]
    seqs = [list(generate_sequence(100 + k, frames, size, facing=facings[k % 3], obstacles=True))
            for k in range(sequences)]
    dataset = write_mods(seqs, root / "mods")
    rng = np.random.default_rng(seed)
    doc = json.loads((dataset / "mods.json").read_text())
    for seq, truth in zip(doc["dataset"]["sequences"], seqs):
        folder = seq["path"].strip("/").split("/")[0]
        for entry, frame in zip(seq["frames"], truth):
            stem = Path(entry["image_file_name"]).stem
            labels = perturbed(frame, rng, speckle)
            if prediction_size:
                labels = cv2.resize(labels, prediction_size, interpolation=cv2.INTER_NEAREST)
            write_image(root / "predictions" / folder / f"{stem}.png", MODS_COLOURS[labels])
    seqs_json = doc["dataset"]["sequences"]
    seqs_json[0]["frames"][1]["exhaustive"] = 0
    for seq in seqs_json:
        for entry in seq["frames"][::3]:
            entry["obstacles"].append({"id": 999, "bbox": [int(rng.integers(0, size[0] - 40)), int(size[1] * 0.7),
                                                          30, 15], "area": 450, "type": "negative"})
    (dataset / "mods.json").write_text(json.dumps(doc))
    ignore = np.zeros((size[1], size[0]), np.uint8)
    ignore[int(size[1] * 0.8):, : size[0] // 3] = 255
    write_image(dataset / "sequences" / seqs_json[min(1, len(seqs_json) - 1)]["path"].strip("/").split("/")[0]
                / "ignore_mask.png", ignore)
    return dataset, root / "predictions"
