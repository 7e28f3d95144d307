"""The ROS 2 node on DDS: transport of large images, and the live node end to end.

    .venv/bin/python benchmarks/ros2.py transport
    .venv/bin/python benchmarks/ros2.py live --model wasr_resnet18_imu --fps 10 --seconds 30

Every participant runs on loopback only (:data:`wasr.data.dds.LOOPBACK`: 127.0.0.1, multicast off,
127.0.0.1 the only peer, and a 4 MB socket receive buffer) in a domain of its own.

- ``codec``: a 1280x720 rgb8 ``sensor_msgs/Image`` to CDR and back, with the binding's machine
  for ``sequence<uint8>`` (a Python int per byte) and with ours (``bytes`` as one block); median of 5.
- ``transport``: a second process publishes 1280x720 rgb8 images at 10 frames/s stamped with the
  wall clock at the publish call; the node's source (:class:`~wasr.inference.sources.topics.TopicSource`)
  yields them as frames for the detector: publish -> detector input.  The other way, the node's
  :class:`~wasr.inference.sinks.topics.Publish` publishes 1280x720 mono8 labels to a subscriber in
  the other process: detector -> subscriber.  p50 and p95 over 30 frames each.
- ``live``: ``wasr ros2`` (random seeded weights, ``--backend``) in its own process; this one publishes
  640x480 rgb8 images at ``--fps`` with IMU at 100 Hz and CameraInfo, and reads ``/wasr/labels``:
  frames/s out, latency from the image's publish to its labels' arrival (p50, p95), drop rate.
"""

from __future__ import annotations

import argparse
import json
import os
import statistics
import subprocess
import sys
import threading
import time
from pathlib import Path

os.environ.setdefault("OMP_NUM_THREADS", str(os.cpu_count()))
ROOT = Path(__file__).resolve().parents[1]

import numpy as np  # noqa: E402

from wasr.data import dds, ros_messages as ros  # noqa: E402

# the loopback configuration, with a socket receive buffer that holds a whole 1280x720 frame: without it
# the kernel drops a best-effort frame's datagrams and no frame of that size arrives
os.environ["CYCLONEDDS_URI"] = dds.LOOPBACK.replace("</General>", "</General><Internal><SocketReceiveBufferSize "
                                                "min=\"4MB\"/></Internal>")
os.environ.setdefault("ROS_DOMAIN_ID", str(150 + os.getpid() % 50))

HD = (1280, 720)


def percentiles(values) -> dict:
    values = sorted(values)
    return {"n": len(values), "p50_ms": round(1e3 * statistics.median(values), 2),
            "p95_ms": round(1e3 * values[min(len(values) - 1, int(0.95 * len(values)))], 2)}


def codec() -> dict:
    import dataclasses
    import types

    import cyclonedds.idl.types as t
    from cyclonedds.idl import IdlStruct

    body = {"__annotations__": {"data": t.sequence[t.uint8]}}  # the binding's own machine for uint8[]
    Plain = dataclasses.dataclass(types.new_class("Plain", (IdlStruct,), {"typename": "bench::Plain"},
                                                  lambda namespace: namespace.update(body)))

    pixels = np.random.default_rng(0).integers(0, 255, (HD[1], HD[0], 3), np.uint8)
    message = dds.to_message(ros.IMAGE, ros.image_message(pixels, ros.header(0), "rgb8"))
    result = {}
    for name, value, cls in (("sequence<uint8> (binding)", Plain(data=pixels.tobytes()), Plain),
                             ("bytes block (wasr)", message, type(message))):
        times = []
        for _ in range(5):
            start = time.perf_counter()
            cls.deserialize(value.serialize())
            times.append(time.perf_counter() - start)
        result[name] = round(1e3 * statistics.median(times), 1)
    return {"codec_ms (serialize + deserialize, 1280x720 rgb8)": result}


