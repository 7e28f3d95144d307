"""wasr ros2: ROS 2 messages on DDS, the live node's outputs, drops, signals, malformed input, the recording.

Every participant runs on loopback only: the Cyclone DDS configuration below (127.0.0.1, multicast
off, 127.0.0.1 the only peer) and a domain id of this test run's own, asserted by
``test_loopback_only``.  No traffic leaves the machine; every wait is bounded.
"""

from __future__ import annotations

import math
import os
import signal
import subprocess
import sys
import threading
import time
from contextlib import contextmanager
from pathlib import Path

import numpy as np
import pytest

pytest.importorskip("cyclonedds")
pytest.importorskip("mcap_ros2")

from wasr.data import dds, ros_messages as ros  # noqa: E402
from wasr.data.rosbag import Bag, BagWriter  # noqa: E402
from wasr.errors import InputError  # noqa: E402
from wasr.inference.loop import StopOnSignal  # noqa: E402
from wasr.inference.ros2 import Node, NodeSpec  # noqa: E402
from wasr.inference.sources.bag import BagOptions  # noqa: E402

LOOPBACK = dds.LOOPBACK
DOMAIN = 10 + (os.getpid() % 40) * 5  # this run's own; each test adds an offset below 5
SIZE, T0 = (64, 48), 1_700_000_000_000_000_000
SRC = Path(__file__).resolve().parents[1] / "src"


@pytest.fixture(autouse=True)
def loopback(monkeypatch, request):
    """The loopback configuration and a domain of this test's own, for every participant it opens."""
    offset = [n.name for n in request.session.items if n.fspath == request.node.fspath].index(request.node.name) % 5
    monkeypatch.setenv("CYCLONEDDS_URI", LOOPBACK)
    monkeypatch.setenv("ROS_DOMAIN_ID", str(DOMAIN + offset))
    return DOMAIN + offset


class Peer:
    """The second participant: publishes inputs on ROS 2's names, collects every output."""

    OUTPUTS = {"/wasr/labels": ros.IMAGE, "/wasr/overlay/compressed": ros.COMPRESSED,
               "/wasr/obstacles": ros.DETECTIONS, "/wasr/water_edge": ros.POLYGON, "/diagnostics": ros.DIAGNOSTICS}

    def __init__(self, inputs: dict):
        self.participant, self.got, self._changed = dds.Participant(), {}, threading.Condition()
        for topic, msgtype in self.OUTPUTS.items():
            self.participant.reader(topic, msgtype, lambda m, t=topic: self._add(t, m), pytest.fail, qos=dds.LATEST)
        self.writers = {topic: self.participant.writer(topic, msgtype, qos=dds.SENSOR_DATA)
                        for topic, msgtype in inputs.items()}

    def _add(self, topic, message):
        with self._changed:
            self.got.setdefault(topic, []).append(message)
            self._changed.notify_all()

    def wait(self, topic: str, count: int, timeout: float = 30.0) -> list:
        with self._changed:
            assert self._changed.wait_for(lambda: len(self.got.get(topic, [])) >= count, timeout), (topic, self.got)
            return list(self.got[topic])

    def matched(self, timeout: float = 10.0) -> None:
        """Wait until every input writer reaches the node's reader."""
        deadline = time.monotonic() + timeout
        while not all(w.matched for w in self.writers.values()):
            assert time.monotonic() < deadline, "the node's readers were not discovered"
            time.sleep(0.02)


def until(condition, timeout: float = 10.0) -> None:
    deadline = time.monotonic() + timeout
    while not condition():
        assert time.monotonic() < deadline, "timed out"
        time.sleep(0.01)


def detector(model="wasr_resnet18_imu", delay=0.0):
    from wasr.inference.detector import Detector

    found = Detector(model, None, backend="torch", size=SIZE)
    if delay:
        detect = found.detect
        found.detect = lambda *a, **k: (time.sleep(delay), detect(*a, **k))[1]
    return found


