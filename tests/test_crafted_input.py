"""Crafted input: headers a decoder reads past (stray bytes between JPEG markers) are sized as the decoder
sizes them and refused before a pixel is decoded, in files, bags, evaluated predictions and streams;
a corrupt MCAP chunk is refused by its CRC, naming the chunk, topic and file."""

import shutil
import struct
from pathlib import Path

import cv2
import numpy as np
import pytest
from typer.testing import CliRunner

from wasr.cli import app
from wasr.data import ros_messages as ros
from wasr.data.rosbag import BagWriter
from wasr.image_header import header_size

LIGHT = ["--random-weights", "--model", "wasr_resnet18", "--size", "64x48", "--backend", "torch"]
CASE = Path(__file__).parent / "data" / "toolkit_cases"


def cli(*args):
    return CliRunner().invoke(app, [str(a) for a in args])


def crafted_jpeg(width=16000, height=16000) -> bytes:
    """A real 8x8 JPEG whose frame header says ``width`` x ``height``, with stray bytes after its APP0 segment
    (libjpeg skips them with a warning and decodes the frame at the size it says)."""
    data = bytearray(cv2.imencode(".jpg", np.full((8, 8, 3), 128, np.uint8))[1].tobytes())
    sof = data.index(b"\xff\xc0")
    data[sof + 5:sof + 9] = struct.pack(">HH", height, width)
    app0_end = 4 + struct.unpack(">H", data[4:6])[0]
    return bytes(data[:app0_end]) + STRAY + bytes(data[app0_end:])


STRAY = b"\x00\x13\x37\x00"


@pytest.fixture
def no_big_decode(monkeypatch):
    """cv2.imdecode, failing the test when asked to decode a crafted frame."""
    decode = cv2.imdecode

    def guarded(data, flags):
        assert STRAY not in np.asarray(data).tobytes()[:64], "a crafted frame was decoded"
        return decode(data, flags)

    monkeypatch.setattr(cv2, "imdecode", guarded)


def test_the_crafted_header_is_read_as_libjpeg_reads_it():
    data = crafted_jpeg(40, 24)
    assert len(data) < 1000 and header_size(data) == (40, 24)
    assert cv2.imdecode(np.frombuffer(data, np.uint8), cv2.IMREAD_COLOR).shape == (24, 40, 3)  # what it decodes to


def test_a_crafted_jpeg_over_the_limit_is_refused_before_decoding(tmp_path, no_big_decode):
    (tmp_path / "in").mkdir()
    (tmp_path / "in" / "big.jpg").write_bytes(crafted_jpeg())
    result = cli("predict", tmp_path / "in" / "big.jpg", "--out", tmp_path / "out", *LIGHT)
    assert f"{tmp_path / 'in' / 'big.jpg'}: 16000x16000 pixels (256 megapixels) is over the limit" in result.output, (
        result.output)
    assert result.exit_code != 0


def test_a_header_that_states_no_size_is_refused_undecoded(tmp_path, no_big_decode):
    from wasr.image_header import HeaderError

    data = crafted_jpeg()
    sof = data.index(b"\xff\xc0")
    (tmp_path / "cut.jpg").write_bytes(data[:sof + 6])  # the frame header cut short
    with pytest.raises(HeaderError, match="its JPEG header states no image size"):
        header_size(data[:sof + 6])
    result = cli("predict", tmp_path / "cut.jpg", "--out", tmp_path / "out", *LIGHT)
    assert (f"{tmp_path / 'cut.jpg'}: not a readable image (its JPEG header states no image size (cut short or "
            "garbled)); refused before decoding") in " ".join(result.output.split()), result.output


