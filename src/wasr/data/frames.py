"""Frames from images (a file, a folder, a glob), a video, a camera or a stream, with their times.

:func:`open_frames` names the source by its text: a camera is ``0`` or ``/dev/video0``, a
stream an ``rtsp://``, ``http(s)://`` (MJPEG, HLS...) or other FFmpeg URL, a video a file
with a video suffix (or an ``http(s)://`` URL whose path has one), anything else images.  A camera or a stream is *live*: it runs until
it ends or the run stops, and each frame's time is the wall clock when it was read
(seconds since the epoch).  Otherwise a frame's time (seconds) comes from a frame-times CSV
(``frame,timestamp``) when one is given; else a video's frame (a file, or a file on a server)
takes its presentation time (its pts in the stream's time base, from the stream's start; a
variable-frame-rate recording keeps its real times), and an image has none (None) unless
the user says its file name is its time (``frame_times=NAME_TIMES``, ``--frame-times names``:
``1690000000.250.jpg`` is 1690000000.25 s).  A number in a name is never taken as a time
unasked: ``00008.jpg`` is the 9th frame of a sequence, not 8.0 s.  Each frame names its ``sequence`` (the video's
or stream's name, an image's folder below the root), where a temporal model's context
starts afresh.
"""

from __future__ import annotations

import csv
import fnmatch
import glob as globbing
import math
import os
import re
import time
from collections.abc import Iterator
from dataclasses import dataclass
from itertools import islice
from pathlib import Path
from urllib.parse import urlparse

import numpy as np

from ..errors import InputError
from ..imageio import ImageError, check_pixels, read_image
from ..outputs import MANIFEST
from .streams import RefusedFrame, StreamReader

IMAGE_SUFFIXES = (".jpg", ".jpeg", ".png", ".bmp", ".tif", ".tiff", ".webp", ".gif")
VIDEO_SUFFIXES = (".mp4", ".avi", ".mov", ".mkv", ".webm", ".m4v", ".mpg", ".mpeg")
STREAM_SCHEMES = ("rtsp", "rtsps", "rtmp", "http", "https", "udp", "tcp", "srt")
_CAMERA = re.compile(r"(\d+)|/dev/video(\d+)")
MAX_DEPTH = 64  #: the most folders below a source folder that a walk goes


@dataclass(frozen=True)
class Selection:
    """Which frames of a source a run keeps: every ``stride``-th, after the ``first`` such frames (a shard
    of a folder, :mod:`wasr.inference.many`), up to ``max_frames`` (None: all).  The one rule for every
    source; refused on construction when stride or max frames is below 1, or first below 0."""

    stride: int = 1
    max_frames: int | None = None
    first: int = 0

    def __post_init__(self):
        if self.stride < 1 or (self.max_frames is not None and self.max_frames < 1):
            raise InputError(f"stride {self.stride}, max frames {self.max_frames}: both must be 1 or more")
        if self.first < 0:
            raise InputError(f"first frame {self.first}: give 0 or more")

    def keeps(self, index: int) -> bool:
        """Is the source's ``index``-th frame one of the stride's?"""
        return index % self.stride == 0

    def apply(self, items) -> Iterator:
        """The kept ones of an iterable in the source's order (an iterable, so that a long one is never listed)."""
        start = self.first * self.stride
        return islice(items, start, None if self.max_frames is None else start + self.max_frames * self.stride,
                      self.stride)

    def count(self, total: int) -> int:
        """How many of ``total`` frames are kept."""
        return max(0, min(math.ceil(total / self.stride) - self.first, self.max_frames or math.inf))

    def settings(self) -> dict:
        """What of it changes a run's outputs (only what differs from every frame)."""
        return ({"stride": self.stride} if self.stride != 1 else {}) | (
            {"max_frames": self.max_frames} if self.max_frames is not None else {}) | (
            {"first": self.first} if self.first else {})


