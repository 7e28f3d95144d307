"""Horizon masks for a whole folder of frames or a video (``wasr horizon``), and where each
frame's roll and pitch come from.

It applies :mod:`wasr.geometry` to the frames of :mod:`.frames` and writes MaSTr1325's
``imus`` layout, so it sits in ``data`` (downstream of geometry, upstream of inference).
"""

from __future__ import annotations

from collections.abc import Callable
from contextlib import ExitStack
from dataclasses import asdict, dataclass, field
from pathlib import Path

from ..errors import InputError
from ..geometry.calibration import Calibration, load_calibration
from ..geometry.horizon import horizon_line, line_mask
from ..geometry.imu import ImuError, ImuLog, Offsets, mods_offsets
from ..imageio import write_image
from ..outputs import OutputFolder
from ..viz import horizon_overlay
from .frames import Capture, Frame, ImageFiles, open_frames, read_frame_times, source_kind
from .mods import ModsLayout

AngleSource = Callable[[Frame], tuple[float, float]]


def fixed_angles(roll: float, pitch: float) -> AngleSource:
    """The same (roll, pitch) for every frame."""
    return lambda frame: (roll, pitch)


def logged_angles(log: ImuLog, clock_offset_s: float = 0.0) -> AngleSource:
    """Angles interpolated from ``log`` at each frame's time plus ``clock_offset_s``."""
    def angles(frame: Frame) -> tuple[float, float]:
        if frame.time is None:
            raise ImuError(f"frame {frame.name} has no time: give a frame-times CSV (--frame-times FILE), or "
                           "--frame-times names when the file names are times in seconds, or use a video")
        roll, pitch = log.at(frame.time + clock_offset_s)
        return float(roll[0]), float(pitch[0])
    return angles


def tabled_angles(table: dict[str, tuple[float, float]], source: str = "the angle table") -> AngleSource:
    """Angles looked up by frame name, e.g. one sequence of :func:`wasr.data.mods.read_mods_angles`."""
    def angles(frame: Frame) -> tuple[float, float]:
        if frame.name not in table:
            raise ImuError(f"{source}: no roll/pitch for frame {frame.name}")
        return table[frame.name]
    return angles


@dataclass(frozen=True)
class AngleOptions:
    """How each frame's roll and pitch are found, in one of three ways: an IMU log (``imu_log``, at the
    frame's time plus ``clock_offset``), MODS's ``mods_json`` (by frame name, for ``sequence``), or
    fixed ``roll``/``pitch``; then the camera's mounting offsets are subtracted: ``roll_offset`` and
    ``pitch_offset``, or with a ``mods_json`` the sequence's from ``offsets``: ``toolkit`` (the MODS
    toolkit's, by the sequence's seqNN) or ``file`` (the dataset's ``imu_offsets.json``)."""

    imu_log: Path | None = None
    mods_json: Path | None = None
    sequence: str | None = None
    roll: float | None = None
    pitch: float | None = None
    units: str = "deg"
    clock_offset: float = 0.0
    max_gap: float = 1.0
    roll_offset: float = 0.0
    pitch_offset: float = 0.0
    offsets: str = "none"

    @property
    def ways(self) -> int:
        """How many ways of the three are given (one is needed to make angles)."""
        return sum([self.imu_log is not None, self.mods_json is not None,
                    self.roll is not None or self.pitch is not None])

    def resolve(self, source=None) -> tuple[AngleSource, Offsets]:
        """(raw angles per frame, the offsets to subtract); ``source``: the frames' folder (MODS: its
        sequence is the folder above it unless ``sequence`` names one)."""
        if self.ways != 1:
            raise ImuError("give the angles one way: --imu-log, --mods-json, or --roll and --pitch")
        if self.offsets not in ("none", "toolkit", "file"):
            raise ImuError(f"offsets {self.offsets!r}: choose none, toolkit or file")
        if self.offsets != "none" and self.mods_json is None:
            raise ImuError(f"--offsets {self.offsets} takes a MODS sequence's mounting offsets: give --mods-json")
        if self.offsets != "none" and (self.roll_offset or self.pitch_offset):
            raise ImuError(f"--offsets {self.offsets} sets the mounting offsets; do not also give "
                           "--roll-offset/--pitch-offset")
        if self.imu_log is not None:
            log = ImuLog.from_csv(self.imu_log, units=self.units, max_gap_s=self.max_gap)
            return logged_angles(log, self.clock_offset), Offsets(self.roll_offset, self.pitch_offset)
        if self.mods_json is None:
            return fixed_angles(self.roll or 0.0, self.pitch or 0.0), Offsets(self.roll_offset, self.pitch_offset)
        layout = ModsLayout(self.mods_json, error=ImuError, coverage=False)
        name = self.sequence or (Path(source).resolve().parent.name if source is not None else "")
        table = layout.angles()
        if name not in table:
            listed = ", ".join(sorted(table)[:5]) + (", ..." if len(table) > 5 else "")
            raise ImuError(f"{self.mods_json}: no sequence {name!r} (give --sequence; it has {listed})")
        angles = tabled_angles(table[name], f"{self.mods_json} ({name})")
        if self.offsets == "file":
            offsets = layout.offset_table()
            if name not in offsets:
                raise ImuError(f"{layout.root}: imu_offsets.json has no offsets for sequence {name!r}")
            return angles, Offsets(*offsets[name])
        if self.offsets == "toolkit":
            numbers, where = layout.sequence_numbers()
            if name not in numbers:
                raise ImuError(f"sequence {name!r} is not in {where}, so it has no toolkit offsets: give "
                               "--roll-offset/--pitch-offset or --offsets file")
            return angles, mods_offsets(numbers[name])
        return angles, Offsets(self.roll_offset, self.pitch_offset)

    def key(self) -> dict:
        """What identifies these angles in a run's settings (files by their SHA-256)."""
        from ..files import sha256

        fields = {k: v for k, v in asdict(self).items() if v is not None}
        for name in ("imu_log", "mods_json"):
            if name in fields:
                fields[name] = sha256(fields[name])
        return fields


