"""Bad input of every kind, through the command line: one `error:` line and exit status 2, nothing
written, never a traceback or a silent wrong result (issue 26, items 5 to 9)."""

from __future__ import annotations

import json
import os
import subprocess
import sys

import numpy as np
import pytest

from test_frames import gradient
from wasr.imageio import write_image

T0 = 1_700_000_000_000_000_000
RANDOM = ("--model", "wasr_resnet18", "--random-weights", "--size", "64x48", "--backend", "torch")


def wasr(*args, block=(), env=None):
    """``wasr ARGS`` in a fresh interpreter; ``block``: optional packages made unimportable there first."""
    code = (f"import sys; sys.modules.update(dict.fromkeys({list(block)!r})); from wasr.cli import main; "
            f"sys.argv = ['wasr', *{[str(a) for a in args]!r}]; main()")
    return subprocess.run([sys.executable, "-c", code], capture_output=True, text=True,
                          env={**os.environ, **(env or {})})


def one_error(result, *fragments):
    """Exit status 2 and one `error:` line holding each fragment."""
    lines = result.stderr.strip().splitlines()
    assert result.returncode == 2, (result.returncode, result.stderr[-2000:])
    assert len(lines) == 1 and lines[0].startswith("error: "), result.stderr[-2000:]
    for fragment in fragments:
        assert fragment in lines[0], lines[0]
    return lines[0]


@pytest.fixture
def frame(tmp_path):
    path = tmp_path / "frames" / "a.png"
    write_image(path, gradient(64, 48))
    return path


# -- 9: a misspelt model and a missing extra, for every command ------------------------------------------
MISSPELT = "wasr_resnet18imu"


@pytest.mark.parametrize("command", [
    ["predict", "{frame}", "--out", "{out}", "--model", MISSPELT, "--random-weights"],
    ["export", "--out", "{out}/m.onnx", "--model", MISSPELT, "--random-weights"],
    ["quantize", "--out", "{out}/q.xml", "--model", MISSPELT, "--random-weights"],
    ["benchmark", "--model", MISSPELT],
    ["ros2", "--model", MISSPELT, "--random-weights"],
    ["models", MISSPELT],
    ["train", "--config", "cpu_smoke", f"model.name={MISSPELT}"],
], ids=lambda c: c[0])
def test_a_misspelt_model_is_one_error_line_with_the_close_match(command, frame, tmp_path):
    args = [a.format(frame=frame, out=tmp_path / "out") for a in command]
    one_error(wasr(*args), f"unknown model '{MISSPELT}'. Did you mean wasr_resnet18_imu")
    assert not (tmp_path / "out").exists()


@pytest.mark.parametrize("block, command, extra", [
    (["onnx"], ["export", "--out", "{out}/m.onnx", *RANDOM[:-2]], "onnx"),
    (["onnxruntime"], ["export", "--out", "{out}/m.onnx", *RANDOM[:-2]], "onnx"),
    (["openvino"], ["quantize", "--out", "{out}/q.xml", *RANDOM[:-2]], "int8"),
    (["nncf"], ["quantize", "--out", "{out}/q.xml", *RANDOM[:-2]], "int8"),
    (["onnxruntime"], ["predict", "{frame}", "--out", "{out}", *RANDOM[:-1], "onnxruntime"], "onnx"),
    (["openvino"], ["benchmark", "--model", "wasr_resnet18", "--backend", "openvino"], "openvino"),
    (["mcap", "mcap_ros2"], ["predict", "{bag}.mcap", "--out", "{out}", *RANDOM], "ros"),
    (["rosbags"], ["predict", "{bag}.db3", "--out", "{out}", *RANDOM], "ros"),
    (["cyclonedds"], ["ros2", *RANDOM[:-2], "--max-frames", "1"], "ros"),
], ids=lambda v: v if isinstance(v, str) else "-".join(v[:2]))
def test_a_missing_optional_extra_is_one_error_line_naming_it(block, command, extra, frame, tmp_path):
    for suffix in (".mcap", ".db3"):
        (tmp_path / f"bag{suffix}").write_bytes(b"not read: the reader is missing")
    args = [a.format(frame=frame, out=tmp_path / "out", bag=tmp_path / "bag") for a in command]
    one_error(wasr(*args, block=block), block[0], f"pip install 'wasr[{extra}]'")
    assert not (tmp_path / "out").exists()


