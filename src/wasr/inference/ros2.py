"""``wasr ros2``: a ROS 2 node on DDS (Cyclone DDS, no ROS needed), the one loop (:mod:`.loop`) over live topics.

Its source is :class:`~.sources.topics.TopicSource` (the newest image, IMU and CameraInfo matched by
stamp), its sinks :class:`~.sinks.topics.Publish` (``/<namespace>/labels``, ``overlay/compressed``,
``obstacles``, ``water_edge``) and, with ``record``, :class:`~.sinks.topics.Record` (an MCAP bag of the
inputs and outputs, finished on stop).  Once a second it publishes ``/diagnostics``
(``diagnostic_msgs/DiagnosticArray``): frames in, out, dropped, failed, malformed messages, latency
(p50 and max of the last second, from an image's arrival to its results' publication), the rates,
the backend; WARN while no image has come for ``silent_s`` (a silent camera is reported, not a crash).
SIGINT or SIGTERM ends it after the frame in hand.
"""

from __future__ import annotations

import logging
import re
import threading
import time
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from ..data import ros_messages as ros
from ..errors import InputError
from ..postprocess import EDGE_TOLERANCE, MIN_AREA
from . import loop
from .runs import PredictRun
from .sources.bag import BagOptions
from .sources.topics import PACINGS
from .spec import check_outputs

log = logging.getLogger(__name__)
_NAME = re.compile(r"[A-Za-z_][A-Za-z0-9_]*(/[A-Za-z_][A-Za-z0-9_]*)*")  # a ROS 2 name's tokens


@dataclass(frozen=True)
class NodeSpec:
    """A node: its input ``topics`` (:class:`~.sources.bag.BagOptions`; the image topic a ``.../compressed``
    one for CompressedImage), the output ``namespace``, the outputs' ``frame_id`` (None: the input's),
    ``record`` (an ``.mcap`` file), ``foxglove`` (``[HOST:]PORT`` of a live view, :mod:`.sinks.foxglove`),
    ``max_frames`` (None: until stopped), ``silent_s`` (no image for this long is reported), ``imu_wait_s``
    (how long a frame waits for the IMU sample after its stamp), ``edge_tolerance`` (the water edge simplified
    to this many pixels in every output; 0: a vertex per column), ``min_area`` (smaller obstacle boxes, in
    pixels, are dropped), ``pacing`` (``fresh``: wait for the next image rather than start on a stale one;
    ``newest``: take the newest at once; :mod:`.sources.topics`)."""

    topics: BagOptions = field(default_factory=lambda: BagOptions("/camera/image_raw"))
    namespace: str = "wasr"
    frame_id: str | None = None
    record: Path | None = None
    foxglove: str | None = None
    max_frames: int | None = None
    silent_s: float = 2.0
    imu_wait_s: float = 0.2
    edge_tolerance: float = EDGE_TOLERANCE
    min_area: float = MIN_AREA
    pacing: str = "fresh"

    def __post_init__(self):
        names = [("namespace", self.namespace)] + [(n, getattr(self.topics, n)) for n in (
            "image_topic", "imu_topic", "camera_info_topic")]
        for option, name in names:
            if name is not None and not _NAME.fullmatch(name.strip("/")):
                raise InputError(f"--{option.replace('_', '-')} {name!r}: not a ROS 2 name (letters, digits and _, "
                                 "parts separated by /, none starting with a digit)")
        if self.record is not None:
            object.__setattr__(self, "record", Path(self.record))
            if self.record.suffix.lower() != ".mcap":
                raise InputError(f"--record {self.record}: the recording is an MCAP bag; name it FILE.mcap")
        if self.max_frames is not None and self.max_frames < 1:
            raise InputError(f"--max-frames {self.max_frames}: give 1 or more")
        check_outputs(self.edge_tolerance, self.min_area, self.foxglove)
        if self.pacing not in PACINGS:
            raise InputError(f"--pacing {self.pacing!r}: choose {' or '.join(PACINGS)}")

    @classmethod
    def from_options(cls, image_topic="/camera/image_raw", camera_info_topic=None, imu_topic=None, calib=None,
                     imu_rotation="0,0,0,1", roll_offset=0.0, pitch_offset=0.0, max_gap=1.0, camera_height=None,
                     clock_offset=0.0, **fields) -> NodeSpec:
        """A spec from the command line's options (those of a bag's topics, :class:`~.sources.bag.BagOptions`)."""
        from ..geometry.imu import Offsets
        from .spec import parse_rotation

        return cls(BagOptions(image_topic, imu_topic, camera_info_topic, calib, parse_rotation(imu_rotation),
                              Offsets(roll_offset, pitch_offset), max_gap, camera_height, clock_offset), **fields)

    def check(self, card) -> None:
        """Refuse topics that do not give what the model (``card``) needs, before it is built."""
        from .sources.bag import check_topics

        check_topics(card, self.topics)


