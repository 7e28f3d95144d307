"""`wasr synth --layout rosbag` -> `wasr predict BAG.mcap` -> the output bag read back with mcap-ros2-support."""

from __future__ import annotations

import json

import numpy as np
import pytest
from typer.testing import CliRunner

pytest.importorskip("mcap_ros2")

from mcap.reader import make_reader  # noqa: E402
from mcap_ros2.decoder import DecoderFactory  # noqa: E402

from wasr.cli import app  # noqa: E402
from wasr.data import ros_messages as ros  # noqa: E402
from wasr.data.rosbag import Bag, BagWriter  # noqa: E402
from wasr.data.synthetic import generate_sequence  # noqa: E402
from wasr.data.synthetic.writers import ROSBAG_TOPICS, write_rosbag  # noqa: E402
from wasr.errors import InputError  # noqa: E402
from wasr.geometry import Offsets  # noqa: E402
from wasr.inference.detector import Detector  # noqa: E402
from wasr.data.frames import Selection  # noqa: E402
from wasr.inference.predict import predict as run_predict  # noqa: E402
from wasr.inference.sinks.bag import TOPICS  # noqa: E402
from wasr.inference.sources.bag import BagOptions  # noqa: E402
from wasr.inference.spec import PredictSpec  # noqa: E402

FRAMES = 3
TYPES = {TOPICS["labels"]: ros.IMAGE, TOPICS["overlay"]: ros.COMPRESSED, TOPICS["obstacles"]: ros.DETECTIONS,
         TOPICS["water_edge"]: ros.POLYGON}


def cli(*args):
    return CliRunner().invoke(app, [str(a) for a in args])


@pytest.fixture(scope="module")
def synthetic(tmp_path_factory):
    """A synthetic input bag and its truth."""
    root = tmp_path_factory.mktemp("bag")
    result = cli("synth", "--layout", "rosbag", "--out", root, "--frames", FRAMES, "--size", "64x48", "--seed", 4)
    assert result.exit_code == 0, result.output
    return root / "synthetic.mcap", json.loads((root / "synthetic_truth.json").read_text())


@pytest.fixture(scope="module")
def detector():
    return Detector("wasr_resnet18_imu", backend="torch", size=(64, 48))


def by_topic(path, topics=None) -> dict[str, list]:
    """{topic: [(schema, message record, decoded message)]} as mcap-ros2-support reads the file."""
    found = {}
    with open(path, "rb") as f:
        reader = make_reader(f, decoder_factories=[DecoderFactory()])
        for schema, channel, record, decoded in reader.iter_decoded_messages(topics):
            found.setdefault(channel.topic, []).append((schema, record, decoded))
    return found


def offered_qos(path) -> dict[str, list]:
    """{topic: the QoS profiles its channel records}, as rosbags (an independent reader of rosbag2's YAML) parses them."""
    from rosbags.rosbag2.metadata import parse_qos

    with open(path, "rb") as f:
        channels = make_reader(f).get_summary().channels.values()
    return {c.topic: [(q.reliability.name, q.history.name, q.depth) for q in parse_qos(c.metadata["offered_qos_profiles"])]
            for c in channels}


def predict(source, out, *extra):
    return cli("predict", source, "--out", out, "--model", "wasr_resnet18_imu", "--random-weights", "--size", "64x48",
               "--backend", "torch", "--image-topic", ROSBAG_TOPICS["image"], *extra)