class Frame:
    """One RGB frame (H, W, 3, uint8, :attr:`image`), its output name stem, index in its source and time (or None).

    ``sequence``: the run of consecutive frames it belongs to (a video's or stream's name, an
    image's folder below the source's root; "" for images at the root), where a temporal model's
    memory starts afresh; ``live``: read from a camera or a stream.  A frame read from files is
    lazy: ``read`` decodes its image and ``read_inputs`` (given the frame) what the model takes
    beside it (:attr:`inputs`: a horizon mask, or angles with the camera), both on first use, so
    that a resumed run skips a done frame without decoding it.  ``files``: the input files it is
    read from (what a resumed run compares); ``path``: its per-frame outputs' path below ``--out``
    without suffix; ``record``: the fields naming it in detections.jsonl; ``where``: how an error names
    it when the error itself does not (a video's frame: the video and the index).
    """

    def __init__(self, name: str, index: int, time: float | None, image: np.ndarray | None = None,
                 sequence: str = "", live: bool = False, *, read=None, read_inputs=None, files=(),
                 path: str | None = None, record: dict | None = None, where: str | None = None):
        self.name, self.index, self.time, self.sequence, self.live = name, index, time, sequence, live
        self._image, self._read, self._inputs, self._read_inputs = image, read, None, read_inputs
        self.files, self.path, self.where = tuple(files), path or name, where
        self.record = record if record is not None else (
            {"frame": name, "index": index, "time": time} | ({"sequence": sequence} if sequence else {}))

    def with_inputs(self, read_inputs, files=()) -> Frame:
        """This frame, with what the model takes beside its image read by ``read_inputs(frame)`` (from
        ``files`` besides its own, e.g. its horizon mask)."""
        self._read_inputs, self.files = read_inputs, self.files + tuple(files)
        return self

    @property
    def image(self) -> np.ndarray:
        if self._image is None:
            self._image = self._read()
        return self._image

    @property
    def inputs(self) -> dict:
        """The keyword arguments of :meth:`~wasr.inference.Detector.detect` beside the image."""
        if self._inputs is None:
            self._inputs = self._read_inputs(self) if self._read_inputs else {}
        return self._inputs

    def stamp(self) -> list[int] | None:
        """Size and modification time (ns) of each of its input files; None when one is missing."""
        try:
            return [v for p in self.files for v in (p.stat().st_size, p.stat().st_mtime_ns)]
        except OSError:
            return None


def frame_key(name: str) -> str:
    """A frame's key in a frame-times CSV: its path below the source without an image suffix
    (``a/00001.png`` -> ``a/00001``; ``00001`` and ``1690000000.250`` stay as they are)."""
    path = Path(name.strip().replace("\\", "/"))
    return (path.with_suffix("") if path.suffix.lower() in IMAGE_SUFFIXES else path).as_posix()


#: ``--frame-times names``: each image's file name is its time in seconds (``1690000000.250.jpg``).
NAME_TIMES = "names"


def read_frame_times(path) -> dict[str, float] | str:
    """A CSV ``frame,timestamp`` -> {frame: seconds}; a frame is named by its path below the source,
    with or without its suffix (:func:`frame_key`: as :attr:`ImageFiles.names`; a video's frame by
    its index, ``00012``).  A frame named twice is an error naming both lines.  ``names``
    (:data:`NAME_TIMES`) is kept as it is: the images' file names are their times."""
    if str(path) == NAME_TIMES:
        return NAME_TIMES
    path = Path(path)
    if not path.is_file():
        raise FileNotFoundError(f"{path}: frame-times file not found")
    times, lines = {}, {}
    with path.open(newline="") as f:
        for line, row in enumerate(csv.reader(f), start=1):
            if not row or (line == 1 and row[0].strip().lower() in ("frame", "name", "file")):
                continue
            try:
                key, seconds = frame_key(row[0]), float(row[1])
            except (IndexError, ValueError):
                raise InputError(f"{path}, line {line}: expected 'frame,timestamp', got {','.join(row)}") from None
            if key in times:
                raise InputError(f"{path}, line {line}: frame {key} has a time already (line {lines[key]}); "
                                 "name each frame once, by its path below the source")
            times[key], lines[key] = seconds, line
    return times


