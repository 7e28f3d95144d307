"""Running the MODS protocol over a dataset folder (:class:`~wasr.data.mods.ModsLayout`) and a
folder of predictions ``<sequence>/<frame>.png``."""

from __future__ import annotations

from dataclasses import dataclass
from functools import lru_cache, partial
from pathlib import Path

import numpy as np

from ..data.mods import ANNOTATIONS, OFFSETS, ModsLayout
from ..geometry import mods_offsets
from ..geometry.calibration import load_calibration
from ..imageio import read_mask
from ..masks import require_size
from .common import EvaluationError, check_missing, group_by, not_a_dataset, run_frames
from .mods import FrameResult, evaluate_frame, summarise
from .options import ModsOptions, OffsetSource, Protocol
from .predictions import PredictionFiles, read_prediction, resize_nearest, set_palette
from .summary import Evaluation, Summary


@dataclass(frozen=True)
class _Task:
    """One frame to score, as a worker process gets it."""

    prediction: Path
    annotation: dict  # the mods.json entry
    coverage: list | None
    horizon: Path
    roll: float  # degrees, mounting offsets subtracted
    pitch: float
    K: np.ndarray
    dist: np.ndarray | None
    exhaustive: bool
    ignore: Path | None
    sequence: str
    name: str
    rules: dict  # horizon_test, overshoot, edge_reference: "toolkit" or "corrected"


def _mounting_offsets(layout: ModsLayout, options: ModsOptions):
    """A function of a sequence folder to its (roll, pitch) mounting offsets in degrees."""
    if options.offsets is OffsetSource.NONE:
        return lambda folder: (0.0, 0.0)
    if options.offsets is OffsetSource.FILE:
        table = layout.offset_table()

        def from_file(folder):
            if folder not in table:
                raise EvaluationError(f"{layout.root / OFFSETS}: no offsets for sequence {folder}")
            return table[folder]
        return from_file
    numbers, source = layout.sequence_numbers(options.mapping)

    def from_toolkit(folder):
        if folder not in numbers:
            raise EvaluationError(f"sequence {folder} is not in {source}, whose seqNN picks the toolkit's mounting "
                                  f"offsets; give a mapping file with a line '{folder} seqNN' (--mapping FILE), or "
                                  "take the offsets from DATASET/imu_offsets.json (--offsets file) or none "
                                  "(--offsets none)")
        o = mods_offsets(numbers[folder])
        return o.roll, o.pitch
    return from_toolkit


@lru_cache(maxsize=4)
def _ignore_mask(path) -> np.ndarray:
    """A sequence's ignore mask, read once per worker while its frames come (read-only)."""
    mask = read_mask(path)
    mask.flags.writeable = False
    return mask


def _score(task: _Task, palette: tuple) -> FrameResult:
    """``palette``: (name, the file it was detected from), :func:`set_palette`'s answer for the set."""
    horizon = read_mask(task.horizon)
    h, w = horizon.shape
    raw = read_prediction(task.prediction, palette[0], detected_from=palette[1])
    if abs(raw.shape[1] / raw.shape[0] - w / h) > 0.02 * w / h:
        raise EvaluationError(f"{task.prediction}: the mask is {raw.shape[1]}x{raw.shape[0]} but the frame is "
                              f"{w}x{h}; a prediction must have the frame's shape (any scale)")
    prediction = resize_nearest(raw, (w, h))
    ignore = _ignore_mask(task.ignore) if task.ignore else None
    if ignore is not None:
        require_size(ignore, (h, w), "ignore mask", "the frames are", task.ignore, " (their horizon masks in imus/)",
                     EvaluationError)
    return evaluate_frame(prediction, task.annotation, task.coverage, (horizon > 0).view(np.uint8), task.roll,
                          task.pitch, task.K, task.dist, task.exhaustive, ignore, task.sequence, task.name,
                          **task.rules)


def evaluate_mods(dataset, predictions, options: ModsOptions, progress=None) -> Evaluation:
    """Score ``predictions/<sequence>/<frame>.png`` against a MODS folder (what
    :func:`wasr.evaluation.evaluate` runs for ``"mods"``)."""
    root, predictions = Path(dataset), PredictionFiles(predictions)
    if not (root / ANNOTATIONS).is_file():
        raise not_a_dataset(root, "mods", ANNOTATIONS)
    layout = ModsLayout(root, options.calibration, EvaluationError)
    offsets = _mounting_offsets(layout, options)
    rules = {"horizon_test": options.horizon_test.value, "overshoot": options.overshoot.value,
             "edge_reference": options.edge_reference.value}
    tasks, absent = [], []
    for seq in layout.select(options.sequences):
        calibration = load_calibration(seq.calibration)
        roll_offset, pitch_offset = offsets(seq.folder)
        for frame in seq.frames:
            prediction = predictions.path(frame.prediction("").as_posix())
            if not prediction.is_file():
                absent.append(prediction)
                continue
            roll, pitch = frame.roll - roll_offset, frame.pitch - pitch_offset
            if max(abs(roll), abs(pitch)) > 90:
                raise EvaluationError(f"{layout.annotations}: sequence {seq.folder}, frame {frame.name}: roll "
                                      f"{roll:g}, pitch {pitch:g} degrees (after the mounting offsets) are beyond "
                                      "+-90; mods.json holds degrees")
            tasks.append(_Task(prediction, frame.annotation, layout.coverage_of(frame), frame.imu, roll, pitch,
                               calibration.K, calibration.dist, frame.exhaustive, seq.ignore_mask, seq.folder,
                               frame.name, rules))
    folders = {seq.folder for seq in layout.sequences}
    strays = [name for name in predictions.entries() if name not in folders]
    check_missing(absent, len(tasks), options.missing.value, predictions, strays)
    no_horizon = [t.horizon for t in tasks if not t.horizon.is_file()]
    if no_horizon:
        raise EvaluationError(f"{len(no_horizon)} horizon masks (imus/) of the frames to score are missing, e.g. "
                              f"{no_horizon[0]}; MODS ships them beside the frames (wasr horizon --mods-json makes "
                              "them from a calibration)")
    palette = set_palette((t.prediction for t in tasks), options.palette.value)  # once; each frame checked against it
    results = run_frames(partial(_score, palette=palette), tasks, options.workers, progress)
    summary = Summary(Protocol.MODS, summarise(results), group_by(results, lambda r: r.sequence, summarise),
                      len(absent), predictions.unfinished)
    return Evaluation(summary, results)