def publisher(kind: str, frames: int, fps: float) -> None:
    """The second process: publish HD images, or read HD labels and print their latencies."""
    participant = dds.Participant()
    if kind == "images":
        write = participant.writer("/camera/image_raw", ros.IMAGE, qos=dds.SENSOR_DATA)
        while not write.matched:
            time.sleep(0.01)
        time.sleep(0.5)
        pixels = np.random.default_rng(1).integers(0, 255, (HD[1], HD[0], 3), np.uint8)
        for _ in range(frames):
            write(ros.image_message(pixels, ros.header(time.time_ns(), "cam"), "rgb8"))
            time.sleep(1 / fps)
    else:
        got, done = [], threading.Event()

        def arrived(message) -> None:
            got.append(time.time_ns() - ros.stamp_ns(message.header))
            if len(got) == frames:
                done.set()

        participant.reader("/wasr/labels", ros.IMAGE, arrived, print, qos=dds.LATEST)
        print("ready", flush=True)
        done.wait(60)
        print(json.dumps(got), flush=True)
    participant.close()


def transport(frames: int = 30) -> dict:
    from wasr.data.frames import Frame
    from wasr.inference.detector import Detection
    from wasr.inference.loop import StopOnSignal
    from wasr.inference.sinks.topics import Publish
    from wasr.inference.sources.bag import BagOptions
    from wasr.inference.sources.topics import TopicSource
    from wasr.models import get_config
    from wasr.postprocess import postprocess

    participant, stop = dds.Participant(), StopOnSignal()
    source = TopicSource(participant, BagOptions("/camera/image_raw"), get_config("wasr_resnet18"), stop, frames)
    child = subprocess.Popen([sys.executable, __file__, "child", "images", str(frames), "10"])
    inbound = [time.time_ns() - frame.record["stamp"] for frame in source]
    child.wait(60)
    source.close()

    child = subprocess.Popen([sys.executable, __file__, "child", "labels", str(frames), "10"], stdout=subprocess.PIPE,
                             text=True)
    assert child.stdout.readline().strip() == "ready"
    sink = Publish(participant, "wasr", None, source.counts, lambda frame: time.monotonic())
    while not sink._publish["labels"].matched:
        time.sleep(0.01)
    time.sleep(0.5)
    labels = np.random.default_rng(2).integers(0, 3, (HD[1], HD[0]), np.uint8)
    detection = Detection(labels, postprocess(labels))
    image = np.zeros((HD[1], HD[0], 3), np.uint8)
    for index in range(frames):  # stamped at the sink's write: it builds the four messages, labels first
        sink.write(Frame(str(index), index, None, image, record={"stamp": time.time_ns(), "frame_id": "cam"}),
                   detection)
        time.sleep(0.1)
    outbound = json.loads(child.stdout.readline())
    child.wait(60)
    participant.close()
    return {"publish -> detector input (1280x720 rgb8)": percentiles(np.array(inbound) / 1e9)
            | {"dropped": source.counts.dropped},
            "detector -> subscriber (1280x720 mono8 labels)": percentiles(np.array(outbound) / 1e9)}