def frame_time(name: str, frame_times: dict[str, float] | str | None = None) -> float | None:
    """A frame's time from ``frame_times`` (see :func:`read_frame_times`): its row (given, it must name
    the frame), or with :data:`NAME_TIMES` its file name read as seconds; None without ``frame_times``."""
    if frame_times == NAME_TIMES:
        try:
            seconds = float(Path(name).name)
        except ValueError:
            seconds = math.nan
        if not math.isfinite(seconds):
            raise InputError(f"frame {name}: --frame-times names reads each file name as its time in seconds, and "
                             f"{Path(name).name!r} is not a number (give a frame-times CSV instead)")
        return seconds
    if frame_times:
        if name not in frame_times:
            raise InputError(f"frame {name}: the frame-times file has no row for it (frames are named by their "
                             "path below the source, with or without the suffix; a video's by index, 00012)")
        return frame_times[name]
    return None


def is_url(source) -> bool:
    """Does ``source`` name a URL FFmpeg opens (a stream, or a video file on a server)?"""
    return urlparse(str(source)).scheme.lower() in STREAM_SCHEMES


def source_kind(source) -> str:
    """What ``source`` names: ``camera`` (``0``, ``/dev/video0``; an existing file or folder named ``0`` is
    images), ``stream`` (a URL), ``video`` (a file with a video suffix, or an ``http(s)://`` URL whose
    path has one: a file on a server, read in media time) or ``images`` (a file, a folder or a glob)."""
    text = str(source)
    if _CAMERA.fullmatch(text) and not (text.isdigit() and Path(text).exists()):  # a folder named 0 stays one
        return "camera"
    if is_url(text):
        url = urlparse(text)
        on_server = url.scheme.lower() in ("http", "https") and Path(url.path).suffix.lower() in VIDEO_SUFFIXES
        return "video" if on_server else "stream"
    if Path(text).suffix.lower() in VIDEO_SUFFIXES and Path(text).is_file():
        return "video"
    return "images"


def sequence_name(source) -> str:
    """The name a video, camera or stream gives its frames' sequence and its output files:
    a video's stem (also on a server), ``camera0``, a stream URL's host, port and path (``127.0.0.1_8080_stream``)."""
    text = str(source)
    kind = source_kind(text)
    if kind == "camera":
        return f"camera{next(g for g in _CAMERA.fullmatch(text).groups() if g is not None)}"
    if kind == "stream":
        url = urlparse(text)
        name = re.sub(r"[^A-Za-z0-9.-]+", "_", f"{url.hostname or ''}_{url.port or ''}_{url.path}").strip("_.")
        return re.sub(r"_+", "_", name) or "stream"
    return Path(urlparse(text).path if is_url(text) else text).stem


