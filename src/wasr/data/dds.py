"""ROS 2 topics on DDS without ROS: Cyclone DDS's Python binding (``cyclonedds``) under ROS 2's names.

A ROS 2 topic ``/wasr/labels`` of ``sensor_msgs/msg/Image`` is the DDS topic ``rt/wasr/labels`` of
the type ``sensor_msgs::msg::dds_::Image_`` (rmw_cyclonedds_cpp's mapping), its samples CDR
(XCDR1, little endian) as ROS 2 writes them.  The DDS types are derived from
:data:`wasr.data.ros_messages.FIELDS`, the one copy of the layouts the bag writer uses too, so a
message the builders of :mod:`.ros_messages` make (a dict) is written to a bag or published alike.
uint8[] fields are ``bytes``, read and written as one block (:func:`_as_blocks`).

The domain is ``ROS_DOMAIN_ID`` (0 unset), the network configuration ``CYCLONEDDS_URI``, read by
Cyclone DDS itself, as for every ROS 2 node on Cyclone DDS.  QoS as ROS 2's presets (:mod:`.ros_qos`):
inputs ``SENSOR_DATA`` (best effort, keep last 5), outputs ``LATEST`` (reliable, keep last 1).
"""

from __future__ import annotations

import dataclasses
import logging
import os
import threading
import types
from collections.abc import Callable
from functools import cache

from ..errors import InputError, MissingPackage
from . import ros_messages as ros
from .ros_qos import LATEST, SENSOR_DATA, QoS

log = logging.getLogger(__name__)
_EXTRA = "install the ros extra: pip install 'wasr[ros]'"


def require() -> None:
    """Refuse, naming the extra to install, when Cyclone DDS's binding is missing (before a model is built)."""
    _idl()


def _idl():
    try:
        import cyclonedds.idl as idl
        import cyclonedds.idl.types as idl_types
    except ImportError:
        raise MissingPackage(f"ROS 2 topics need cyclonedds; {_EXTRA}") from None
    return idl, idl_types


def type_name(msgtype: str) -> str:
    """'sensor_msgs/msg/Image' -> 'sensor_msgs::msg::dds_::Image_' (the DDS type name ROS 2 uses)."""
    package, _, name = msgtype.partition("/")
    return f"{package}::msg::dds_::{name.rpartition('/')[2]}_"


def topic_name(topic: str) -> str:
    """'/wasr/labels' -> 'rt/wasr/labels' (a ROS 2 topic's DDS name)."""
    return "rt/" + topic.lstrip("/")


def domain_id() -> int:
    """``ROS_DOMAIN_ID`` (0 when unset); a value that is not a domain (0 to 232) is refused."""
    text = os.environ.get("ROS_DOMAIN_ID", "").strip() or "0"
    if not text.isdigit() or int(text) > 232:
        raise InputError(f"ROS_DOMAIN_ID={text!r}: give a whole number from 0 to 232")
    return int(text)


def _fields(short: str):
    """(name, type text, array length or None or -1 for unbounded, default text) of each field of ``short``."""
    for line in ros.FIELDS[short].splitlines():
        words = line.split()
        if len(words) < 2 or "=" in line:  # a blank line, or a constant
            continue
        kind, length = words[0], None
        if kind.endswith("]"):
            kind, _, size = kind[:-1].partition("[")
            length = int(size) if size else -1
        yield words[1], kind, length, words[2] if len(words) > 2 else None


_PRIMITIVE = {"bool": "bool", "byte": "uint8", "char": "uint8", "int8": "int8", "uint8": "uint8", "int16": "int16",
              "uint16": "uint16", "int32": "int32", "uint32": "uint32", "int64": "int64", "uint64": "uint64",
              "float32": "float32", "float64": "float64"}


_NESTED: dict[type, dict[str, tuple[type, bool]]] = {}  # {DDS type: {field: (message type, a list of them)}}