@contextmanager
def running(node: Node, inputs: dict):
    """The node's run in a thread and a :class:`Peer` with writers of ``inputs``; yields (peer, results), whose
    ``run`` is the node's once it ended (by its max_frames; stopped when the block ends otherwise)."""
    stop, results = StopOnSignal(), {}
    thread = threading.Thread(target=lambda: results.setdefault("run", node.run(stop)), daemon=True)
    thread.start()
    peer = Peer(inputs)
    try:
        yield peer, results
        if node.spec.max_frames is not None:
            thread.join(10)
    finally:
        stop.requested = True
        thread.join(10)
        peer.participant.close()
    assert not thread.is_alive() and "run" in results


def scene(index: int) -> np.ndarray:
    """A frame: sky above a tilted horizon, water below, a dark block on it."""
    w, h = SIZE
    y, x = np.mgrid[0:h, 0:w]
    rgb = np.where((y > h * 0.45 + (x - w / 2) * 0.1 * (index - 1))[..., None], [30, 80, 140], [180, 200, 230])
    rgb[26:34, 10 + 8 * index:20 + 8 * index] = 20
    return (rgb + np.random.default_rng(index).integers(0, 20, rgb.shape)).astype(np.uint8)


def test_types_are_ros2s():
    """The DDS types carry ROS 2's names and serialize as ROS 2 (and the bag writer) does; uint8[] as bytes."""
    from mcap_ros2._dynamic import serialize_dynamic

    h = ros.header(T0 + 5, "cam")
    found = {"obstacles": [{"bbox": [1, 2, 3, 4], "range_m": 10.0, "bearing_deg": 5.0, "range_error_m": 1.0}],
             "water_edge": [[0, 1], [2, 3]], "edge_distance_m": [5.0, None]}
    messages = {ros.IMAGE: ros.image_message(scene(0), h, "bgr8"), ros.COMPRESSED: ros.compressed_message(scene(0), h),
                ros.IMU: ros.imu_message(h, ros.quaternion_from_rpy(3, 4)),
                ros.CAMERA_INFO: ros.camera_info_message(h, np.eye(3), SIZE),
                ros.DETECTIONS: ros.detections_message(found, h), ros.POLYGON: ros.water_edge_message(found, h),
                ros.DIAGNOSTICS: ros.diagnostics_message(h, "wasr", 1, "no image", {"frames in": 0})}
    for msgtype, message in messages.items():
        short = ros._short(msgtype)
        cdr = dds.to_message(msgtype, message).serialize()
        assert cdr == serialize_dynamic(short, ros.definition(msgtype))[short](message), msgtype
        assert cdr[:4] == b"\x00\x01\x00\x00"  # CDR little endian, as ROS 2 writes it
    assert dds.message_class(ros.IMAGE).__idl_typename__ == "sensor_msgs::msg::dds_::Image_"
    assert dds.message_class(ros.DETECTIONS).__idl_typename__ == "vision_msgs::msg::dds_::Detection2DArray_"
    assert dds.topic_name("/wasr/labels") == "rt/wasr/labels"
    image = dds.message_class(ros.IMAGE).deserialize(dds.to_message(ros.IMAGE, messages[ros.IMAGE]).serialize())
    assert isinstance(image.data, bytes) and np.array_equal(ros.image_array(image, "x"), scene(0))


def test_qos_profiles_read_from_discovery_as_rosbag2_records_them():
    """A publisher's Cyclone DDS QoS as the profile a recording keeps, in rosbag2's YAML (read by rosbags)."""
    from cyclonedds.core import Policy
    from cyclonedds.qos import Qos
    from rosbags.rosbag2.metadata import parse_qos

    from wasr.data.ros_qos import SENSOR_DATA, QoS, channel_metadata

    latched = dds._profile(Qos(Policy.Reliability.Reliable(max_blocking_time=1), Policy.History.KeepAll,
                               Policy.Durability.TransientLocal))
    assert latched == QoS(True, 0, True)
    assert dds._profile(dds._qos(SENSOR_DATA)) == SENSOR_DATA
    parsed = parse_qos(channel_metadata([latched, SENSOR_DATA])["offered_qos_profiles"])
    assert [(q.reliability.name, q.history.name, q.depth, q.durability.name) for q in parsed] == [
        ("RELIABLE", "KEEP_ALL", 0, "TRANSIENT_LOCAL"), ("BEST_EFFORT", "KEEP_LAST", 5, "VOLATILE")]
    assert parsed[0].deadline.sec == 9223372036 and parsed[0].deadline.nsec == 854775807  # infinite
    assert channel_metadata([]) == {"offered_qos_profiles": ""}  # none discovered: rosbag2's empty list


