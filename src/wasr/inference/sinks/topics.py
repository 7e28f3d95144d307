"""Live ROS 2 topics under a namespace (``/wasr`` by default), each message with its input image's header
(stamp; frame id, or the one given), reliable keep last 1 (:data:`wasr.data.dds.LATEST`):

- ``<ns>/labels``: ``sensor_msgs/Image`` mono8 at the input's size, the card's class ids;
- ``<ns>/overlay/compressed``: ``sensor_msgs/CompressedImage`` jpeg, the overlay;
- ``<ns>/obstacles``: ``vision_msgs/Detection2DArray``; ``<ns>/water_edge``: ``geometry_msgs/PolygonStamped``
  (as in the bags ``wasr predict`` writes, :func:`.bag.result_messages`).

:class:`Publish` publishes them on a :class:`~wasr.data.dds.Participant`, :class:`Record` writes them to
an MCAP bag (beside the inputs the source records there).  Neither is in the ``wasr predict`` registry:
the ROS 2 node (:mod:`wasr.inference.ros2`) opens them."""

from __future__ import annotations

import time

from ..loop import Sink
from .bag import result_messages


def topics(namespace: str) -> dict[str, str]:
    """{labels, overlay, obstacles, water_edge: their topic under ``namespace``}."""
    base = "/" + namespace.strip("/")
    return {"labels": f"{base}/labels", "overlay": f"{base}/overlay/compressed", "obstacles": f"{base}/obstacles",
            "water_edge": f"{base}/water_edge"}


class Publish(Sink):
    """Publishes each frame's results; ``counts`` (:class:`~wasr.inference.sources.topics.Counts`) get
    the frame and its latency from ``arrived(frame)`` (``time.monotonic()`` of its image's arrival)."""

    def __init__(self, participant, namespace: str, frame_id: str | None, counts, arrived, edge_tolerance: float = 0.0):
        from ...data import ros_messages as ros

        self.topics, self.frame_id, self.counts, self.arrived = topics(namespace), frame_id, counts, arrived
        self.edge_tolerance = edge_tolerance
        kinds = {"labels": ros.IMAGE, "overlay": ros.COMPRESSED, "obstacles": ros.DETECTIONS, "water_edge": ros.POLYGON}
        self._publish = {name: participant.writer(topic, kinds[name]) for name, topic in self.topics.items()}

    def done(self, frame) -> bool:
        return False

    def write(self, frame, detection) -> None:
        for name, _, message in result_messages(frame, detection, self.frame_id, self.edge_tolerance):
            self._publish[name](message)
        self.counts.published += 1
        self.counts.latencies.append(time.monotonic() - self.arrived(frame))

    def commit(self) -> None:
        pass


class Record(Sink):
    """Writes each frame's results to ``bag`` (a :class:`~wasr.data.rosbag.BagWriter` open already) at its
    stamp; commit finishes the bag, abort drops it."""

    def __init__(self, bag, namespace: str, frame_id: str | None, edge_tolerance: float = 0.0):
        self.bag, self.topics, self.frame_id, self.edge_tolerance = bag, topics(namespace), frame_id, edge_tolerance

    def done(self, frame) -> bool:
        return False

    def write(self, frame, detection) -> None:
        for name, msgtype, message in result_messages(frame, detection, self.frame_id, self.edge_tolerance):
            self.bag.write(self.topics[name], msgtype, message, frame.record["stamp"])

    def commit(self) -> None:
        self.bag.close()

    def abort(self) -> None:
        self.bag.close(keep=False)