def test_the_synthetic_bag_holds_images_imu_and_camera_info_of_the_sequence(synthetic, tmp_path):
    path, truth = synthetic
    again = write_rosbag(generate_sequence(4, FRAMES, (64, 48)), tmp_path / "again.mcap")
    assert again.read_bytes() == path.read_bytes()  # same seed, same bytes
    messages = by_topic(path)
    assert {t: m[0][0].name for t, m in messages.items()} == {
        ROSBAG_TOPICS["image"]: ros.IMAGE, ROSBAG_TOPICS["imu"]: ros.IMU, ROSBAG_TOPICS["camera_info"]: ros.CAMERA_INFO}
    assert offered_qos(path) == {t: [("BEST_EFFORT", "KEEP_LAST", 5)] for t in ROSBAG_TOPICS.values()}  # a sensor's
    assert all(len(m) == FRAMES for m in messages.values())
    frames = list(generate_sequence(4, FRAMES, (64, 48)))
    for (_, record, image), frame, true in zip(messages[ROSBAG_TOPICS["image"]], frames, truth["frames"]):
        assert (image.encoding, image.width, image.height) == ("rgb8", 64, 48)
        assert np.array_equal(np.frombuffer(image.data, np.uint8).reshape(48, 64, 3), frame.image)
        assert ros.stamp_ns(image.header) == record.log_time == true["stamp"] == 1_700_000_000 * 10**9 + round(
            frame.time * 1e9)
    for (_, _, sample), frame in zip(messages[ROSBAG_TOPICS["imu"]], frames):
        q = sample.orientation
        assert np.allclose(ros.camera_angles((q.x, q.y, q.z, q.w)), (frame.imu_roll, frame.imu_pitch), atol=1e-9)
    info = messages[ROSBAG_TOPICS["camera_info"]][0][2]
    assert np.allclose(np.reshape(info.k, (3, 3)), frames[0].K) and (info.width, info.height) == (64, 48)


def test_predict_writes_a_bag_of_results_with_the_inputs_headers(synthetic, tmp_path):
    path, truth = synthetic
    out = tmp_path / "out"
    offsets = truth["imu_offsets"]
    result = predict(path, out, "--imu-topic", ROSBAG_TOPICS["imu"], "--camera-info-topic",
                     ROSBAG_TOPICS["camera_info"], "--roll-offset", offsets["roll"], "--pitch-offset", offsets["pitch"])
    assert result.exit_code == 0, result.output
    assert f"wrote {FRAMES} frames" in result.output
    assert sorted(p.name for p in out.iterdir() if not p.name.startswith(".")) == ["detections.jsonl",
                                                                                  "synthetic.wasr.mcap"]
    messages = by_topic(out / "synthetic.wasr.mcap")
    assert {t: m[0][0].name for t, m in messages.items()} == TYPES
    assert offered_qos(out / "synthetic.wasr.mcap") == {t: [("RELIABLE", "KEEP_LAST", 1)] for t in TYPES}  # the node's
    stamps = [f["stamp"] for f in truth["frames"]]
    for topic, found in messages.items():
        assert [ros.stamp_ns(m.header) for _, _, m in found] == stamps, topic
        assert [record.log_time for _, record, _ in found] == stamps, topic
        assert {m.header.frame_id for _, _, m in found} == {"camera_optical_frame"}
    records = [json.loads(line) for line in (out / "detections.jsonl").read_text().splitlines()]
    assert [r["stamp"] for r in records] == stamps and [r["index"] for r in records] == list(range(FRAMES))
    assert [r["frame"] for r in records] == [f"{i:05d}" for i in range(FRAMES)]  # text, as for images and videos
    assert [r["time"] for r in records] == [s / 1e9 for s in stamps]
    for record, mask, overlay, obstacles, edge in zip(records, *([m for _, _, m in messages[TOPICS[k]]] for k in
                                                                  ("labels", "overlay", "obstacles", "water_edge"))):
        assert (mask.encoding, mask.width, mask.height, mask.step) == ("mono8", 64, 48, 64)
        assert set(np.unique(np.frombuffer(mask.data, np.uint8))) <= {0, 1, 2}
        assert overlay.format == "jpeg" and bytes(overlay.data[:2]) == b"\xff\xd8"
        boxes = [[d.bbox.center.position.x - d.bbox.size_x / 2, d.bbox.center.position.y - d.bbox.size_y / 2,
                  d.bbox.size_x, d.bbox.size_y] for d in obstacles.detections]
        assert np.allclose(boxes, [o["bbox"] for o in record["obstacles"]]) if boxes else not record["obstacles"]
        assert [d.results[0].hypothesis.score for d in obstacles.detections] == [
            o["confidence"] for o in record["obstacles"]]
        assert [[p.x, p.y] for p in edge.polygon.points] == record["water_edge"]

    again = predict(path, out, "--imu-topic", ROSBAG_TOPICS["imu"], "--camera-info-topic",
                    ROSBAG_TOPICS["camera_info"], "--roll-offset", offsets["roll"], "--pitch-offset", offsets["pitch"])
    assert again.exit_code == 0 and f"skipped {FRAMES} already done" in again.output, again.output