def test_loopback_only(loopback):
    """The configuration in force: loopback interface, no multicast, 127.0.0.1 the only peer, our domain."""
    uri = os.environ["CYCLONEDDS_URI"]
    assert uri == LOOPBACK and '<NetworkInterface address="127.0.0.1"/>' in uri
    assert "<AllowMulticast>false</AllowMulticast>" in uri and uri.count("<Peer ") == 1
    assert '<Peer address="127.0.0.1"/>' in uri
    participant = dds.Participant()
    try:
        assert participant.domain_id == loopback != 0
        groups = Path("/proc/net/igmp").read_text() if Path("/proc/net/igmp").exists() else ""
        assert "010000EF" not in groups.upper().replace(" ", "")  # SPDP's 239.255.0.1 is never joined
    finally:
        participant.close()


def test_outputs_equal_wasr_predict(tmp_path):
    """Image, Imu and CameraInfo in; every output topic out with the input's header, labels as `wasr predict`
    gives on a bag of the same messages."""
    found = detector()
    K = np.array([[60.0, 0, 32], [0, 60, 24], [0, 0, 1]])
    frames = [(T0 + i * 100_000_000, scene(i)) for i in range(3)]
    imu = [(T0 + i * 20_000_000 - 200_000_000, ros.quaternion_from_rpy(2 * math.sin(i / 5), 3 + i * 0.1))
           for i in range(30)]
    info = ros.camera_info_message(ros.header(T0 - 300_000_000, "cam"), K, SIZE)
    spec = NodeSpec(BagOptions("/camera/image_raw", "/imu/data", "/camera/camera_info", camera_height=2.0),
                    max_frames=3)
    node = Node(found, spec)
    inputs = {"/camera/image_raw": ros.IMAGE, "/imu/data": ros.IMU, "/camera/camera_info": ros.CAMERA_INFO}
    with running(node, inputs) as (peer, results):
        peer.matched()
        peer.writers["/camera/camera_info"](info)
        for stamp, q in imu:
            peer.writers["/imu/data"](ros.imu_message(ros.header(stamp, "imu_link"), q))
            time.sleep(0.002)
        for count, (stamp, rgb) in enumerate(frames, start=1):
            peer.writers["/camera/image_raw"](ros.image_message(rgb, ros.header(stamp, "camera_optical"), "rgb8"))
            peer.wait("/wasr/labels", count)
        for topic in ("/wasr/overlay/compressed", "/wasr/obstacles", "/wasr/water_edge"):
            assert [ros.stamp_ns(m.header) for m in peer.wait(topic, 3)] == [s for s, _ in frames], topic
        labels = peer.wait("/wasr/labels", 3)
    assert results["run"].written == 3 and not results["run"].failed
    assert [ros.stamp_ns(m.header) for m in labels] == [s for s, _ in frames]
    assert {m.header.frame_id for m in labels} == {"camera_optical"} and labels[0].encoding == "mono8"
    assert node.counts.received == 3 and node.counts.dropped == 0 and not node.counts.malformed

    bag = tmp_path / "same.mcap"
    with BagWriter(bag) as writer:
        writer.write("/camera/camera_info", ros.CAMERA_INFO, info, T0 - 300_000_000)
        for stamp, q in imu:
            writer.write("/imu/data", ros.IMU, ros.imu_message(ros.header(stamp, "imu_link"), q), stamp)
        for stamp, rgb in frames:
            writer.write("/camera/image_raw", ros.IMAGE, ros.image_message(rgb, ros.header(stamp, "camera_optical"),
                                                                           "rgb8"), stamp)
    from wasr.inference.predict import predict
    from wasr.inference.spec import PredictSpec

    predict(found, PredictSpec(str(bag), tmp_path / "pred", bag=spec.topics))
    expected = [ros.image_array(m, "")[..., 0] for _, m in Bag(tmp_path / "pred" / "same.wasr.mcap").messages(
        "/wasr/labels")]
    assert len(expected) == 3
    for got, want in zip(labels, expected):
        assert np.array_equal(np.frombuffer(got.data, np.uint8).reshape(SIZE[1], SIZE[0]), want)
    assert len({np.asarray(w).tobytes() for w in expected}) > 1  # the frames differ: the comparison means something