def test_a_gif_in_a_folder_is_predicted_as_one_given_directly(frame, tmp_path):
    from PIL import Image

    Image.fromarray(gradient(64, 48, shift=90)).save(frame.parent / "b.gif")
    direct = wasr("predict", frame.parent / "b.gif", "--out", tmp_path / "one", *RANDOM)
    assert direct.returncode == 0 and "wrote 1 frames" in direct.stdout, direct.stderr
    folder = wasr("predict", frame.parent, "--out", tmp_path / "all", *RANDOM)
    assert folder.returncode == 0 and "wrote 2 frames" in folder.stdout, folder.stderr
    assert sorted(p.name for p in (tmp_path / "all").glob("*.png")) == ["a.png", "b.png"]


def test_a_truncated_cached_download_is_deleted_and_said_so(tmp_path):
    cached = tmp_path / "torch" / "hub" / "checkpoints" / "ewasr_resnet18.pth"
    cached.parent.mkdir(parents=True)
    cached.write_bytes(b"PK\x03\x04 an interrupted download")
    result = wasr("export", "--model", "ewasr_resnet18", "--weights", "published", "--out", tmp_path / "m.onnx",
                  env={"TORCH_HOME": str(tmp_path / "torch")})
    one_error(result, str(cached), "it was the cached download of ewasr_resnet18's published weights and is now "
                                   "deleted: run again to download it afresh")
    assert not cached.exists() and not (tmp_path / "m.onnx").exists()


# -- 8: safe defaults ------------------------------------------------------------------------------------
def test_export_without_weights_is_refused_unless_random_weights_are_asked_for(tmp_path):
    one_error(wasr("export", "--model", "wasr_resnet18", "--size", "64x48", "--out", tmp_path / "m.onnx"),
              "give --weights (a checkpoint)", "--random-weights")
    assert not (tmp_path / "m.onnx").exists()


@pytest.mark.parametrize("change, message", [
    ({"size": 5}, "size is 5, expected [width, height], two positive whole numbers"),
    ({"files": ...}, "files is missing, expected {xml: SHA-256, bin: SHA-256}"),
    ({"model": 3}, "model is 3, expected a model name"),
])
def test_a_quantized_record_missing_a_key_or_of_a_wrong_type_is_named(change, message, frame, tmp_path):
    pytest.importorskip("openvino")
    from wasr.inference.quantize import FORMAT

    record = {"format": FORMAT, "model": "wasr_resnet18", "size": [64, 48], "weights": None,
              "files": {"xml": "0" * 64, "bin": "0" * 64}}
    record = {k: v for k, v in {**record, **change}.items() if v is not ...}
    (tmp_path / "q.json").write_text(json.dumps(record))
    result = wasr("predict", frame, "--out", tmp_path / "out", *RANDOM[:-2], "--quantized", tmp_path / "q.xml")
    one_error(result, f"{tmp_path / 'q.json'}: {message}")
    assert not (tmp_path / "out").exists()


def test_quantize_keeps_a_record_or_weights_already_beside_the_xml(tmp_path):
    for name in ("q.json", "q.bin"):
        (tmp_path / name).write_text("a user's file")
        one_error(wasr("quantize", "--out", tmp_path / "q.xml", *RANDOM[:-2]), "a quantized model is already there",
                  name, "--overwrite")
        assert (tmp_path / name).read_text() == "a user's file"
        (tmp_path / name).unlink()


# -- 7: schema and content -------------------------------------------------------------------------------
def _bag(path, messages, definitions=None):
    """An MCAP bag of (topic, type, message); ``definitions``: {type: the definition its schema carries}."""
    pytest.importorskip("mcap_ros2")
    from mcap_ros2.writer import Writer
    from wasr.data import ros_messages as ros

    with open(path, "wb") as f:
        writer, schemas = Writer(f), {}
        for n, (topic, msgtype, message) in enumerate(messages):
            if msgtype not in schemas:
                text = (definitions or {}).get(msgtype, ros.definition(msgtype))
                schemas[msgtype] = writer.register_msgdef(msgtype, text)
            writer.write_message(topic, schemas[msgtype], message, log_time=T0 + n, publish_time=T0 + n)
        writer.finish()
    return path


