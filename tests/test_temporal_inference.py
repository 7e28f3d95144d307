"""Temporal inference with WaSR-T: the Detector's context across frames, `wasr predict` over
sequences (folders, videos, MODS), gaps and resumed runs, the backends, the sequential ONNX export."""

from __future__ import annotations

import shutil

import cv2
import numpy as np
import onnx
import pytest
import torch
from typer.testing import CliRunner

import wasr
from wasr.cli import app
from wasr.data.synthetic import generate_scenes, generate_sequence
from wasr.data.mods import ModsLayout
from wasr.data.synthetic.writers import write_mods
from wasr.errors import InputError
from wasr.imageio import read_image, read_mask, write_image
from wasr.inference import registry
from wasr.inference.auto import measure_agreement
from wasr.inference.detector import Detector
from wasr.inference.loop import refill
from wasr.inference.predict import predict as run_predict
from wasr.inference.spec import PredictSpec
from wasr.models import Preprocess
from wasr.viz import colorize

MODEL, SIZE = "wasrt_mobilenet_v3", (128, 96)


@pytest.fixture(scope="module")
def weights(tmp_path_factory):
    """Random weights whose batch norms are calibrated on generated frames: at PyTorch's initial running
    statistics the encoder's deepest features vanish (1e-9) and no frame's context would show."""
    torch.manual_seed(0)
    model = wasr.build_model(MODEL)
    x = Preprocess(model.config, SIZE).images([f.image for f in generate_scenes(5, 6, SIZE)])
    for module in model.modules():
        if isinstance(module, torch.nn.BatchNorm2d):
            module.momentum = None  # the average over the calibration batch
    with torch.no_grad():
        model.train()(x[:4], context=x[None, :5].expand(4, -1, -1, -1, -1))
    return wasr.save_weights(model.eval(), tmp_path_factory.mktemp("wasrt") / "wasrt.safetensors")


@pytest.fixture(scope="module")
def frames():
    return [f.image for f in generate_scenes(9, 5, SIZE)]


def detector(weights, backend="torch") -> Detector:
    return Detector(MODEL, weights=weights, backend=backend, size=SIZE)


def probabilities(d: Detector, image, sequence=None) -> np.ndarray:
    return d.detect(image, probabilities=True, sequence=sequence).probabilities


def test_detector_keeps_the_context_within_a_sequence_and_resets_between(weights, frames):
    d = detector(weights)
    first = probabilities(d, frames[0], "a")
    for image in frames[1:4]:
        probabilities(d, image, "a")
    later = probabilities(d, frames[0], "a")  # the same picture after four others: their context shows
    assert np.abs(later - first).max() > 0.1
    assert np.allclose(probabilities(d, frames[0], "b"), first, atol=1e-5)  # a new key: a fresh context
    probabilities(d, frames[1])  # None is a key of its own, and consecutive Nones one sequence
    assert not np.allclose(probabilities(d, frames[0]), first, atol=1e-3)
    d.reset()
    assert np.allclose(probabilities(d, frames[0]), first, atol=1e-5)


def test_the_backends_that_run_temporal_models(weights, frames):
    cpu = torch.device("cpu")
    assert all(registry.SPECS[b].stateful for b in registry.available_backends(cpu, stateful=True))
    if registry.spec("openvino").missing() is None:
        assert "openvino" in registry.available_backends(cpu)
        with pytest.raises(InputError, match="backend 'openvino' does not run temporal models such as "
                                             "wasrt_mobilenet_v3; use torch, torch-bf16, onnxruntime or auto"):
            detector(weights, "openvino")
    with pytest.raises(InputError, match="call detect\\(frame, sequence=...\\) for each frame"):
        detector(weights).detect_batch(frames[:2])
    if registry.spec("onnxruntime").missing() is None:
        torch_run, onnx_run = detector(weights), detector(weights, "onnxruntime")
        for image in frames:
            a = torch_run.detect(image, probabilities=True).probabilities
            b = onnx_run.detect(image, probabilities=True).probabilities
            assert np.abs(a - b).max() < 1e-3  # float32 arithmetic in another order, the memory fed back


def test_the_agreement_of_a_temporal_backend_covers_frames_with_memory(weights):
    """auto adopts a backend on its agreement: a wrong memory path must show in it."""
    d = detector(weights)
    torch_backend = d.runner("torch")

    class FirstFrameOnly:  # right on a sequence's first frame, wrong on every later one
        def __call__(self, x, imu=None, state=None):
            logits, state_out = torch_backend(x, imu, state)
            return (logits if state is None else -logits), state_out

    d.network.runners["broken"] = FirstFrameOnly()
    assert measure_agreement(d, "torch") == 1.0
    assert measure_agreement(d, "broken") < 1 / (d.config.context + 1) + 0.2


def test_export_writes_the_sequential_model_with_its_memory(weights, tmp_path):
    result = CliRunner().invoke(app, ["export", "--model", MODEL, "--weights", str(weights), "--size", "128x96",
                                      "-o", str(tmp_path / "wasrt.onnx")])
    assert result.exit_code == 0, result.output
    assert "on a sequence of 7 generated frames, the memory fed back: relative error" in result.output
    error = float(result.output.split("relative error ")[1].split(",")[0])
    assert error < 1e-4
    graph = onnx.load(tmp_path / "wasrt.onnx").graph
    assert [i.name for i in graph.input] == ["image", "memory", "start"]
    assert [o.name for o in graph.output] == ["logits", "next_memory"]
    memory = [d.dim_value or d.dim_param for d in graph.input[1].type.tensor_type.shape.dim]
    assert memory == ["batch", 5, 120, 6, 8]