def test_compressed_and_malformed_messages():
    """CompressedImage on a .../compressed topic; malformed images and IMU samples are counted and skipped."""
    found = detector("wasr_resnet18")
    node = Node(found, NodeSpec(BagOptions("/cam/image/compressed"), max_frames=1))
    with running(node, {"/cam/image/compressed": ros.COMPRESSED}) as (peer, results):
        peer.matched()
        publish = peer.writers["/cam/image/compressed"]
        publish({"header": ros.header(T0, "cam"), "format": "tiff", "data": b"II*\x00"})  # not jpeg or png
        until(lambda: sum(node.counts.malformed.values()) == 1)  # decoded one at a time: a newer one would drop it
        publish({"header": ros.header(T0 + 1, "cam"), "format": "jpeg", "data": b"\xff\xd8 not a jpeg"})
        until(lambda: sum(node.counts.malformed.values()) == 2)
        publish(ros.compressed_message(scene(1), ros.header(T0 + 2, "cam"), "png"))
        labels = peer.wait("/wasr/labels", 1)
    assert node.counts.malformed == {"/cam/image/compressed": 2} and results["run"].written == 1
    assert ros.stamp_ns(labels[0].header) == T0 + 2
    want = found.detect(scene(1)).labels
    assert np.array_equal(np.frombuffer(labels[0].data, np.uint8).reshape(want.shape), want)


def test_malformed_imu_and_image_are_skipped():
    """An Image whose step does not fit its data, one in another encoding, and IMU samples without an orientation
    are logged, counted and skipped; the node goes on."""
    node = Node(detector("wasr_resnet18"), NodeSpec(BagOptions("/camera/image_raw", "/imu", calibration=None,
                                                               camera_info_topic="/info"), max_frames=1))
    inputs = {"/camera/image_raw": ros.IMAGE, "/imu": ros.IMU, "/info": ros.CAMERA_INFO}
    with running(node, inputs) as (peer, results):
        peer.matched()
        good = ros.image_message(scene(0), ros.header(T0, "cam"), "rgb8")
        peer.writers["/camera/image_raw"](good | {"step": 1000})
        until(lambda: node.counts.malformed.get("/camera/image_raw") == 1)
        peer.writers["/camera/image_raw"](good | {"encoding": "rgba8"})
        peer.writers["/imu"](ros.imu_message(ros.header(T0), (0.0, 0.0, 0.0, 0.0)))  # no rotation
        unknown = ros.imu_message(ros.header(T0 + 1), (0.0, 0.0, 0.0, 1.0)) | {"orientation_covariance": [-1.0] * 9}
        peer.writers["/imu"](unknown)
        peer.writers["/info"](ros.camera_info_message(ros.header(T0), np.zeros((3, 3)), SIZE))  # no K
        until(lambda: sum(node.counts.malformed.values()) == 5)
        for i in range(-5, 6):
            peer.writers["/imu"](ros.imu_message(ros.header(T0 + i * 50_000_000), (0.0, 0.0, 0.0, 1.0)))
        peer.writers["/info"](ros.camera_info_message(ros.header(T0), np.diag([60.0, 60, 1]), SIZE))
        time.sleep(0.2)
        peer.writers["/camera/image_raw"](good)
        peer.wait("/wasr/labels", 1)
    assert node.counts.malformed == {"/camera/image_raw": 2, "/imu": 2, "/info": 1}
    assert results["run"].written == 1 and not results["run"].failed