def test_a_bag_message_whose_fields_are_not_its_schemas_name_is_named(tmp_path):
    from wasr.data import ros_messages as ros

    imu = ros.imu_message(ros.header(T0), (0.0, 0.0, 0.0, 1.0))
    path = _bag(tmp_path / "odd.mcap", [("/image", ros.IMAGE, imu)], {ros.IMAGE: ros.definition(ros.IMU)})
    result = wasr("predict", path, "--out", tmp_path / "out", "--image-topic", "/image", *RANDOM)
    one_error(result, f"{path}, topic /image, message 0: it has no height, width, encoding",
              "fields of the sensor_msgs/msg/Image its schema names")


def test_a_negative_header_stamp_is_named(tmp_path):
    from wasr.data import ros_messages as ros

    image = ros.image_message(gradient(64, 48), ros.header(-5 * 10**9), "rgb8")
    path = _bag(tmp_path / "early.mcap", [("/image", ros.IMAGE, image)])
    result = wasr("predict", path, "--out", tmp_path / "out", "--image-topic", "/image", *RANDOM)
    one_error(result, f"{path}, topic /image, message 0: the header stamp is negative (sec -5, nanosec 0)")


def _mods(root, sequences):
    root.mkdir(parents=True, exist_ok=True)
    (root / "mods.json").write_text(json.dumps({"dataset": {"sequences": sequences}}))
    return root


def _sequence(folder, names, num_frames=None):
    frames = [{"image_file_name": n, "roll": 0.0, "pitch": 0.0, "obstacles": [], "water_edges": []} for n in names]
    return {"path": f"/{folder}/frames/", "num_frames": len(names) if num_frames is None else num_frames,
            "frames": frames}


@pytest.mark.parametrize("sequences, message", [
    ([_sequence("kope100-1", ["0001L.jpg", "0002L.jpg", "0001L.jpg"])],
     "sequence kope100-1: frame 0001L.jpg is listed twice (frames 0 and 2)"),
    ([_sequence("kope100-1", ["0001L.jpg"]), _sequence("kope100-1", ["0002L.jpg"])],
     "sequence kope100-1 is listed twice (entries 0 and 1)"),
    ([_sequence("kope100-1", ["0001L.jpg", "0002L.jpg"], num_frames=3)],
     "sequence kope100-1: num_frames is 3 but frames lists 2"),
], ids=["frame-twice", "sequence-twice", "num-frames"])
def test_a_mods_json_that_would_score_a_frame_twice_or_miscounts_is_refused(sequences, message, tmp_path):
    root = _mods(tmp_path / "mods", sequences)
    result = wasr("evaluate", "--dataset", root, "--predictions", tmp_path / "pred", "--out", tmp_path / "out")
    one_error(result, f"{root / 'mods.json'}: {message}")
    assert not (tmp_path / "out").exists()


def test_a_temporal_model_with_a_stride_is_refused(frame, tmp_path):
    result = wasr("predict", frame.parent, "--out", tmp_path / "out", "--model", "wasrt_mobilenet_v3",
                  "--random-weights", "--stride", "3")
    one_error(result, "--stride 3: wasrt_mobilenet_v3 remembers the 5 frames before each one as consecutive",
              "its memory would span 15 frames")
    assert not (tmp_path / "out").exists()


# -- 6: calibration geometry -----------------------------------------------------------------------------
def _camera(path, **values):
    path.write_text(json.dumps({"fx": 1000.0, "fy": 1000.0, "cx": 639.5, "cy": 479.5, **values}))
    return path


def test_a_calibration_of_another_aspect_ratio_is_refused(frame, tmp_path):
    wide = _camera(tmp_path / "wide.json", cx=959.5, cy=539.5, width=1920, height=1080)
    result = wasr("horizon", frame.parent, "-c", wide, "--roll", 0, "--pitch", 0, "--out", tmp_path / "m")
    one_error(result, f"{wide}: made for 1920x1080 (aspect 1.778), the frame is 64x48 (aspect 1.333): not a resize "
                      "of the calibrated image")
    assert not list((tmp_path / "m").glob("*.png"))
    fitting = _camera(tmp_path / "vga.json", width=1280, height=960)
    assert wasr("horizon", frame.parent, "-c", fitting, "--roll", 0, "--pitch", 0, "--out", tmp_path / "ok",
                "--overwrite").returncode == 0
    assert (tmp_path / "ok" / "a.png").is_file()


