"""The MODS annotation files (``mods.json``, ``dextr_coverage.json``): read and checked, entry by entry.

Every reader of MODS (evaluation, ``wasr predict --layout mods``, the dataset loader, the
IMU angles) goes through :func:`read_mods_json`, so an entry with a missing key, a value of
the wrong type, or a name that would lead outside the dataset is refused once, here, with
the file, the entry and the field named.
"""

from __future__ import annotations

import json
import math
from pathlib import Path, PurePosixPath

from .errors import InputError
from .files import inside


def _load(path: Path, error: type[Exception]):
    if not path.is_file():
        raise FileNotFoundError(f"{path}: not found")
    try:
        return json.loads(path.read_text(errors="replace"))
    except json.JSONDecodeError as e:
        raise error(f"{path}: not a MODS annotation file (not JSON: {e})") from None


def _number(value) -> bool:
    return isinstance(value, (int, float)) and not isinstance(value, bool) and math.isfinite(value)


def _numbers(value, count: int | None = None) -> bool:
    return isinstance(value, list) and all(map(_number, value)) and (count is None or len(value) == count)


def _plain_name(name, folder: str, what: str, error: type[Exception]) -> str:
    """``name`` when it is one file or folder name in ``folder`` (no subfolders, not '.', not
    climbing or absolute)."""
    if not isinstance(name, str):
        raise error(f"{what}: expected a name (a string), got {type(name).__name__}")
    inside(folder, name, what)  # refuses absolute, empty and climbing names
    if len(PurePosixPath(name.replace("\\", "/")).parts) != 1:
        raise error(f"{what}: {name!r} is not a plain name (no folders, not '.'); refused")
    return name


def sequence_folder(sequence: dict, source="mods.json", error: type[Exception] = InputError) -> str:
    """The folder of a sequence entry, whose ``path`` is ``/<folder>/frames/``; a path whose folder
    is empty, '.', '..' or otherwise not a plain name inside ``sequences/`` is refused."""
    path = sequence.get("path") if isinstance(sequence, dict) else None
    what = f"{source}: sequence {sequence.get('id', '?') if isinstance(sequence, dict) else '?'}, path {path!r}"
    if not isinstance(path, str):
        raise error(f"{what}: expected the path '/<sequence folder>/frames/'")
    return _plain_name(path.replace("\\", "/").strip("/").split("/")[0], "sequences", what, error)


def _check_frame(frame, what: str, error: type[Exception]) -> None:
    if not isinstance(frame, dict):
        raise error(f"{what}: expected an object, got {type(frame).__name__}")
    _plain_name(frame.get("image_file_name"), "frames", f"{what}: image_file_name", error)
    what = f"{what.rpartition(', frame ')[0]}, frame {PurePosixPath(frame['image_file_name']).stem}"
    if not (_number(frame.get("roll")) and _number(frame.get("pitch"))):
        raise error(f"{what}: roll/pitch missing or not a number (roll {frame.get('roll', 'missing')!r}, "
                    f"pitch {frame.get('pitch', 'missing')!r}); expected degrees")
    if "exhaustive" in frame and not _number(frame["exhaustive"]):
        raise error(f"{what}: exhaustive is {frame['exhaustive']!r}; expected 0 or 1")
    obstacles = frame.get("obstacles", [])
    if not isinstance(obstacles, list):
        raise error(f"{what}: obstacles is not a list")
    for k, o in enumerate(obstacles):
        where = f"{what}, obstacle {k}"
        if not isinstance(o, dict):
            raise error(f"{where}: expected an object, got {type(o).__name__}")
        if not _numbers(o.get("bbox"), 4) or min(o["bbox"]) < 0:
            raise error(f"{where}: bbox is {o.get('bbox', 'missing')!r}; expected [x, y, width, height], "
                        "4 numbers that are not negative")
        if not _number(o.get("area")) or o["area"] < 0:
            raise error(f"{where}: area is {o.get('area', 'missing')!r}; expected a number of pixels")
        if not isinstance(o.get("type"), str):
            raise error(f"{where}: type is {o.get('type', 'missing')!r}; expected ship, person, other or negative")
    edges = frame.get("water_edges", [])
    if not isinstance(edges, list):
        raise error(f"{what}: water_edges is not a list")
    for k, e in enumerate(edges):
        if not (isinstance(e, dict) and _numbers(e.get("x_axis")) and _numbers(e.get("y_axis"))
                and len(e["x_axis"]) == len(e["y_axis"])):
            raise error(f"{what}, water edge {k}: expected x_axis and y_axis, two lists of numbers of one length")


def read_mods_json(path, error: type[Exception] = InputError) -> list[dict]:
    """The ``dataset.sequences`` list of a mods.json, every entry checked; ``error`` (an InputError
    subclass) is raised naming the file, the entry and the field."""
    path = Path(path)
    data = _load(path, error)
    sequences = data.get("dataset", {}).get("sequences") if isinstance(data, dict) and isinstance(
        data.get("dataset"), dict) else None
    if not isinstance(sequences, list):
        raise error(f"{path}: not a MODS annotation file (expected dataset.sequences, a list)")
    for n, seq in enumerate(sequences):
        if not isinstance(seq, dict):
            raise error(f"{path}: sequence {n}: expected an object, got {type(seq).__name__}")
        folder = sequence_folder(seq, path, error)
        if not isinstance(seq.get("frames"), list):
            raise error(f"{path}: sequence {folder}: frames is {'missing' if 'frames' not in seq else 'not a list'}")
        if "exhaustive" in seq and not _number(seq["exhaustive"]):
            raise error(f"{path}: sequence {folder}: exhaustive is {seq['exhaustive']!r}; expected 0 or 1")
        for i, frame in enumerate(seq["frames"]):
            _check_frame(frame, f"{path}: sequence {folder}, frame {i}", error)
    return sequences


def read_coverage(path, sequences: list[dict], error: type[Exception] = InputError) -> list[list[list[dict]]]:
    """dextr_coverage.json as [sequence][frame] -> its obstacles' coverage records, checked against
    ``sequences`` (from :func:`read_mods_json`): one entry per sequence and per frame, each record
    with ``id``, ``p_above_water_edge`` and ``expected_coverage``."""
    path = Path(path)
    data = _load(path, error)
    entries = data.get("sequences") if isinstance(data, dict) else None
    if not isinstance(entries, list) or len(entries) != len(sequences):
        count = len(entries) if isinstance(entries, list) else "no"
        raise error(f"{path}: expected sequences, one entry per sequence of mods.json ({len(sequences)}); "
                    f"it has {count}")
    coverage = []
    for n, (entry, seq) in enumerate(zip(entries, sequences)):
        frames = entry.get("frames") if isinstance(entry, dict) else None
        if not isinstance(frames, list) or len(frames) != len(seq["frames"]):
            raise error(f"{path}: sequence {n}: expected frames, one entry per frame of mods.json "
                        f"({len(seq['frames'])}); it has {len(frames) if isinstance(frames, list) else 'no'}")
        records = []
        for i, frame in enumerate(frames):
            obstacles = frame.get("obstacles") if isinstance(frame, dict) else None
            if not isinstance(obstacles, list) or not all(
                    isinstance(o, dict) and "id" in o and _number(o.get("p_above_water_edge"))
                    and _number(o.get("expected_coverage")) for o in obstacles):
                raise error(f"{path}: sequence {n}, frame {i}: expected obstacles, a list of objects with id, "
                            "p_above_water_edge and expected_coverage (numbers)")
            records.append(obstacles)
        coverage.append(records)
    return coverage
