"""The MODS layout, read and checked in one place.

A MODS folder holds ``mods.json`` (sequences, frames, IMU angles, obstacles, water edges),
``dextr_coverage.json`` (the obstacles' expected coverage), ``sequences/<folder>/frames/``
(the images), ``sequences/<folder>/imus/<frame>.png`` (horizon masks),
``sequences/<folder>/ignore_mask.png`` (some sequences) and
``calibration/calibration-<prefix>.yaml``, ``<prefix>`` being the folder's name up to its
first ``-``.  The seqNN of a folder, which picks the toolkit's mounting offsets, comes from
a sequence mapping (``<folder> seqNN`` lines): a real download has none, so the package
carries the toolkit's table; synthetic sets carry their own ``sequence_mapping.txt`` and
their true offsets in ``imu_offsets.json``.  Predictions for the set are
``<predictions>/<folder>/<frame>.png``.

:class:`ModsLayout` is the one reader: the evaluator, ``wasr predict --layout mods``, the
dataset loader (:class:`wasr.data.datasets.MODS`), ``wasr horizon --mods-json`` and the
synthetic writer take every name and path from here.  Every entry of the annotation files
is checked as it is read, so a missing key, a value of the wrong type or a name that would
lead outside the dataset is refused once, naming the file, the entry and the field.
"""

from __future__ import annotations

import json
import math
from dataclasses import dataclass
from pathlib import Path, PurePosixPath

from ..errors import InputError
from ..files import inside

ANNOTATIONS = "mods.json"
COVERAGE = "dextr_coverage.json"
MAPPING = "sequence_mapping.txt"
OFFSETS = "imu_offsets.json"
SEQUENCES = "sequences"
FRAMES = "frames"
IMUS = "imus"
IGNORE_MASK = "ignore_mask.png"
CALIBRATION = "calibration"

#: The MODS toolkit's sequence mapping (sequence folder -> seqNN), carried beside this module.
TOOLKIT_MAPPING = "mods_sequence_mapping.txt"


def calibration_name(folder: str) -> str:
    """The calibration file of a sequence folder: ``calibration-<prefix>.yaml``."""
    return f"calibration-{folder.split('-')[0]}.yaml"


# -- checking the annotation files -----------------------------------------------------------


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


def sequence_folder(sequence: dict, source=ANNOTATIONS, error: type[Exception] = InputError) -> str:
    """The folder of a sequence entry, whose ``path`` is ``/<folder>/frames/``; a path whose folder
    is empty, '.', '..' or otherwise not a plain name inside ``sequences/`` is refused."""
    path = sequence.get("path") if isinstance(sequence, dict) else None
    what = f"{source}: sequence {sequence.get('id', '?') if isinstance(sequence, dict) else '?'}, path {path!r}"
    if not isinstance(path, str):
        raise error(f"{what}: expected the path '/<sequence folder>/frames/'")
    return _plain_name(path.replace("\\", "/").strip("/").split("/")[0], SEQUENCES, what, error)


