"""The Detector and `wasr predict`: any size and channel order in; masks, overlays, detections out."""

import json
import signal
import subprocess
import sys
import time

import numpy as np
import pytest

import wasr
from wasr.data.synthetic import generate_scenes, generate_sequence
from wasr.data.synthetic.writers import write_mods, write_video
from wasr.geometry import Calibration
from wasr.imageio import read_image, write_image
from wasr.inference.detector import Detector, as_rgb


@pytest.fixture(scope="module")
def detector():
    import torch

    torch.manual_seed(0)
    return Detector("wasr_resnet18_imu", backend="torch", size=(128, 96))


@pytest.fixture(scope="module")
def frame():
    return next(generate_scenes(5, 1, (200, 150)))


@pytest.mark.parametrize("size", [(1278, 958), (1920, 1080), (100, 75), (321, 123)])
def test_any_frame_size_gives_full_size_labels(detector, size):
    scene = next(generate_scenes(1, 1, size))
    result = detector.detect(scene.image, imu_mask=scene.horizon, probabilities=True)
    assert result.labels.shape == (size[1], size[0]) and result.labels.dtype == np.uint8
    assert result.probabilities.shape == (3, size[1], size[0])
    assert np.allclose(result.probabilities.sum(0), 1, atol=1e-4)
    # the same classes, but where float32 softmax rounds two near-equal logits to one probability
    assert (result.probabilities.argmax(0) == result.labels).mean() > 0.999


def test_channel_orders_and_grey_and_alpha(detector, frame):
    rgb = detector.detect(frame.image, imu_mask=frame.horizon).labels
    bgr = detector.detect(frame.image[..., ::-1], imu_mask=frame.horizon, channels="bgr").labels
    assert np.array_equal(rgb, bgr)
    rgba = np.concatenate([frame.image, np.full(frame.image.shape[:2] + (1,), 255, np.uint8)], 2)
    assert np.array_equal(detector.detect(rgba, imu_mask=frame.horizon).labels, rgb)
    grey = frame.image.mean(2).astype(np.uint8)
    assert as_rgb(grey).shape == frame.image.shape
    with pytest.raises(ValueError, match="channels must be 'rgb' or 'bgr'"):
        detector.detect(frame.image, imu_mask=frame.horizon, channels="hsv")


def test_horizon_from_roll_pitch_and_calibration(detector, frame):
    camera = Calibration(frame.K, size=(200, 150))
    from_angles = detector.detect(frame.image, roll=frame.roll, pitch=frame.pitch, calibration=camera)
    assert np.array_equal(from_angles.imu, frame.horizon)
    with pytest.raises(ValueError, match="needs a horizon mask: give imu_mask, or roll, pitch and a calibration"):
        detector.detect(frame.image)
    with pytest.raises(ValueError, match="the horizon mask is 10x10 but the frame is 200x150"):
        detector.detect(frame.image, imu_mask=np.zeros((10, 10), np.uint8))


@pytest.fixture(scope="module")
def fitted_weights(tmp_path_factory):
    """R18-IMU weights fitted briefly to generated scenes: trained-like logits, not near-ties everywhere."""
    import torch

    from wasr.benchmark import fit_to_scenes

    torch.manual_seed(0)
    net = fit_to_scenes(wasr.build_model("wasr_resnet18_imu"), steps=20, size=(128, 96))
    return wasr.save_weights(net, tmp_path_factory.mktemp("fitted") / "w.safetensors")


