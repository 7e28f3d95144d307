"""Joint augmentation of image, labels and horizon mask, keyed by a NumPy generator.

Every operation takes a ``Sample`` (image RGB uint8, labels uint8 with 255 ignore, imu
uint8 0/1 or None) and a ``np.random.Generator`` and returns a new ``Sample``.  Geometric
operations resample labels and horizon masks with nearest neighbour; areas brought in
from outside the frame are labelled ignore.  The generator is made from (seed, epoch,
index), so augmentation is identical however many worker processes load the data and
after a resume (PyTorch's global random state is not used).

Two recipes: the paper's (mirroring, rotations of +-5 and +-15 degrees, elastic
deformation of the water only, colour transfer between training images) and the
published PyTorch recipe's (flip, shift-scale-rotate with ignore fill, colour jitter,
gamma, noise).
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass, replace

import numpy as np

from ..data.datasets import IGNORE_INDEX


@dataclass
class Sample:
    image: np.ndarray
    labels: np.ndarray | None
    imu: np.ndarray | None


def _warp(sample: Sample, matrix: np.ndarray) -> Sample:
    import cv2

    h, w = sample.image.shape[:2]
    image = cv2.warpAffine(sample.image, matrix, (w, h), flags=cv2.INTER_LINEAR, borderValue=(0, 0, 0))
    labels = None if sample.labels is None else cv2.warpAffine(
        sample.labels, matrix, (w, h), flags=cv2.INTER_NEAREST, borderValue=IGNORE_INDEX)
    imu = None if sample.imu is None else cv2.warpAffine(
        sample.imu, matrix, (w, h), flags=cv2.INTER_NEAREST, borderMode=cv2.BORDER_REPLICATE)
    return Sample(image, labels, imu)


def hflip(sample: Sample, rng) -> Sample:
    flip = lambda a: None if a is None else np.ascontiguousarray(a[:, ::-1])  # noqa: E731
    return Sample(flip(sample.image), flip(sample.labels), flip(sample.imu))


def rotate(sample: Sample, rng, angles=(-15.0, -5.0, 5.0, 15.0)) -> Sample:
    """Rotation about the centre by one of ``angles`` degrees (the paper's +-5 and +-15)."""
    import cv2

    h, w = sample.image.shape[:2]
    angle = float(angles[rng.integers(len(angles))])
    return _warp(sample, cv2.getRotationMatrix2D(((w - 1) / 2, (h - 1) / 2), angle, 1.0))


def shift_scale_rotate(sample: Sample, rng, shift: float = 0.1, scale: float = 0.2, angle: float = 15.0) -> Sample:
    """A random similarity: shift up to ``shift`` of the size, scale 1 +- ``scale``, rotation +- ``angle``."""
    import cv2

    h, w = sample.image.shape[:2]
    matrix = cv2.getRotationMatrix2D(((w - 1) / 2, (h - 1) / 2), rng.uniform(-angle, angle),
                                     rng.uniform(1 - scale, 1 + scale))
    matrix[:, 2] += rng.uniform(-shift, shift, 2) * (w, h)
    return _warp(sample, matrix)


def elastic_water(sample: Sample, rng, alpha: float = 0.04, sigma: float = 0.03) -> Sample:
    """Elastic deformation of the water pixels only (their labels stay water).

    ``alpha``: displacement scale as a share of the width; ``sigma``: smoothness of the
    random field as a share of the width.
    """
    import cv2

    if sample.labels is None:
        return sample
    h, w = sample.image.shape[:2]
    water = sample.labels == 1
    if not water.any():
        return sample
    coarse = max(2, round(1 / sigma))
    field = rng.uniform(-1, 1, (2, max(2, round(coarse * h / w)), coarse)).astype(np.float32)
    dx, dy = (cv2.resize(f, (w, h), interpolation=cv2.INTER_CUBIC) * alpha * w for f in field)
    xs, ys = np.meshgrid(np.arange(w, dtype=np.float32), np.arange(h, dtype=np.float32))
    moved = cv2.remap(sample.image, xs + dx, ys + dy, cv2.INTER_LINEAR, borderMode=cv2.BORDER_REFLECT)
    image = np.where(water[..., None], moved, sample.image)
    return replace(sample, image=image)


def color_transfer(sample: Sample, rng, donor: Callable[[np.random.Generator], np.ndarray] | None = None,
                   strength: float = 1.0) -> Sample:
    """Reinhard colour transfer: match the Lab mean and spread of another training image."""
    import cv2

    if donor is None:
        return sample
    source = cv2.cvtColor(sample.image, cv2.COLOR_RGB2LAB).astype(np.float32)
    target = cv2.cvtColor(donor(rng), cv2.COLOR_RGB2LAB).astype(np.float32)
    mean_s, std_s = source.mean((0, 1)), source.std((0, 1)) + 1e-3
    mean_t, std_t = target.mean((0, 1)), target.std((0, 1)) + 1e-3
    moved = (source - mean_s) * (std_t / std_s) + mean_t
    lab = source + strength * (moved - source)
    image = cv2.cvtColor(np.clip(lab, 0, 255).astype(np.uint8), cv2.COLOR_LAB2RGB)
    return replace(sample, image=image)


def color_jitter(sample: Sample, rng, brightness: float = 0.2, contrast: float = 0.2, saturation: float = 0.2,
                 hue: float = 0.02) -> Sample:
    import cv2

    image = sample.image.astype(np.float32)
    image = image * rng.uniform(1 - brightness, 1 + brightness)
    mean = image.mean()
    image = (image - mean) * rng.uniform(1 - contrast, 1 + contrast) + mean
    hsv = cv2.cvtColor(np.clip(image, 0, 255).astype(np.uint8), cv2.COLOR_RGB2HSV).astype(np.float32)
    hsv[..., 1] *= rng.uniform(1 - saturation, 1 + saturation)
    hsv[..., 0] = (hsv[..., 0] + rng.uniform(-hue, hue) * 180) % 180
    image = cv2.cvtColor(np.clip(hsv, 0, 255).astype(np.uint8), cv2.COLOR_HSV2RGB)
    return replace(sample, image=image)


def gamma(sample: Sample, rng, low: float = 0.8, high: float = 1.2) -> Sample:
    g = rng.uniform(low, high)
    lut = np.clip(255 * (np.arange(256) / 255) ** g, 0, 255).astype(np.uint8)
    return replace(sample, image=lut[sample.image])


def noise(sample: Sample, rng, sigma: float = 6.0) -> Sample:
    """Gaussian sensor noise of up to ``sigma`` grey levels (drawn per sample)."""
    image = sample.image + rng.normal(0, rng.uniform(0, sigma), sample.image.shape).astype(np.float32)
    return replace(sample, image=np.clip(image, 0, 255).astype(np.uint8))


OPERATIONS: dict[str, Callable] = {
    "hflip": hflip, "rotate": rotate, "shift_scale_rotate": shift_scale_rotate, "elastic_water": elastic_water,
    "color_transfer": color_transfer, "color_jitter": color_jitter, "gamma": gamma, "noise": noise,
}

RECIPES = {
    "paper": [{"op": "hflip", "p": 0.5}, {"op": "rotate", "p": 0.5, "angles": [-15, -5, 5, 15]},
              {"op": "elastic_water", "p": 0.3}, {"op": "color_transfer", "p": 0.3}],
    "pytorch": [{"op": "hflip", "p": 0.5},
                {"op": "shift_scale_rotate", "p": 0.5, "shift": 0.1, "scale": 0.2, "angle": 15},
                {"op": "color_jitter", "p": 0.5}, {"op": "gamma", "p": 0.3}, {"op": "noise", "p": 0.3}],
    "none": [],
}


class Augment:
    """A list of operations, each applied with its probability ``p``, in order."""

    def __init__(self, steps: list[dict]):
        self.steps = []
        for step in steps:
            step = dict(step)
            name = step.pop("op", None)
            if name not in OPERATIONS:
                raise ValueError(f"unknown augmentation {name!r}; known: {', '.join(OPERATIONS)}")
            p = float(step.pop("p", 1.0))
            self.steps.append((OPERATIONS[name], p, step))

    @classmethod
    def from_config(cls, config: dict) -> "Augment":
        """``{"recipe": "paper" | "pytorch" | "none"}`` or ``{"ops": [{"op": ..., "p": ..., params}]}``."""
        if config.get("ops"):
            return cls(config["ops"])
        recipe = config.get("recipe", "none")
        if recipe not in RECIPES:
            raise ValueError(f"unknown augmentation recipe {recipe!r}; known: {', '.join(RECIPES)}")
        return cls(RECIPES[recipe])

    def __call__(self, sample: Sample, rng: np.random.Generator, donor=None) -> Sample:
        for operation, p, params in self.steps:
            if rng.random() < p:
                extra = {"donor": donor} if operation is color_transfer else {}
                sample = operation(sample, rng, **params, **extra)
        return sample


def resize(sample: Sample, size: tuple[int, int]) -> Sample:
    """To ``size`` (W, H): area for the image, nearest for labels and horizon mask."""
    import cv2

    if (sample.image.shape[1], sample.image.shape[0]) == tuple(size):
        return sample
    near = lambda a: None if a is None else cv2.resize(a, size, interpolation=cv2.INTER_NEAREST)  # noqa: E731
    return Sample(cv2.resize(sample.image, size, interpolation=cv2.INTER_AREA), near(sample.labels), near(sample.imu))