def _diagnostics(counts, previous: tuple[int, int], seconds: float, backend: str, model: str, silent_s: float,
                 topic: str) -> tuple[dict, tuple[int, int]]:
    """The DiagnosticArray of the last ``seconds`` (``previous``: frames in and out at its start)."""
    latencies, counts.latencies = counts.latencies, []
    idle = time.monotonic() - counts.last_image if counts.last_image is not None else None
    silent = idle is None or idle > silent_s
    text = (f"no image on {topic} for {idle:.1f} s" if idle is not None else f"no image on {topic} yet") if silent \
        else "running"
    values = {"frames in": counts.received, "frames out": counts.published, "frames dropped": counts.dropped,
              "frames failed": counts.handled - counts.published,
              "malformed messages": sum(counts.malformed.values()),
              "input rate (frames/s)": f"{(counts.received - previous[0]) / seconds:.2f}",
              "output rate (frames/s)": f"{(counts.published - previous[1]) / seconds:.2f}",
              "latency p50 (ms)": f"{np.median(latencies) * 1e3:.1f}" if latencies else "",
              "latency max (ms)": f"{max(latencies) * 1e3:.1f}" if latencies else "",
              "backend": backend, "model": model}
    header = ros.header(time.time_ns())
    return ros.diagnostics_message(header, "wasr: segmentation", 1 if silent else 0, text, values, model), (
        counts.received, counts.published)


class Node:
    """A live node: ``Node(detector, spec).run()`` until SIGINT/SIGTERM (or ``stop.requested``, or
    ``spec.max_frames``); :attr:`counts` what it saw (:class:`~.sources.topics.Counts`)."""

    def __init__(self, detector, spec: NodeSpec):
        from ..data.dds import Participant

        self.detector, self.spec = detector, spec
        self.participant = Participant()
        self.counts = self.foxglove = None  # the run's counts and live view, once it runs

    def run(self, stop: loop.StopOnSignal | None = None, progress=None) -> PredictRun:
        """Run the node; ``progress(handled, None)`` after each frame."""
        from ..data.rosbag import BagWriter
        from .sinks.foxglove import Foxglove, address
        from .sinks.topics import Publish, Record
        from .sources.topics import TopicSource

        spec = self.spec
        bag = BagWriter(spec.record).__enter__() if spec.record is not None else None
        try:
            with (stop or loop.StopOnSignal()) as stop:
                source = TopicSource(self.participant, spec.topics, self.detector.config, stop, spec.max_frames,
                                     bag.write if bag else None, spec.imu_wait_s, spec.pacing)
                self.counts = source.counts
                sinks = [Publish(self.participant, spec.namespace, spec.frame_id, source.counts,
                                 lambda frame: source.arrived, spec.edge_tolerance)]
                if bag:
                    sinks.append(Record(bag, spec.namespace, spec.frame_id, spec.edge_tolerance))
                if spec.foxglove is not None:
                    self.foxglove = Foxglove(*address(spec.foxglove), spec.edge_tolerance)
                    sinks.append(self.foxglove)
                done = threading.Event()
                reporter = threading.Thread(target=self._report, args=(done,), daemon=True, name="wasr-diagnostics")
                reporter.start()
                def handled(count: int, total: int | None) -> None:
                    source.counts.handled = count
                    if progress:
                        progress(count, total)

                try:
                    return loop.run(self.detector, source, sinks, stop, handled, spec.min_area)
                finally:
                    done.set()
                    reporter.join()
        except BaseException:
            if bag is not None:
                bag.close(keep=False)  # idempotent after the loop's abort
            raise
        finally:
            self.participant.close()

    def _report(self, done: threading.Event) -> None:
        """``/diagnostics`` once a second until ``done``."""
        publish = self.participant.writer("/diagnostics", ros.DIAGNOSTICS)
        previous, started = (0, 0), time.monotonic()
        while not done.wait(1.0):
            now = time.monotonic()
            message, previous = _diagnostics(self.counts, previous, now - started, self.detector.backend,
                                             self.detector.config.name, self.spec.silent_s,
                                             self.spec.topics.image_topic)
            started = now
            try:
                publish(message)
            except Exception as e:  # the binding's DDSException: report it, keep the node running
                log.warning("/diagnostics: not published (%s)", e)
