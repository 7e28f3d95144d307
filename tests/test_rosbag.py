"""ROS 2 bags without ROS: message definitions, reading MCAP and .db3, IMU angles, CameraInfo, errors."""

from __future__ import annotations

import math

import numpy as np
import pytest

pytest.importorskip("mcap_ros2")

from wasr.data import ros_messages as ros  # noqa: E402
from wasr.data.rosbag import Bag, BagError, BagWriter, camera_calibration, imu_log, is_bag  # noqa: E402
from wasr.errors import InputError  # noqa: E402
from wasr.geometry import ImuError, horizon_line  # noqa: E402

T0 = 1_700_000_000_000_000_000
K = np.array([[400.0, 0.0, 31.5], [0.0, 400.0, 23.5], [0.0, 0.0, 1.0]])


def picture(seed: int = 0, size=(48, 32)) -> np.ndarray:
    """Flat 8 x 8 blocks of random colours (JPEG keeps them close)."""
    blocks = np.random.default_rng(seed).integers(0, 256, (-(-size[1] // 8), -(-size[0] // 8), 3), dtype=np.uint8)
    return np.ascontiguousarray(blocks.repeat(8, 0).repeat(8, 1)[:size[1], :size[0]])


def write(path, messages):
    """messages: (topic, type, message, stamp)."""
    with BagWriter(path) as bag:
        for topic, msgtype, message, stamp in messages:
            bag.write(topic, msgtype, message, stamp)
    return path


def imu(stamp, roll, pitch, yaw=0.0):
    return ("/imu", ros.IMU, ros.imu_message(ros.header(stamp, "imu_link"), ros.quaternion_from_rpy(roll, pitch, yaw)),
            stamp)


# -- definitions ----------------------------------------------------------------------------------
ROSBAGS_KNOWN = (ros.IMAGE, ros.COMPRESSED, ros.IMU, ros.CAMERA_INFO, ros.POLYGON,
                 "geometry_msgs/msg/PoseWithCovariance")


@pytest.mark.parametrize("msgtype", ROSBAGS_KNOWN)
def test_definitions_have_the_fields_of_jazzy(msgtype):
    """Parsed by rosbags, each definition and each of its dependencies equals rosbags' ROS 2 Jazzy store."""
    from rosbags.typesys import Stores, get_types_from_msg, get_typestore

    jazzy = get_typestore(Stores.ROS2_JAZZY).fielddefs
    parsed = get_types_from_msg(ros.definition(msgtype), msgtype)
    assert msgtype in parsed and len(parsed) > 1
    for name, fields in parsed.items():
        assert fields == jazzy[name], name


def test_vision_msgs_definitions_are_those_of_vision_msgs_4():
    """vision_msgs 4.1.1 (ros-perception/vision_msgs, vision_msgs/msg/*.msg), field by field."""
    from rosbags.typesys import get_types_from_msg

    parsed = get_types_from_msg(ros.definition(ros.DETECTIONS), ros.DETECTIONS)

    def names(msgtype):
        return [(field, kind[1] if kind[0].name == "NAME" else kind[1][0] if kind[0].name == "BASE" else
                 f"{kind[1][0][1]}[]") for field, kind in parsed[msgtype][1]]

    assert names("vision_msgs/msg/Detection2DArray") == [("header", "std_msgs/msg/Header"),
                                                         ("detections", "vision_msgs/msg/Detection2D[]")]
    assert names("vision_msgs/msg/Detection2D") == [
        ("header", "std_msgs/msg/Header"), ("results", "vision_msgs/msg/ObjectHypothesisWithPose[]"),
        ("bbox", "vision_msgs/msg/BoundingBox2D"), ("id", "string")]
    assert names("vision_msgs/msg/ObjectHypothesisWithPose") == [
        ("hypothesis", "vision_msgs/msg/ObjectHypothesis"), ("pose", "geometry_msgs/msg/PoseWithCovariance")]
    assert names("vision_msgs/msg/ObjectHypothesis") == [("class_id", "string"), ("score", "float64")]
    assert names("vision_msgs/msg/BoundingBox2D") == [("center", "vision_msgs/msg/Pose2D"), ("size_x", "float64"),
                                                      ("size_y", "float64")]
    assert names("vision_msgs/msg/Pose2D") == [("position", "vision_msgs/msg/Point2D"), ("theta", "float64")]
    assert names("vision_msgs/msg/Point2D") == [("x", "float64"), ("y", "float64")]


def test_a_definition_is_concatenated_as_rosbag2_does():
    text = ros.definition(ros.POLYGON)
    blocks = text.split("\n" + "=" * 80 + "\n")
    assert blocks[0] == "std_msgs/Header header\nPolygon polygon\n"  # the type itself first, without a delimiter
    # dependencies depth first, each once, in sorted order, named as the fields name them
    assert [b.splitlines()[0] for b in blocks[1:]] == ["MSG: geometry_msgs/Polygon", "MSG: geometry_msgs/Point32",
                                                     "MSG: std_msgs/Header", "MSG: builtin_interfaces/Time"]


# -- images ----------------------------------------------------------------------------------------
def test_image_encodings_and_compressed_images_round_trip(tmp_path):
    rgb = picture()
    grey = rgb[..., 1]
    stamps = [T0 + i * 100_000_000 for i in range(5)]
    path = write(tmp_path / "images.mcap", [
        ("/rgb", ros.IMAGE, ros.image_message(rgb, ros.header(stamps[0], "cam"), "rgb8"), stamps[0]),
        ("/bgr", ros.IMAGE, ros.image_message(rgb, ros.header(stamps[1], "cam"), "bgr8"), stamps[1]),
        ("/mono", ros.IMAGE, ros.image_message(grey, ros.header(stamps[2], "cam"), "mono8"), stamps[2]),
        ("/png", ros.COMPRESSED, ros.compressed_message(rgb, ros.header(stamps[3], "cam"), "png"), stamps[3]),
        ("/jpeg", ros.COMPRESSED, ros.compressed_message(rgb, ros.header(stamps[4], "cam"), "jpeg"), stamps[4]),
    ])
    bag = Bag(path)
    assert bag.topics == {"/rgb": ros.IMAGE, "/bgr": ros.IMAGE, "/mono": ros.IMAGE, "/png": ros.COMPRESSED,
                          "/jpeg": ros.COMPRESSED}
    assert set(bag.counts.values()) == {1}
    decoded = {topic: next(bag.frames(topic)) for topic in bag.topics}
    assert [decoded[t].stamp for t in ("/rgb", "/bgr", "/mono", "/png", "/jpeg")] == stamps
    assert all(f.frame_id == "cam" for f in decoded.values())
    for topic in ("/rgb", "/bgr", "/png"):
        assert np.array_equal(decoded[topic].image(), rgb), topic
    assert np.array_equal(decoded["/mono"].image(), np.repeat(grey[..., None], 3, axis=2))
    jpeg = decoded["/jpeg"].image()
    assert jpeg.shape == rgb.shape and np.abs(jpeg.astype(int) - rgb).mean() < 8  # lossy
    # bgr8 is stored in blue-green-red order
    bgr = next(bag.messages("/bgr"))[1]
    assert np.frombuffer(bgr.data, np.uint8)[:3].tolist() == rgb[0, 0, ::-1].tolist()


def test_an_image_with_padded_rows_is_read_by_its_step():
    rgb = picture(1, (5, 3))
    padded = np.zeros((3, 20), np.uint8)
    padded[:, :15] = rgb.reshape(3, 15)

    class Message:
        encoding, height, width, step, data = "rgb8", 3, 5, 20, padded.tobytes()

    assert np.array_equal(ros.image_array(Message, "here"), rgb)
    Message.data = padded.tobytes()[:50]
    with pytest.raises(InputError, match="here: a 5x3 rgb8 image needs a step of at least 15 and 60 bytes"):
        ros.image_array(Message, "here")


def test_an_unsupported_encoding_is_refused_naming_topic_and_encoding(tmp_path):
    message = ros.image_message(picture(), ros.header(T0), "rgb8") | {"encoding": "rgba8"}
    path = write(tmp_path / "b.mcap", [("/camera/rgba", ros.IMAGE, message, T0),
                                        ("/camera/tiff", ros.COMPRESSED, {"header": ros.header(T0), "format": "tiff",
                                                                          "data": b"II*\x00"}, T0)])
    frame = next(Bag(path).frames("/camera/rgba"))
    with pytest.raises(InputError, match=r"b.mcap, topic /camera/rgba, message 0: image encoding 'rgba8' is not "
                                         r"supported; use one of rgb8, bgr8, mono8"):
        frame.image()
    with pytest.raises(InputError, match="topic /camera/tiff, message 0: compressed image format 'tiff'"):
        next(Bag(path).frames("/camera/tiff")).image()


# -- topics and files ----------------------------------------------------------------------------
def test_unknown_wrong_and_empty_topics_are_errors_listing_the_bag(tmp_path):
    path = write(tmp_path / "b.mcap", [("/camera/image_raw", ros.IMAGE,
                                        ros.image_message(picture(), ros.header(T0), "rgb8"), T0), imu(T0, 0, 0)])
    bag = Bag(path)
    with pytest.raises(BagError, match=r"no topic '/cam' \(--image-topic\); the bag's topics: /camera/image_raw "
                                       r"\(sensor_msgs/msg/Image, 1\), /imu \(sensor_msgs/msg/Imu, 1\)"):
        list(bag.frames("/cam"))
    with pytest.raises(BagError, match="topic /imu holds sensor_msgs/msg/Imu, not sensor_msgs/msg/Image or "
                                       "sensor_msgs/msg/CompressedImage"):
        list(bag.frames("/imu"))
    bag.counts["/imu"] = 0  # as a bag whose topic was announced but never published reads
    with pytest.raises(BagError, match="topic /imu has no messages"):
        imu_log(bag, "/imu")


def test_a_db3_bag_is_an_empty_topic_when_nothing_was_published(tmp_path):
    rosbags = pytest.importorskip("rosbags.rosbag2")
    from rosbags.typesys import Stores, get_typestore

    store = get_typestore(Stores.ROS2_JAZZY)
    with rosbags.Writer(tmp_path / "bag", version=9) as writer:
        writer.add_connection("/imu", ros.IMU, typestore=store)
    with pytest.raises(BagError, match="topic /imu has no messages"):
        imu_log(Bag(tmp_path / "bag" / "bag.db3"), "/imu")


def test_a_file_that_is_no_bag_is_refused(tmp_path):
    (tmp_path / "x.mcap").write_bytes(b"not an mcap file at all")
    with pytest.raises(BagError, match="x.mcap: not a readable MCAP file"):
        Bag(tmp_path / "x.mcap")
    (tmp_path / "x.db3").write_bytes(b"not sqlite")
    with pytest.raises(BagError, match="x.db3: not a readable rosbag2 .db3 file"):
        Bag(tmp_path / "x.db3")
    with pytest.raises(FileNotFoundError, match="no such bag file"):
        Bag(tmp_path / "missing.mcap")


def test_a_cut_bag_and_a_topic_without_a_ros2msg_definition_are_errors(tmp_path):
    from mcap.writer import Writer

    whole = write(tmp_path / "whole.mcap", [imu(T0 + i, 0, 0) for i in range(50)])
    (tmp_path / "cut.mcap").write_bytes(whole.read_bytes()[:-100])
    with pytest.raises(BagError, match="cut.mcap: not a readable MCAP file .* `mcap recover` repairs it"):
        Bag(tmp_path / "cut.mcap")
    with open(tmp_path / "idl.mcap", "wb") as f:
        writer = Writer(f)
        writer.start(profile="ros2")
        schema = writer.register_schema(ros.IMAGE, "ros2idl", b"module sensor_msgs {};")
        channel = writer.register_channel("/image", "cdr", schema)
        writer.add_message(channel, log_time=T0, data=b"\x00\x01\x00\x00", publish_time=T0)
        writer.finish()
    with pytest.raises(BagError, match="idl.mcap, topic /image: cannot be read"):
        list(Bag(tmp_path / "idl.mcap").frames("/image"))


def test_db3_bags_are_read_through_rosbags(tmp_path):
    rosbags = pytest.importorskip("rosbags.rosbag2")
    from rosbags.typesys import Stores, get_typestore

    store = get_typestore(Stores.ROS2_JAZZY)
    types = store.types
    rgb = picture(3)

    def header(stamp):
        return types["std_msgs/msg/Header"](stamp=types["builtin_interfaces/msg/Time"](
            sec=stamp // 10**9, nanosec=stamp % 10**9), frame_id="cam")

    with rosbags.Writer(tmp_path / "run", version=9) as writer:
        images = writer.add_connection("/image", ros.IMAGE, typestore=store)
        imus = writer.add_connection("/imu", ros.IMU, typestore=store)
        for i in range(3):
            stamp = T0 + i * 50_000_000
            image = types[ros.IMAGE](header=header(stamp), height=32, width=48, encoding="bgr8", is_bigendian=0,
                                     step=144, data=np.ascontiguousarray(rgb[..., ::-1]).reshape(-1))
            writer.write(images, stamp, store.serialize_cdr(image, ros.IMAGE))
            x, y, z, w = ros.quaternion_from_rpy(2.0 * i, -1.0, 30.0)
            q = types["geometry_msgs/msg/Quaternion"](x=x, y=y, z=z, w=w)
            vector = types["geometry_msgs/msg/Vector3"](x=0.0, y=0.0, z=0.0)
            sample = types[ros.IMU](header=header(stamp), orientation=q, orientation_covariance=np.zeros(9),
                                    angular_velocity=vector, angular_velocity_covariance=np.zeros(9),
                                    linear_acceleration=vector, linear_acceleration_covariance=np.zeros(9))
            writer.write(imus, stamp, store.serialize_cdr(sample, ros.IMU))
    bag = Bag(tmp_path / "run" / "run.db3")
    assert bag.topics == {"/image": ros.IMAGE, "/imu": ros.IMU} and bag.counts == {"/image": 3, "/imu": 3}
    frames = list(bag.frames("/image"))
    assert [f.stamp for f in frames] == [T0, T0 + 50_000_000, T0 + 100_000_000]
    assert all(np.array_equal(f.image(), rgb) for f in frames)
    log = imu_log(bag, "/imu")
    roll, pitch = log.at(np.array([T0, T0 + 25_000_000]) / 1e9)
    assert np.allclose(roll, [0.0, 1.0], atol=1e-6) and np.allclose(pitch, -1.0, atol=1e-6)
    # the bag folder `ros2 bag record` writes is read through its one storage file
    assert is_bag(tmp_path / "run") and Bag(tmp_path / "run").path == tmp_path / "run" / "run.db3"
    (tmp_path / "run" / "run_1.db3").write_bytes(b"")
    with pytest.raises(BagError, match=r"run: a bag folder with one storage file .* it has run.db3, run_1.db3 "
                                       r"\(a split bag: predict each file\)"):
        Bag(tmp_path / "run")


# -- IMU -------------------------------------------------------------------------------------------
@pytest.mark.parametrize("roll, pitch, yaw", [(0, 0, 0), (5, 0, 0), (0, -7, 0), (12, 9, 0), (-20, 15, 135)])
def test_the_identity_mount_gives_the_imus_roll_and_pitch_whatever_the_heading(roll, pitch, yaw):
    assert np.allclose(ros.camera_angles(ros.quaternion_from_rpy(roll, pitch, yaw)), (roll, pitch), atol=1e-9)


def test_the_camera_angles_place_the_horizon_as_the_camera_sees_it():
    """Bow down (positive pitch) puts the horizon above the image centre; starboard down (positive roll)
    raises it on the right of the image (a smaller row)."""
    level = horizon_line(*ros.camera_angles(ros.quaternion_from_rpy(0, 0)), K)
    down = horizon_line(*ros.camera_angles(ros.quaternion_from_rpy(0, 5)), K)
    assert down.y_at(31.5) < level.y_at(31.5) - 30
    starboard = horizon_line(*ros.camera_angles(ros.quaternion_from_rpy(5, 0)), K)
    assert starboard.y_at(63) < starboard.y_at(0)


def test_a_mount_turns_the_imus_angles_into_the_cameras():
    # the IMU turned 180 degrees about z (x backward, y right): its roll and pitch are the camera's, negated
    turned = ros.quaternion_from_rpy(0, 0, 180)
    assert np.allclose(ros.camera_angles(ros.quaternion_from_rpy(4, 6), turned), (-4, -6), atol=1e-9)
    # turned 90 degrees about z (x to the camera's left, y backward): the IMU's x going down is the
    # camera's left going down, a negative roll
    left = ros.quaternion_from_rpy(0, 0, 90)
    assert np.allclose(ros.camera_angles(ros.quaternion_from_rpy(0, 6), left), (-6, 0), atol=1e-9)
    with pytest.raises(InputError, match="no length"):
        ros.camera_angles((0, 0, 0, 0))


def test_imu_angles_are_interpolated_by_stamp_within_the_max_gap(tmp_path):
    stamps = [T0, T0 + 100_000_000, T0 + 200_000_000, T0 + 2_200_000_000]  # then a 2 s dropout
    path = write(tmp_path / "imu.mcap", [imu(s, r, p, yaw=40) for s, r, p in
                                         zip(stamps, [0, 2, 4, 4], [10, 8, 6, 6])])
    log = imu_log(Bag(path), "/imu", max_gap_s=1.0)
    roll, pitch = log.at(np.array([T0 + 50_000_000, T0 + 150_000_000, T0 + 200_000_000]) / 1e9)
    assert np.allclose(roll, [1, 3, 4], atol=1e-6) and np.allclose(pitch, [9, 7, 6], atol=1e-6)
    with pytest.raises(ImuError, match=r"topic /imu: the IMU samples around frame time .* are 2 s apart, more than "
                                       r"the 1 s allowed"):
        log.at((T0 + 1_000_000_000) / 1e9)
    assert np.allclose(imu_log(Bag(path), "/imu", max_gap_s=3.0).at((T0 + 1_200_000_000) / 1e9)[0], 4.0)
    with pytest.raises(ImuError, match="outside the IMU log"):
        log.at((T0 - 10_000_000) / 1e9)


def test_an_imu_without_orientation_or_with_two_samples_at_one_stamp_is_refused(tmp_path):
    blind = imu(T0, 0, 0)
    blind[2]["orientation_covariance"] = [-1.0] + [0.0] * 8
    with pytest.raises(BagError, match=r"topic /imu, message 0: the IMU gives no orientation"):
        imu_log(Bag(write(tmp_path / "a.mcap", [blind])), "/imu")
    with pytest.raises(BagError, match=f"two IMU messages share the stamp {T0} ns"):
        imu_log(Bag(write(tmp_path / "b.mcap", [imu(T0, 0, 0), imu(T0, 1, 1)])), "/imu")


# -- camera info ----------------------------------------------------------------------------------
def test_camera_info_gives_k_d_and_the_size(tmp_path):
    dist = [0.1, -0.05, 0.001, 0.002, 0.01]
    info = ros.camera_info_message(ros.header(T0, "cam"), K, (64, 48), dist)
    camera = camera_calibration(Bag(write(tmp_path / "c.mcap", [("/info", ros.CAMERA_INFO, info, T0)])), "/info")
    assert np.array_equal(camera.K, K) and np.allclose(camera.dist, dist) and camera.size == (64, 48)
    plain = ros.camera_info_message(ros.header(T0, "cam"), K, (64, 48))
    assert camera_calibration(Bag(write(tmp_path / "p.mcap", [("/info", ros.CAMERA_INFO, plain, T0)])),
                              "/info").dist is None  # all-zero plumb_bob: no distortion


def test_camera_info_that_cannot_be_used_is_refused(tmp_path):
    fisheye = ros.camera_info_message(ros.header(T0), K, (64, 48)) | {"distortion_model": "equidistant",
                                                                      "d": [0.1, 0, 0, 0]}
    with pytest.raises(InputError, match="topic /info, message 0: distortion model 'equidistant' is not supported"):
        camera_calibration(Bag(write(tmp_path / "f.mcap", [("/info", ros.CAMERA_INFO, fisheye, T0)])), "/info")
    empty = ros.camera_info_message(ros.header(T0), np.zeros((3, 3)), (64, 48))
    with pytest.raises(InputError, match="the camera matrix k is empty"):
        camera_calibration(Bag(write(tmp_path / "e.mcap", [("/info", ros.CAMERA_INFO, empty, T0)])), "/info")
    other = ros.camera_info_message(ros.header(T0 + 1), K * [[2], [2], [1]], (64, 48))
    changing = write(tmp_path / "x.mcap", [("/info", ros.CAMERA_INFO, ros.camera_info_message(
        ros.header(T0), K, (64, 48)), T0), ("/info", ros.CAMERA_INFO, other, T0 + 1)])
    with pytest.raises(BagError, match="the camera changes at message 1"):
        camera_calibration(Bag(changing), "/info")


# -- WaSR's results as messages --------------------------------------------------------------------
def test_obstacles_carry_their_range_and_bearing_as_the_pose_of_their_result():
    scene = {"obstacles": [{"bbox": [10, 20, 6, 4], "range_m": 20.0, "bearing_deg": 30.0, "range_error_m": 0.5,
                            "confidence": 0.75},
                           {"bbox": [1, 2, 3, 4], "range_m": None, "bearing_deg": None, "range_error_m": None},
                           {"bbox": [0, 0, 2, 2]}],
             "water_edge": [[0.0, 30.0], [1.0, 29.0]], "edge_distance_m": [80.5, None]}
    header = ros.header(T0, "cam")
    message = ros.detections_message(scene, header)
    first, unknown, plain = message["detections"]
    assert first["bbox"] == {"center": {"position": {"x": 13.0, "y": 22.0}, "theta": 0.0}, "size_x": 6.0,
                             "size_y": 4.0}
    assert first["id"] == "0" and first["header"] == header
    result = first["results"][0]
    assert result["hypothesis"] == {"class_id": "obstacle", "score": 0.75}  # the obstacle's confidence
    position = result["pose"]["pose"]["position"]
    assert math.isclose(position["x"], 20 * math.cos(math.radians(30))) and math.isclose(position["y"], -10.0)
    assert result["pose"]["covariance"][0] == result["pose"]["covariance"][7] == 0.25
    assert plain["results"][0]["hypothesis"]["score"] == 1.0  # a scene without confidences
    for other in (unknown, plain):
        assert other["results"][0]["pose"]["covariance"][0] == -1.0
        assert other["results"][0]["pose"]["pose"]["position"] == {"x": 0.0, "y": 0.0, "z": 0.0}
    edge = ros.water_edge_message(scene, header)["polygon"]["points"]
    assert edge == [{"x": 0.0, "y": 30.0, "z": 80.5}, {"x": 1.0, "y": 29.0, "z": 0.0}]


def test_the_bag_writer_leaves_nothing_when_it_fails(tmp_path):
    with pytest.raises(RuntimeError), BagWriter(tmp_path / "out.mcap") as bag:
        bag.write("/imu", *imu(T0, 0, 0)[1:])
        raise RuntimeError("interrupted")
    assert list(tmp_path.iterdir()) == []
