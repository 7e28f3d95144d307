"""Horizon masks for a whole folder of frames or a video (``wasr horizon``), and where each
frame's roll and pitch come from.

It applies :mod:`wasr.geometry` to the frames of :mod:`.frames` and writes MaSTr1325's
``imus`` layout, so it sits in ``data`` (downstream of geometry, upstream of inference).
"""

from __future__ import annotations

from collections.abc import Callable
from contextlib import ExitStack
from dataclasses import dataclass, field
from pathlib import Path

from ..geometry.calibration import Calibration
from ..geometry.horizon import horizon_line, line_mask
from ..geometry.imu import ImuError, ImuLog, Offsets
from ..imageio import write_image
from ..outputs import OutputFolder
from ..viz import horizon_overlay
from .frames import Frame, FrameSource

AngleSource = Callable[[Frame], tuple[float, float]]


def fixed_angles(roll: float, pitch: float) -> AngleSource:
    """The same (roll, pitch) for every frame."""
    return lambda frame: (roll, pitch)


def logged_angles(log: ImuLog, clock_offset_s: float = 0.0) -> AngleSource:
    """Angles interpolated from ``log`` at each frame's time plus ``clock_offset_s``."""
    def angles(frame: Frame) -> tuple[float, float]:
        if frame.time is None:
            raise ImuError(f"frame {frame.name} has no time: name frames by their time in seconds, "
                           "give a frame-times CSV, or use a video")
        roll, pitch = log.at(frame.time + clock_offset_s)
        return float(roll[0]), float(pitch[0])
    return angles


def tabled_angles(table: dict[str, tuple[float, float]], source: str = "the angle table") -> AngleSource:
    """Angles looked up by frame name, e.g. one sequence of :func:`read_mods_angles`."""
    def angles(frame: Frame) -> tuple[float, float]:
        if frame.name not in table:
            raise ImuError(f"{source}: no roll/pitch for frame {frame.name}")
        return table[frame.name]
    return angles


@dataclass
class HorizonRun:
    """What :func:`write_horizon_masks` wrote: per frame (name, roll, pitch) in degrees."""

    out_dir: Path
    frames: list[tuple[str, float, float]] = field(default_factory=list)
    overlay_dir: Path | None = None


def write_horizon_masks(source: FrameSource, calibration: Calibration, angles: AngleSource,
                        out_dir, offsets: Offsets = Offsets(), overlay_dir=None,
                        progress: Callable[[int, int], None] | None = None, overwrite: bool = False) -> HorizonRun:
    """Write ``<out_dir>/<frame>.png`` (0/1, uint8, frame size; MaSTr1325's ``imus`` naming).

    ``calibration`` is scaled to each frame's size when it records its own size.  With
    ``overlay_dir`` the frames are also written there as JPEGs with the line drawn on them.
    Both folders are :class:`~wasr.outputs.OutputFolder` s: masks that no ``wasr horizon``
    wrote (a dataset's own ``imus``) are never replaced, and an earlier run's only with
    ``overwrite``.
    """
    run = HorizonRun(Path(out_dir), overlay_dir=Path(overlay_dir) if overlay_dir else None)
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
