"""Live ROS 2 topics (:class:`~wasr.data.dds.Participant`): the newest image of the image topic, with the
camera's roll and pitch from the IMU topic interpolated at its stamp and the camera of the CameraInfo
topic (or a calibration file), as a bag's (:mod:`.bag`, the same :class:`~.bag.BagOptions`).

Never behind: Cyclone DDS's thread keeps only the newest image; one the loop has not taken when a
newer one comes is dropped and counted (:class:`Counts`), never queued.  Fresh (``pacing="fresh"``,
the default): when the loop asks for a frame and the newest image is older than a third of the
camera's period (the median interval of its last arrivals), it waits for the next image, due within
two thirds of a period, rather than start on a stale one (with the next image's wait, the lowest
mean age of the results; it takes the old one if the next is late).  ``pacing="newest"`` takes the
newest at once: more frames a second when inference is slower than the camera, each older by up
to a period.  A message that cannot be
read (an unsupported encoding, a step that does not fit its data, an IMU without orientation, a
CameraInfo without K) is logged, counted and skipped.  Live: never resumed; it runs until ``stop``
is requested or ``max_frames`` were given.  Not in the ``wasr predict`` registry: the ROS 2 node
(:mod:`wasr.inference.ros2`) opens it with its participant.
"""

from __future__ import annotations

import logging
import threading
import time
from collections import deque
from dataclasses import dataclass, field

import numpy as np

from ...data import ros_messages as ros
from ...data.frames import Frame
from ...errors import InputError
from ...geometry.calibration import load_calibration
from ...geometry.imu import ImuLog
from ..loop import FrameSource
from .bag import BagOptions, check_topics

log = logging.getLogger(__name__)

IMU_SAMPLES = 4096  # the IMU samples kept for interpolation (40 s at 100 Hz)
PACINGS = ("fresh", "newest")


class Period:
    """The camera's period: the median interval of the last arrivals of its images."""

    def __init__(self, kept: int = 9):
        self._arrivals: deque = deque(maxlen=kept)

    def arrived(self, at: float) -> None:
        self._arrivals.append(at)

    def wait(self, now: float) -> float:
        """How long to wait for the next image rather than take the newest (it arrived last): none when it is
        younger than a third of a period (or the period is not known yet); else until the next is due, with
        a sixth of a period's grace."""
        if len(self._arrivals) < 3:
            return 0.0
        period = float(np.median(np.diff(self._arrivals)))
        age = now - self._arrivals[-1]
        return period * 7 / 6 - age if period / 3 < age < period else 0.0


@dataclass
class Counts:
    """What a live run saw: ``received`` images, ``dropped`` (a newer one came before the loop took it),
    ``malformed`` messages by topic, ``handled`` frames (detected or failed), ``published`` frames, the
    ``latencies`` (s, from an image's arrival to its results' publication) since the last report."""

    received: int = 0
    dropped: int = 0
    handled: int = 0
    published: int = 0
    malformed: dict[str, int] = field(default_factory=dict)
    latencies: list[float] = field(default_factory=list)
    last_image: float | None = None  # time.monotonic() of the last image