def test_a_bag_recorded_again_under_its_name_is_not_skipped_as_done(tmp_path):
    bag = write_rosbag(generate_sequence(4, 2, (64, 48)), tmp_path / "run.mcap")
    out, horizons = tmp_path / "out", ("--imu-topic", ROSBAG_TOPICS["imu"], "--camera-info-topic",
                                        ROSBAG_TOPICS["camera_info"])
    assert predict(bag, out, *horizons).exit_code == 0
    first = (out / "detections.jsonl").read_text()
    write_rosbag(generate_sequence(9, 3, (64, 48)), bag)  # another recording, the same file name
    again = predict(bag, out, *horizons)
    assert again.exit_code == 2 and "source_file" in again.output and "--overwrite" in again.output, again.output
    assert (out / "detections.jsonl").read_text() == first  # nothing lost
    redone = predict(bag, out, *horizons, "--overwrite")
    assert redone.exit_code == 0 and "wrote 3 frames" in redone.output, redone.output
    assert len((out / "detections.jsonl").read_text().splitlines()) == 3


def test_horizons_come_from_the_imu_at_each_images_stamp(synthetic, detector, tmp_path):
    """With the mounting offsets subtracted, the angles each frame is predicted with are the true ones
    within the IMU's noise, and the camera is the CameraInfo's."""
    path, truth = synthetic
    seen = []
    real = detector.detect
    detector.detect = lambda image, **inputs: seen.append(inputs) or real(image, **inputs)
    try:
        offsets = Offsets(truth["imu_offsets"]["roll"], truth["imu_offsets"]["pitch"])
        options = BagOptions(ROSBAG_TOPICS["image"], ROSBAG_TOPICS["imu"], ROSBAG_TOPICS["camera_info"],
                             offsets=offsets)
        run = run_predict(detector, PredictSpec(path, tmp_path / "out", bag=options))
    finally:
        detector.detect = real
    assert run.written == FRAMES and not run.failed
    for inputs, frame in zip(seen, truth["frames"]):
        assert abs(inputs["roll"] - frame["roll"]) < 0.5 and abs(inputs["pitch"] - frame["pitch"]) < 0.5
        assert np.allclose(inputs["roll"], frame["imu_roll"] - offsets.roll)
        assert inputs["calibration"].size == (64, 48)


def test_an_image_without_an_imu_sample_fails_alone(detector, tmp_path):
    """A frame in an IMU dropout is reported; the others are written."""
    t0 = 1_700_000_000 * 10**9
    frames = list(generate_sequence(1, 3, (64, 48)))
    with BagWriter(tmp_path / "gap.mcap") as bag:
        for i, frame in enumerate(frames):
            stamp = t0 + i * 1_000_000_000
            bag.write("/image", ros.IMAGE, ros.image_message(frame.image, ros.header(stamp), "rgb8"), stamp)
        for stamp in (t0, t0 + 200_000_000, t0 + 1_800_000_000, t0 + 2_000_000_000):  # 1.6 s without a sample
            bag.write("/imu", ros.IMU, ros.imu_message(ros.header(stamp), ros.quaternion_from_rpy(0, 0)), stamp)
        bag.write("/info", ros.CAMERA_INFO, ros.camera_info_message(ros.header(t0), frames[0].K, (64, 48)), t0)
    run = run_predict(detector, PredictSpec(tmp_path / "gap.mcap", tmp_path / "out", bag=BagOptions("/image", "/imu", "/info")))
    assert run.written == 2 and len(run.failed) == 1
    assert "1.6 s apart, more than the 1 s allowed" in run.failed[0]
    labels = by_topic(tmp_path / "out" / "gap.wasr.mcap", [TOPICS["labels"]])[TOPICS["labels"]]
    assert [ros.stamp_ns(m.header) for _, _, m in labels] == [t0, t0 + 2 * 10**9]


