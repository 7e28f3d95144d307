"""A file per frame below ``--out``: its mask (``masks``: ``<path>.png`` in the run's palette) and its
overlay (``overlays``: ``overlays/<path>.jpg``), ``<path>`` being the frame's (its name below the
source, or ``<video>/<index>``)."""

from __future__ import annotations

import os
from datetime import datetime, timezone

from ...imageio import write_image
from ...viz import colorize, detection_overlay
from ..loop import Sink
from .base import Target, register_sink


def frame_caption(frame) -> str:
    """What an overlay says about its frame: the index and the time (a live frame's as UTC)."""
    if frame.time is None:
        when = ""
    elif frame.live:
        when = datetime.fromtimestamp(frame.time, timezone.utc).strftime("  %Y-%m-%d %H:%M:%S.%f")[:-3] + " UTC"
    else:
        when = f"  {frame.time:.2f} s"
    return f"frame {frame.index}{when}"


class FrameFiles(Sink):
    """One picture per frame, ``folder/<frame path><suffix>`` below ``--out``; done when it was written
    after each of the frame's input files last changed (a frame replaced in place is redone)."""

    folder, suffix = "", ".png"

    def __init__(self, target: Target):
        self.target, self._staged = target, []

    def render(self, frame, detection):
        raise NotImplementedError

    def path(self, frame):
        return self.target.out / self.folder / f"{frame.path}{self.suffix}"

    def done(self, frame) -> bool:
        if frame is None:
            return True
        try:
            written = self.path(frame).stat().st_mtime_ns
            return all(p.stat().st_mtime_ns <= written for p in frame.files)
        except OSError:
            return False


    def write(self, frame, detection) -> None:
        path = self.path(frame)
        if self.target.staged:
            self._staged.append(path)
            path = self.target.temporary(path)
        write_image(path, self.render(frame, detection))

    def commit(self) -> None:
        """A staged run's pictures replace the earlier run's of the same source, all of those its manifest lists."""
        if not self.target.staged:
            return
        folder = self.target.out / self.folder / self.target.name
        for earlier in folder.glob(f"*{self.suffix}") if folder.is_dir() else []:
            if self.target.folder.owns(earlier):
                earlier.unlink()
        for path in self._staged:
            os.replace(self.target.temporary(path), path)

    def abort(self) -> None:
        for path in self._staged:
            self.target.temporary(path).unlink(missing_ok=True)


@register_sink("masks")
class Masks(FrameFiles):
    """The card's class ids (palette ``labels``), or the classes in a benchmark palette."""

    def render(self, frame, detection):
        labels, palette = detection.labels, self.target.palette
        return labels if palette == "labels" else colorize(labels, self.target.card.colours(palette))


@register_sink("overlays")
class Overlays(FrameFiles):
    """Water tinted, the edge pink, boxes yellow, with a legend and the frame's index and time."""

    folder, suffix = "overlays", ".jpg"

    def render(self, frame, detection):
        return detection_overlay(frame.image, detection.labels, detection.scene, caption=frame_caption(frame))