class Capture:
    """The frames of a video file, a camera or a stream, read by OpenCV (FFmpeg for files and URLs).

    Opened (and its frame size checked) on construction, so that a source that cannot be
    read is an :class:`InputError` naming it before anything else is done.  ``stride``
    keeps every N-th frame (the others are skipped undecoded), ``max_frames`` stops after
    that many.  ``fps``: the frame rate the source states (None when it gives none);
    ``len()``: a video's frame count as its container announces it (0 for live sources).
    ``timeout_s``: how long a stream (or a video on a server) may take to open or to deliver a
    frame; ``ended``: the source stopped delivering frames before ``max_frames`` (a video's end,
    or a camera or stream that closed or timed out).
    """

    def __init__(self, source, frame_times: dict[str, float] | None = None, stride: int = 1,
                 max_frames: int | None = None, timeout_s: float = 10.0):
        import cv2

        if frame_times == NAME_TIMES:
            raise InputError(f"{source}: --frame-times names is for images named by their times; a video's frames "
                             "take their presentation times (or give a frame-times CSV of frame index, seconds)")
        self.selection = Selection(stride, max_frames)
        self.source, self.kind = str(source), source_kind(source)
        self.name, self.live = sequence_name(source), self.kind in ("camera", "stream")
        self.frame_times = frame_times or {}
        self.ended = False
        timeouts = [cv2.CAP_PROP_OPEN_TIMEOUT_MSEC, round(timeout_s * 1000),
                    cv2.CAP_PROP_READ_TIMEOUT_MSEC, round(timeout_s * 1000)]
        if self.kind == "camera":
            device = self.source if self.source.startswith("/dev/") else f"/dev/video{self.source}"
            if not Path(device).exists():
                raise InputError(f"camera {self.source}: no such device ({device} does not exist)")
            self._capture = cv2.VideoCapture(int(re.sub(r"\D", "", self.source)))
            problem = f"camera {self.source} ({device}): cannot be opened (busy, or not a video capture device)"
        elif self.kind == "stream":  # by PyAV, each frame sized as it comes (see wasr.data.streams)
            self._capture = StreamReader(self.source, timeout_s)
            if self._capture.size:
                self._check_size(*self._capture.size)
            self.fps, self._length = self._capture.fps, 0
            return
        else:
            self._capture = (cv2.VideoCapture(self.source, cv2.CAP_FFMPEG, timeouts) if is_url(self.source)
                             else cv2.VideoCapture(self.source))
            problem = f"{self.source}: not a readable video (corrupt or an unsupported codec)"
        if not self._capture.isOpened():
            raise ImageError(problem)
        self._check_size(int(self._capture.get(cv2.CAP_PROP_FRAME_WIDTH)),
                         int(self._capture.get(cv2.CAP_PROP_FRAME_HEIGHT)))
        self.fps = self._capture.get(cv2.CAP_PROP_FPS) or None
        if self.live and self.fps is not None and not 0 < self.fps <= 1000:
            self.fps = None  # FFmpeg's guess for a stream without a rate
        self._length = 0 if self.live else max(int(self._capture.get(cv2.CAP_PROP_FRAME_COUNT)), 0)

    def _check_size(self, width: int, height: int) -> None:
        """The frame size the source states, before any frame is decoded, within the pixel limit."""
        try:
            check_pixels(width, height, self.source)
        except ImageError:
            self.close()
            raise

    def __len__(self) -> int:
        return self._length

    def _frame(self, index: int, when: float | None, image: np.ndarray | None = None, read=None) -> Frame:
        name = f"{index:05d}"
        return Frame(name, index, when, image, self.name, self.live, read=read, path=f"{self.name}/{name}",
                     where=f"{self.source}, frame {index}",
                     record={"frame": name, "index": index, "time": when, "sequence": self.name})

    def _stream_frames(self, reader: StreamReader) -> Iterator[Frame]:
        """A stream's frames; one refused by its size (:class:`StreamReader`) is a failed frame, and the last."""
        frames, kept = reader.frames(self.selection.keeps), 0
        while self.selection.max_frames is None or kept < self.selection.max_frames:
            try:
                index, rgb = next(frames, (None, None))
            except RefusedFrame as e:
                yield self._frame(e.index, time.time(), read=lambda reason=e.reason: _refuse(reason))
                return
            if index is None:
                self.ended = True
                return
            if rgb is not None:
                yield self._frame(index, time.time(), rgb)
                kept += 1

    def __iter__(self) -> Iterator[Frame]:
        import cv2

        capture, self._capture = self._capture, None
        if capture is None:
            raise RuntimeError(f"{self.source}: a capture is read once")
        if isinstance(capture, StreamReader):
            try:
                yield from self._stream_frames(capture)
            finally:
                capture.close()
            return
        try:
            index = kept = 0
            last = None  # the previous decoded frame's presentation time (s)
            while self.selection.max_frames is None or kept < self.selection.max_frames:
                if not self.selection.keeps(index):
                    if not capture.grab():
                        self.ended = True
                        break
                    last = self._media_time(capture, index, last)
                    index += 1
                    continue
                ok, bgr = capture.read()
                if not ok:
                    self.ended = True
                    break
                name = f"{index:05d}"
                if not self.live:
                    last = self._media_time(capture, index, last)
                when = (time.time() if self.live else frame_time(name, self.frame_times) if self.frame_times
                        else last)
                yield self._frame(index, when, cv2.cvtColor(bgr, cv2.COLOR_BGR2RGB))
                index, kept = index + 1, kept + 1
        finally:
            capture.release()

    def _media_time(self, capture, index: int, last: float | None) -> float | None:
        """The presentation time (s) of the frame just decoded (a file's, not a live source's); refused
        when it does not come after the one before (a file whose timestamps are broken)."""
        import cv2

        if self.live:
            return None
        seconds = round(capture.get(cv2.CAP_PROP_POS_MSEC) * 1000) / 1e6  # to the microsecond
        if not math.isfinite(seconds) or (last is not None and seconds <= last):
            raise ImageError(f"{self.source}, frame {index}: presentation time {seconds:.3f} s does not come after "
                             f"the previous frame's {last if last is not None else math.nan:.3f} s (broken "
                             "timestamps); give the frames' times with a frame-times CSV")
        return seconds

    def close(self) -> None:
        """Release a capture that is not going to be read."""
        if isinstance(self._capture, StreamReader):
            self._capture.close()
        elif self._capture is not None:
            self._capture.release()
        self._capture = None


