"""ROS 2 bags without ROS: rosbag2 MCAP files (mcap, mcap-ros2-support) and SQLite ``.db3`` files
(rosbags), read by topic; MCAP files written with Jazzy's message definitions.

What a prediction needs from a bag: the frames of an image topic (``sensor_msgs/Image`` rgb8,
bgr8 or mono8, or ``CompressedImage`` jpeg or png) with their header stamps, the camera's roll
and pitch from an IMU topic at those stamps (:func:`imu_log`: an :class:`~wasr.geometry.ImuLog`
interpolated with its max-gap rule), and the camera from a ``CameraInfo`` topic.
"""

from __future__ import annotations

import os
import threading
from collections.abc import Iterator
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from .. import __version__
from ..errors import InputError, MissingPackage
from ..geometry.calibration import Calibration
from ..geometry.imu import ImuLog
from . import ros_messages as ros
from .ros_qos import LATEST, channel_metadata

BAG_SUFFIXES = (".mcap", ".db3")
_EXTRA = "install the ros extra: pip install 'wasr[ros]'"


class BagError(InputError):
    """A bag, topic or message that cannot be used; the message names the bag and topic."""


def is_bag(source) -> bool:
    """A rosbag2 storage file (``.mcap``, ``.db3``), or a bag folder as ``ros2 bag record`` writes it
    (``metadata.yaml`` beside its storage files)."""
    path = Path(source)
    return (path.suffix.lower() in BAG_SUFFIXES and path.is_file()) or (path / "metadata.yaml").is_file()


def storage_file(source) -> Path:
    """The storage file of a bag: ``source`` itself, or a bag folder's one ``.mcap`` or ``.db3``."""
    path = Path(source)
    if not path.is_dir():
        return path
    files = sorted(p for p in path.iterdir() if p.suffix.lower() in BAG_SUFFIXES and p.is_file())
    if len(files) != 1:
        found = ", ".join(p.name for p in files) or "none"
        raise BagError(f"{path}: a bag folder with one storage file (.mcap or .db3) is read; it has {found} "
                       "(a split bag: predict each file)")
    return files[0]


@dataclass(frozen=True)
class BagFrame:
    """One message of an image topic: its index, header stamp (ns) and frame id; :meth:`image` decodes it."""

    index: int
    stamp: int
    frame_id: str
    message: object
    where: str  # the bag, topic and message, for errors

    def image(self) -> np.ndarray:
        """RGB uint8 (H, W, 3); an InputError naming the message when it cannot be decoded."""
        decode = ros.compressed_array if hasattr(self.message, "format") else ros.image_array
        return decode(self.message, self.where)


