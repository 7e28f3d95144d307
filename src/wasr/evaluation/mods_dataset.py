"""Running the MODS protocol over a dataset folder and a folder of predictions."""

from __future__ import annotations

import json
from collections.abc import Callable
from dataclasses import asdict
from functools import lru_cache
from pathlib import Path

import numpy as np

from ..geometry import mods_offsets
from ..geometry.imu import read_sequence_mapping, toolkit_sequence_mapping
from ..geometry.calibration import load_calibration
from ..imageio import read_mask
from ..mods_format import read_coverage, read_mods_json, sequence_folder
from .common import EvaluationError, check_missing, group_by, not_a_dataset, run_frames
from .mods import FrameResult, evaluate_frame, summarise
from .predictions import read_prediction, resize_nearest, set_palette


OFFSETS = ("toolkit", "file", "none")


def _sequence_mapping(root: Path, mapping) -> tuple[dict[str, int], str]:
    """(folder -> seqNN, where it comes from): ``mapping`` when given, else the dataset's
    ``sequence_mapping.txt`` when it has one (synthetic sets do), else the toolkit's table."""
    if mapping is not None:
        return read_sequence_mapping(mapping), str(mapping)
    if (root / "sequence_mapping.txt").is_file():
        return read_sequence_mapping(root / "sequence_mapping.txt"), str(root / "sequence_mapping.txt")
    return toolkit_sequence_mapping(), "the MODS toolkit's sequence mapping (its 94 sequences)"


def _offset_table(root: Path) -> dict:
    """{folder: {"roll", "pitch"}} from ``imu_offsets.json`` (degrees), checked."""
    path = root / "imu_offsets.json"
    if not path.is_file():
        raise EvaluationError(f"{path}: not found; offsets='file' reads the mounting offsets of each sequence from "
                              "it (synthetic sets have one); use offsets='toolkit' or 'none'")
    try:
        table = json.loads(path.read_text())["sequences"]
        return {folder: (float(v["roll"]), float(v["pitch"])) for folder, v in table.items()}
    except (json.JSONDecodeError, KeyError, TypeError, ValueError, AttributeError) as e:
        raise EvaluationError(f"{path}: expected {{\"sequences\": {{folder: {{\"roll\": deg, \"pitch\": deg}}}}}} "
                              f"({type(e).__name__}: {e})") from None


def _offsets_for(folder: str, offsets: str, root: Path, table: dict, source: str):
    """The (roll, pitch) mounting offsets in degrees of a sequence folder."""
    if offsets == "none":
        return 0.0, 0.0
    if offsets == "file":
        if folder not in table:
            raise EvaluationError(f"{root / 'imu_offsets.json'}: no offsets for sequence {folder}")
        return table[folder]
    if folder not in table:
        raise EvaluationError(f"sequence {folder} is not in {source}, whose seqNN picks the toolkit's mounting "
                              f"offsets; give a mapping file with a line '{folder} seqNN' (--mapping FILE), or "
                              "take the offsets from DATASET/imu_offsets.json (--offsets file) or none "
                              "(--offsets none)")
    o = mods_offsets(table[folder])
    return o.roll, o.pitch


@lru_cache(maxsize=4)
def _ignore_mask(path) -> np.ndarray:
    """A sequence's ignore mask, read once per worker while its frames come (read-only)."""
    mask = read_mask(path)
    mask.flags.writeable = False
    return mask


def _score(task) -> FrameResult:
    (prediction_path, gt_frame, coverage, imu_path, roll, pitch, K, dist, exhaustive, ignore_path,
     folder, stem, options, (palette, detected_from)) = task
    horizon = read_mask(imu_path)
    h, w = horizon.shape
    raw = read_prediction(prediction_path, palette, detected_from=detected_from)
    if abs(raw.shape[1] / raw.shape[0] - w / h) > 0.02 * w / h:
        raise EvaluationError(f"{prediction_path}: the mask is {raw.shape[1]}x{raw.shape[0]} but the frame is {w}x{h}; "
                              "a prediction must have the frame's shape (any scale)")
    prediction = resize_nearest(raw, (w, h))
    ignore = _ignore_mask(ignore_path) if ignore_path else None
    if ignore is not None and ignore.shape != (h, w):
        raise EvaluationError(f"{ignore_path}: the ignore mask is {ignore.shape[1]}x{ignore.shape[0]} but the frames "
                              f"are {w}x{h} (their horizon masks in imus/)")
    return evaluate_frame(prediction, gt_frame, coverage, (horizon > 0).view(np.uint8), roll, pitch, K, dist,
                          exhaustive, ignore, folder, stem, **options)