class TopicSource(FrameSource):
    resume, live, total, fps, palette = "never", True, None, None, None

    def __init__(self, participant, options: BagOptions, card, stop, max_frames: int | None = None,
                 record=None, imu_wait_s: float = 0.2, pacing: str = "fresh"):
        """Subscribe to ``options``' topics; ``stop.requested`` ends the frames; ``record(topic, msgtype,
        message, stamp, offered)`` gets every message read (``offered()``: its publishers' QoS profiles); a frame
        waits up to ``imu_wait_s`` for the IMU after its stamp; ``pacing``: fresh or newest (the module's notes)."""
        check_topics(card, options)
        self.period = Period() if pacing == "fresh" else None
        self.options, self.stop, self.max_frames, self.imu_wait_s = options, stop, max_frames, imu_wait_s
        self.counts, self._record, self._participant = Counts(), record, participant
        self._newest, self.arrived, self._ready = None, None, threading.Condition()
        self._imu: deque = deque(maxlen=IMU_SAMPLES)  # (stamp s, roll, pitch) in stamp order
        self._cameras: deque = deque(maxlen=16)  # (stamp ns, Calibration)
        self.camera = load_calibration(options.calibration) if options.calibration is not None else None
        self.compressed = options.image_topic.endswith("/compressed")
        topics = [(options.image_topic, ros.COMPRESSED if self.compressed else ros.IMAGE, self._image),
                  (options.imu_topic, ros.IMU, self._imu_sample),
                  (options.camera_info_topic, ros.CAMERA_INFO, self._camera_info)]
        self._readers = [participant.reader(topic, msgtype, self._on(topic, msgtype, handle), self._unreadable(topic))
                         for topic, msgtype, handle in topics if topic is not None]

    # -- Cyclone DDS's thread --------------------------------------------------------------
    def _malformed(self, topic: str, problem) -> None:
        self.counts.malformed[topic] = self.counts.malformed.get(topic, 0) + 1
        log.warning("%s: skipped a message: %s", topic, problem)

    def _unreadable(self, topic: str):
        return lambda error: self._malformed(topic, f"it does not deserialize ({type(error).__name__}: {error})")

    def _on(self, topic: str, msgtype: str, handle):
        def on_message(message) -> None:
            try:
                handle(message, f"{topic}, stamp {ros.stamp_ns(message.header)}")
            except InputError as e:
                self._malformed(topic, e)
                return
            if self._record is not None:
                self._record(topic, msgtype, message, ros.stamp_ns(message.header),
                             lambda: self._participant.offered(topic))
        return on_message

    def _image(self, message, where: str) -> None:
        with self._ready:
            self.counts.received += 1
            self.counts.last_image = time.monotonic()
            if self.period is not None:
                self.period.arrived(self.counts.last_image)
            if self._newest is not None:
                self.counts.dropped += 1
            self._newest = message
            self._ready.notify_all()

    def _imu_sample(self, message, where: str) -> None:
        if float(message.orientation_covariance[0]) == -1.0:
            raise InputError(f"{where}: the IMU gives no orientation (orientation_covariance[0] is -1)")
        q = message.orientation
        roll, pitch = ros.camera_angles((q.x, q.y, q.z, q.w), self.options.mount)
        stamp = ros.stamp_ns(message.header) / 1e9
        with self._ready:
            if self._imu and stamp <= self._imu[-1][0]:
                raise InputError(f"{where}: not after the IMU sample before it ({self._imu[-1][0]:.9f} s)")
            self._imu.append((stamp, roll, pitch))
            self._ready.notify_all()

    def _camera_info(self, message, where: str) -> None:
        camera = ros.camera_calibration(message, where)
        with self._ready:
            self._cameras.append((ros.stamp_ns(message.header), camera))

    # -- the loop's thread -----------------------------------------------------------------
    def _decode(self, message, where: str) -> np.ndarray:
        return (ros.compressed_array if self.compressed else ros.image_array)(message, where)

    def _camera_at(self, stamp: int):
        """The calibration file's camera, or the CameraInfo last stamped at or before ``stamp`` (else the first)."""
        if self.camera is not None:
            return self.camera
        with self._ready:
            cameras = list(self._cameras)
        if not cameras:
            raise InputError(f"no CameraInfo on {self.options.camera_info_topic} yet: the frame has no camera")
        before = [camera for at, camera in cameras if at <= stamp]
        return before[-1] if before else cameras[0][1]

    def _inputs(self, frame) -> dict:
        """The horizon at the image's stamp (on the IMU's clock), waiting up to ``imu_wait_s`` for the IMU
        sample after it."""
        at = frame.record["stamp"] / 1e9 + self.options.clock_offset
        with self._ready:
            self._ready.wait_for(lambda: self._imu and self._imu[-1][0] >= at, timeout=self.imu_wait_s)
            samples = np.array(self._imu, np.float64).reshape(-1, 3)
        if not len(samples):
            raise InputError(f"no IMU sample on {self.options.imu_topic} yet: the frame has no horizon")
        imu = ImuLog(samples[:, 0], samples[:, 1], samples[:, 2], self.options.imu_topic, self.options.max_gap_s)
        roll, pitch = imu.at(at)
        roll, pitch = self.options.offsets.apply(float(roll[0]), float(pitch[0]))
        return {"roll": roll, "pitch": pitch, "calibration": self._camera_at(frame.record["stamp"]),
                "camera_height": self.options.camera_height}

    def __iter__(self):
        topic, index = self.options.image_topic, 0
        while not self.stop.requested and (self.max_frames is None or index < self.max_frames):
            with self._ready:
                self._ready.wait_for(lambda: self._newest is not None or self.stop.requested, timeout=0.1)
                stale = self._newest
                wait = self.period.wait(time.monotonic()) if stale is not None and self.period else 0.0
                if wait > 0:
                    self._ready.wait_for(lambda: self._newest is not stale or self.stop.requested, timeout=wait)
                message, self._newest, arrived = self._newest, None, self.counts.last_image
            if message is None:
                continue
            stamp, frame_id = ros.stamp_ns(message.header), str(message.header.frame_id)
            where = f"{topic}, stamp {stamp}"
            try:
                image = self._decode(message, where)
            except InputError as e:
                self._malformed(topic, e)
                continue
            self.arrived = arrived  # when the image of the frame in hand arrived (time.monotonic())
            name = f"{index:06d}"
            frame = Frame(name, index, stamp / 1e9, image, sequence=topic, live=True, where=where,
                          record={"frame": name, "index": index, "stamp": stamp, "time": stamp / 1e9,
                                  "frame_id": frame_id})
            index += 1
            yield frame.with_inputs(self._inputs) if self.options.imu_topic is not None else frame

    def close(self) -> None:
        """Unsubscribe: no message is read (nor recorded) after it."""
        for unsubscribe in self._readers:
            unsubscribe()
        self._readers = []
