"""A video file, a camera or a stream (:class:`~wasr.data.frames.Capture`).  A video is resumed whole (a
rerun skips it when an earlier run did it whole, and redoes it whole otherwise); a camera or a
stream is live: never resumed, it runs until it ends or the run is stopped."""

from __future__ import annotations

from ...data.frames import Capture, source_kind
from ...data.rosbag import is_bag
from ...imageio import ImageError
from ..horizons import require_horizons
from ..runs import selection
from ..loop import FrameSource
from .base import register_source


@register_source
class CaptureSource(FrameSource):
    palette = None

    @staticmethod
    def claims(spec) -> bool:
        return spec.layout == "tree" and not is_bag(spec.source) and source_kind(spec.source) != "images"

    def __init__(self, spec, card):
        horizon = require_horizons(card, spec.horizons, video=True)
        self.capture = Capture(spec.source, spec.frame_times, spec.selection.stride, spec.selection.max_frames)
        self.selection, self.live, self.name = spec.selection, self.capture.live, self.capture.name
        self.resume = "never" if self.live else "whole"
        self.horizons = spec.horizons if spec.horizons and spec.horizons.wanted(card) else None
        self.fps = self.capture.fps / spec.selection.stride if self.capture.fps and not self.live else None
        self.total = spec.selection.count(len(self.capture)) if len(self.capture) else None
        self.origin = self.capture.source
        self.settings = {"palette": spec.palette, "overlay": spec.overlay, "masks": spec.masks, "horizon": horizon,
                         **selection(spec.selection, spec.frame_times)}
        self.outputs = ["detections"] + (["masks"] if spec.masks else []) + (["overlay_video"] if spec.overlay else [])

    def __iter__(self):
        for frame in self.capture:
            yield frame.with_inputs(self.horizons.inputs) if self.horizons else frame

    def finish(self, run) -> None:
        """Refuse a source that gave no frame; report a video that ended before the frames its container
        announces, and a live source that stopped delivering frames."""
        read = run.written + len(run.failed)
        if run.interrupted:
            return
        if not run.written:
            raise ImageError(f"{self.capture.source}: no frame could be read" + (f": {run.failed[0]}" if run.failed
                                                                                 else ""))
        if self.live and self.capture.ended:
            what = "camera" if self.capture.kind == "camera" else "stream"
            run.failed.append(f"{self.capture.source}: the {what} stopped delivering frames after {read} (closed, or "
                              "no frame within the read timeout); the outputs hold the frames that were read")
        elif self.total and read < self.total:
            run.failed.append(f"{self.capture.source}: read {read} of the {self.total} frames its container "
                              "announces (a truncated or damaged file?); the outputs hold the frames that were read")

    def close(self) -> None:
        self.capture.close()