def test_a_crafted_compressed_image_in_a_bag_is_refused_before_decoding(tmp_path, no_big_decode):
    bag = tmp_path / "crafted.mcap"
    good = ros.compressed_message(np.full((48, 64, 3), 90, np.uint8), ros.header(1_000, "cam"))
    bad = {"header": ros.header(2_000, "cam"), "format": "jpeg", "data": crafted_jpeg()}
    with BagWriter(bag) as writer:
        for stamp, message in ((1_000, good), (2_000, bad)):
            writer.write("/camera/compressed", ros.COMPRESSED, message, stamp)
    result = cli("predict", bag, "--out", tmp_path / "out", *LIGHT, "--image-topic", "/camera/compressed")
    assert result.exit_code == 1, result.output
    assert (f"{bag}, topic /camera/compressed, message 1 (jpeg): 16000x16000 pixels (256 megapixels) is over the "
            "limit") in " ".join(result.output.split())


def test_a_crafted_prediction_is_refused_by_the_evaluator_before_decoding(tmp_path, no_big_decode):
    dataset, predictions = tmp_path / "mods", tmp_path / "pred"
    shutil.copytree(CASE / "mods", dataset)
    shutil.copytree(CASE / "mods_predictions", predictions)
    crafted = predictions / "synth01-00000000-00000005" / "00000000L.png"
    crafted.write_bytes(crafted_jpeg())
    result = CliRunner().invoke(app, ["evaluate", "--workers", "1", "--dataset", str(dataset), "--predictions",
                                      str(predictions), "--out", str(tmp_path / "o")])
    assert result.exit_code == 2, result.output
    assert f"{crafted}: 16000x16000 pixels (256 megapixels) is over the limit" in " ".join(result.output.split())


# -- 4. corrupt MCAP chunks ---------------------------------------------------------------------------------
@pytest.fixture(scope="module")
def corrupt_bag(tmp_path_factory):
    """The synthetic bag (images, CameraInfo and IMU in one zstd chunk), and a copy with 50 bytes of that chunk
    flipped (it still decompresses: only its CRC tells)."""
    root = tmp_path_factory.mktemp("bag")
    assert cli("synth", "--layout", "rosbag", "--out", root, "--frames", 4, "--size", "64x48", "--seed", 4).exit_code == 0
    good = root / "synthetic.mcap"
    data = bytearray(good.read_bytes())
    from mcap.reader import make_reader

    with open(good, "rb") as f:
        chunk = make_reader(f).get_summary().chunk_indexes[0]
    middle = chunk.chunk_start_offset + chunk.chunk_length // 2  # inside the chunk's compressed records
    for k in range(50):
        data[middle + k] ^= 0x5A
    bad = root / "corrupt.mcap"
    bad.write_bytes(bytes(data))
    return good, bad


def chunk_named(bag) -> str:
    """How the refusal names the bag's one chunk (its offset: after the file's header, as its index says)."""
    from mcap.reader import make_reader

    with open(bag, "rb") as f:
        offset = make_reader(f).get_summary().chunk_indexes[0].chunk_start_offset
    return (f"chunk 1 of 1 (at byte {offset}, topics /camera/camera_info, /camera/image_raw, /imu/data), messages "
            "logged 1700000000000000000 to 1700000000300000000 ns, fails its CRC check")


def test_a_corrupt_chunk_of_images_is_refused_naming_the_chunk_and_topic(tmp_path, corrupt_bag):
    good, bad = corrupt_bag
    assert cli("predict", good, "--out", tmp_path / "good", *LIGHT, "--image-topic", "/camera/image_raw").exit_code == 0
    result = cli("predict", bad, "--out", tmp_path / "out", *LIGHT, "--image-topic", "/camera/image_raw")
    assert result.exit_code == 2, result.output
    assert f"error: {bad}, topic /camera/image_raw: {chunk_named(good)}" in " ".join(result.output.split())
    assert not (tmp_path / "out" / "corrupt.wasr.mcap").exists()