def test_every_backend_agrees_with_float32_on_generated_scenes(fitted_weights):
    from wasr.inference.auto import measure_agreement
    from wasr.inference.registry import SPECS

    detector = Detector("wasr_resnet18_imu", fitted_weights, backend="torch", size=(128, 96))
    for backend in list(SPECS)[1:-1]:  # int8: tests/test_int8.py
        assert measure_agreement(detector, backend, frames=3) >= 0.995, backend
    scene = next(generate_scenes(9, 1, (128, 96)))
    x, imu = detector.preprocess.inputs([scene.image], [scene.horizon])
    reference = detector.runner("torch")(x, imu)[0]
    for backend in ("onnxruntime", "openvino"):  # the float32 ones
        error = np.abs(detector.runner(backend)(x, imu)[0] - reference).max() / np.abs(reference).max()
        assert float(error) < 1e-4, backend
        assert detector.runner(backend)(np.repeat(x, 2, 0), np.repeat(imu, 2, 0))[0].shape == (2, 3, 24, 32)


@pytest.mark.parametrize("native_bf16", [True, False])
def test_auto_takes_the_fastest_backend_that_agrees(fitted_weights, caplog, monkeypatch, native_bf16):
    from wasr.inference import backends, registry

    monkeypatch.setattr(backends, "native_bf16", lambda: native_bf16)
    with caplog.at_level("INFO", logger="wasr.inference.detector"):
        auto = wasr.Detector("wasr_resnet18_imu", fitted_weights, backend="auto", size=(64, 48))
    trials = auto.trials
    assert sorted(t.backend for t in trials) == sorted(  # int8: with a quantized file; bf16: where the CPU has it
        b for b in registry.available_backends(auto.device)
        if b != "openvino-int8" and (native_bf16 or not b.endswith("-bf16")))
    assert [t.median_s for t in trials] == sorted(t.median_s for t in trials)
    chosen = next(i for i, t in enumerate(trials) if t.backend == auto.backend)
    assert trials[chosen].agreement >= 0.995 and auto.agreement == trials[chosen].agreement
    assert all(t.agreement < 0.995 for t in trials[:chosen]) and all(t.agreement is None for t in trials[chosen + 1:])
    assert f"backend auto chose {auto.backend}" in caplog.text
    scene = next(generate_scenes(3, 1, (80, 60)))
    assert auto.detect(scene.image, imu_mask=scene.horizon).labels.shape == (60, 80)


def test_openvino_bf16_on_a_cpu_without_bf16_says_it_computes_float32(monkeypatch):
    from wasr.inference import backends, registry

    if registry.spec("openvino").missing():
        pytest.skip("OpenVINO is not installed")
    monkeypatch.setattr(backends, "native_bf16", lambda: False)
    assert wasr.Detector("wasr_resnet18", backend="openvino-bf16", size=(64, 48)).precision == "float32"
    monkeypatch.setattr(backends, "native_bf16", lambda: True)
    assert wasr.Detector("wasr_resnet18", backend="openvino-bf16", size=(64, 48)).precision == "bf16"
    assert wasr.Detector("wasr_resnet18", backend="torch-bf16", size=(64, 48)).precision == "bf16"


def test_a_backend_without_its_package_names_the_extra(monkeypatch):
    from dataclasses import replace

    import torch

    from wasr.inference import registry

    monkeypatch.setitem(registry.SPECS, "openvino", replace(registry.SPECS["openvino"], modules=("openvino_absent_here",)))
    with pytest.raises(ImportError, match=r"'openvino' needs openvino_absent_here: pip install 'wasr\[openvino\]'"):
        Detector("wasr_resnet18", backend="openvino", size=(64, 48))
    assert "openvino" not in registry.available_backends(torch.device("cpu"))
    with pytest.raises(ValueError, match="backend must be one of torch, torch-bf16, onnxruntime, openvino, "
                                         "openvino-bf16, openvino-int8 or auto, got 'tensorrt'"):
        Detector("wasr_resnet18", backend="tensorrt", size=(64, 48))


def test_batch_equals_single_frames(detector):
    scenes = list(generate_scenes(2, 2, (160, 120)))
    batch = detector.detect_batch([s.image for s in scenes], [s.horizon for s in scenes])
    for result, scene in zip(batch, scenes):
        assert np.array_equal(result.labels, detector.detect(scene.image, imu_mask=scene.horizon).labels)