def _refuse(message: str):
    raise ImageError(message)


def _is_image(path: Path) -> bool:
    return path.suffix.lower() in IMAGE_SUFFIXES and not path.name.startswith(".")


class _Skipped:
    """The folders a listing of source images leaves out: ``exclude`` (a run's --out, --imu-dir) and any
    folder below ``base`` that holds a wasr outputs manifest (an earlier run's outputs), with what is under them."""

    def __init__(self, base: Path, exclude):
        self.base = base.resolve()
        self.exclude = {Path(p).resolve() for p in exclude if p is not None}
        self._known: dict[Path, bool] = {}

    def folder(self, folder: Path) -> bool:
        folder = folder.resolve()
        if folder not in self._known:
            self._known[folder] = folder in self.exclude or (
                folder != self.base and (folder / MANIFEST).is_file())
        return self._known[folder]

    def file(self, path: Path) -> bool:
        folder = path.parent.resolve()
        while True:
            if self.folder(folder):
                return True
            if folder == self.base or folder == folder.parent or self.base not in folder.parents:
                return False
            folder = folder.parent


def _real(folder) -> tuple[int, int]:
    info = os.stat(folder)
    return info.st_dev, info.st_ino


def walk_images(root, skip=None) -> list[Path]:
    """The images under the folder ``root``, sorted by folder, then name; a folder for which ``skip(folder)`` is
    true is left out with what is under it.

    Links to folders are followed, but each real folder is walked once, at the first path that reaches it
    (a folder's subfolders before theirs, real ones before links, in name order): a link back up (to ``.`` or a
    parent) or a second path to a folder adds no frame.  A tree more than :data:`MAX_DEPTH` folders deep is an InputError."""
    root = Path(root)
    files, seen = [], {_real(root)}
    for folder, subfolders, names in os.walk(root, followlinks=True):
        at = Path(folder)
        kept = []
        for name in sorted(subfolders, key=lambda d: ((at / d).is_symlink(), d)):
            try:
                real = _real(at / name)
            except OSError:  # gone, or not readable: os.walk would skip it too
                continue
            if real not in seen and not (skip and skip(at / name)):
                seen.add(real)
                kept.append(name)
        if kept and len(at.relative_to(root).parts) >= MAX_DEPTH:
            raise InputError(f"{root}: folders more than {MAX_DEPTH} deep ({at / kept[0]}); give a shallower folder")
        subfolders[:] = kept
        files += [p for p in (at / n for n in names) if _is_image(p)]
    return sorted(files, key=lambda p: (p.parent, p.name))


def _glob_base(pattern: str) -> Path:
    """The leading folders of a glob pattern, before its first wildcard."""
    parts = Path(pattern).parts
    fixed = parts[:next((i for i, p in enumerate(parts) if globbing.has_magic(p)), len(parts))]
    return Path(*fixed) if fixed else Path(".")


def _matches(parts: tuple[str, ...], pattern: tuple[str, ...]) -> bool:
    """Does a path (its ``parts``) match a glob's ``pattern`` parts, ``**`` standing for any folders, as
    :func:`glob.glob` matches (a wildcard never matches a hidden name)?"""
    if not pattern:
        return not parts
    if pattern[0] == "**":
        return _matches(parts, pattern[1:]) or bool(parts) and not parts[0].startswith(".") and _matches(
            parts[1:], pattern)
    return bool(parts) and (not parts[0].startswith(".") or pattern[0].startswith(".")) and fnmatch.fnmatchcase(
        parts[0], pattern[0]) and _matches(parts[1:], pattern[1:])