@cache
def message_class(msgtype: str) -> type:
    """The DDS type (a ``cyclonedds.idl.IdlStruct`` dataclass) of ``msgtype`` (``pkg/msg/Name`` or ``pkg/Name``),
    derived from its Jazzy definition."""
    idl, t = _idl()
    short = ros._short(msgtype) if msgtype.count("/") == 2 else msgtype
    package, _, name_only = short.partition("/")
    annotations, defaults, nested, blocks = {}, {}, {}, []
    for name, kind, length, default in _fields(short):
        if kind in _PRIMITIVE or kind == "string":
            element = str if kind == "string" else (bool if kind == "bool" else getattr(t, _PRIMITIVE[kind]))
            value = "" if kind == "string" else (float(default) if default else 0.0) if "float" in kind else (
                int(default) if default else 0)
        else:
            element, value = message_class(kind if "/" in kind else f"{package}/{kind}"), None
            nested[name] = (element, length is not None)
        if length == -1 and kind in ("uint8", "byte"):
            blocks.append(name)
            annotations[name], defaults[name] = t.sequence[t.uint8], dataclasses.field(default=b"")
        elif length == -1:
            annotations[name], defaults[name] = t.sequence[element], dataclasses.field(default_factory=list)
        elif length is not None:
            annotations[name] = t.array[element, length]
            defaults[name] = dataclasses.field(default_factory=(lambda e=element, v=value, n=length: [
                e() if v is None else v for _ in range(n)]))
        else:
            annotations[name] = element
            defaults[name] = (dataclasses.field(default_factory=element) if value is None else
                              dataclasses.field(default=value))
    body = {"__annotations__": annotations, **defaults}
    cls = types.new_class(f"{name_only}_", (idl.IdlStruct,), {"typename": type_name(f"{package}/msg/{name_only}")},
                          lambda namespace: namespace.update(body))
    cls = dataclasses.dataclass(cls)
    _NESTED[cls] = nested
    if blocks:
        _as_blocks(cls, blocks)
    return cls


def _as_blocks(cls: type, names: list[str]) -> None:
    """The fast path for uint8[]: ``bytes`` read and written as one block.  The binding's machine for a
    sequence<uint8> packs and unpacks a Python int per byte (about 0.3 s for a 1280x720 rgb8 image);
    its machine for ``bytes`` writes the same CDR (a uint32 length, the bytes) but cannot describe the
    type to XTypes, so the type keeps its sequence<uint8> declaration and only the machines are swapped."""
    from cyclonedds.idl._machinery import BytesMachine

    cls.__idl__.populate()
    for machine in (cls.__idl__.v1_machine, cls.__idl__.v2_machine):
        for name in names:
            machine.members_machines[name] = BytesMachine()


def _build(cls: type, value):
    if isinstance(value, cls):
        return value
    nested, fields = _NESTED[cls], {}
    for name, item in value.items():
        if name in nested:
            kind, many = nested[name]
            fields[name] = [_build(kind, v) for v in item] if many else _build(kind, item)
        else:
            fields[name] = bytes(item) if isinstance(item, (bytearray, memoryview)) else item
    return cls(**fields)


def to_message(msgtype: str, value):
    """``value`` (a builder's dict, or an object of the type already) as an object of :func:`message_class`."""
    return _build(message_class(msgtype), value)


# -- participants ------------------------------------------------------------------------
def _qos(qos: QoS):
    from cyclonedds.core import Policy
    from cyclonedds.qos import Qos
    from cyclonedds.util import duration

    reliability = (Policy.Reliability.Reliable(max_blocking_time=duration(milliseconds=100)) if qos.reliable else
                   Policy.Reliability.BestEffort)
    return Qos(reliability, Policy.History.KeepLast(qos.depth), Policy.Durability.Volatile)


def _profile(qos) -> QoS:
    """A discovered endpoint's Cyclone DDS QoS as a :class:`~.ros_qos.QoS` (keep all: depth 0)."""
    from cyclonedds.core import Policy

    return QoS(isinstance(qos[Policy.Reliability], Policy.Reliability.Reliable),
               getattr(qos[Policy.History], "depth", 0), qos[Policy.Durability] == Policy.Durability.TransientLocal)


