"""A Foxglove live view (``foxglove-sdk``'s WebSocket server): open ``ws://HOST:PORT`` in Foxglove
(Open connection -> Foxglove WebSocket) and add an Image panel on ``/wasr/image`` or ``/wasr/overlay`` with
the annotations ``/wasr/obstacles`` and ``/wasr/water_edge`` ticked.  Each message is logged at its
frame's stamp:

- ``/wasr/image``: ``foxglove.CompressedImage`` jpeg, the input; ``/wasr/overlay``: the overlay;
- ``/wasr/obstacles``: ``foxglove.ImageAnnotations``, a box (line loop) per obstacle with its range when known;
- ``/wasr/water_edge``: ``foxglove.ImageAnnotations``, the water edge as a line strip.

A frame without a stamp (an image, a video's frame) is logged at its time in the source (or, with none,
when it is shown), its annotations in the frame ``camera``.  Bound to 127.0.0.1 unless another host is given;
not in the registry of outputs on disk: ``wasr ros2 --foxglove`` and ``wasr predict --foxglove`` open it."""

from __future__ import annotations

import time

from ...errors import InputError, MissingPackage
from ..loop import Sink

YELLOW, PINK = {"r": 1.0, "g": 0.85, "b": 0.0, "a": 1.0}, {"r": 1.0, "g": 0.2, "b": 0.6, "a": 1.0}  # as the overlay


def address(text: str) -> tuple[str, int]:
    """'[HOST:]PORT' -> (host, port); the host 127.0.0.1 when not given; port 0: any free one."""
    host, _, port = text.rpartition(":")
    if not port.isdigit() or int(port) > 65535 or (host.startswith("[") != host.endswith("]")):
        raise InputError(f"--foxglove {text!r}: give [HOST:]PORT, e.g. 8765 or 0.0.0.0:8765")
    return host.strip("[]") or "127.0.0.1", int(port)


def _jpeg(rgb) -> bytes:
    import cv2

    ok, data = cv2.imencode(".jpg", cv2.cvtColor(rgb, cv2.COLOR_RGB2BGR), [cv2.IMWRITE_JPEG_QUALITY, 85])
    return data.tobytes()


class Foxglove(Sink):
    """Serves each frame's image, overlay, obstacles and water edge on ``host:port`` (:attr:`port`: the one bound)."""

    def __init__(self, host: str, port: int, edge_tolerance: float = 0.0):
        self.edge_tolerance = edge_tolerance
        try:
            import foxglove
            from foxglove.channels import CompressedImageChannel, ImageAnnotationsChannel
        except ImportError:
            raise MissingPackage("--foxglove needs foxglove-sdk; install the ros extra: pip install 'wasr[ros]'") \
                from None
        self._context = foxglove.Context()
        try:
            self._server = foxglove.start_server(name="wasr", host=host, port=port, context=self._context)
        except RuntimeError as e:  # the port is taken, the host is not this machine's
            raise InputError(f"--foxglove {host}:{port}: cannot serve there ({e})") from None
        self.port = self._server.port
        self._images = {name: CompressedImageChannel(f"/wasr/{name}", context=self._context)
                        for name in ("image", "overlay")}
        self._annotations = {name: ImageAnnotationsChannel(f"/wasr/{name}", context=self._context)
                             for name in ("obstacles", "water_edge")}

    def done(self, frame) -> bool:
        return False

    def write(self, frame, detection) -> None:
        from foxglove.messages import (Color, CompressedImage, ImageAnnotations, Point2, PointsAnnotation,
                                       PointsAnnotationType, TextAnnotation, Timestamp)

        from ...viz import detection_overlay

        stamp = frame.record.get("stamp", time.time_ns() if frame.time is None else round(frame.time * 1e9))
        when = Timestamp(sec=stamp // 1_000_000_000, nsec=stamp % 1_000_000_000)
        frame_id, scene = frame.record.get("frame_id", "camera"), detection.scene.to_dict(self.edge_tolerance)
        pictures = {"image": frame.image, "overlay": detection_overlay(frame.image, detection.labels, detection.scene)}
        for name, rgb in pictures.items():
            self._images[name].log(CompressedImage(timestamp=when, frame_id=frame_id, data=_jpeg(rgb), format="jpeg"),
                                   log_time=stamp)
        boxes, texts = [], []
        for obstacle in scene.get("obstacles", []):
            x, y, w, h = (float(v) for v in obstacle["bbox"])
            boxes.append(PointsAnnotation(timestamp=when, type=PointsAnnotationType.LineLoop, thickness=2,
                                          outline_color=Color(**YELLOW),
                                          points=[Point2(x=x, y=y), Point2(x=x + w, y=y), Point2(x=x + w, y=y + h),
                                                  Point2(x=x, y=y + h)]))
            if obstacle.get("range_m") is not None:
                texts.append(TextAnnotation(timestamp=when, position=Point2(x=x, y=y), font_size=12,
                                            text=f"{obstacle['range_m']:.0f} m", text_color=Color(**YELLOW),
                                            background_color=Color(r=0.0, g=0.0, b=0.0, a=0.6)))
        self._annotations["obstacles"].log(ImageAnnotations(timestamp=when, points=boxes, texts=texts), log_time=stamp)
        edge = PointsAnnotation(timestamp=when, type=PointsAnnotationType.LineStrip, thickness=2,
                                outline_color=Color(**PINK),
                                points=[Point2(x=float(x), y=float(y)) for x, y in scene.get("water_edge", [])])
        self._annotations["water_edge"].log(ImageAnnotations(timestamp=when, points=[edge]), log_time=stamp)

    def commit(self) -> None:
        self._server.stop()

    def abort(self) -> None:
        self._server.stop()
