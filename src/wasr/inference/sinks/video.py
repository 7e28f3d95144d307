"""``<name>_overlay.mp4``: the overlays as H.264 (:mod:`wasr.videoio`), a file's at its frame rate over the
stride, a live source's at the pace its frames came."""

from __future__ import annotations

from ...videoio import H264Writer
from ...viz import detection_overlay
from .base import Target, register_sink
from .files import frame_caption


@register_sink("overlay_video")
class OverlayVideo:
    def __init__(self, target: Target):
        self.path = target.out / f"{target.name}_overlay.mp4"
        self._video = H264Writer(self.path, target.fps)

    def done(self, frame) -> bool:
        return self.path.is_file()

    def begin(self, kept) -> None:
        pass

    def write(self, frame, detection) -> None:
        overlay = detection_overlay(frame.image, detection.labels, detection.scene, caption=frame_caption(frame))
        self._video.write(overlay, frame.time if frame.live else None)

    def commit(self) -> None:
        self._video.close()

    def abort(self) -> None:
        self._video.abort()