def test_random_weights_are_the_same_draw_every_time(detector, frame):
    """A rerun of `wasr predict --random-weights` resumes its folder: it must be the same network."""
    import torch

    torch.manual_seed(123)  # whatever the caller's generator holds
    again = Detector("wasr_resnet18_imu", backend="torch", size=(128, 96))
    assert all(torch.equal(a, b) for a, b in zip(again.net.state_dict().values(), detector.net.state_dict().values()))
    assert torch.initial_seed() == 123  # the caller's generator is left as it was


def run_predict(*args):
    return subprocess.run([sys.executable, "-m", "wasr", "predict", *map(str, args)], capture_output=True, text=True)


def test_predict_a_folder_tree_resumes_and_reports_bad_files(tmp_path):
    weights = wasr.save_weights(wasr.build_model("wasr_resnet18"), tmp_path / "w.safetensors")
    scenes = list(generate_scenes(3, 3, (160, 120)))
    for i, s in enumerate(scenes):
        write_image(tmp_path / "in" / ("a" if i else "b") / f"{s.name}.jpg", s.image)
    (tmp_path / "in" / "a" / "broken.jpg").write_bytes(b"not an image")
    out = tmp_path / "out"
    args = ["--model", "wasr_resnet18", "--weights", weights, "--out", out, "--overlay", "--size", "128x96",
            "--backend", "torch"]
    first = run_predict(tmp_path / "in", *args)
    assert first.returncode == 1 and "broken.jpg: not a readable image" in first.stderr
    assert sorted(p.relative_to(out).as_posix() for p in out.rglob("*.png")) == ["a/0002.png", "a/0003.png", "b/0001.png"]
    assert (out / "overlays" / "a" / "0002.jpg").is_file()
    lines = [json.loads(line) for line in (out / "detections.jsonl").read_text().splitlines()]
    assert sorted(line["frame"] for line in lines) == ["a/0002", "a/0003", "b/0001"]
    assert read_image(out / "b" / "0001.png").shape == (120, 160, 3)
    with (out / "detections.jsonl").open("a") as f:
        f.write('{"frame": "a/00')  # a line torn by a kill
    (out / "a" / "0003.png").unlink()
    again = run_predict(tmp_path / "in", *args)
    assert "wrote 1 frames" in again.stdout and "skipped 2 already done" in again.stdout
    frames = [json.loads(line)["frame"] for line in (out / "detections.jsonl").read_text().splitlines()]
    assert sorted(frames) == ["a/0002", "a/0003", "b/0001"]  # the torn line is gone, a redone frame has one line
    assert not list(out.rglob(".*tmp*"))