def test_an_imu_model_without_imu_or_camera_topics_is_refused_listing_the_topics(synthetic, tmp_path):
    path, _ = synthetic
    for extra in ((), ("--imu-topic", ROSBAG_TOPICS["imu"])):
        result = predict(path, tmp_path / "out", *extra)
        assert result.exit_code == 2, result.output
        assert "wasr_resnet18_imu needs a horizon for every frame: give --imu-topic and --camera-info-topic" in \
            result.output
        assert "/camera/camera_info (sensor_msgs/msg/CameraInfo, 3)" in " ".join(result.output.split())
    assert not (tmp_path / "out").exists()


def test_unknown_topics_and_options_for_other_sources_are_refused(synthetic, tmp_path):
    path, _ = synthetic
    result = cli("predict", path, "--out", tmp_path / "out", "--model", "wasr_resnet18", "--random-weights",
                 "--size", "64x48", "--backend", "torch", "--image-topic", "/camera/image")
    assert result.exit_code == 2
    assert "no topic '/camera/image' (--image-topic); the bag's topics: /camera/camera_info" in " ".join(
        result.output.split())
    missing = cli("predict", path, "--out", tmp_path / "out", "--model", "wasr_resnet18", "--random-weights",
                  "--backend", "torch")
    assert missing.exit_code == 2 and "give the image topic to predict (--image-topic); the bag's image topics: " \
        "/camera/image_raw" in " ".join(missing.output.split())
    folder = cli("predict", tmp_path, "--out", tmp_path / "o2", "--model", "wasr_resnet18", "--random-weights",
                 "--image-topic", "/x")
    assert folder.exit_code == 2 and "--image-topic: for ROS 2 bags (.mcap, .db3)" in folder.output
    angles = predict(path, tmp_path / "o3", "--roll", "1", "--pitch", "2")
    assert angles.exit_code == 2 and "a bag's horizons come from --imu-topic" in " ".join(angles.output.split())
    rotation = predict(path, tmp_path / "o4", "--imu-rotation", "0,0,1")
    assert rotation.exit_code == 2 and "--imu-rotation '0,0,1': give a quaternion x,y,z,w" in rotation.output
    zero = predict(path, tmp_path / "o5", "--imu-rotation", "0,0,0,0")
    assert zero.exit_code == 2 and "--imu-rotation '0,0,0,0': quaternion (0, 0, 0, 0) has no length" in zero.output


def test_a_model_without_imu_input_runs_on_images_alone(synthetic, tmp_path):
    path, _ = synthetic
    result = cli("predict", path, "--out", tmp_path / "out", "--model", "wasr_resnet18", "--random-weights",
                 "--size", "64x48", "--backend", "torch", "--image-topic", ROSBAG_TOPICS["image"])
    assert result.exit_code == 0, result.output
    assert Bag(tmp_path / "out" / "synthetic.wasr.mcap").counts == {topic: FRAMES for topic in TYPES}


def test_the_python_api_refuses_two_cameras(synthetic, detector, tmp_path):
    path, _ = synthetic
    calib = tmp_path / "calib.json"
    calib.write_text(json.dumps({"fx": 100, "fy": 100, "cx": 32, "cy": 24}))
    options = BagOptions(ROSBAG_TOPICS["image"], ROSBAG_TOPICS["imu"], ROSBAG_TOPICS["camera_info"], calib)
    with pytest.raises(InputError, match="give the camera one way"):
        run_predict(detector, PredictSpec(path, tmp_path / "out", bag=options))


def test_a_camera_height_puts_metres_on_the_water_edge_and_the_obstacles(synthetic, tmp_path):
    path, truth = synthetic
    offsets = truth["imu_offsets"]
    imu = ("--imu-topic", ROSBAG_TOPICS["imu"], "--camera-info-topic", ROSBAG_TOPICS["camera_info"],
           "--roll-offset", offsets["roll"], "--pitch-offset", offsets["pitch"])
    out = tmp_path / "out"
    result = predict(path, out, *imu, "--camera-height", 2.0)
    assert result.exit_code == 0, result.output
    records = [json.loads(line) for line in (out / "detections.jsonl").read_text().splitlines()]
    edges = [m for _, _, m in by_topic(out / "synthetic.wasr.mcap")[TOPICS["water_edge"]]]
    for record, edge in zip(records, edges):
        assert len(record["edge_distance_m"]) == len(record["water_edge"])
        assert np.allclose([p.z for p in edge.polygon.points],  # Point32: float32
                           [d if d is not None else 0.0 for d in record["edge_distance_m"]], rtol=1e-6)
    without_imu = cli("predict", path, "--out", tmp_path / "o2", "--model", "wasr_resnet18", "--random-weights",
                      "--image-topic", ROSBAG_TOPICS["image"], "--camera-height", 2.0)
    assert without_imu.exit_code == 2 and "--camera-height needs" in without_imu.output


