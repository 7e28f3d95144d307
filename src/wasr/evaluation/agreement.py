"""How far a model's masks of real frames agree with another model's: the measure of synthetic training.

The frames are a folder of images and a folder of the other model's colour masks of them (same stem,
``.png``), such as ``../shared/samples/tf_outputs``: five real 512x384 frames and the original
TensorFlow WaSR's predictions (the ``modd2`` palette).  Per class the intersection and union of the
two label maps are summed over the frames (as the LaRS evaluator sums its IoU), mIoU is their mean;
every frame is scored at its mask's size, the model run at its working size and its logits resized.
Masks of another model are no ground truth: the figure says how much a model sees real water as
WaSR did, on a handful of frames, not how accurate it is.
"""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path

import numpy as np

from ..errors import InputError
from ..imageio import read_image
from ..masks import require_size
from ..palettes import PALETTES, PROTOCOL_CLASSES
from .predictions import read_prediction

IMAGE_SUFFIXES = (".jpg", ".jpeg", ".png")
#: The sample frames the project measures synthetic training by (``../shared/samples`` beside a clone).
TF_SAMPLES = Path("../shared/samples/tf_outputs")


@dataclass
class FrameAgreement:
    name: str
    image: np.ndarray  # RGB uint8
    reference: np.ndarray  # the other model's class ids (0 obstacle, 1 water, 2 sky), uint8
    labels: np.ndarray  # this model's, at the same size
    iou: dict[str, float | None]  # per class; None where neither map has the class


@dataclass
class Agreement:
    iou: dict[str, float | None]  # per class over all frames
    miou: float
    frames: list[FrameAgreement]

    def line(self) -> str:
        parts = ", ".join(f"{c} {_three(v)}" for c, v in self.iou.items())
        return f"mIoU {self.miou:.3f} over {len(self.frames)} frames ({parts})"


def _three(value: float | None) -> str:
    return "-" if value is None else f"{value:.3f}"


def reference_frames(folder, palette: str = "modd2") -> list[tuple[str, Path, Path]]:
    """(name, image, mask) of ``folder/images`` and ``folder/masks``; a frame without its mask is an error."""
    folder = Path(folder)
    images = sorted(p for p in (folder / "images").glob("*") if p.suffix.lower() in IMAGE_SUFFIXES)
    if not images:
        raise InputError(f"{folder}/images: no frames (.jpg, .png) to score; a reference folder holds images/ "
                         "and masks/ (the other model's colour masks, same names, .png)")
    if palette not in PALETTES:
        raise InputError(f"unknown palette {palette!r}; known: {', '.join(PALETTES)}")
    pairs = []
    for image in images:
        mask = folder / "masks" / f"{image.stem}.png"
        if not mask.is_file():
            raise InputError(f"{mask}: missing; every frame in {folder}/images needs its mask there")
        pairs.append((image.stem, image, mask))
    return pairs


def _ious(inter: np.ndarray, union: np.ndarray) -> dict[str, float | None]:
    return {c: (float(i / u) if u else None) for c, i, u in zip(PROTOCOL_CLASSES, inter, union)}


def mask_agreement(detector, folder=TF_SAMPLES, palette: str = "modd2") -> Agreement:
    """``detector`` (a :class:`~wasr.inference.detector.Detector` without IMU input) on the frames of
    ``folder``, scored against their masks (module notes)."""
    inter, union, frames = np.zeros(3), np.zeros(3), []
    for name, image_path, mask_path in reference_frames(folder, palette):
        image = read_image(image_path)
        reference = read_prediction(mask_path, palette)
        require_size(reference, image.shape, "mask", where=mask_path, of=f"its frame {image_path.name} is")
        labels = detector.config.protocol_labels(detector.detect(image).labels)
        counts = np.array([[np.count_nonzero((labels == c) & (reference == c)),
                            np.count_nonzero((labels == c) | (reference == c))] for c in range(3)])
        inter, union = inter + counts[:, 0], union + counts[:, 1]
        frames.append(FrameAgreement(name, image, reference, labels, _ious(counts[:, 0], counts[:, 1])))
    iou = _ious(inter, union)
    scored = [v for v in iou.values() if v is not None]
    return Agreement(iou, float(np.mean(scored)), frames)


def agreement_sheet(agreement: Agreement, width: int = 256, palette: str = "modd2") -> np.ndarray:
    """One RGB picture: a column per frame, rows frame / the other model's mask / this model's."""
    import cv2

    colours = np.array(PALETTES[palette], np.uint8)
    columns = []
    for frame in agreement.frames:
        h, w = frame.reference.shape
        size = (width, round(width * h / w))
        columns.append(np.concatenate([
            cv2.resize(frame.image, size, interpolation=cv2.INTER_AREA),
            cv2.resize(colours[frame.reference], size, interpolation=cv2.INTER_NEAREST),
            cv2.resize(colours[np.minimum(frame.labels, 2)], size, interpolation=cv2.INTER_NEAREST)], 0))
    return np.concatenate(columns, 1)
