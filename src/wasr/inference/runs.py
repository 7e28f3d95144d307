"""What every prediction run shares: its tally, and the settings that name its outputs."""

from __future__ import annotations

import hashlib
import json
import time
from dataclasses import dataclass, field
from pathlib import Path

from .. import __version__
from ..data.frames import is_url, source_kind


KEPT_FAILURES = 1000  # failed frames a run names; the rest are counted


@dataclass
class PredictRun:
    """What a run did, and when (``time.perf_counter()`` values): ``first_out`` when the first frame's
    outputs were written, ``started``/``finished`` the frame loop's ends."""

    written: int = 0
    skipped: int = 0
    failed: list[str] = field(default_factory=list)  # the first KEPT_FAILURES frames that failed, by name
    failures: int = 0  # every frame that failed (a live run of days may fail more than it keeps)
    interrupted: bool = False  # stopped by a signal before the source ended
    first_out: float | None = None
    started: float = 0.0
    finished: float = 0.0

    def fail(self, problem: str) -> None:
        """A frame that could not be read or detected: counted, and named while fewer than KEPT_FAILURES are."""
        self.failures += 1
        if len(self.failed) < KEPT_FAILURES:
            self.failed.append(problem)

    def wrote(self) -> None:
        self.written += 1
        if self.first_out is None:
            self.first_out = time.perf_counter()

    @property
    def frames_per_s(self) -> float | None:
        """Frames written per second of the frame loop."""
        seconds = self.finished - self.started
        return self.written / seconds if self.written and seconds > 0 else None

    def summary(self, out, backend: str, age: float, resume: str) -> tuple[list[str], list[str], int]:
        """What ``wasr predict`` says at the end: (lines, problems, exit status); ``age``: seconds since the
        process started, ``resume``: the source's rule (``whole``: a rerun redoes it whole)."""
        lines = [f"wrote {self.written} frames to {out} (backend {backend})"
                 + (f", skipped {self.skipped} already done" if self.skipped else "")]
        rate = f"{self.frames_per_s:.2f} frames/s" if self.frames_per_s else "no frame predicted"
        startup = (f"start-up {age - (time.perf_counter() - self.first_out):.2f} s (to the first frame out), "
                   if self.first_out else "")
        lines.append(f"{startup}{rate}, wall {age:.2f} s")
        problems = [f"failed: {problem}" for problem in self.failed]
        if self.failures > len(self.failed):
            problems.append(f"failed: {self.failures - len(self.failed)} more frames (only the first "
                            f"{len(self.failed)} are named)")
        if self.interrupted and resume != "never":
            rerun = "a rerun redoes it whole" if resume == "whole" else "a rerun continues with the frames not done"
            problems.append(f"interrupted: the outputs hold the {self.written} frames this run did; {rerun}")
            return lines, problems, 130
        return lines, problems, 1 if self.failed else 0


def describe(error: BaseException) -> str:
    """A run's error in a line (how a run of several names a source's failure): a user error's message, any
    other with its type."""
    from ..errors import InputError

    return str(error) if isinstance(error, (InputError, OSError)) else f"{type(error).__name__}: {error}"


_IMPORTED = time.perf_counter()


def process_age() -> float:
    """Seconds since this process started (Linux: from /proc; elsewhere since this module was imported)."""
    import os

    try:
        ticks = int(open("/proc/self/stat").read().rpartition(")")[2].split()[19])
        return float(open("/proc/uptime").read().split()[0]) - ticks / os.sysconf("SC_CLK_TCK")
    except (OSError, ValueError, IndexError):
        return time.perf_counter() - _IMPORTED


def run_settings(detector, source, **outputs) -> dict:
    """Everything that changes a prediction run's files: the model, weights, size, precision, source and
    ``outputs`` (a file or folder by its absolute path, a camera or URL as given; a single file, such as
    a video or a bag, also by its size and time of change, so that a rerun on a file replaced under the
    same name is refused rather than resumed on stale outputs)."""
    where = str(source) if source_kind(source) == "camera" or is_url(source) else str(Path(source).resolve())
    settings = {"wasr": __version__, "model": detector.config.name, "weights": detector.weights_digest,
                "size": list(detector.size), "precision": detector.precision, "source": where}
    if Path(where).is_file():
        stat = Path(where).stat()
        settings["source_file"] = {"bytes": stat.st_size, "modified_ns": stat.st_mtime_ns}
    return {**settings, **outputs}


def selection(chosen, frame_times: dict | None = None) -> dict:
    """The settings of a run's frame selection (a :class:`~wasr.data.frames.Selection`) and frame times
    (by digest): only what differs from every frame, untimed."""
    kept = chosen.settings()
    if isinstance(frame_times, str):  # NAME_TIMES: the names are the times
        kept["frame_times"] = frame_times
    elif frame_times:
        kept["frame_times"] = hashlib.sha256(json.dumps(sorted(frame_times.items())).encode()).hexdigest()
    return kept