def test_to_run_refills_the_context_before_each_frame_to_write():
    todo = [False, False, False, False, False, False, False, True, False, True]
    assert refill(todo, 0) == todo
    assert refill(todo, 2) == [False] * 5 + [True] * 3 + [True, True]


def write_sequences(root, frames):
    """Folder a holds frames 0-3, folder b frames 0 and 4: b's first frame is a's first picture."""
    for name, picks in (("a", (0, 1, 2, 3)), ("b", (0, 4))):
        for index, pick in enumerate(picks):
            write_image(root / name / f"{index:03d}.png", frames[pick])
    return root


def masks(folder) -> dict[str, np.ndarray]:
    return {p.relative_to(folder).as_posix(): cv2.imread(str(p), cv2.IMREAD_UNCHANGED) for p in sorted(folder.rglob("*.png"))}


def test_wasr_predict_resets_the_context_at_each_folder(weights, frames, tmp_path):
    source = write_sequences(tmp_path / "seqs", frames)
    flat = tmp_path / "flat"  # the same frames as one sequence: a's, then b's
    for path in sorted(source.rglob("*.png")):
        flat.mkdir(exist_ok=True)
        shutil.copy(path, flat / f"{path.parent.name}{path.name}")
    runner = CliRunner()

    def predict(src, out):
        result = runner.invoke(app, ["predict", str(src), "-o", str(out), "--weights", str(weights), "--backend",
                                     "torch", "--size", "128x96", "--palette", "labels"])
        assert result.exit_code == 0, result.output
        return masks(out)

    both, alone, one = predict(source, tmp_path / "both"), predict(source / "b", tmp_path / "alone"), \
        predict(flat, tmp_path / "one")
    assert both["b/000.png"].tobytes() == both["a/000.png"].tobytes() == alone["000.png"].tobytes()
    assert both["b/001.png"].tobytes() == alone["001.png"].tobytes()
    # In one folder b's frames follow a's and see them: the reset above is what made them equal.
    assert (one["b000.png"] != alone["000.png"]).mean() > 0.01
    assert one["a003.png"].tobytes() == both["a/003.png"].tobytes()


def test_a_resumed_run_refills_the_context_and_a_gap_resets_it(weights, frames, tmp_path):
    source = write_sequences(tmp_path / "seqs", frames)
    d = detector(weights)
    out = tmp_path / "out"
    run_predict(d, PredictSpec(str(source), out, palette="labels"))
    before = masks(out)
    (out / "a" / "002.png").unlink()
    run = run_predict(d, PredictSpec(str(source), out, palette="labels"))
    assert (run.written, run.skipped) == (1, 5)
    assert masks(out)["a/002.png"].tobytes() == before["a/002.png"].tobytes()

    (source / "a" / "001.png").write_bytes(b"not a picture")  # a/002 now follows a gap
    run = run_predict(d, PredictSpec(str(source), tmp_path / "gap", palette="labels"))
    assert len(run.failed) == 1 and "001.png" in run.failed[0]
    d.reset()
    fresh = d.detect(frames[2]).labels
    gap = masks(tmp_path / "gap")
    assert gap["a/002.png"].tobytes() == fresh.tobytes()  # a new sequence starts after the gap
    assert (before["a/002.png"] != fresh).mean() > 0.01


def test_a_video_and_mods_sequences_start_with_a_fresh_context(weights, tmp_path):
    sequences = [list(generate_sequence(seed, 3, SIZE)) for seed in (1, 2)]
    video = tmp_path / "clip.avi"
    writer = cv2.VideoWriter(str(video), cv2.VideoWriter_fourcc(*"MJPG"), 10.0, SIZE)
    for frame in sequences[0]:
        writer.write(cv2.cvtColor(frame.image, cv2.COLOR_RGB2BGR))
    writer.release()
    used = detector(weights)
    for frame in sequences[1]:
        used.detect(frame.image, sequence="before")
    run_predict(used, PredictSpec(video, tmp_path / "used", masks=True))
    run_predict(detector(weights), PredictSpec(video, tmp_path / "fresh", masks=True))
    assert masks(tmp_path / "used").keys() == masks(tmp_path / "fresh").keys() != set()
    assert all(a.tobytes() == b.tobytes() for a, b in zip(masks(tmp_path / "used").values(),
                                                           masks(tmp_path / "fresh").values()))

    dataset = write_mods(sequences, tmp_path / "mods")
    run = run_predict(used, PredictSpec(dataset, tmp_path / "predictions", layout="mods"))
    assert run.written == 6 and not run.failed
    frames = ModsLayout(dataset, coverage=False).frames
    start = next(f for f in frames if f.sequence != frames[0].sequence)  # the second sequence's first frame
    used.reset()
    fresh = colorize(used.detect(read_image(start.image)).labels, used.config.colours("mods"))
    assert read_image(start.prediction(tmp_path / "predictions")).tobytes() == fresh.tobytes()
