"""Progress of the long commands, one helper for all: a rich bar when stderr is a terminal, else a
line on stderr every ``$WASR_PROGRESS_SECONDS`` seconds (:data:`DEFAULT_SECONDS` unless set), for
systemd units, log files and CI."""

from __future__ import annotations

import math
import os
import sys
import time
from contextlib import contextmanager

from ..errors import InputError

VARIABLE = "WASR_PROGRESS_SECONDS"
DEFAULT_SECONDS = 30.0


def interval() -> float:
    """Seconds between two progress lines: ``$WASR_PROGRESS_SECONDS``, else :data:`DEFAULT_SECONDS`."""
    text = os.environ.get(VARIABLE, "").strip()
    if not text:
        return DEFAULT_SECONDS
    try:
        seconds = float(text)
    except ValueError:
        seconds = math.nan
    if not seconds > 0 or math.isinf(seconds):
        raise InputError(f"{VARIABLE}={text!r}: give the seconds between progress lines as a positive number, e.g. 30")
    return seconds


def duration(seconds: float) -> str:
    """``seconds`` as 42s, 3m05s or 2h07m."""
    seconds = int(round(seconds))
    if seconds < 60:
        return f"{seconds}s"
    if seconds < 3600:
        return f"{seconds // 60}m{seconds % 60:02d}s"
    return f"{seconds // 3600}h{seconds % 3600 // 60:02d}m"


class ProgressLines:
    """The ``progress(done, total[, frames_per_s])`` callback that writes ``description: done/total unit, rate, ETA`` to
    ``stream`` at most once every ``every`` seconds, and a last line from :meth:`finish`.  The rate is
    measured from the first call (so that a start-up, or the steps a resumed run had done, do not count);
    ``total`` None: no ETA; a ``done`` below the last one starts a new pass, measured afresh."""

    def __init__(self, description: str, unit: str = "frames", every: float = DEFAULT_SECONDS, stream=None,
                 clock=time.monotonic):
        self.description, self.unit, self.every, self.clock = description, unit, every, clock
        self.stream = stream or sys.stderr
        self.started = self.written = clock()
        self.done, self.total, self.base = 0, None, None  # base: (done, time) at the pass's first call
        self.frames_per_s = None

    def __call__(self, done: int, total: int | None, frames_per_s: float | None = None) -> None:
        """``frames_per_s``: the frames' rate, when the unit is another (sources)."""
        now = self.clock()
        self.frames_per_s = frames_per_s
        if self.base is None or done < self.done:
            self.base = (done, now)
        self.done, self.total = done, total
        if now - self.written >= self.every:
            self.written = now
            self._write(now)

    def rate(self, now: float) -> float | None:
        """Units per second since the pass's first call; None before there is a second."""
        if self.base is None or now <= self.base[1] or self.done == self.base[0]:
            return None
        return (self.done - self.base[0]) / (now - self.base[1])

    def _write(self, now: float) -> None:
        rate = self.rate(now)
        text = f"{self.description}: {self.done}{f'/{self.total}' if self.total else ''} {self.unit}"
        if rate:
            text += f", {rate:.2f} {self.unit}/s"
            if self.total:
                text += f", ETA {duration(max(self.total - self.done, 0) / rate)}"
        if self.frames_per_s:
            text += f", {self.frames_per_s:.2f} frames/s"
        print(f"{text}, {duration(now - self.started)} elapsed", file=self.stream, flush=True)

    def finish(self) -> None:
        """The last line: what was done, in how long."""
        now = self.clock()
        rate = self.rate(now)
        print(f"{self.description}: done, {self.done} {self.unit} in {duration(now - self.started)}"
              + (f" ({rate:.2f} {self.unit}/s)" if rate else ""), file=self.stream, flush=True)


def on_terminal() -> bool:
    """Whether stderr is a terminal (then progress is a bar, else lines)."""
    return sys.stderr.isatty()


@contextmanager
def progress_bar(description: str, unit: str = "frames"):
    """Yields the ``progress(done, total[, frames_per_s])`` callback the library calls: a transient rich bar on a terminal,
    else :class:`ProgressLines` every :func:`interval` seconds."""
    if not on_terminal():
        lines = ProgressLines(description, unit, interval())
        yield lines
        lines.finish()
        return
    from rich.console import Console
    from rich.progress import Progress

    with Progress(console=Console(stderr=True), transient=True) as bar:
        task = bar.add_task(description, total=None)

        def progress(done, total, frames_per_s=None):
            note = f" ({frames_per_s:.1f} frames/s)" if frames_per_s else ""
            bar.update(task, completed=done, total=total or None, description=description + note)

        yield progress