def test_stride_max_frames_and_clock_offset_apply_to_a_bag(synthetic, tmp_path):
    path, _ = synthetic
    horizons = ("--imu-topic", ROSBAG_TOPICS["imu"], "--camera-info-topic", ROSBAG_TOPICS["camera_info"])
    result = predict(path, tmp_path / "out", *horizons, "--stride", 2)
    assert result.exit_code == 0 and "wrote 2 frames" in result.output, result.output
    lines = [json.loads(line) for line in (tmp_path / "out" / "detections.jsonl").open()]
    assert [(r["frame"], r["index"]) for r in lines] == [("00000", 0), ("00002", 2)]
    assert Bag(tmp_path / "out" / "synthetic.wasr.mcap").counts == {topic: 2 for topic in TYPES}
    settings = json.loads((tmp_path / "out" / ".wasr-outputs.json").read_text())["settings"]
    assert settings["stride"] == 2 and "max_frames" not in settings and "clock_offset" not in settings
    first = predict(path, tmp_path / "one", *horizons, "--max-frames", 1)
    assert first.exit_code == 0 and "wrote 1 frames" in first.output, first.output
    late = predict(path, tmp_path / "late", *horizons, "--clock-offset", 100)  # every stamp past the IMU's end
    assert late.exit_code == 2 and "no image of /camera/image_raw could be predicted" in late.output, late.output


@pytest.mark.parametrize("extra, message", [
    (("--frame-times", "t.csv"), "--frame-times does not apply to a bag: its images carry their stamps"),
    (("--imu-units", "rad"), "--imu-units does not apply to a bag: its IMU topic gives orientations"),
    (("--offsets", "toolkit"), "--offsets does not apply to a bag: that is for --mods-json"),
])
def test_options_a_bag_has_no_use_for_are_refused(synthetic, tmp_path, extra, message):
    path, _ = synthetic
    result = predict(path, tmp_path / "out", "--imu-topic", ROSBAG_TOPICS["imu"], "--camera-info-topic",
                     ROSBAG_TOPICS["camera_info"], *extra)
    assert result.exit_code == 2 and message in " ".join(result.output.split()), result.output
    assert not (tmp_path / "out").exists()


def test_a_clock_offset_without_the_imu_topic_is_refused(synthetic, tmp_path):
    path, _ = synthetic
    result = cli("predict", path, "--out", tmp_path / "out", "--model", "wasr_resnet18", "--random-weights",
                 "--image-topic", ROSBAG_TOPICS["image"], "--clock-offset", 2)
    assert result.exit_code == 2 and "--clock-offset 2: shifts the image stamps to the IMU's clock" in result.output


def test_the_clock_offset_moves_each_stamp_on_the_imu_clock(synthetic, detector, tmp_path):
    """Shifted by one frame period, each image is predicted with the next image's IMU reading."""
    path, truth = synthetic
    seen = []
    real = detector.detect
    detector.detect = lambda image, **inputs: seen.append(inputs["roll"]) or real(image, **inputs)
    try:
        period = truth["frames"][1]["time"] - truth["frames"][0]["time"]
        options = BagOptions(ROSBAG_TOPICS["image"], ROSBAG_TOPICS["imu"], ROSBAG_TOPICS["camera_info"],
                             clock_offset=period)
        run = run_predict(detector, PredictSpec(path, tmp_path / "out", bag=options, selection=Selection(max_frames=2)))
    finally:
        detector.detect = real
    assert run.written == 2
    assert np.allclose(seen, [f["imu_roll"] for f in truth["frames"][1:3]], atol=1e-3)
    settings = json.loads((tmp_path / "out" / ".wasr-outputs.json").read_text())["settings"]
    assert settings["clock_offset"] == period and settings["max_frames"] == 2