#: A Cyclone DDS configuration (``CYCLONEDDS_URI``) for one machine: the loopback interface, multicast off,
#: 127.0.0.1 the only peer.  No traffic leaves the computer: for tests, benchmarks, a node and its clients on one host.
LOOPBACK = ("<CycloneDDS><Domain id=\"any\"><General><Interfaces><NetworkInterface address=\"127.0.0.1\"/>"
            "</Interfaces><AllowMulticast>false</AllowMulticast><MaxMessageSize>65500B</MaxMessageSize></General>"
            "<Discovery><ParticipantIndex>auto</ParticipantIndex><MaxAutoParticipantIndex>30</MaxAutoParticipantIndex>"
            "<Peers><Peer address=\"127.0.0.1\"/></Peers></Discovery></Domain></CycloneDDS>")
_CREATING = threading.Lock()  # the binding's topic creation (its type registration) is not safe in two threads at once


class Writer:
    """``writer(message)`` publishes a builder's dict or a :func:`message_class` object; ``matched``: the
    readers it reaches now."""

    def __init__(self, writer, msgtype: str):
        self._writer, self.msgtype = writer, msgtype

    def __call__(self, message) -> None:
        self._writer.write(to_message(self.msgtype, message))

    @property
    def matched(self) -> int:
        return self._writer.get_publication_matched_status().current_count


class Participant:
    """One DDS participant in the domain of ``ROS_DOMAIN_ID``: writers and readers of ROS 2 topics."""

    def __init__(self):
        _idl()
        from cyclonedds.domain import DomainParticipant

        self.domain_id = domain_id()
        self._participant = DomainParticipant(self.domain_id)
        self._topics, self._entities, self._readers = {}, [], {}

    def _topic(self, topic: str, msgtype: str):
        from cyclonedds.topic import Topic

        with _CREATING:
            if topic not in self._topics:
                self._topics[topic] = Topic(self._participant, topic_name(topic), message_class(msgtype))
            return self._topics[topic]

    def writer(self, topic: str, msgtype: str, qos=LATEST) -> Writer:
        """A :class:`Writer` of ``topic``."""
        from cyclonedds.pub import DataWriter

        writer = DataWriter(self._participant, self._topic(topic, msgtype), qos=_qos(qos))
        self._entities.append(writer)
        return Writer(writer, msgtype)

    def reader(self, topic: str, msgtype: str, on_message: Callable[[object], None],
               on_error: Callable[[Exception], None], qos=SENSOR_DATA) -> Callable[[], None]:
        """Call ``on_message(message)`` from Cyclone DDS's thread for every sample of ``topic``, and
        ``on_error(error)`` for samples that do not deserialize (they are dropped), until the returned
        ``unsubscribe()``."""
        from cyclonedds.core import Listener
        from cyclonedds.sub import DataReader, InvalidSample

        def available(reader) -> None:
            while True:
                try:
                    samples = reader.take(N=64)
                except Exception as e:  # the binding's struct and value errors on a malformed sample
                    on_error(e)
                    continue
                if not samples:
                    return
                for sample in samples:
                    if not isinstance(sample, InvalidSample):
                        on_message(sample)

        reader = DataReader(self._participant, self._topic(topic, msgtype), qos=_qos(qos),
                            listener=Listener(on_data_available=available))
        self._entities.append(reader)
        self._readers[topic] = reader

        def unsubscribe() -> None:
            if reader in self._entities:
                self._entities.remove(reader)
                self._readers.pop(topic, None)
                reader.__del__()  # dds_delete: waits for a callback in progress

        return unsubscribe

    def offered(self, topic: str) -> list[QoS]:
        """The QoS profiles the publishers that this participant's reader of ``topic`` matched offer."""
        reader = self._readers.get(topic)
        if reader is None:
            return []
        return [_profile(reader.get_matched_publication_data(handle).qos)
                for handle in reader.get_matched_publications()]

    def close(self) -> None:
        """Leave the domain: its readers stop calling back (idempotent)."""
        if self._participant is not None:
            self._participant.__del__()  # dds_delete: the participant with its readers and writers
            self._participant = None
            self._topics.clear()
            self._entities.clear()
            self._readers.clear()
