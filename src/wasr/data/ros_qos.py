"""ROS 2 QoS profiles: the two this package uses on DDS, and how rosbag2 records one in a bag.

rosbag2 keeps, per topic, the QoS profiles its publishers offered, as the YAML string of the
channel metadata key ``offered_qos_profiles`` (a list of profiles; Jazzy's bag version 9 names the
policies as ``rmw/qos_string_conversions.h`` does: ``keep_last``, ``reliable``, ``best_effort``,
``volatile``, ``automatic``; durations ``{sec, nsec}``, infinite as ``RMW_DURATION_INFINITE``).
``ros2 bag play`` offers them again on replay.
"""

from __future__ import annotations

from collections.abc import Iterable
from dataclasses import dataclass

import yaml

OFFERED = "offered_qos_profiles"
INFINITE = {"sec": 9223372036, "nsec": 854775807}  # RMW_DURATION_INFINITE


@dataclass(frozen=True)
class QoS:
    """A profile: ``reliable`` or best effort, the last ``depth`` samples kept (0: keep all),
    ``transient_local`` or volatile."""

    reliable: bool
    depth: int
    transient_local: bool = False

    def as_rosbag2(self) -> dict:
        """The profile as rosbag2 writes it (no deadline, lifespan or lease: infinite)."""
        return {"history": "keep_last" if self.depth else "keep_all", "depth": self.depth,
                "reliability": "reliable" if self.reliable else "best_effort",
                "durability": "transient_local" if self.transient_local else "volatile",
                "deadline": dict(INFINITE), "lifespan": dict(INFINITE), "liveliness": "automatic",
                "liveliness_lease_duration": dict(INFINITE), "avoid_ros_namespace_conventions": False}


SENSOR_DATA = QoS(False, 5)  # rclcpp's SensorDataQoS: the live node's inputs
LATEST = QoS(True, 1)  # the live node's outputs (and the bags wasr predict writes)


def channel_metadata(offered: Iterable[QoS]) -> dict[str, str]:
    """A bag channel's metadata for a topic whose publishers offered ``offered``."""
    profiles = [qos.as_rosbag2() for qos in offered]
    return {OFFERED: yaml.safe_dump(profiles, sort_keys=False) if profiles else ""}


def offered(metadata: dict[str, str]) -> list[dict]:
    """The offered profiles a bag channel's metadata records (rosbag2's YAML), [] when none."""
    return yaml.safe_load(metadata.get(OFFERED) or "[]") or []
