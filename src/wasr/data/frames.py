"""Frames from a folder of images, a single image or a video, with their times.

A frame's time (seconds) comes from, in order: a frame-times CSV (``frame,timestamp``),
the file name when it is a number (``1690000000.250.jpg``), or, for a video, the frame
index over the frame rate.  Frames without any of these have no time (None).
"""

from __future__ import annotations

import csv
from collections.abc import Iterator
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from ..imageio import ImageError, check_pixels, read_image

IMAGE_SUFFIXES = (".jpg", ".jpeg", ".png", ".bmp", ".tif", ".tiff", ".webp")
VIDEO_SUFFIXES = (".mp4", ".avi", ".mov", ".mkv", ".webm", ".m4v", ".mpg", ".mpeg")


@dataclass
class Frame:
    """One RGB frame (H, W, 3, uint8), its output name stem, index and time (or None)."""

    name: str
    index: int
    time: float | None
    image: np.ndarray


def read_frame_times(path) -> dict[str, float]:
    """A CSV ``frame,timestamp`` (frame: a file name or stem) -> {stem: seconds}."""
    path = Path(path)
    if not path.is_file():
        raise FileNotFoundError(f"{path}: frame-times file not found")
    times = {}
    with path.open(newline="") as f:
        for line, row in enumerate(csv.reader(f), start=1):
            if not row or (line == 1 and row[0].strip().lower() in ("frame", "name", "file")):
                continue
            try:
                times[Path(row[0].strip()).stem] = float(row[1])
            except (IndexError, ValueError):
                raise ValueError(f"{path}, line {line}: expected 'frame,timestamp', got {','.join(row)}") from None
    return times


def frame_time(stem: str, frame_times: dict[str, float] | None = None) -> float | None:
    """An image's time: from ``frame_times`` (see :func:`read_frame_times`), else its name when that is a number."""
    if frame_times and stem in frame_times:
        return frame_times[stem]
    try:
        return float(stem)
    except ValueError:
        return None


class FrameSource:
    """Iterate the frames of ``path`` (a folder, an image or a video) in order.

    ``fps`` is a video's frame rate as its container states it (None for images, or a
    video that gives none).
    """

    def __init__(self, path, frame_times: dict[str, float] | None = None):
        self.path = Path(path)
        self.frame_times = frame_times or {}
        if self.path.is_dir():
            self.files = sorted(p for p in self.path.iterdir()
                                if p.suffix.lower() in IMAGE_SUFFIXES and not p.name.startswith("."))
            if not self.files:
                raise FileNotFoundError(f"{self.path}: no images ({', '.join(IMAGE_SUFFIXES)}) in this folder")
            self.is_video = False
        elif self.path.is_file():
            self.is_video = self.path.suffix.lower() in VIDEO_SUFFIXES
            self.files = [] if self.is_video else [self.path]
        else:
            raise FileNotFoundError(f"{self.path}: no such folder, image or video")
        self.fps = None
        self._length = len(self.files) if not self.is_video else self._probe_video()

    def _open_video(self):
        import cv2

        capture = cv2.VideoCapture(str(self.path))
        if not capture.isOpened():
            raise ImageError(f"{self.path}: not a readable video (corrupt or an unsupported codec)")
        try:  # the frame size, from the container, before any frame is decoded
            check_pixels(int(capture.get(cv2.CAP_PROP_FRAME_WIDTH)), int(capture.get(cv2.CAP_PROP_FRAME_HEIGHT)),
                         self.path)
        except ImageError:
            capture.release()
            raise
        return capture

    def _probe_video(self) -> int:
        """The frame count; sets ``fps``."""
        import cv2

        capture = self._open_video()
        try:
            self.fps = capture.get(cv2.CAP_PROP_FPS) or None
            return max(int(capture.get(cv2.CAP_PROP_FRAME_COUNT)), 0)
        finally:
            capture.release()

    def __len__(self) -> int:
        return self._length

    def __iter__(self) -> Iterator[Frame]:
        if not self.is_video:
            for index, file in enumerate(self.files):
                yield Frame(file.stem, index, frame_time(file.stem, self.frame_times), read_image(file))
            return
        import cv2

        capture = self._open_video()
        fps = self.fps
        try:
            index = 0
            while True:
                ok, bgr = capture.read()
                if not ok:
                    break
                name = f"{index:05d}"
                yield Frame(name, index, self.frame_times.get(name, index / fps if fps else None),
                            cv2.cvtColor(bgr, cv2.COLOR_BGR2RGB))
                index += 1
        finally:
            capture.release()