class Bag:
    """The messages of a rosbag2 file (or of a bag folder's one file, :func:`storage_file`) by topic.

    ``topics``: {topic: message type (``pkg/msg/Name``)}; ``counts``: {topic: messages}.
    """

    def __init__(self, path):
        self.path = storage_file(path)
        if not self.path.is_file():
            raise FileNotFoundError(f"{self.path}: no such bag file")
        suffix = self.path.suffix.lower()
        if suffix not in BAG_SUFFIXES:
            raise BagError(f"{self.path}: not a rosbag2 file (.mcap or .db3)")
        self._mcap = suffix == ".mcap"
        self.topics, self.counts = self._index_mcap() if self._mcap else self._index_db3()

    def _mcap_reader(self, f, decoders=()):
        """An MCAP reader of the open file ``f`` that checks every chunk's CRC as it reads it, and the summary."""
        from mcap.reader import NonSeekingReader, SeekingReader

        reader = SeekingReader(f, validate_crcs=True, decoder_factories=decoders)
        summary = reader.get_summary()
        if summary is None or not summary.chunk_indexes:  # no index: read it through (mcap's own fallback checks no CRC)
            f.seek(0)
            reader = NonSeekingReader(f, validate_crcs=True, decoder_factories=decoders)
        return reader, summary

    def _corrupt(self, error, summary, topic: str | None = None) -> BagError:
        """The BagError of a record that fails its CRC check (mcap's CRCValidationError): which chunk, its
        messages' log times and topics, and the topic being read."""
        record, reading = error.record, f", topic {topic}" if topic else ""
        crc = f"fails its CRC check (stored {error.expected:#010x}, computed {error.actual:#010x})"
        if not hasattr(record, "message_start_time"):
            return BagError(f"{self.path}{reading}: the data section {crc}: the file is corrupt; nothing of it is used")
        indexes = sorted(summary.chunk_indexes, key=lambda c: c.chunk_start_offset) if summary else []
        number, index = next(((n, c) for n, c in enumerate(indexes, start=1)
                              if (c.message_start_time, c.message_end_time, c.uncompressed_size, c.compressed_size) ==
                              (record.message_start_time, record.message_end_time, record.uncompressed_size,
                               len(record.data))),
                             (None, None))
        where = (f"chunk {number} of {len(indexes)} (at byte {index.chunk_start_offset}, topics "
                 f"{', '.join(sorted(summary.channels[c].topic for c in index.message_index_offsets))})"
                 if index is not None else "a chunk")
        return BagError(f"{self.path}{reading}: {where}, messages logged {record.message_start_time} to "
                        f"{record.message_end_time} ns, {crc}: the bag is corrupt there; nothing of it is used "
                        "(`mcap recover` keeps the chunks that pass)")

    def _index_mcap(self) -> tuple[dict, dict]:
        try:
            from mcap.stream_reader import CRCValidationError
        except ImportError:
            raise MissingPackage(f"{self.path}: reading MCAP bags needs mcap and mcap-ros2-support; {_EXTRA}") from None
        topics, counts, summary = {}, {}, None
        try:
            with self.path.open("rb") as f:
                reader, summary = self._mcap_reader(f)
                if summary is not None and summary.statistics is not None:
                    for cid, channel in summary.channels.items():
                        topics[channel.topic] = summary.schemas[channel.schema_id].name
                        counts[channel.topic] = summary.statistics.channel_message_counts.get(cid, 0)
                else:  # a bag without a summary (its recorder was killed): count by reading it through
                    for schema, channel, _ in reader.iter_messages():
                        topics[channel.topic] = schema.name if schema else ""
                        counts[channel.topic] = counts.get(channel.topic, 0) + 1
        except CRCValidationError as e:
            raise self._corrupt(e, summary) from None
        except Exception as e:  # mcap raises its own errors, struct and value errors on a damaged file
            raise BagError(f"{self.path}: not a readable MCAP file ({type(e).__name__}: {e}); a bag whose recorder "
                           "was killed is cut short: `mcap recover` repairs it") from None
        return topics, counts

    def _index_db3(self) -> tuple[dict, dict]:
        try:
            from rosbags.rosbag2 import Reader
        except ImportError:
            raise MissingPackage(f"{self.path}: reading .db3 bags needs rosbags; {_EXTRA}") from None
        try:
            with Reader(self.path) as reader:
                topics = {c.topic: c.msgtype for c in reader.connections}
                counts = {c.topic: c.msgcount for c in reader.connections}
        except Exception as e:  # rosbags' ReaderError, sqlite3 errors
            raise BagError(f"{self.path}: not a readable rosbag2 .db3 file ({type(e).__name__}: {e})") from None
        return topics, counts

    def listing(self) -> str:
        """The bag's topics with their types and counts, for messages."""
        return ", ".join(f"{t} ({self.topics[t]}, {self.counts.get(t, 0)})" for t in sorted(self.topics)) or "none"

    def require(self, topic: str, types: tuple[str, ...], option: str) -> str:
        """``topic``'s type, one of ``types``; a missing, empty or other topic is a BagError naming it."""
        if topic not in self.topics:
            raise BagError(f"{self.path}: no topic {topic!r} ({option}); the bag's topics: {self.listing()}")
        if self.topics[topic] not in types:
            raise BagError(f"{self.path}: topic {topic} holds {self.topics[topic]}, not {' or '.join(types)} "
                           f"({option}); the bag's topics: {self.listing()}")
        if not self.counts.get(topic):
            raise BagError(f"{self.path}: topic {topic} has no messages ({option}); the bag's topics: "
                           f"{self.listing()}")
        return self.topics[topic]

    def messages(self, topic: str) -> Iterator[tuple[int, object]]:
        """(log time in ns, decoded message) of ``topic``, in log-time order; a message without the fields
        of the type its schema names is a BagError naming it."""
        for index, (log_time, message) in enumerate(self._decoded(topic)):
            if missing := ros.missing_fields(message, self.topics[topic]):
                raise BagError(f"{self.path}, topic {topic}, message {index}: it has no {', '.join(missing)}, "
                               f"fields of the {self.topics[topic]} its schema names: the schema's definition is "
                               "not that type's")
            yield log_time, message

    def _decoded(self, topic: str) -> Iterator[tuple[int, object]]:
        if self._mcap:
            from mcap.stream_reader import CRCValidationError
            from mcap_ros2.decoder import DecoderFactory

            with self.path.open("rb") as f:
                reader, summary = self._mcap_reader(f, [DecoderFactory()])
                try:
                    for _, _, message, decoded in reader.iter_decoded_messages(topics=[topic], log_time_order=True):
                        yield message.log_time, decoded
                except CRCValidationError as e:
                    raise self._corrupt(e, summary, topic) from None
                except Exception as e:  # no ros2msg definition to decode with, a damaged chunk
                    raise BagError(f"{self.path}, topic {topic}: cannot be read ({type(e).__name__}: {e})") from None
            return
        from rosbags.rosbag2 import Reader
        from rosbags.typesys import Stores, get_typestore

        store = get_typestore(Stores.ROS2_JAZZY)
        with Reader(self.path) as reader:
            connections = [c for c in reader.connections if c.topic == topic]
            try:
                for connection, log_time, raw in reader.messages(connections=connections):
                    yield log_time, store.deserialize_cdr(raw, connection.msgtype)
            except Exception as e:  # a damaged database or message
                raise BagError(f"{self.path}, topic {topic}: cannot be read ({type(e).__name__}: {e})") from None

    def frames(self, topic: str) -> Iterator[BagFrame]:
        """The messages of an image topic (Image or CompressedImage) with their header stamps, in log-time order."""
        self.require(topic, (ros.IMAGE, ros.COMPRESSED), "--image-topic")
        for index, (_, msg) in enumerate(self.messages(topic)):
            where = f"{self.path}, topic {topic}, message {index}"
            yield BagFrame(index, stamp(msg, where), str(msg.header.frame_id), msg, where)