def test_slow_inference_drops_frames_keeps_newest():
    """Frames published faster than inference are dropped (counted), never queued: the newest is run next."""
    node = Node(detector("wasr_resnet18", delay=0.6), NodeSpec(max_frames=2))
    with running(node, {"/camera/image_raw": ros.IMAGE}) as (peer, results):
        peer.matched()
        publish = peer.writers["/camera/image_raw"]
        publish(ros.image_message(scene(0), ros.header(T0, "cam"), "rgb8"))
        until(lambda: node.counts.received == 1)
        time.sleep(0.05)  # the loop has taken it: inference (0.6 s) runs
        for i in range(1, 9):
            publish(ros.image_message(scene(i % 3), ros.header(T0 + i, "cam"), "rgb8"))
            time.sleep(0.02)
        labels = peer.wait("/wasr/labels", 2)
    assert [ros.stamp_ns(m.header) for m in labels] == [T0, T0 + 8]
    assert node.counts.received == 9 and node.counts.dropped == 7 and results["run"].written == 2


def test_fresh_pacing_waits_for_the_next_image_only_when_the_newest_is_stale():
    """A third of the camera's period old or more (and not yet a period): wait until the next is due (and a sixth
    of a period's grace); younger, or with the period unknown (fewer than 3 images), or the camera late: take it."""
    from wasr.inference.sources.topics import Period

    period = Period()
    for at in (10.0, 10.1, 10.2):
        assert period.wait(at + 0.05) == 0.0  # not known before three arrivals
        period.arrived(at)
    assert period.wait(10.2 + 0.02) == 0.0  # fresh enough
    assert period.wait(10.2 + 0.05) == pytest.approx(0.1 * 7 / 6 - 0.05)
    assert period.wait(10.2 + 0.099) == pytest.approx(0.1 * 7 / 6 - 0.099)
    assert period.wait(10.2 + 0.15) == 0.0  # the camera is late: do not wait on it
    with pytest.raises(InputError, match="--pacing 'slow': choose fresh or newest"):
        NodeSpec(pacing="slow")


def test_cli_node_sigint_diagnostics_and_record(tmp_path, loopback):
    """`wasr ros2` as a process: diagnostics say the camera is silent, then publishes labels; SIGINT ends it
    within 2 s with status 0 or 130 and the recording is a whole bag of inputs and outputs."""
    record = tmp_path / "run.mcap"
    env = {**os.environ, "PYTHONPATH": str(SRC), "OMP_NUM_THREADS": "1"}
    process = subprocess.Popen([sys.executable, "-m", "wasr", "ros2", "--random-weights", "--model", "wasr_resnet18",
                                "--size", "64x48", "--backend", "torch", "--frame-id", "boat", "--record",
                                str(record)], env=env, stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True)
    peer = Peer({"/camera/image_raw": ros.IMAGE})
    try:
        diagnostics = peer.wait("/diagnostics", 1, timeout=60)[0].status[0]
        assert diagnostics.level == 1 and "no image on /camera/image_raw" in diagnostics.message
        assert {v.key for v in diagnostics.values} >= {"frames in", "frames out", "frames dropped", "backend",
                                                       "latency p50 (ms)"}
        peer.matched()
        peer.writers["/camera/image_raw"](ros.image_message(scene(1), ros.header(T0, "cam"), "rgb8"))
        label = peer.wait("/wasr/labels", 1)[0]
        assert label.header.frame_id == "boat" and ros.stamp_ns(label.header) == T0
        after = peer.wait("/diagnostics", len(peer.got["/diagnostics"]) + 1, timeout=5)[-1].status[0]
        assert {v.key: v.value for v in after.values}["frames out"] == "1"
        assert process.stdout.readline().startswith("wasr ros2: wasr_resnet18 (torch) on /camera/image_raw")
        started = time.monotonic()
        process.send_signal(signal.SIGINT)
        progress = process.stdout.readline()  # stderr (here in stdout) is no terminal: a progress line as it ends
        summary = process.stdout.readline()  # after the node stopped: outputs final, participant gone
        stopped = time.monotonic() - started
        code = process.wait(timeout=10)
        ended = time.monotonic() - started
    finally:
        if process.poll() is None:
            process.kill()
        peer.participant.close()
    assert code in (0, 130) and stopped < 2.0 and ended < 2.0, (code, stopped, ended)  # the process gone too
    assert progress.startswith("wasr ros2 (torch): done, 1 frames in ")
    assert summary.startswith("1 frames in, 1 out, 0 dropped")
    bag = Bag(record)
    assert bag.counts["/camera/image_raw"] == 1 and bag.counts["/wasr/labels"] == 1
    assert bag.topics["/wasr/obstacles"] == ros.DETECTIONS and bag.counts["/wasr/overlay/compressed"] == 1
    from rosbags.rosbag2.metadata import parse_qos
    from mcap.reader import make_reader

    with record.open("rb") as f:  # the QoS each topic's publisher offered, as rosbag2 records it
        offered = {c.topic: [(q.reliability.name, q.depth) for q in parse_qos(c.metadata["offered_qos_profiles"])]
                   for c in make_reader(f).get_summary().channels.values()}
    assert offered == {"/camera/image_raw": [("BEST_EFFORT", 5)]} | {
        t: [("RELIABLE", 1)] for t in ("/wasr/labels", "/wasr/obstacles", "/wasr/water_edge", "/wasr/overlay/compressed")}