def live(model: str, fps: float, seconds: float, backend: str, pacing: str) -> dict:
    """``wasr ros2`` in its own process; images (640x480), IMU and CameraInfo from here; labels read here."""
    from wasr.data.synthetic import generate_sequence
    from wasr.geometry.calibration import Calibration
    from wasr.inference.detector import Detector

    frames = list(generate_sequence(seed=3, frames=10, size=(640, 480)))
    detector, times = Detector(model, None, backend=backend), []
    for frame in frames[:3] + frames * 2:  # one inference, alone, for the comparison: 3 to warm up, 20 timed
        start = time.perf_counter()
        detector.detect(frame.image, roll=1.0, pitch=2.0, calibration=Calibration(frame.K, None, (640, 480)))
        times.append(time.perf_counter() - start)
    inference, detector = statistics.median(times[3:]), None
    participant = dds.Participant()
    images = participant.writer("/camera/image_raw", ros.IMAGE, qos=dds.SENSOR_DATA)
    imu = participant.writer("/imu/data", ros.IMU, qos=dds.SENSOR_DATA)
    info = participant.writer("/camera/camera_info", ros.CAMERA_INFO, qos=dds.SENSOR_DATA)
    published, arrived = {}, {}
    participant.reader("/wasr/labels", ros.IMAGE, lambda m: arrived.setdefault(ros.stamp_ns(m.header), time.time_ns()),
                       print, qos=dds.LATEST)
    node = subprocess.Popen([sys.executable, "-m", "wasr", "ros2", "--random-weights", "--model", model, "--backend",
                             backend, "--imu-topic", "/imu/data", "--camera-info-topic", "/camera/camera_info",
                             "--pacing", pacing],
                            env={**os.environ, "PYTHONPATH": str(ROOT / "src"), "OMP_NUM_THREADS": str(os.cpu_count())},
                            stdout=subprocess.PIPE, text=True)
    stop = threading.Event()
    try:
        print(node.stdout.readline().strip(), file=sys.stderr)
        while not (images.matched and imu.matched and info.matched):
            time.sleep(0.05)

        def inertial() -> None:
            while not stop.wait(0.01):
                now = time.time_ns()
                imu(ros.imu_message(ros.header(now, "imu_link"), ros.quaternion_from_rpy(1.0, 2.0)))
                if now // 10_000_000 % 100 == 0:
                    info(ros.camera_info_message(ros.header(now, "cam"), frames[0].K, (640, 480)))

        threading.Thread(target=inertial, daemon=True).start()
        info(ros.camera_info_message(ros.header(time.time_ns(), "cam"), frames[0].K, (640, 480)))
        time.sleep(1.0)
        warm = time.monotonic() + 5.0  # the first frames: the backend's warm-up, not counted
        end = warm + seconds
        index = 0
        while time.monotonic() < end:
            stamp = time.time_ns()
            images(ros.image_message(frames[index % len(frames)].image, ros.header(stamp, "cam"), "rgb8"))
            if time.monotonic() >= warm:
                published[stamp] = True
            index += 1
            time.sleep(max(0.0, 1 / fps - (time.time_ns() - stamp) / 1e9))
        time.sleep(3.0)
    finally:
        stop.set()
        node.send_signal(2)
        print(node.communicate(timeout=30)[0].strip(), file=sys.stderr)
        participant.close()
    counted = {s: arrived[s] - s for s in published if s in arrived}
    return {"model": model, "backend": backend, "pacing": pacing, "inference_alone_ms": round(1e3 * inference, 1), "camera_fps": fps,
            "seconds": seconds, "input": "640x480 rgb8",
            "frames_published": len(published), "frames_out": len(counted),
            "fps_out": round(len(counted) / seconds, 2), "drop_rate": round(1 - len(counted) / len(published), 3),
            "latency": percentiles(np.array(list(counted.values())) / 1e9)}


def main() -> None:
    parser = argparse.ArgumentParser()
    parser.add_argument("what", choices=["codec", "transport", "live", "child"])
    parser.add_argument("args", nargs="*")
    parser.add_argument("--model", default="wasr_resnet18_imu")
    parser.add_argument("--backend", default="torch")
    parser.add_argument("--fps", type=float, default=10.0)
    parser.add_argument("--seconds", type=float, default=30.0)
    parser.add_argument("--pacing", default="fresh", choices=["fresh", "newest"])
    options = parser.parse_args()
    if options.what == "child":
        publisher(options.args[0], int(options.args[1]), float(options.args[2]))
        return
    result = {"codec": codec, "transport": lambda: codec() | transport(),
              "live": lambda: live(options.model, options.fps, options.seconds, options.backend,
                                   options.pacing)}[options.what]()
    print(json.dumps(result, indent=1))


if __name__ == "__main__":
    main()