def evaluate_mods(dataset, predictions, palette: str = "auto", offsets: str = "toolkit", mapping=None,
                  calibration_dir=None, sequences: list[str] | None = None, missing: str = "error",
                  workers: int = 1, horizon_test: str = "toolkit", overshoot: str = "toolkit",
                  edge_reference: str = "toolkit",
                  progress: Callable[[int, int], None] | None = None) -> tuple[dict, list[FrameResult]]:
    """Score ``predictions/<sequence>/<frame>.png`` against a MODS folder; (summary, frames).

    ``offsets``: the IMU mounting offsets subtracted from mods.json's angles: ``"toolkit"``
    (the toolkit's, by the seqNN of each sequence folder in ``mapping``, else in the
    dataset's ``sequence_mapping.txt``, else in the toolkit's own table of the 94 MODS
    sequences), ``"file"`` (``imu_offsets.json``) or ``"none"``.  ``sequences``: score only
    these sequence folders."""
    root, predictions = Path(dataset), Path(predictions)
    if offsets not in OFFSETS:
        raise EvaluationError(f"offsets {offsets!r}: choose {', '.join(OFFSETS)}")
    if mapping is not None and offsets != "toolkit":
        raise EvaluationError(f"a sequence mapping picks the toolkit's offsets; offsets={offsets!r} uses none "
                              "(give one or the other)")
    path = root / "mods.json"
    if not path.is_file():
        raise not_a_dataset(root, "mods", "mods.json")
    sequences_gt = read_mods_json(path, EvaluationError)
    if not sequences_gt:
        raise EvaluationError(f"{path}: lists no sequences")
    coverage_path = root / "dextr_coverage.json"
    coverage_all = read_coverage(coverage_path, sequences_gt, EvaluationError) if coverage_path.is_file() else None
    table, source = {}, ""
    if offsets == "toolkit":
        table, source = _sequence_mapping(root, mapping)
    elif offsets == "file":
        table = _offset_table(root)
    calibrations = Path(calibration_dir) if calibration_dir else root / "calibration"
    tasks, absent = [], []
    options = {"horizon_test": horizon_test, "overshoot": overshoot, "edge_reference": edge_reference}
    folders = [sequence_folder(seq, path, EvaluationError) for seq in sequences_gt]
    unknown = sorted(set(sequences or ()) - set(folders))
    if unknown:
        raise EvaluationError(f"{path}: no sequence {', '.join(unknown)}; it has {', '.join(folders[:5])}"
                              f"{', ...' if len(folders) > 5 else ''}")
    for s, (seq, folder) in enumerate(zip(sequences_gt, folders)):
        if sequences and folder not in sequences:
            continue
        calibration = load_calibration(calibrations / f"calibration-{folder.split('-')[0]}.yaml")
        roll_offset, pitch_offset = _offsets_for(folder, offsets, root, table, source)
        ignore = root / "sequences" / folder / "ignore_mask.png"
        for i, frame in enumerate(seq["frames"]):
            stem = Path(frame["image_file_name"]).stem
            prediction = predictions / folder / f"{stem}.png"
            if not prediction.is_file():
                absent.append(prediction)
                continue
            coverage = coverage_all[s][i] if coverage_all else None
            exhaustive = seq.get("exhaustive", 1) == 1 and frame.get("exhaustive", 1) == 1
            roll, pitch = frame["roll"] - roll_offset, frame["pitch"] - pitch_offset
            if max(abs(roll), abs(pitch)) > 90:
                raise EvaluationError(f"{path}: sequence {folder}, frame {stem}: roll {roll:g}, pitch {pitch:g} "
                                      "degrees (after the mounting offsets) are beyond +-90; mods.json holds degrees")
            tasks.append((prediction, frame, coverage, root / "sequences" / folder / "imus" / f"{stem}.png",
                          roll, pitch, calibration.K, calibration.dist,
                          exhaustive, ignore if ignore.is_file() else None, folder, stem, options))
    strays = sorted(p.name for p in predictions.iterdir() if p.name not in folders) if predictions.is_dir() else []
    check_missing(absent, len(tasks), missing, predictions, strays)
    no_horizon = [t[3] for t in tasks if not t[3].is_file()]
    if no_horizon:
        raise EvaluationError(f"{len(no_horizon)} horizon masks (imus/) of the frames to score are missing, e.g. "
                              f"{no_horizon[0]}; MODS ships them beside the frames (wasr horizon --mods-json makes "
                              "them from a calibration)")
    colours = set_palette((t[0] for t in tasks), palette)  # once per set; each frame is checked against it
    results = run_frames(_score, [(*t, colours) for t in tasks], workers, progress)
    summary = summarise(results)
    summary["missing_predictions"] = len(absent)
    summary["sequences"] = group_by(results, lambda r: r.sequence, summarise)
    return summary, results


def frame_rows(results) -> list[dict]:
    """Per-frame CSV rows of either protocol's frame results (boxes and arrays flattened or left out)."""
    rows = []
    for r in results:
        d = asdict(r)
        for key in ("tp_boxes", "fp_boxes", "fn_boxes"):
            d.pop(key, None)
        for key in ("intersection", "union"):
            if key in d:
                for name, value in zip(("obstacle", "water", "sky"), d.pop(key)):
                    d[f"{key}_{name}"] = int(value)
        rows.append(d)
    return rows
