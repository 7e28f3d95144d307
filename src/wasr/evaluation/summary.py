"""What an evaluation returns: typed scores per protocol, per sequence and per frame.

Every ratio is None when there is nothing to divide (no obstacle annotated or detected, no
annotated water edge, an empty class): nothing to score is no score, never a perfect one.
``wasr.evaluation.report`` writes these as summary.json, frames.csv and sequences.csv.
"""

from __future__ import annotations

from dataclasses import dataclass, field

from .common import f1_score, ratio
from .options import Protocol


@dataclass(frozen=True)
class Detections:
    """Obstacle detections counted over frames: true positives, false positives, misses."""

    tp: int
    fp: int
    fn: int

    @property
    def f1(self) -> float | None:
        return f1_score(self.tp, self.fp, self.fn)

    @property
    def precision(self) -> float | None:
        return ratio(self.tp, self.tp + self.fp)

    @property
    def recall(self) -> float | None:
        return ratio(self.tp, self.tp + self.fn)


@dataclass(frozen=True)
class ModsEdge:
    """MODS water-edge figures: the toolkit's error (ceil of the mean, px), the mean itself, the share of
    edge columns within 20 px (robustness), and the over/undershoot shares of the mis-placed pixels."""

    error_px: float | None
    mean_error_px: float | None
    robustness: float | None
    overshoot: float | None
    undershoot: float | None


@dataclass(frozen=True)
class Modd2Edge:
    """MODD2's mu_edg and its standard deviation over frames, in pixels at 1278x958."""

    error_px: float | None
    std_px: float | None


@dataclass(frozen=True)
class LarsEdge:
    """LaRS water-edge accuracy: correct pixels in the band where static obstacle meets water."""

    accuracy: float | None


@dataclass(frozen=True)
class Segmentation:
    """LaRS segmentation figures: IoU per class (by name), their mean, and Q = mIoU x F1."""

    iou: dict[str, float | None]
    miou: float | None
    q: float | None


@dataclass(frozen=True)
class ModsScores:
    frames: int
    water_edge: ModsEdge
    obstacles: Detections
    danger_zone: Detections  # obstacles inside the 15 m danger zone


@dataclass(frozen=True)
class Modd2Scores:
    frames: int
    water_edge: Modd2Edge
    obstacles: Detections


@dataclass(frozen=True)
class LarsScores:
    frames: int
    segmentation: Segmentation
    water_edge: LarsEdge
    obstacles: Detections
    fp_water_share: float | None  # the share of the (eroded) water covered by false-positive blobs


Scores = ModsScores | Modd2Scores | LarsScores


@dataclass(frozen=True)
class Summary:
    """A protocol's scores over the set and per sequence (MODS, MODD2; empty for LaRS), how many
    frames had no prediction (skipped, with ``missing="skip"``), and the sources of a tree of
    prediction runs that did not finish (not read, :class:`~.predictions.PredictionFiles`)."""

    protocol: Protocol
    scores: Scores
    sequences: dict[str, Scores] = field(default_factory=dict)
    missing: int = 0
    unfinished: list[str] = field(default_factory=list)


@dataclass(frozen=True)
class Evaluation:
    """The summary and every frame's result (``FrameResult``, ``Modd2Frame`` or ``LarsFrame``), in order."""

    summary: Summary
    frames: list
