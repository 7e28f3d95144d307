"""A ROS 2 bag (MCAP or .db3, :class:`~wasr.data.rosbag.Bag`): the messages of its image topic, each frame
named by its index on the topic and timed by its header stamp; horizons (models with IMU input, or
whenever the options give them) from the IMU topic's orientation at each image's stamp plus
``clock_offset``, with the camera of the CameraInfo topic or a calibration file.  Resumed whole;
its outputs are ``<name>.wasr.mcap`` (:mod:`wasr.inference.sinks.bag`) and detections.jsonl, a line
per image: ``frame`` (its index on the topic as text, ``00012``, as a video's), ``index`` (the same, a number),
``stamp`` (ns), ``time`` (s), ``frame_id`` and the scene."""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path

from ...data import ros_messages as ros
from ...data.frames import Frame
from ...data.rosbag import Bag, BagError, camera_calibration, imu_log, is_bag
from ...errors import InputError
from ...files import sha256
from ...geometry.calibration import load_calibration
from ...geometry.imu import Offsets
from ..runs import selection
from ..loop import FrameSource
from .base import register_source


@dataclass(frozen=True)
class BagOptions:
    """Where a bag's frames, IMU and camera are: topics, or a calibration file for the camera;
    ``mount`` the camera-IMU quaternion (x, y, z, w; :mod:`wasr.data.ros_messages`), ``offsets``
    mounting angles subtracted after it, ``max_gap_s`` the longest IMU dropout interpolated across;
    ``camera_height`` (m above the water): obstacles and the water edge get metres (needs the IMU topic);
    ``clock_offset`` (s) added to each image's stamp to reach the IMU's clock."""

    image_topic: str | None
    imu_topic: str | None = None
    camera_info_topic: str | None = None
    calibration: Path | None = None
    mount: tuple[float, float, float, float] = (0.0, 0.0, 0.0, 1.0)
    offsets: Offsets = Offsets()
    max_gap_s: float = 1.0
    camera_height: float | None = None
    clock_offset: float = 0.0

    def key(self) -> dict:
        """What of these changes the outputs, for the run's settings."""
        return {"image_topic": self.image_topic, "imu_topic": self.imu_topic,
                "camera_info_topic": None if self.calibration else self.camera_info_topic,
                "calibration": sha256(self.calibration) if self.calibration else None, "mount": list(self.mount),
                "offsets": [self.offsets.roll, self.offsets.pitch], "max_gap_s": self.max_gap_s,
                "camera_height": self.camera_height} | ({"clock_offset": self.clock_offset} if self.clock_offset else {})


def check_topics(config, options: BagOptions, has: str = "") -> None:
    """Refuse topics that do not give what the model (``config``, its card) and the options need: a horizon for
    an IMU model, the camera for the IMU, the IMU for metres; ``has``: what the topics are, for messages."""
    if options.calibration is not None and options.camera_info_topic is not None:
        raise InputError("give the camera one way: --camera-info-topic or --calib")
    camera = options.calibration is not None or options.camera_info_topic is not None
    if config.imu and (options.imu_topic is None or not camera):
        raise BagError(f"{config.name} needs a horizon for every frame: give --imu-topic and --camera-info-topic "
                       f"(or --calib); {has}or use the model without IMU input ({config.pair!r})")
    if options.camera_height is not None and options.imu_topic is None:
        raise InputError("--camera-height needs the camera's roll and pitch: give --imu-topic (and the camera)")
    if options.imu_topic is not None and not camera:
        raise InputError(f"--imu-topic {options.imu_topic} needs the camera: give --camera-info-topic or --calib")


def open_bag(config, source, options: BagOptions | None) -> Bag:
    """The bag, with its image topic, and for an IMU model (``config``, its card) its IMU and camera
    topics, checked before any model is built; what is missing is named with the bag's topics."""
    bag = Bag(source)
    if options is None or options.image_topic is None:
        images = [t for t, kind in sorted(bag.topics.items()) if kind in (ros.IMAGE, ros.COMPRESSED)]
        raise BagError(f"{source}: give the image topic to predict (--image-topic); the bag's image topics: "
                       f"{', '.join(images) or 'none'}")
    bag.require(options.image_topic, (ros.IMAGE, ros.COMPRESSED), "--image-topic")
    check_topics(config, options, f"{bag.path} has the topics {bag.listing()}; ")
    return bag


@register_source
class BagSource(FrameSource):
    resume, live, fps, palette = "whole", False, None, None
    outputs = ["bag", "detections"]

    @staticmethod
    def claims(spec) -> bool:
        return spec.layout == "tree" and is_bag(spec.source)

    def __init__(self, spec, card):
        if spec.horizons is not None or spec.frame_times:
            raise InputError(f"{spec.source}: a bag's horizons come from --imu-topic and its images carry their "
                             "stamps; --imu-dir, --imu-log, --mods-json, --roll/--pitch and --frame-times are for "
                             "images and videos")
        self.bag, self.options, self.selection = open_bag(card, spec.source, spec.bag), spec.bag, spec.selection
        self.log = self.camera = None
        if self.options.imu_topic is not None:
            self.camera = (load_calibration(self.options.calibration) if self.options.calibration is not None else
                           camera_calibration(self.bag, self.options.camera_info_topic))
            self.log = imu_log(self.bag, self.options.imu_topic, self.options.mount, self.options.max_gap_s)
        self.name, self.origin = f"{self.bag.path.stem}.wasr.mcap", spec.source
        self.total = spec.selection.count(self.bag.counts[self.options.image_topic])
        self.settings = {"layout": "rosbag", **self.options.key(), **selection(spec.selection)}

    def _inputs(self, frame) -> dict:
        """The horizon at the image's stamp (on the IMU's clock)."""
        roll, pitch = self.log.at(frame.record["stamp"] / 1e9 + self.options.clock_offset)
        roll, pitch = self.options.offsets.apply(float(roll[0]), float(pitch[0]))
        return {"roll": roll, "pitch": pitch, "calibration": self.camera, "camera_height": self.options.camera_height}

    def __iter__(self):
        topic = self.options.image_topic
        for message in self.selection.apply(self.bag.frames(topic)):
            name = f"{message.index:05d}"
            frame = Frame(name, message.index, message.stamp / 1e9, sequence=topic, read=message.image,
                          record={"frame": name, "index": message.index, "stamp": message.stamp,
                                  "time": message.stamp / 1e9, "frame_id": message.frame_id})
            yield frame.with_inputs(self._inputs) if self.log is not None else frame

    def finish(self, run) -> None:
        if not run.written and not run.interrupted:
            raise BagError(f"{self.origin}: no image of {self.options.image_topic} could be predicted: "
                           f"{run.failed[0]}")