def stamp(msg, where: str) -> int:
    """A message's header stamp (ns); a negative one is a BagError naming the message."""
    try:
        return ros.stamp_ns(msg.header)
    except InputError as e:
        raise BagError(f"{where}: {e}" if where else str(e)) from None


def imu_log(bag: Bag, topic: str, mount=(0.0, 0.0, 0.0, 1.0), max_gap_s: float = 1.0) -> ImuLog:
    """The camera's roll and pitch (degrees) by header stamp (s) from ``topic``'s orientations, through
    the camera-IMU ``mount`` (:mod:`.ros_messages`); samples in stamp order, duplicates refused."""
    bag.require(topic, (ros.IMU,), "--imu-topic")
    rows = []
    for index, (_, msg) in enumerate(bag.messages(topic)):
        if float(msg.orientation_covariance[0]) == -1.0:
            raise BagError(f"{bag.path}, topic {topic}, message {index}: the IMU gives no orientation "
                           "(orientation_covariance[0] is -1)")
        q = msg.orientation
        try:
            rows.append((stamp(msg, ""), *ros.camera_angles((q.x, q.y, q.z, q.w), mount)))
        except InputError as e:
            raise BagError(f"{bag.path}, topic {topic}, message {index}: {e}") from None
    rows.sort(key=lambda row: row[0])
    stamps = np.array([row[0] for row in rows], np.int64)
    if (np.diff(stamps) == 0).any():
        raise BagError(f"{bag.path}, topic {topic}: two IMU messages share the stamp "
                       f"{stamps[1:][np.diff(stamps) == 0][0]} ns")
    angles = np.array([row[1:] for row in rows], np.float64)
    return ImuLog(stamps / 1e9, angles[:, 0], angles[:, 1], f"{bag.path}, topic {topic}", max_gap_s)


