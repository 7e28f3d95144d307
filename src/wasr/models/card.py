"""The model card: everything a registered model expects and is, in one record.

Training, the Detector, export, the benchmarks and the demo ask the card (``model.config``,
:func:`wasr.models.get_config`) for the classes and their colours, mean/std, the working
size and the size rule, the output stride, ``aux``, the network's inputs (``inputs``: the image, and
the horizon mask with IMU input) and its paired variant, whether it is stateful (``stateful``: a
temporal model), and the published weights; none of them re-types any of it.

Class ids are positions in ``classes``.  Each class says what the three-class protocols
(MODS, MODD2, LaRS) and the separation loss count it as (``counts_as``: obstacle, water
or sky), so a model with boats and buoys as classes of their own is scored as obstacles.
"""

from __future__ import annotations

from dataclasses import asdict, dataclass, replace
from pathlib import PurePosixPath
from urllib.parse import urlparse

import numpy as np

from ..errors import InputError
from ..palettes import PALETTES, PROTOCOL_CLASSES


@dataclass(frozen=True)
class LabelClass:
    """One class of a model: its name, its colour in masks and pictures, and what the
    three-class protocols count it as (``obstacle``, ``water`` or ``sky``)."""

    name: str
    colour: tuple[int, int, int]
    counts_as: str


#: WaSR's classes: the benchmarks' three, in the colours of LaRS and the published PyTorch WaSR.
WASR_CLASSES = tuple(LabelClass(name, colour, name) for name, colour in zip(PROTOCOL_CLASSES, PALETTES["lars"]))
IMAGENET_MEAN = (0.485, 0.456, 0.406)
IMAGENET_STD = (0.229, 0.224, 0.225)
WASR_SIZE = (512, 384)  # width, height: the working size of the WaSR family (WASR_SPEC.md section 1)


@dataclass(frozen=True)
class Reported:
    """Figures the authors report for a network, with where they report them."""

    benchmark: str
    figures: tuple[tuple[str, float], ...]
    source: str
    note: str = ""

    def __str__(self) -> str:
        figures = ", ".join(f"{name} {value:g}" for name, value in self.figures)
        return f"{self.benchmark}: {figures} ({self.source}{'; ' + self.note if self.note else ''})"


@dataclass(frozen=True)
class PublishedWeights:
    """Released weights: where they are, who publishes them and under which licence.

    ``sha256`` is None when the publisher gives no digest: the download is then checked by
    its layout alone (every key, shape and dtype, strictly) when it is loaded.
    """

    url: str
    sha256: str | None
    source: str
    licence: str
    note: str = ""

    @property
    def file_name(self) -> str:
        return PurePosixPath(urlparse(self.url).path).name