def _glob(pattern: str, skipped: _Skipped) -> list[Path]:
    """The images a glob pattern matches, but those in skipped folders; a recursive one (``**``) walks its
    base as :func:`walk_images` does (each real folder once), so that links cannot make it loop."""
    if "**" not in pattern:
        return sorted(Path(p) for p in globbing.glob(pattern)
                      if Path(p).suffix.lower() in IMAGE_SUFFIXES and not skipped.file(Path(p)))
    base = _glob_base(pattern)
    rest = Path(pattern).parts[len(base.parts):]
    found = walk_images(base, skipped.folder) if base.is_dir() else []
    return sorted(p for p in found if _matches(p.relative_to(base).parts, rest))


class ImageFiles:
    """The images of an image file, a folder (recursive) or a glob pattern, sorted, every ``stride``-th
    of them up to ``max_frames``.

    ``root`` is the folder their names are relative to; ``names`` the output name of each
    (its path below ``root`` without the suffix).  Left out: the folders ``exclude`` names (a run's
    own output folder and horizon masks, when they sit inside the source) and every folder below
    the source's that holds a wasr outputs manifest (an earlier run's outputs).  A folder without
    images is an :class:`InputError`, a pattern that matches none a :class:`FileNotFoundError`.
    """

    live, fps = False, None

    def __init__(self, source, frame_times: dict[str, float] | None = None, stride: int = 1,
                 max_frames: int | None = None, exclude=(), first: int = 0):
        self.selection = Selection(stride, max_frames, first)
        path = Path(source)
        if path.is_dir():
            files = walk_images(path, _Skipped(path, exclude).folder)  # a folder: a sequence
            if not files:
                raise InputError(f"{path}: no images ({', '.join(IMAGE_SUFFIXES)}) in this folder or below it")
            self.root = path
        elif path.is_file():
            self.root, files = path.parent, [path]
        else:
            files = _glob(str(source), _Skipped(_glob_base(str(source)), exclude))
            if not files:
                raise FileNotFoundError(f"{source}: no such image, folder or matching files")
            self.root = Path(os.path.commonpath([str(f.parent) for f in files]))
        self.files = list(self.selection.apply(files))
        self.indices = list(self.selection.apply(range(len(files))))
        self.names = [file.relative_to(self.root).with_suffix("").as_posix() for file in self.files]
        self.source, self.frame_times = str(source), frame_times or {}
        if frame_times == NAME_TIMES:  # every name a number of seconds, checked before any work
            for name in self.names:
                frame_time(name, NAME_TIMES)
        elif missing := [n for n in self.names if frame_times and n not in frame_times]:
            raise InputError(f"{source}: the frame-times file has no row for {len(missing)} of the {len(self.names)} "
                             f"frames (first: {', '.join(missing[:3])}); name each frame by its path below the "
                             "source, with or without its suffix")

    def __len__(self) -> int:
        return len(self.files)

    def read(self, position: int) -> Frame:
        """The ``position``-th kept image as a frame (its index counts every image of the source)."""
        file, name = self.files[position], self.names[position]
        folder = Path(name).parent.as_posix()
        return Frame(name, self.indices[position], frame_time(name, self.frame_times),
                     sequence="" if folder == "." else folder, read=lambda: read_image(file), files=(file,))

    def __iter__(self) -> Iterator[Frame]:
        for position in range(len(self)):
            yield self.read(position)


def open_frames(source, frame_times: dict[str, float] | None = None, stride: int = 1,
                max_frames: int | None = None, exclude=()) -> Capture | ImageFiles:
    """The frames ``source`` names (see the module notes), every ``stride``-th up to ``max_frames``;
    images in the folders ``exclude`` names (or in an earlier run's outputs) are left out."""
    if source_kind(source) == "images":
        return ImageFiles(source, frame_times, stride, max_frames, exclude)
    return Capture(source, frame_times, stride, max_frames)
