"""IMU readings: roll and pitch per frame from MODS ``mods.json`` or from a CSV log.

Angles go out in degrees, with the rig's mounting offsets subtracted (``angle - offset``,
as the MODS toolkit does before it draws the danger zone).
"""

from __future__ import annotations

import csv
import math
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from ..mods_format import read_mods_json, sequence_folder
from ..errors import InputError

#: Camera-IMU mounting offsets (pitch, roll) in radians for MODS sequences by their
#: ``seqNN`` number, from the MODS toolkit's config (bborja/mods_evaluation,
#: configs/config.py, OFFSETS.CAM_IMU_CALIB): (first seq, last seq, pitch, roll).
MODS_MOUNTING_OFFSETS_RAD = (
    (1, 3, -0.073, 0.039),
    (4, 8, -0.043, 0.039),
    (9, 22, -0.043, 0.049),
    (23, 47, -0.063, 0.039),
    (48, 65, -0.093, 0.039),
    (66, 67, -0.063, 0.039),
    (68, 10_000, -0.063, 0.059),
)


#: The MODS toolkit's sequence mapping (sequence folder -> seqNN), beside this module.
TOOLKIT_MAPPING = "mods_sequence_mapping.txt"


class ImuError(InputError):
    """An IMU log or reading that cannot be used."""


@dataclass(frozen=True)
class Offsets:
    """Constant mounting angles of the camera on the IMU, in degrees."""

    roll: float = 0.0
    pitch: float = 0.0

    def apply(self, roll: float, pitch: float) -> tuple[float, float]:
        return roll - self.roll, pitch - self.pitch


def read_sequence_mapping(path) -> dict[str, int]:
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
            raise ImuError(f"{path}, line {number}: expected '<sequence folder> seqNN', got {line.strip()!r}")
        if parts[0] in mapping:
            raise ImuError(f"{path}, line {number}: sequence {parts[0]} is mapped twice")
        mapping[parts[0]] = int(parts[1][3:])
    if not mapping:
        raise ImuError(f"{path}: the sequence mapping has no '<sequence folder> seqNN' lines")
    return mapping


def toolkit_sequence_mapping() -> dict[str, int]:
    """The MODS toolkit's sequence mapping of the 94 MODS sequences (gt_data/sequence_mapping.txt of
    bborja/mods_evaluation), carried in this package: the dataset itself has none."""
    from importlib.resources import as_file, files

    with as_file(files(__package__) / TOOLKIT_MAPPING) as path:
        return read_sequence_mapping(path)


def mods_offsets(sequence_number: int) -> Offsets:
    """The MODS toolkit's mounting offsets for sequence ``seqNN`` (its sequence mapping)."""
    for first, last, pitch, roll in MODS_MOUNTING_OFFSETS_RAD:
        if first <= sequence_number <= last:
            return Offsets(roll=math.degrees(roll), pitch=math.degrees(pitch))
    raise ValueError(f"MODS sequence numbers start at 1, got {sequence_number}")


def read_mods_angles(path) -> dict[str, dict[str, tuple[float, float]]]:
    """Raw (roll, pitch) in degrees from ``mods.json``: {sequence folder: {frame stem: angles}}."""
    return {sequence_folder(seq, path, ImuError): {Path(frame["image_file_name"]).stem:
                                                   (float(frame["roll"]), float(frame["pitch"]))
                                                   for frame in seq["frames"]}
            for seq in read_mods_json(path, ImuError)}


class ImuLog:
    """A CSV log ``timestamp,roll,pitch`` queried at frame times by linear interpolation.

    Rows whose roll or pitch is empty or NaN are dropped as missing samples; a query is
    answered only when the samples either side of it are at most ``max_gap_s`` apart, so a
    dropout longer than that is an error rather than a made-up angle.  Times outside the
    log are errors: give the right clock offset instead.
    """

    def __init__(self, times: np.ndarray, roll: np.ndarray, pitch: np.ndarray, source: str = "",
                 max_gap_s: float = 1.0):
        self.times, self.roll, self.pitch = times, roll, pitch
        self.source, self.max_gap_s = source, max_gap_s

    @classmethod
    def from_csv(cls, path, units: str = "deg", max_gap_s: float = 1.0) -> "ImuLog":
        """Read ``timestamp,roll,pitch`` (a header row names the columns; seconds; ``units`` deg or rad)."""
        path = Path(path)
        if units not in ("deg", "rad"):
            raise ValueError(f"units must be 'deg' or 'rad', got {units!r}")
        if not path.is_file():
            raise FileNotFoundError(f"{path}: IMU log not found")
        with path.open(newline="") as f:
            rows = list(csv.reader(f))
        if not rows:
            raise ImuError(f"{path}: the IMU log is empty")
        header = [h.strip().lower() for h in rows[0]]
        try:
            columns = [header.index(name) for name in ("timestamp", "roll", "pitch")]
        except ValueError:
            raise ImuError(f"{path}: the first row must name the columns timestamp, roll, pitch; "
                           f"got {', '.join(rows[0])}") from None
        samples = []
        for line, row in enumerate(rows[1:], start=2):
            if not any(cell.strip() for cell in row):
                continue
            try:
                t, roll, pitch = (float(row[i]) if row[i].strip() else math.nan for i in columns)
            except (ValueError, IndexError):
                raise ImuError(f"{path}, line {line}: expected numbers for timestamp, roll, pitch; "
                               f"got {','.join(row)}") from None
            if not math.isfinite(t):
                raise ImuError(f"{path}, line {line}: the timestamp is missing or not a number")
            if math.isfinite(roll) and math.isfinite(pitch):
                samples.append((t, roll, pitch))
        if not samples:
            raise ImuError(f"{path}: no complete IMU samples (every roll or pitch is missing)")
        data = np.array(samples)
        order = np.argsort(data[:, 0], kind="stable")
        data = data[order]
        if (np.diff(data[:, 0]) == 0).any():
            t = data[1:, 0][np.diff(data[:, 0]) == 0][0]
            raise ImuError(f"{path}: two samples share the timestamp {t:g}")
        if units == "rad":
            data[:, 1:] = np.degrees(data[:, 1:])
        return cls(data[:, 0], data[:, 1], data[:, 2], str(path), max_gap_s)

    def at(self, times) -> tuple[np.ndarray, np.ndarray]:
        """(roll, pitch) in degrees at each of ``times`` (seconds on the log's clock)."""
        times = np.atleast_1d(np.asarray(times, dtype=np.float64))
        first, last = self.times[0], self.times[-1]
        outside = (times < first) | (times > last) | ~np.isfinite(times)
        if outside.any():
            t = times[outside][0]
            raise ImuError(f"{self.source}: frame time {t:.3f} s is outside the IMU log "
                           f"({first:.3f} to {last:.3f} s); check the clock offset")
        right = np.clip(np.searchsorted(self.times, times, side="left"), 0, len(self.times) - 1)
        left = np.clip(right - 1, 0, None)
        exact = self.times[right] == times
        gap = np.where(exact, 0.0, self.times[right] - self.times[left])
        if (gap > self.max_gap_s).any():
            i = np.flatnonzero(gap > self.max_gap_s)[0]
            raise ImuError(f"{self.source}: the IMU samples around frame time {times[i]:.3f} s are "
                           f"{gap[i]:g} s apart, more than the {self.max_gap_s:g} s allowed "
                           "(missing samples; raise max_gap to interpolate across them)")
        return np.interp(times, self.times, self.roll), np.interp(times, self.times, self.pitch)
