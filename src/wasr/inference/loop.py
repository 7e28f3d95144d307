"""The one prediction loop: frames from a :class:`FrameSource`, detected, handed to each :class:`Sink`.

Every source (images, videos, cameras, streams, bags, MODS) and every output (masks, overlays,
detections.jsonl, the overlay video, the output bag) meets here, and nowhere else:

- a frame that cannot be read or detected is recorded in ``failed`` (named) and the run goes on;
  a temporal model's memory starts afresh after it, and at each sequence's first frame
  (the Detector resets when a frame's ``sequence`` differs from the previous one's);
- a source whose runs resume frame by frame (``resume == "frames"``: images, MODS) skips every
  frame that each sink holds already, written from its inputs as they are now; for a temporal
  model the ``context`` frames before a frame to write are run again (not written) to refill its
  memory, so that a resumed run writes what one run would;
- SIGINT or SIGTERM (:class:`StopOnSignal`) ends the run after the frame in hand; the sinks then
  commit what was done;
- any other error aborts every sink: nothing half-written replaces an earlier output.

This module knows no source or sink: they come as objects that follow the two protocols.
"""

from __future__ import annotations

import signal
import threading
import time
from collections.abc import Callable, Iterator
from typing import Protocol

from ..data.frames import Frame
from ..errors import InputError
from ..postprocess import MIN_AREA
from .runs import PredictRun


class FrameSource(Protocol):
    """Frames in their source's order, with what the model needs beside each image (``Frame.inputs``).

    ``resume``: how a rerun with the same settings continues: ``"frames"`` (frame by frame),
    ``"whole"`` (skipped when done whole, redone whole otherwise) or ``"never"`` (a live source);
    ``total``: the frames it will give (None: unknown, a live source).  A class that subclasses it
    inherits the no-op ``finish`` and ``close``."""

    resume: str
    total: int | None

    def __iter__(self) -> Iterator[Frame]: ...

    def finish(self, run: PredictRun) -> None:
        """After the last frame: raise when nothing could be read; report in ``run.failed`` what it
        knows went wrong (a video shorter than its container says)."""

    def close(self) -> None:
        """Let go of what it holds open (idempotent)."""


class Sink(Protocol):
    """One kind of output.  ``done(frame)``: it holds this frame's output, written from the frame's
    inputs as they are now (``done(None)``: the whole run's output is there); ``begin(kept)``: the
    frames of an earlier run whose outputs stay; ``commit()`` makes what was written final (under
    its own names), ``abort()`` drops it.  A subclass inherits the no-op ``begin`` and ``abort``."""

    def done(self, frame: Frame | None) -> bool: ...

    def begin(self, kept: list[Frame]) -> None:
        """Before the first frame."""

    def write(self, frame: Frame, detection) -> None: ...

    def commit(self) -> None: ...

    def abort(self) -> None:
        """After an error: drop what was written."""


class StopOnSignal:
    """Within it, SIGINT and SIGTERM set ``requested`` instead of stopping the process (a second one
    raises :class:`KeyboardInterrupt`); outside the main thread it does nothing but hold the flag."""

    SIGNALS = (signal.SIGINT, signal.SIGTERM)

    def __init__(self):
        self.requested = False
        self._previous = {}

    def _handle(self, number, frame) -> None:
        if self.requested:
            raise KeyboardInterrupt
        self.requested = True

    def __enter__(self) -> StopOnSignal:
        if threading.current_thread() is threading.main_thread():
            self._previous = {s: signal.signal(s, self._handle) for s in self.SIGNALS}
        return self

    def __exit__(self, *exc) -> None:
        for number, handler in self._previous.items():
            signal.signal(number, handler)
        self._previous = {}


def refill(todo: list[bool], context: int) -> list[bool]:
    """The frames that go through the network: those to write and, for a temporal model, the
    ``context`` frames before each (they refill the memory a resumed run starts without)."""
    return [any(todo[i:i + context + 1]) for i in range(len(todo))]


def run(detector, source: FrameSource, sinks: list[Sink], stop: StopOnSignal | None = None,
        progress: Callable[[int, int | None], None] | None = None, min_area: float = MIN_AREA) -> PredictRun:
    """Detect every frame of ``source`` (obstacle boxes of ``min_area`` pixels or more) and write it to every
    sink (see the module notes)."""
    stop = stop or StopOnSignal()
    frames, todo = source, None
    if source.resume == "frames":
        frames = list(source)
        todo = [not all(sink.done(frame) for sink in sinks) for frame in frames]
    kept = [frame for frame, redo in zip(frames, todo) if not redo] if todo is not None else []
    for sink in sinks:
        sink.begin(kept)
    needed = refill(todo, detector.config.context) if todo is not None else None
    result = PredictRun(started=time.perf_counter())
    detector.reset()  # what an earlier call saw is no context of these frames
    try:
        for count, frame in enumerate(frames, start=1):
            if needed is not None and not needed[count - 1]:
                result.skipped += 1
                detector.reset()
            else:
                try:
                    detection = detector.detect(frame.image, sequence=frame.sequence, min_area=min_area, **frame.inputs)
                except (InputError, FileNotFoundError) as e:
                    result.fail(f"{frame.where}: {e}" if frame.where else str(e))
                    detector.reset()
                else:
                    if todo is None or todo[count - 1]:
                        for sink in sinks:
                            sink.write(frame, detection)
                        result.wrote()
                    else:  # run only to refill a temporal model's memory
                        result.skipped += 1
            if progress:
                progress(count, source.total)
            if stop.requested and (source.total is None or count < source.total):
                result.interrupted = True
                break
        result.finished = time.perf_counter()
        source.finish(result)
    except BaseException:
        for sink in sinks:
            sink.abort()
        raise
    finally:
        source.close()
    for sink in sinks:
        sink.commit()
    return result