def test_foxglove_live_view():
    """A Foxglove client on 127.0.0.1 sees the channels advertised and receives the frame's annotations."""
    pytest.importorskip("foxglove")
    aiohttp = pytest.importorskip("aiohttp")
    import asyncio
    import json
    import struct

    node = Node(detector("wasr_resnet18"), NodeSpec(foxglove="127.0.0.1:0"))

    async def client(peer):
        async with aiohttp.ClientSession() as session, session.ws_connect(
                f"ws://127.0.0.1:{node.foxglove.port}", protocols=["foxglove.sdk.v1"]) as ws:
            channels = {}
            while len(channels) < 4:
                message = json.loads((await ws.receive(timeout=10)).data)
                if message["op"] == "advertise":
                    channels |= {c["topic"]: c for c in message["channels"]}
            await ws.send_str(json.dumps({"op": "subscribe", "subscriptions": [
                {"id": 7, "channelId": channels["/wasr/obstacles"]["id"]}]}))
            await asyncio.sleep(0.3)
            peer.writers["/camera/image_raw"](ros.image_message(scene(1), ros.header(T0, "cam"), "rgb8"))
            while True:
                message = await ws.receive(timeout=20)
                if message.type == aiohttp.WSMsgType.BINARY and message.data[0] == 1:
                    return channels, struct.unpack_from("<IQ", message.data, 1)

    with running(node, {"/camera/image_raw": ros.IMAGE}) as (peer, results):
        until(lambda: node.foxglove is not None)
        peer.matched()
        channels, (subscription, log_time) = asyncio.run(client(peer))
    assert set(channels) == {"/wasr/image", "/wasr/overlay", "/wasr/obstacles", "/wasr/water_edge"}
    assert channels["/wasr/obstacles"]["schemaName"] == "foxglove.ImageAnnotations"
    assert channels["/wasr/image"]["schemaName"] == "foxglove.CompressedImage"
    assert subscription == 7 and log_time == T0 and results["run"].written == 1


@pytest.mark.parametrize("args, message", [
    (["--namespace", "1wasr"], "not a ROS 2 name"),
    (["--record", "run.bag"], "name it FILE.mcap"),
    (["--model", "wasr_resnet18_imu"], "needs a horizon for every frame"),
    (["--imu-topic", "/imu"], "needs the camera"),
    (["--imu-rotation", "0,0,0,0"], "no length"),
    (["--foxglove", "localhost:port"], "give [HOST:]PORT"),
])
def test_cli_refuses(args, message):
    from typer.testing import CliRunner

    from wasr.cli import app

    options = ["ros2", "--random-weights", "--model", "wasr_resnet18", *args]
    result = CliRunner().invoke(app, options)
    assert result.exit_code == 2 and message in result.output, result.output