def camera_calibration(bag: Bag, topic: str) -> Calibration:
    """The camera of ``topic``'s first CameraInfo; a later one that differs is refused."""
    bag.require(topic, (ros.CAMERA_INFO,), "--camera-info-topic")
    first = None
    for index, (_, msg) in enumerate(bag.messages(topic)):
        camera = ros.camera_calibration(msg, f"{bag.path}, topic {topic}, message {index}")
        if first is None:
            first = camera
        elif camera.size != first.size or not np.array_equal(camera.K, first.K) or not (
                (camera.dist is None and first.dist is None) or
                (camera.dist is not None and first.dist is not None and np.array_equal(camera.dist, first.dist))):
            raise BagError(f"{bag.path}, topic {topic}: the camera changes at message {index}; predict one "
                           "camera setting at a time (give --calib to use one for all)")
    return first


class BagWriter:
    """An MCAP file with the ``ros2`` profile and Jazzy's definitions, written under a temporary
    name and renamed into place when the ``with`` block ends without an error.  Messages are a
    builder's dicts (:mod:`.ros_messages`) or read messages; several threads may write.  Each
    topic's channel records the QoS its publisher offered (:mod:`.ros_qos`), as rosbag2 does."""

    def __init__(self, path):
        self.path = Path(path)
        self._temporary = self.path.with_name(f".{self.path.name}.tmp-{os.getpid()}")
        self._schemas, self._channels = {}, {}  # msgtype: (schema id, encoder); topic: channel id
        self._lock = threading.Lock()

    def __enter__(self) -> BagWriter:
        try:
            from mcap.writer import Writer
        except ImportError:
            raise MissingPackage(f"{self.path}: writing MCAP bags needs mcap-ros2-support; {_EXTRA}") from None
        self.path.parent.mkdir(parents=True, exist_ok=True)
        self._file = self._temporary.open("wb")
        self._writer = Writer(self._file)
        self._writer.start(profile="ros2", library=f"wasr {__version__}")
        return self

    def write(self, topic: str, msgtype: str, message, stamp: int, offered=(LATEST,)) -> None:
        """One message on ``topic``, logged (and published) at ``stamp`` ns; ``offered``: the QoS
        profiles its publishers offer (or a function giving them), kept from the topic's first message."""
        with self._lock:
            if topic not in self._channels:
                schema, _ = self._schema(msgtype)
                profiles = offered() if callable(offered) else offered
                self._channels[topic] = self._writer.register_channel(topic, "cdr", schema,
                                                                      channel_metadata(profiles))
            _, encode = self._schema(msgtype)
            self._writer.add_message(self._channels[topic], log_time=stamp, publish_time=stamp, data=encode(message))

    def _schema(self, msgtype: str):
        """(schema id, CDR encoder) of ``msgtype``, registered on first use."""
        if msgtype not in self._schemas:
            from mcap.well_known import SchemaEncoding
            from mcap_ros2._dynamic import serialize_dynamic

            text = ros.definition(msgtype)
            schema = self._writer.register_schema(msgtype, SchemaEncoding.ROS2, text.encode())
            self._schemas[msgtype] = schema, serialize_dynamic(msgtype, text)[msgtype]
        return self._schemas[msgtype]

    def __exit__(self, kind, error, traceback) -> None:
        self.close(keep=kind is None)

    def close(self, keep: bool = True) -> None:
        """Finish the file and rename it into place (``keep``), or drop it."""
        with self._lock:
            self._close(keep)

    def _close(self, keep: bool) -> None:
        try:
            if keep:
                self._writer.finish()
                self._file.close()
                os.replace(self._temporary, self.path)
        finally:
            self._file.close()
            self._temporary.unlink(missing_ok=True)
