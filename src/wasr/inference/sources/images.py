"""Images: a file, a folder (recursive) or a glob (:class:`~wasr.data.frames.ImageFiles`); resumed frame by
frame, each frame's horizon from masks named as the frames (``--imu-dir``) or angles at its time."""

from __future__ import annotations

from ...data.frames import ImageFiles, source_kind
from ...data.rosbag import is_bag
from ..horizons import require_horizons
from ..runs import selection
from ..loop import FrameSource
from .base import register_source


@register_source
class Images(FrameSource):
    resume, live, name, fps, palette = "frames", False, "", None, None

    @staticmethod
    def claims(spec) -> bool:
        return spec.layout == "tree" and not is_bag(spec.source) and source_kind(spec.source) == "images"

    def __init__(self, spec, card):
        horizon = require_horizons(card, spec.horizons)
        self.files = ImageFiles(spec.source, spec.frame_times, spec.selection.stride, spec.selection.max_frames,
                                exclude=spec.own_folders, first=spec.selection.first)
        self.horizons = spec.horizons if spec.horizons and spec.horizons.wanted(card) else None
        self.mask_dir = spec.horizons.imu_dir if self.horizons and card.imu else None
        self.origin, self.total = self.files.source, len(self.files)
        self.settings = {"palette": spec.palette, "overlay": spec.overlay, "horizon": horizon,
                         **selection(spec.selection, spec.frame_times)}
        # detections last: a frame's line in detections.jsonl means its mask and overlay are written
        self.outputs = ["masks"] + (["overlays"] if spec.overlay else []) + ["detections"]

    def __iter__(self):
        for position in range(self.total):
            frame = self.files.read(position)
            if self.horizons:
                frame.with_inputs(self.horizons.inputs, [self.mask_dir / f"{frame.name}.png"] if self.mask_dir else [])
            yield frame