@dataclass(frozen=True)
class ModelCard:
    """One registered model.

    ``size`` is the working size (width, height); H and W must be multiples of
    ``size_multiple`` (``size_reason`` says why).  ``output_stride``: the logits are
    1/``output_stride`` of the input.  ``aux``: the model returns encoder features (ResNet
    layer3) under ``"aux"`` for the separation loss.  ``imu``: the network takes a horizon mask
    beside the image; ``pair``: the same network with (or without) it.  ``context``: a temporal
    model's number of past frames (0: the model sees one frame).  What the network takes and
    whether it carries a state, as every consumer asks it: :attr:`inputs` and :attr:`stateful`.
    ``origin``: where the architecture comes from.
    """

    name: str
    family: str
    encoder: str
    imu: bool = False
    pair: str | None = None
    classes: tuple[LabelClass, ...] = WASR_CLASSES
    mean: tuple[float, float, float] = IMAGENET_MEAN
    std: tuple[float, float, float] = IMAGENET_STD
    size: tuple[int, int] = WASR_SIZE
    size_multiple: int = 1
    size_reason: str = ""
    output_stride: int = 1
    aux: bool = True
    context: int = 0
    origin: str = ""
    weights: PublishedWeights | None = None
    reported: tuple[Reported, ...] = ()

    def __post_init__(self):
        problems = []
        names = [c.name for c in self.classes]
        if not names or len(set(names)) != len(names):
            problems.append(f"classes must be named, each once (got {names})")
        for c in self.classes:
            if c.counts_as not in PROTOCOL_CLASSES:
                problems.append(f"class {c.name!r} counts as {c.counts_as!r}; choose {', '.join(PROTOCOL_CLASSES)}")
            if len(c.colour) != 3 or not all(isinstance(v, int) and 0 <= v <= 255 for v in c.colour):
                problems.append(f"class {c.name!r} has colour {c.colour!r}; give three integers 0-255 (RGB)")
        if names and not (self.ids_counted_as("water") and self.ids_counted_as("obstacle")):
            problems.append("some class must count as water and some as obstacle (the protocols and the "
                            "separation loss need both)")
        if len(self.mean) != 3 or len(self.std) != 3 or min(self.std) <= 0:
            problems.append(f"mean and std need three values each, std positive (got {self.mean}, {self.std})")
        if self.context < 0:
            problems.append(f"context must be 0 or a number of past frames (got {self.context})")
        if self.size_multiple < 1 or self.output_stride < 1:
            problems.append("size_multiple and output_stride must be positive")
        elif len(self.size) != 2 or min(self.size) <= 0 or any(v % self.size_multiple for v in self.size):
            problems.append(f"size {self.size} must be (width, height), multiples of {self.size_multiple}")
        if problems:
            raise InputError(f"model card {self.name!r}: " + "; ".join(problems))

    # -- inputs -----------------------------------------------------------------------
    @property
    def inputs(self) -> tuple[str, ...]:
        """What the network takes beside its state: ``("image",)``, or ``("image", "imu_mask")`` with IMU input."""
        return ("image", "imu_mask") if self.imu else ("image",)

    @property
    def stateful(self) -> bool:
        """Whether the network carries a state from frame to frame (a temporal model: ``context`` past frames)."""
        return self.context > 0

    # -- classes ----------------------------------------------------------------------
    @property
    def class_names(self) -> tuple[str, ...]:
        return tuple(c.name for c in self.classes)

    def ids_counted_as(self, protocol_class: str) -> tuple[int, ...]:
        """The class ids the protocols (and the separation loss) count as ``protocol_class``."""
        return tuple(i for i, c in enumerate(self.classes) if c.counts_as == protocol_class)

    @property
    def protocol_ids(self) -> np.ndarray:
        """Per class id, its id among the protocols' obstacle (0), water (1) and sky (2)."""
        return np.array([PROTOCOL_CLASSES.index(c.counts_as) for c in self.classes], np.uint8)

    def protocol_labels(self, labels: np.ndarray) -> np.ndarray:
        """The model's class ids as the protocols' 0 obstacle, 1 water, 2 sky (other values: 255)."""
        lut = np.full(256, 255, np.uint8)
        lut[:len(self.classes)] = self.protocol_ids
        return lut[labels]

    def colours(self, palette: str | None = None) -> np.ndarray:
        """K x 3 RGB colours per class id: the card's own (``None``), or a benchmark palette's
        (``lars``, ``mods``, ``modd2``) colour of what each class counts as."""
        if palette is None:
            return np.array([c.colour for c in self.classes], np.uint8)
        if palette not in PALETTES:
            raise InputError(f"unknown palette {palette!r}; known: {', '.join(PALETTES)}")
        return np.array(PALETTES[palette], np.uint8)[self.protocol_ids]

    # -- sizes ------------------------------------------------------------------------
    def check_size(self, height: int, width: int) -> None:
        """An InputError naming sizes that work when H or W is not a positive multiple of ``size_multiple``."""
        if height <= 0 or width <= 0:
            raise InputError(f"input size {int(height)}x{int(width)} (H x W): height and width must be positive")
        multiple = self.size_multiple
        if height % multiple == 0 and width % multiple == 0:
            return
        height, width = int(height), int(width)  # tensors while tracing

        def near(n: int) -> str:
            low = n // multiple * multiple
            if n == low:
                return str(n)
            return f"{low} or {low + multiple}" if low else str(multiple)

        raise InputError(
            f"input size {height}x{width} (H x W) does not work: height and width must be "
            f"multiples of {multiple} ({self.size_reason}); use a height of {near(height)} and a width of "
            f"{near(width)} (the working size is {self.size[1]}x{self.size[0]}): resize or pad the image first.")

    def working_size(self, size: tuple[int, int] | None = None) -> tuple[int, int]:
        """``size`` (width, height) checked against the size rule; None: the card's working size."""
        size = self.size if size is None else (int(size[0]), int(size[1]))
        self.check_size(size[1], size[0])
        return size

    # -- variants and files -----------------------------------------------------------
    def derive(self, name: str, **changes) -> ModelCard:
        """A card for a new model built from this one (e.g. other ``classes``).

        The pairing, the published weights and the reported figures belong to this model
        alone, so they are dropped unless ``changes`` gives them.
        """
        return replace(self, name=name, **{"pair": None, "weights": None, "reported": (), **changes})

    def describe(self) -> str:
        """The whole card as text (``wasr models NAME``)."""
        width, height = self.size
        lines = [f"{self.name}: {self.family}, {self.encoder} encoder ({self.origin})" if self.origin
                 else f"{self.name}: {self.family}, {self.encoder} encoder",
                 f"  classes       " + ", ".join(f"{i} {c.name} {c.colour}" + ("" if c.counts_as == c.name else
                                                                              f" (counts as {c.counts_as})")
                                                   for i, c in enumerate(self.classes)),
                 f"  input         RGB / 255, mean {self.mean}, std {self.std}; working size {width}x{height}, "
                 f"H and W multiples of {self.size_multiple}" + (f" ({self.size_reason})" if self.size_reason else ""),
                 f"  output        logits at stride {self.output_stride}"
                 + ("; aux: encoder layer3 features (separation loss)" if self.aux else "; no aux features"),
                 f"  IMU input     {'yes' if self.imu else 'no'}"
                 + (f"; the variant {'without' if self.imu else 'with'} it: {self.pair}" if self.pair else "")]
        if self.context:
            lines.append(f"  temporal      the {self.context} frames before each frame are its context "
                         "(kept across a sequence's frames, reset at its start)")
        if self.weights:
            w = self.weights
            lines += [f"  weights       {w.url}",
                      f"                sha256 {w.sha256 or 'none published (checked by layout when loaded)'}",
                      f"                {w.source}; licence {w.licence}"] + ([f"                {w.note}"] if w.note else [])
        else:
            lines.append("  weights       none published")
        lines += [f"  reported      {r}" for r in self.reported]
        return "\n".join(lines)

    def metadata(self) -> dict:
        """What :func:`wasr.save_weights` writes beside the weights (JSON-able values)."""
        record = asdict(self)
        record["classes"] = list(self.class_names)
        record["colours"] = [list(c.colour) for c in self.classes]
        record["counts_as"] = [c.counts_as for c in self.classes]
        for key in ("name", "weights", "reported", "origin", "size_reason"):
            del record[key]
        return record


PAPER_TABLE_I = "Bovcon & Kristan, ICRA 2020 (arXiv 2001.01921), Table I"


def paper_modd2(method: str, edge_px: float, edge_std_px: float, tp: int, fp: int, fn: int, f1: float) -> Reported:
    """A row of the WaSR paper's MODD2 table (WASR_SPEC.md section 11): the authors' own training on
    MaSTr1325 of the network named ``method``."""
    return Reported("MODD2", (("water_edge_px", edge_px), ("water_edge_std_px", edge_std_px), ("tp", tp),
                              ("fp", fp), ("fn", fn), ("f1_percent", f1)),
                    PAPER_TABLE_I, f"row {method}: the paper's network and training, not weights shipped here")
