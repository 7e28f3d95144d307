"""``<bag>.wasr.mcap``: for each image message, with its header (stamp and frame id) and logged at its stamp,

- ``/wasr/labels``: ``sensor_msgs/Image`` mono8, the card's class ids;
- ``/wasr/overlay``: ``sensor_msgs/CompressedImage`` jpeg, the overlay of ``wasr predict --overlay``;
- ``/wasr/obstacles``: ``vision_msgs/Detection2DArray`` (:func:`wasr.data.ros_messages.detections_message`);
- ``/wasr/water_edge``: ``geometry_msgs/PolygonStamped`` in pixels
  (:func:`wasr.data.ros_messages.water_edge_message`).

Written under a temporary name, renamed at commit."""

from __future__ import annotations

from collections.abc import Iterator

from ...data import ros_messages as ros
from ...data.rosbag import BagWriter
from ...viz import detection_overlay
from ..loop import Sink
from .base import Target, register_sink

TOPICS = {"labels": "/wasr/labels", "overlay": "/wasr/overlay", "obstacles": "/wasr/obstacles",
          "water_edge": "/wasr/water_edge"}


def result_messages(frame, detection, frame_id: str | None = None,
                    edge_tolerance: float = 0.0) -> Iterator[tuple[str, str, dict]]:
    """(name, message type, message) of labels, obstacles, water_edge and overlay, each made when asked for (the
    labels first: a live sink sends them before the overlay is drawn), for a frame with a ``stamp`` and a
    ``frame_id`` in its record, with its header (``frame_id``: another frame's name instead); the water edge
    simplified to ``edge_tolerance`` pixels."""
    header = ros.header(frame.record["stamp"], frame_id or frame.record["frame_id"])
    yield "labels", ros.IMAGE, ros.image_message(detection.labels, header, "mono8")
    scene = detection.scene.to_dict(edge_tolerance)
    yield "obstacles", ros.DETECTIONS, ros.detections_message(scene, header)
    yield "water_edge", ros.POLYGON, ros.water_edge_message(scene, header)
    overlay = detection_overlay(frame.image, detection.labels, detection.scene)
    yield "overlay", ros.COMPRESSED, ros.compressed_message(overlay, header)


@register_sink("bag")
class OutputBag(Sink):
    def __init__(self, target: Target):
        self.path, self.edge_tolerance, self._writer = target.out / target.name, target.edge_tolerance, None

    def done(self, frame) -> bool:
        return self.path.is_file()

    def begin(self, kept) -> None:
        self._writer = BagWriter(self.path).__enter__()

    def write(self, frame, detection) -> None:
        for name, msgtype, message in result_messages(frame, detection, edge_tolerance=self.edge_tolerance):
            self._writer.write(TOPICS[name], msgtype, message, frame.record["stamp"])

    def commit(self) -> None:
        self._writer.close()

    def abort(self) -> None:
        if self._writer is not None:
            self._writer.close(keep=False)