def test_a_calibration_without_an_image_size_is_refused(frame, tmp_path):
    bare = _camera(tmp_path / "bare.json")
    result = wasr("horizon", frame.parent, "-c", bare, "--roll", 0, "--pitch", 0, "--out", tmp_path / "m")
    one_error(result, f"{bare}: it names no image size, so it cannot be fitted to frames of 64x48")
    predicted = wasr("predict", frame, "--out", tmp_path / "p", "--model", "wasr_resnet18_imu", "--random-weights",
                     "--size", "64x48", "--backend", "torch", "--calib", bare, "--roll", 0, "--pitch", 0)
    assert predicted.returncode != 0 and "it names no image size" in predicted.stderr + predicted.stdout
    assert not list((tmp_path / "p").glob("*.png"))


def test_an_exif_rotated_jpeg_is_not_fitted_to_a_landscape_calibration(tmp_path):
    from PIL import Image

    exif = Image.Exif()
    exif[0x0112] = 6  # orientation: rotate 90 degrees to show
    (tmp_path / "frames").mkdir()
    Image.fromarray(gradient(64, 48)).save(tmp_path / "frames" / "phone.jpg", exif=exif)
    camera = _camera(tmp_path / "camera.json", width=1280, height=960)
    result = wasr("horizon", tmp_path / "frames", "-c", camera, "--roll", 0, "--pitch", 0, "--out", tmp_path / "m")
    one_error(result, "made for 1280x960 (aspect 1.333), the frame is 48x64 (aspect 0.750)")


def _camera_bag(path, image_size, info_size, roi=None, binning=(0, 0)):
    from wasr.data import ros_messages as ros

    K = np.array([[80.0, 0.0, 31.5], [0.0, 80.0, 47.5], [0.0, 0.0, 1.0]])
    info = ros.camera_info_message(ros.header(T0), K, info_size)
    info["binning_x"], info["binning_y"] = binning
    if roi:
        info["roi"] = {**info["roi"], **roi}
    width, height = image_size
    messages = [("/info", ros.CAMERA_INFO, info), ("/imu", ros.IMU, ros.imu_message(ros.header(T0), (0, 0, 0, 1))),
                ("/imu", ros.IMU, ros.imu_message(ros.header(T0 + 10**9), (0, 0, 0, 1))),
                ("/image", ros.IMAGE, ros.image_message(gradient(width, height), ros.header(T0 + 1), "rgb8"))]
    return _bag(path, messages)


def test_camera_info_roi_and_binning_are_applied_as_ros_defines_them(tmp_path):
    from wasr.data.rosbag import Bag, camera_calibration

    half = _camera_bag(tmp_path / "roi.mcap", (64, 48), (64, 96), roi={"y_offset": 24, "height": 48})
    camera = camera_calibration(Bag(half), "/info")
    assert camera.size == (64, 48) and camera.K[1, 2] == 47.5 - 24 and camera.K[1, 1] == 80.0
    binned = _camera_bag(tmp_path / "bin.mcap", (32, 48), (64, 96), binning=(2, 2))
    camera = camera_calibration(Bag(binned), "/info")
    assert camera.size == (32, 48) and np.allclose(camera.K[:2], [[40, 0, 15.75], [0, 40, 23.75]])
    args = ("--image-topic", "/image", "--imu-topic", "/imu", "--camera-info-topic", "/info", "--model",
            "wasr_resnet18_imu", "--random-weights", "--size", "64x48", "--backend", "torch")
    ok = wasr("predict", half, "--out", tmp_path / "out", *args)
    assert ok.returncode == 0 and "wrote 1 frames" in ok.stdout, ok.stderr


def test_camera_info_of_another_size_than_the_images_is_refused(tmp_path):
    path = _camera_bag(tmp_path / "other.mcap", (64, 48), (128, 96))
    result = wasr("predict", path, "--out", tmp_path / "out", "--image-topic", "/image", "--imu-topic", "/imu",
                  "--camera-info-topic", "/info", "--model", "wasr_resnet18_imu", "--random-weights", "--size",
                  "64x48", "--backend", "torch")
    one_error(result, "topic /info, message 0: the camera is for images of 128x96, the frame is 64x48")
