"""A small synthetic LaRS split with imperfect predictions, for the LaRS evaluator's tests."""

from pathlib import Path

import numpy as np

from mods_cases import perturbed
from wasr.data.synthetic import generate_scenes
from wasr.data.synthetic.writers import write_lars
from wasr.imageio import write_image

LARS_COLOURS = np.array([[247, 195, 37], [41, 167, 224], [90, 75, 164]], np.uint8)


def make_lars_case(root, frames=8, size=(256, 192), seed=1) -> tuple[Path, Path]:
    """(split folder, predictions folder); some predictions carry a colour outside the palette."""
    root = Path(root)
    truth = list(generate_scenes(31, frames, size, obstacles=True))
    split = write_lars(truth, root / "val")
    rng = np.random.default_rng(seed)
    for frame in truth:
        picture = LARS_COLOURS[perturbed(frame, rng, speckle=0.0005)]
        if rng.random() < 0.3:
            picture[:10, :10] = (12, 34, 56)
        write_image(root / "predictions" / f"{frame.name}.png", picture)
    return split, root / "predictions"
