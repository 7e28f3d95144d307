"""Calibration files: MODD2/MODS OpenCV YAML, plain YAML/JSON, ROS camera_info."""

import json

import cv2
import numpy as np
import pytest

from wasr.geometry import Calibration, CalibrationError, load_calibration

K = np.array([[1012.5, 0.0, 641.3], [0.0, 1013.1, 472.8], [0.0, 0.0, 1.0]])
D = np.array([-0.21, 0.06, 0.0008, -0.0004, -0.008])

MODS_STYLE = """%YAML:1.0
M1: !!opencv-matrix
   rows: 3
   cols: 3
   dt: d
   data: [ 1.0125e+03, 0., 6.413e+02, 0., 1.0131e+03, 4.728e+02, 0., 0., 1. ]
D1: !!opencv-matrix
   rows: 1
   cols: 5
   dt: d
   data: [ -2.1e-01, 6.0e-02, 8.0e-04, -4.0e-04, -8.0e-03 ]
M2: !!opencv-matrix
   rows: 3
   cols: 3
   dt: d
   data: [ 9.9e+02, 0., 6.3e+02, 0., 9.9e+02, 4.7e+02, 0., 0., 1. ]
imageSize: [ 1278, 958 ]
"""


def test_reads_a_mods_style_opencv_yaml(tmp_path):
    path = tmp_path / "calibration-kope100.yaml"
    path.write_text(MODS_STYLE)
    camera = load_calibration(path)
    assert np.allclose(camera.K, K) and np.allclose(camera.dist, D)
    assert camera.size == (1278, 958)


def test_reads_what_opencv_filestorage_writes(tmp_path):
    path = tmp_path / "stereo.yml"
    storage = cv2.FileStorage(str(path), cv2.FILE_STORAGE_WRITE)
    for name, value in [("M1", K), ("D1", D[None]), ("M2", K), ("D2", D[None]), ("R", np.eye(3)),
                        ("T", np.zeros((3, 1)))]:
        storage.write(name, value)
    storage.release()
    camera = load_calibration(path)
    assert np.allclose(camera.K, K) and np.allclose(camera.dist, D) and camera.size is None


@pytest.mark.parametrize("suffix", [".yaml", ".json"])
def test_reads_plain_intrinsics(tmp_path, suffix):
    values = {"fx": 1012.5, "fy": 1013.1, "cx": 641.3, "cy": 472.8, "distortion": D.tolist(),
              "width": 1278, "height": 958}
    path = tmp_path / f"camera{suffix}"
    path.write_text(json.dumps(values) if suffix == ".json"
                    else "\n".join(f"{k}: {v}" for k, v in values.items()))
    camera = load_calibration(path)
    assert np.allclose(camera.K, K) and np.allclose(camera.dist, D) and camera.size == (1278, 958)


def test_reads_a_ros_camera_info(tmp_path):
    path = tmp_path / "camera_info.yaml"
    path.write_text(f"""image_width: 1278
image_height: 958
camera_name: bow
camera_matrix:
  rows: 3
  cols: 3
  data: {K.reshape(-1).tolist()}
distortion_model: plumb_bob
distortion_coefficients:
  rows: 1
  cols: 5
  data: {D.tolist()}
""")
    camera = load_calibration(path)
    assert np.allclose(camera.K, K) and np.allclose(camera.dist, D) and camera.size == (1278, 958)


def test_for_size_scales_k_and_keeps_the_distortion():
    camera = Calibration(K, D, (1278, 958))
    small = camera.for_size((512, 384))
    assert small.size == (512, 384) and np.allclose(small.dist, D)
    assert small.K[0, 0] == pytest.approx(1012.5 * 512 / 1278)
    assert np.allclose(small.for_size((1278, 958)).K, K)
    with pytest.raises(CalibrationError, match="it names no image size, so it cannot be fitted to frames of 640x480"):
        Calibration(K).for_size((640, 480))  # no recorded size: never taken as the frame's
    with pytest.raises(CalibrationError, match=r"made for 1278x958 \(aspect 1.334\), the frame is 640x360"):
        camera.for_size((640, 360))  # 16:9 frames: x and y would scale apart
    exact = Calibration(K, D, (1278, 958), exact=True)
    assert exact.for_size((1278, 958)) is exact
    with pytest.raises(CalibrationError, match="the camera is for images of 1278x958, the frame is 639x479"):
        exact.for_size((639, 479))  # a CameraInfo's camera is its images', never a resize


def test_a_file_without_k_says_what_it_expected(tmp_path):
    path = tmp_path / "calibration-kope100.yaml"
    path.write_text(MODS_STYLE.replace("M1:", "Q1:"))
    with pytest.raises(CalibrationError, match=r"calibration-kope100.yaml: no camera matrix: expected M1"):
        load_calibration(path)
    plain = tmp_path / "partial.json"
    plain.write_text('{"fx": 1000, "cy": 400}')
    with pytest.raises(CalibrationError, match="partial.json: no camera matrix"):
        load_calibration(plain)


@pytest.mark.parametrize("text, message", [
    ("fx: [1, 2\n", "not valid YAML"),
    ("- 1\n- 2\n", "expected a mapping"),
    ("fx: 0\nfy: 1000\ncx: 1\ncy: 1\n", "focal lengths"),
    ("fx: 1000\nfy: 1000\ncx: 1\ncy: 1\ndistortion: [0.1, 0.2, 0.3]\n", "3 coefficients"),
    ("camera_matrix: [1, 0, 0, 1]\n", "camera_matrix has 4 values"),
])
def test_broken_files_name_the_file_and_the_problem(tmp_path, text, message):
    path = tmp_path / "camera.yaml"
    path.write_text(text)
    with pytest.raises(CalibrationError, match=message) as error:
        load_calibration(path)
    assert str(path) in str(error.value)


def test_missing_file(tmp_path):
    with pytest.raises(FileNotFoundError, match="nowhere.yaml: calibration file not found"):
        load_calibration(tmp_path / "nowhere.yaml")