@dataclass
class HorizonRun:
    """What :func:`write_horizon_masks` wrote: per frame (name, roll, pitch) in degrees, after ``offsets``."""

    out_dir: Path
    frames: list[tuple[str, float, float]] = field(default_factory=list)
    overlay_dir: Path | None = None
    offsets: Offsets = Offsets()

    def lines(self) -> list[str]:
        """What was written, and the range of the angles (``wasr horizon`` prints them)."""
        rolls, pitches = [r for _, r, _ in self.frames], [p for _, _, p in self.frames]
        return [f"wrote {len(self.frames)} masks to {self.out_dir}"
                + (f" and overlays to {self.overlay_dir}" if self.overlay_dir else ""),
                f"roll {min(rolls):.2f} to {max(rolls):.2f} deg, pitch {min(pitches):.2f} to {max(pitches):.2f} deg "
                f"(after offsets {self.offsets.roll:.3f}, {self.offsets.pitch:.3f})"]


def write_horizon_masks(source: ImageFiles | Capture, calibration: Calibration, angles: AngleSource,
                        out_dir, offsets: Offsets = Offsets(), overlay_dir=None,
                        progress: Callable[[int, int], None] | None = None, overwrite: bool = False) -> HorizonRun:
    """Write ``<out_dir>/<frame>.png`` (0/1, uint8, frame size; MaSTr1325's ``imus`` naming, the frames'
    names as :func:`~wasr.data.frames.open_frames` gives them: an image's path below the source).

    ``calibration`` is scaled to each frame's size when it records its own size.  With
    ``overlay_dir`` the frames are also written there as JPEGs with the line drawn on them.
    Both folders are :class:`~wasr.outputs.OutputFolder` s: masks that no ``wasr horizon``
    wrote (a dataset's own ``imus``) are never replaced, and an earlier run's only with
    ``overwrite``.
    """
    run = HorizonRun(Path(out_dir), overlay_dir=Path(overlay_dir) if overlay_dir else None, offsets=offsets)
    total = len(source)
    with ExitStack() as folders:
        for folder in filter(None, (run.out_dir, run.overlay_dir)):
            folders.enter_context(OutputFolder(folder, "horizon", overwrite=overwrite))
        for done, frame in enumerate(source, start=1):
            h, w = frame.image.shape[:2]
            camera = calibration.for_size((w, h))
            roll, pitch = offsets.apply(*angles(frame))
            try:
                line = horizon_line(roll, pitch, camera.K, camera.dist)
            except ValueError as e:
                raise ImuError(f"frame {frame.name}: {e}") from None
            mask = line_mask(line, (w, h))
            write_image(run.out_dir / f"{frame.name}.png", mask)
            if run.overlay_dir is not None:
                write_image(run.overlay_dir / f"{frame.name}.jpg", horizon_overlay(frame.image, line, mask))
            run.frames.append((frame.name, roll, pitch))
            if progress:
                progress(done, total)
    return run


def write_source_masks(source: str, calibration_file, angles: AngleOptions, out, overlay_dir=None,
                       frame_times=None, overwrite: bool = False,
                       progress: Callable[[int, int], None] | None = None) -> HorizonRun:
    """``wasr horizon``: the masks of a folder (recursive), an image, a glob or a video, from the
    ``calibration_file`` and ``angles`` (:class:`AngleOptions`), as :func:`write_horizon_masks` writes
    them into ``out`` (no default: a folder beside the frames would be inside the user's dataset);
    ``frame_times``: a CSV of frame,timestamp for a folder of frames."""
    if source_kind(source) in ("camera", "stream"):
        raise InputError(f"{source}: a live source has no end to write masks for; record it (or give a video, "
                         "a folder or a glob)")
    raw, mounting = angles.resolve(source)
    camera = load_calibration(calibration_file)
    frames = open_frames(source, read_frame_times(frame_times) if frame_times else None, exclude=(out, overlay_dir))
    return write_horizon_masks(frames, camera, raw, out, mounting, overlay_dir, progress, overwrite)