def test_a_killed_predict_resumes_without_partial_files_or_redoing_frames(tmp_path):
    weights = wasr.save_weights(wasr.build_model("wasr_resnet18"), tmp_path / "w.safetensors")
    names = [f"{i:03d}" for i in range(24)]
    scene = next(generate_scenes(7, 1, (96, 72)))
    for i, name in enumerate(names):
        write_image(tmp_path / "in" / f"{name}.png", np.roll(scene.image, i, axis=1))
    out = tmp_path / "out"
    command = [sys.executable, "-m", "wasr", "predict", str(tmp_path / "in"), "--model", "wasr_resnet18", "--weights",
               str(weights), "--out", str(out), "--size", "64x48", "--backend", "torch", "--overlay"]
    process = subprocess.Popen(command, stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
    jsonl = out / "detections.jsonl"
    try:
        while process.poll() is None and (not jsonl.is_file() or jsonl.read_text().count("\n") < 3):
            time.sleep(0.005)
        assert process.poll() is None, "predict finished before it could be killed"
        process.send_signal(signal.SIGKILL)
    finally:
        process.wait()
    finished = [json.loads(line)["frame"] for line in jsonl.read_text().splitlines() if line.endswith("}")]
    assert 3 <= len(finished) < len(names)
    stamps = {name: ((out / f"{name}.png").stat().st_mtime_ns, (out / "overlays" / f"{name}.jpg").stat().st_mtime_ns)
              for name in finished}
    again = run_predict(*command[4:])
    assert again.returncode == 0, again.stderr
    assert f"skipped {len(finished)} already done" in again.stdout
    assert {name: ((out / f"{name}.png").stat().st_mtime_ns, (out / "overlays" / f"{name}.jpg").stat().st_mtime_ns)
            for name in finished} == stamps  # nothing finished was redone
    assert sorted(json.loads(line)["frame"] for line in jsonl.read_text().splitlines()) == names
    assert sorted(p.stem for p in out.glob("*.png")) == names
    assert all(read_image(out / f"{name}.png").shape == (72, 96, 3) for name in names)
    assert [p for p in out.rglob("*") if ".tmp-" in p.name] == []  # no temporary left among the outputs


def test_predict_mods_layout_is_what_evaluate_reads(tmp_path):
    dataset = write_mods([generate_sequence(4, 2, (160, 120))], tmp_path / "mods")
    weights = wasr.save_weights(wasr.build_model("wasr_resnet18_imu"), tmp_path / "w.safetensors")
    out = tmp_path / "pred"
    result = run_predict(dataset, "--source-layout", "mods", "--model", "wasr_resnet18_imu", "--weights", weights,
                         "--out", out, "--size", "128x96", "--backend", "torch")
    assert result.returncode == 0, result.stderr
    scored = subprocess.run([sys.executable, "-m", "wasr", "evaluate", "--dataset", str(dataset), "--predictions",
                             str(out), "--out", str(tmp_path / "eval")], capture_output=True, text=True)
    assert scored.returncode == 0, scored.stderr
    assert json.loads((tmp_path / "eval" / "summary.json").read_text())["frames"] == 2


def test_predict_a_video_writes_an_overlay_video_and_masks(tmp_path):
    video = write_video(generate_sequence(6, 4, (160, 120)), tmp_path / "run.mp4", fps=5.0)
    weights = wasr.save_weights(wasr.build_model("wasr_resnet18_imu"), tmp_path / "w.safetensors")
    result = run_predict(video, "--model", "wasr_resnet18_imu", "--weights", weights, "--out", tmp_path / "o",
                         "--roll", 0, "--pitch", 0, "--calib", tmp_path / "run_calibration.yaml", "--masks",
                         "--overlay", "--size", "128x96", "--backend", "torch")
    assert result.returncode == 0, result.stderr
    from wasr.data.frames import open_frames

    overlay = open_frames(tmp_path / "o" / "run_overlay.mp4")
    assert len(overlay) == 4 and overlay.fps == 5.0  # the source's frame rate
    assert not list((tmp_path / "o").glob(".*tmp-*"))
    masks = sorted((tmp_path / "o" / "run").glob("*.png"))
    assert len(masks) == 4 and read_image(masks[0]).shape == (120, 160, 3)


def test_predict_takes_horizons_from_an_imu_log(tmp_path):
    video = write_video(generate_sequence(6, 3, (160, 120)), tmp_path / "run.mp4", fps=10.0)  # + run_imu.csv
    weights = wasr.save_weights(wasr.build_model("wasr_resnet18_imu"), tmp_path / "w.safetensors")
    common = ["--model", "wasr_resnet18_imu", "--weights", weights, "--calib", tmp_path / "run_calibration.yaml",
              "--size", "64x48", "--backend", "torch", "--imu-log", tmp_path / "run_imu.csv"]
    result = run_predict(video, "--out", tmp_path / "video", *common, "--overlay")
    assert result.returncode == 0, result.stderr
    assert len(wasr.data.frames.open_frames(tmp_path / "video" / "run_overlay.mp4")) == 3
    frames = tmp_path / "frames"  # the same frames as images named by their time in seconds
    for frame in wasr.data.frames.open_frames(video):
        write_image(frames / f"{frame.time:.1f}.png", frame.image)
    result = run_predict(frames, "--out", tmp_path / "images", *common, "--frame-times", "names")
    assert result.returncode == 0, result.stderr
    assert len(list((tmp_path / "images").glob("*.png"))) == 3
    late = run_predict(frames, "--out", tmp_path / "late", *common, "--frame-times", "names", "--clock-offset", 1000)
    assert late.returncode == 1 and late.stderr.count("outside the IMU log") == 3
    no_camera = run_predict(frames, "--out", tmp_path / "x", *common[:4], "--imu-log", tmp_path / "run_imu.csv")
    assert no_camera.returncode == 2 and "give --calib" in no_camera.stderr


@pytest.mark.parametrize("name", ["wasr_resnet18_imu", "wasr_resnet101_imu"])
def test_onnx_export_matches_pytorch_float32(tmp_path, name):
    import onnxruntime as ort
    import torch

    from wasr.inference.export import export_onnx

    report = export_onnx(name, tmp_path / "m.onnx", size=(128, 96))
    assert report.relative_error < 1e-4 and report.argmax_agreement >= 0.995
    session = ort.InferenceSession(str(report.path), providers=["CPUExecutionProvider"])
    assert [i.name for i in session.get_inputs()] == ["image", "imu_mask"]
    batch = session.run(None, {"image": np.zeros((2, 3, 96, 128), np.float32),
                               "imu_mask": np.ones((2, 96, 128), np.float32)})[0]
    assert batch.shape == (2, 3, 24, 32)  # dynamic batch


def test_cli_export(tmp_path):
    out = subprocess.run([sys.executable, "-m", "wasr", "export", "--model", "wasr_resnet18", "--random-weights", "--size", "64x48",
                          "--out", str(tmp_path / "plain.onnx")], capture_output=True, text=True)
    assert out.returncode == 0, out.stderr
    assert "relative error" in out.stdout and (tmp_path / "plain.onnx").is_file()


def test_macs_scale_with_the_frame_area():
    from wasr.benchmark import count_macs

    net = wasr.build_model("wasr_resnet18_imu").eval()
    small, large = count_macs(net, (128, 96)), count_macs(net, (256, 192))
    # everything scales with the area but the 1x1 convolutions on pooled (1 x 1) maps
    assert large == pytest.approx(4 * small, rel=1e-3) and large < 4 * small and small > 1e9 / 16


def test_benchmark_cli_prints_every_backend(tmp_path):
    result = subprocess.run([sys.executable, "-m", "wasr", "benchmark", "--model", "wasr_resnet18", "--size", "64x48",
                             "--repeats", "1", "--backend", "torch", "--backend", "torch-bf16"],
                            capture_output=True, text=True)
    assert result.returncode == 0, result.stderr
    lines = result.stdout.splitlines()
    assert "GMAC per frame" in lines[0] and "bf16" in lines[0]
    assert lines[2].startswith("torch ") and "100.00%" in lines[2] and lines[3].startswith("torch-bf16")


def test_predict_a_glob(tmp_path):
    weights = wasr.save_weights(wasr.build_model("wasr_resnet18"), tmp_path / "w.safetensors")
    for s in generate_scenes(8, 3, (96, 72)):
        write_image(tmp_path / "in" / f"frame_{s.name}.jpg", s.image)
    write_image(tmp_path / "in" / "other.jpg", np.zeros((72, 96, 3), np.uint8))
    result = run_predict(str(tmp_path / "in" / "frame_*.jpg"), "--model", "wasr_resnet18", "--weights", weights,
                         "--out", tmp_path / "out", "--palette", "labels", "--size", "96x72", "--backend", "torch")
    assert result.returncode == 0, result.stderr
    written = sorted(p.name for p in (tmp_path / "out").glob("*.png"))
    assert written == ["frame_0001.png", "frame_0002.png", "frame_0003.png"]
    assert set(np.unique(read_image(tmp_path / "out" / "frame_0001.png"))) <= {0, 1, 2}