def _check_frame(frame, what: str, error: type[Exception]) -> None:
    if not isinstance(frame, dict):
        raise error(f"{what}: expected an object, got {type(frame).__name__}")
    _plain_name(frame.get("image_file_name"), FRAMES, f"{what}: image_file_name", error)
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
    subclass) is raised naming the file, the entry and the field.  A sequence or a frame listed twice
    (it would be scored twice) and a ``num_frames`` that is not the count of ``frames`` are refused."""
    path = Path(path)
    data = _load(path, error)
    sequences = data.get("dataset", {}).get("sequences") if isinstance(data, dict) and isinstance(
        data.get("dataset"), dict) else None
    if not isinstance(sequences, list):
        raise error(f"{path}: not a MODS annotation file (expected dataset.sequences, a list)")
    folders: dict[str, int] = {}
    for n, seq in enumerate(sequences):
        if not isinstance(seq, dict):
            raise error(f"{path}: sequence {n}: expected an object, got {type(seq).__name__}")
        folder = sequence_folder(seq, path, error)
        if folder in folders:
            raise error(f"{path}: sequence {folder} is listed twice (entries {folders[folder]} and {n}); each "
                        "sequence once, or its frames are scored twice")
        folders[folder] = n
        if not isinstance(seq.get("frames"), list):
            raise error(f"{path}: sequence {folder}: frames is {'missing' if 'frames' not in seq else 'not a list'}")
        if "num_frames" in seq and not (_number(seq["num_frames"]) and seq["num_frames"] == len(seq["frames"])):
            raise error(f"{path}: sequence {folder}: num_frames is {seq['num_frames']!r} but frames lists "
                        f"{len(seq['frames'])}; the file is inconsistent (cut short, or edited)")
        if "exhaustive" in seq and not _number(seq["exhaustive"]):
            raise error(f"{path}: sequence {folder}: exhaustive is {seq['exhaustive']!r}; expected 0 or 1")
        names: dict[str, int] = {}
        for i, frame in enumerate(seq["frames"]):
            _check_frame(frame, f"{path}: sequence {folder}, frame {i}", error)
            if frame["image_file_name"] in names:
                raise error(f"{path}: sequence {folder}: frame {frame['image_file_name']} is listed twice (frames "
                            f"{names[frame['image_file_name']]} and {i}); each frame once, or it is scored twice")
            names[frame["image_file_name"]] = i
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


def read_sequence_mapping(path, error: type[Exception] = InputError) -> dict[str, int]:
    """``<folder> seqNN`` lines -> {folder: NN}, the MODS toolkit's sequence mapping format
    (blank lines and ``#`` comments skipped); any other line is an error naming it."""
    path = Path(path)
    if not path.is_file():
        raise FileNotFoundError(f"{path}: sequence mapping not found")
    mapping = {}
    for number, line in enumerate(path.read_text(errors="replace").splitlines(), start=1):
        parts = line.split()
        if not parts or parts[0].startswith("#"):
            continue
        if len(parts) != 2 or not (parts[1].startswith("seq") and parts[1][3:].isdigit() and int(parts[1][3:]) >= 1):
            raise error(f"{path}, line {number}: expected '<sequence folder> seqNN', got {line.strip()!r}")
        if parts[0] in mapping:
            raise error(f"{path}, line {number}: sequence {parts[0]} is mapped twice")
        mapping[parts[0]] = int(parts[1][3:])
    if not mapping:
        raise error(f"{path}: the sequence mapping has no '<sequence folder> seqNN' lines")
    return mapping


def toolkit_sequence_mapping() -> dict[str, int]:
    """The MODS toolkit's sequence mapping of the 94 MODS sequences (gt_data/sequence_mapping.txt of
    bborja/mods_evaluation), carried in this package: the dataset itself has none."""
    from importlib.resources import as_file, files

    with as_file(files(__package__) / TOOLKIT_MAPPING) as path:
        return read_sequence_mapping(path)


# -- the layout ------------------------------------------------------------------------------


@dataclass(frozen=True)
class ModsFrame:
    """One frame of mods.json with the paths of its files (which may be absent: nothing is read)."""

    sequence: str  # the sequence folder
    name: str  # the image's stem, which names the horizon mask and the prediction
    image: Path
    imu: Path  # the horizon mask
    roll: float  # raw IMU degrees, mounting offsets not subtracted
    pitch: float
    exhaustive: bool  # every obstacle annotated (the frame's and its sequence's flag)
    annotation: dict  # the checked mods.json entry: obstacles, water_edges
    position: tuple[int, int]  # (sequence, frame) index in mods.json

    def prediction(self, predictions) -> Path:
        """Where a predictions folder holds this frame's mask: ``<predictions>/<folder>/<frame>.png``."""
        return Path(predictions) / self.sequence / f"{self.name}.png"


@dataclass(frozen=True)
class ModsSequence:
    folder: str
    path: Path  # ``sequences/<folder>``
    frames: tuple[ModsFrame, ...]
    calibration: Path  # ``calibration-<prefix>.yaml`` in the calibration folder (may be absent)
    ignore_mask: Path | None  # ``ignore_mask.png`` when the sequence has one

    @property
    def frames_dir(self) -> Path:
        return self.path / FRAMES


class ModsLayout:
    """A MODS folder (or its mods.json): its sequences and frames with their paths, checked.

    ``calibration_dir``: where the ``calibration-<prefix>.yaml`` files are (default
    ``root/calibration``).  ``error``: the InputError subclass raised for a malformed file.
    ``coverage``: also read dextr_coverage.json (when there is one; :meth:`coverage_of`).
    Only the annotation files are read here; the mapping and the offsets file are read when
    asked for, and no image or mask is opened.
    """

    def __init__(self, root, calibration_dir=None, error: type[Exception] = InputError, coverage: bool = True):
        root = Path(root)
        self.annotations = root if root.suffix == ".json" else root / ANNOTATIONS
        self.root = self.annotations.parent
        self.error = error
        if not self.annotations.is_file():
            raise error(f"{self.root}: not a MODS folder (no {ANNOTATIONS})")
        self.entries = read_mods_json(self.annotations, error)
        if not self.entries:
            raise error(f"{self.annotations}: lists no sequences")
        calibrations = Path(calibration_dir) if calibration_dir else self.root / CALIBRATION
        self.sequences = [self._sequence(s, entry, calibrations) for s, entry in enumerate(self.entries)]
        path = self.root / COVERAGE
        self.coverage = read_coverage(path, self.entries, error) if coverage and path.is_file() else None

    def _sequence(self, s: int, entry: dict, calibrations: Path) -> ModsSequence:
        folder = sequence_folder(entry, self.annotations, self.error)
        base = self.root / SEQUENCES / folder
        exhaustive = entry.get("exhaustive", 1) == 1
        frames = []
        for i, frame in enumerate(entry["frames"]):
            image = inside(base / FRAMES, frame["image_file_name"],
                           f"{self.annotations}, sequence {s + 1}: image_file_name")
            frames.append(ModsFrame(folder, image.stem, image, base / IMUS / f"{image.stem}.png",
                                    float(frame["roll"]), float(frame["pitch"]),
                                    exhaustive and frame.get("exhaustive", 1) == 1, frame, (s, i)))
        ignore = base / IGNORE_MASK
        return ModsSequence(folder, base, tuple(frames), calibrations / calibration_name(folder),
                            ignore if ignore.is_file() else None)

    @property
    def frames(self) -> list[ModsFrame]:
        """Every frame, sequence by sequence."""
        return [f for seq in self.sequences for f in seq.frames]

    def select(self, folders) -> list[ModsSequence]:
        """The sequences named in ``folders`` (all for None); an unknown name is an error listing some."""
        if folders is None:
            return self.sequences
        known = [seq.folder for seq in self.sequences]
        unknown = sorted(set(folders) - set(known))
        if unknown:
            raise self.error(f"{self.annotations}: no sequence {', '.join(unknown)}; it has {', '.join(known[:5])}"
                             f"{', ...' if len(known) > 5 else ''}")
        return [seq for seq in self.sequences if seq.folder in set(folders)]

    def coverage_of(self, frame: ModsFrame) -> list[dict] | None:
        """The coverage records of ``frame``'s obstacles (None without dextr_coverage.json)."""
        s, i = frame.position
        return self.coverage[s][i] if self.coverage else None

    def sequence_numbers(self, mapping=None) -> tuple[dict[str, int], str]:
        """(folder -> seqNN, where it comes from): the ``mapping`` file when given, else the dataset's
        ``sequence_mapping.txt`` when it has one (synthetic sets do), else the toolkit's table."""
        own = self.root / MAPPING
        if mapping is not None:
            return read_sequence_mapping(mapping, self.error), str(mapping)
        if own.is_file():
            return read_sequence_mapping(own, self.error), str(own)
        return toolkit_sequence_mapping(), "the MODS toolkit's sequence mapping (its 94 sequences)"

    def offset_table(self) -> dict[str, tuple[float, float]]:
        """{folder: (roll, pitch)} mounting offsets in degrees from ``imu_offsets.json``, checked."""
        path = self.root / OFFSETS
        if not path.is_file():
            raise self.error(f"{path}: not found; offsets='file' reads the mounting offsets of each sequence from "
                             "it (synthetic sets have one); use offsets='toolkit' or 'none'")
        try:
            table = json.loads(path.read_text())["sequences"]
            return {folder: (float(v["roll"]), float(v["pitch"])) for folder, v in table.items()}
        except (json.JSONDecodeError, KeyError, TypeError, ValueError, AttributeError) as e:
            raise self.error(f"{path}: expected {{\"sequences\": {{folder: {{\"roll\": deg, \"pitch\": deg}}}}}} "
                             f"({type(e).__name__}: {e})") from None

    def angles(self) -> dict[str, dict[str, tuple[float, float]]]:
        """Raw (roll, pitch) in degrees: {sequence folder: {frame name: angles}}."""
        return {seq.folder: {f.name: (f.roll, f.pitch) for f in seq.frames} for seq in self.sequences}


def read_mods_angles(path) -> dict[str, dict[str, tuple[float, float]]]:
    """Raw (roll, pitch) in degrees from a ``mods.json``: {sequence folder: {frame name: angles}};
    a malformed file is an :class:`~wasr.geometry.imu.ImuError`."""
    from ..geometry.imu import ImuError

    path = Path(path)
    if not path.is_file():
        raise FileNotFoundError(f"{path}: not found")
    return ModsLayout(path, error=ImuError, coverage=False).angles()