def test_a_corrupt_chunk_of_camera_info_or_imu_is_refused_before_any_frame(tmp_path, corrupt_bag):
    from wasr.data.synthetic.writers import write_calibration

    good, bad = corrupt_bag
    imu = ["--model", "wasr_resnet18_imu", "--random-weights", "--size", "64x48", "--backend", "torch",
           "--image-topic", "/camera/image_raw", "--imu-topic", "/imu/data"]
    result = cli("predict", bad, "--out", tmp_path / "a", *imu, "--camera-info-topic", "/camera/camera_info")
    named = chunk_named(good)
    assert result.exit_code == 2 and f"{bad}, topic /camera/camera_info: {named}" in " ".join(result.output.split())
    calibration = write_calibration(tmp_path / "camera.yaml", np.array([[60.0, 0, 32], [0, 60, 24], [0, 0, 1]]),
                                    (64, 48))
    result = cli("predict", bad, "--out", tmp_path / "b", *imu, "--calib", calibration)
    assert result.exit_code == 2 and f"{bad}, topic /imu/data: {named}" in " ".join(result.output.split())


def test_a_corrupt_chunk_of_a_bag_without_chunk_indexes_is_refused_by_its_crc(tmp_path, corrupt_bag):
    from mcap.reader import make_reader
    from mcap.writer import CompressionType, IndexType, Writer

    good, _ = corrupt_bag
    unindexed = tmp_path / "unindexed.mcap"
    with good.open("rb") as f, unindexed.open("wb") as out:  # the same messages, read through: no chunk index
        writer, schemas, channels = Writer(out, index_types=IndexType.NONE, compression=CompressionType.NONE), {}, {}
        writer.start(profile="ros2")
        for schema, channel, message in make_reader(f).iter_messages():
            if schema.id not in schemas:
                schemas[schema.id] = writer.register_schema(schema.name, schema.encoding, schema.data)
            if channel.id not in channels:
                channels[channel.id] = writer.register_channel(channel.topic, channel.message_encoding,
                                                               schemas[schema.id])
            writer.add_message(channels[channel.id], message.log_time, message.data, message.publish_time)
        writer.finish()
    data = bytearray(unindexed.read_bytes())
    for k in range(50):
        data[len(data) // 2 + k] ^= 0x5A
    unindexed.write_bytes(bytes(data))
    result = cli("predict", unindexed, "--out", tmp_path / "out", *LIGHT, "--image-topic", "/camera/image_raw")
    assert result.exit_code == 2, result.output
    assert (f"error: {unindexed}, topic /camera/image_raw: a chunk, messages logged 1700000000000000000 to 1700000000300000000 ns, fails its "
            "CRC check") in " ".join(result.output.split())


# -- 3. stream frames ---------------------------------------------------------------------------------------
def stream_run(tmp_path, size_of, *extra):
    from mjpeg_server import MjpegServer

    with MjpegServer(fps=20.0, max_frames=8, size_of=size_of) as server:
        result = cli("predict", server.url, "--out", tmp_path / "out", *LIGHT, "--max-frames", 6, *extra)
    lines = (tmp_path / "out" / "detections.jsonl").read_text().splitlines()
    return server.url, result, lines


def test_a_stream_frame_of_another_size_is_refused_not_rescaled(tmp_path):
    url, result, lines = stream_run(tmp_path, lambda i: (96, 72) if i < 3 else (128, 96))
    assert result.exit_code == 1, result.output
    assert (f"{url}, frame 3: 128x96 pixels, but the stream's frames were 96x72; a stream whose frame size changes "
            "is not rescaled") in " ".join(result.output.split())
    assert len(lines) == 3  # the frames before it are kept


def test_a_stream_frame_over_the_limit_arriving_mid_stream_is_refused(tmp_path):
    url, result, lines = stream_run(tmp_path, lambda i: (96, 72) if i < 2 else (200, 150), "--max-pixels", 10000)
    assert result.exit_code == 1, result.output
    assert (f"{url}, frame 2: 200x150 pixels (0.03 megapixels) is over the limit of 0.01 megapixels"
            in " ".join(result.output.split()))
    assert len(lines) == 2
