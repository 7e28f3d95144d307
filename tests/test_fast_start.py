"""A cached start without PyTorch: the NumPy pre- and post-processing against PyTorch's arithmetic, and a
second `wasr predict` on ONNX Runtime that never imports torch and writes what the torch backend writes."""

from __future__ import annotations

import json
import subprocess
import sys

import numpy as np
import pytest
import torch
import torch.nn.functional as F

import wasr
from wasr.data.synthetic import generate_scenes
from wasr.data.synthetic.writers import write_mastr
from wasr.imageio import read_mask
from wasr.inference import backend_cache
from wasr.inference.detector import Detector, argmax_labels, softmax, upsample
from wasr.models import Preprocess, get_config

# `wasr ARGS...` in this interpreter, then which of torch and torchvision it imported (its last line).
WASR_THEN_MODULES = ("import sys\nfrom wasr.cli import app\ntry:\n    app(sys.argv[1:], prog_name='wasr')\n"
                     "finally:\n    print([m for m in ('torch', 'torchvision') if m in sys.modules])\n")
SIZE = (64, 48)


@pytest.mark.parametrize("frame_size", [(200, 150), (37, 29)], ids=["shrunk", "enlarged-odd"])
def test_the_numpy_input_is_pytorchs_arithmetic(frame_size):
    card = get_config("wasr_resnet18_imu")
    preprocess = Preprocess(card, SIZE)
    frames = [f.image for f in generate_scenes(3, 2, frame_size)]
    resized = torch.from_numpy(np.stack([preprocess.resize(f) for f in frames])).float()
    mean, std = torch.tensor(card.mean), torch.tensor(card.std)
    want = ((resized / 255 - mean) / std).permute(0, 3, 1, 2).numpy()
    got = preprocess.arrays(frames)
    assert got.dtype == np.float32 and got.shape == (2, 3, 48, 64) and got.flags.c_contiguous
    np.testing.assert_array_max_ulp(got, want, maxulp=1)
    assert np.array_equal(preprocess.images(frames).numpy(), got)


@pytest.mark.parametrize("logit_size, frame_size", [((16, 12), (200, 151)), ((16, 12), (37, 29)),
                                                     ((15, 11), (61, 47)), ((16, 12), (9, 7)),
                                                     ((128, 96), (1920, 1080))],
                         ids=["up", "up-odd", "odd-logits", "down", "full-hd"])
@pytest.mark.parametrize("classes", [1, 3, 5])
def test_upsampling_is_bilinear_with_half_pixel_centres(logit_size, frame_size, classes):
    """OpenCV's INTER_LINEAR is F.interpolate(align_corners=False) up to float32 rounding: PyTorch computes each
    source coordinate in float32 (a few ulps of the logits' width), which moves a value by that much of the
    step to its neighbour, in x and in y."""
    (w, h), (fw, fh) = logit_size, frame_size
    logits = np.random.default_rng(classes).normal(0, 4, (2, classes, h, w)).astype(np.float32)
    want = F.interpolate(torch.from_numpy(logits), size=(fh, fw), mode="bilinear", align_corners=False).numpy()
    got = upsample(logits, (fw, fh))
    assert got.shape == (2, classes, fh, fw) and got.dtype == np.float32
    eps = np.finfo(np.float32).eps
    step = max(np.abs(np.diff(logits, axis=2)).max(initial=0), np.abs(np.diff(logits, axis=3)).max(initial=0))
    np.testing.assert_allclose(got, want, rtol=0, atol=2 * 4 * eps * max(w, h) * step + 4 * eps * np.abs(logits).max())
    assert (got.argmax(1) == want.argmax(1)).mean() >= 0.9999
    probabilities = softmax(got)
    np.testing.assert_allclose(probabilities, torch.softmax(torch.from_numpy(got), 1).numpy(), rtol=0, atol=1e-6)


@pytest.mark.parametrize("classes", [1, 2, 3, 5])
def test_the_labels_are_the_argmax_of_the_logits_the_first_class_on_ties(classes):
    logits = np.random.default_rng(classes).normal(0, 1, (2, classes, 30, 41)).astype(np.float32).round(1)
    logits[:, :, :4] = 0  # every class equal
    logits[1, -1, 5:9] = logits[1, 0, 5:9] + 1
    labels = argmax_labels(logits)
    assert labels.dtype == np.uint8 and labels.shape == (2, 30, 41)
    assert np.array_equal(labels, logits.argmax(1)) and not labels[:, :4].any()


def test_detect_on_onnxruntime_matches_the_torch_backend_label_for_label(tmp_path):
    torch.manual_seed(3)
    weights = wasr.save_weights(wasr.build_model("wasr_resnet18_imu").eval(), tmp_path / "w.safetensors")
    onnx = Detector("wasr_resnet18_imu", weights, backend="onnxruntime", size=SIZE)
    reference = Detector("wasr_resnet18_imu", weights, backend="torch", size=SIZE)
    for frame in generate_scenes(5, 2, (97, 71)):
        got, want = onnx.detect(frame.image, frame.horizon), reference.detect(frame.image, frame.horizon)
        assert got.labels.shape == (71, 97) and (got.labels == want.labels).mean() >= 0.999


def wasr_cli(*args: str) -> tuple[subprocess.CompletedProcess, list[str]]:
    """Run `wasr ARGS` in a fresh interpreter; its result and the torch packages it imported."""
    run = subprocess.run([sys.executable, "-c", WASR_THEN_MODULES, *args], capture_output=True, text=True)
    lines = run.stdout.strip().splitlines()
    return run, json.loads(lines[-1].replace("'", '"')) if lines else None


def test_a_warm_predict_never_imports_torch_and_writes_what_torch_writes(tmp_path):
    """The first run chooses (auto) and converts; the second reads both from the cache: no PyTorch."""
    torch.manual_seed(0)
    weights = wasr.save_weights(wasr.build_model("wasr_resnet18_imu").eval(), tmp_path / "w.safetensors")
    root = write_mastr(generate_scenes(11, 3, (160, 120)), tmp_path / "frames")
    common = ["--weights", str(weights), "--imu-dir", str(root / "imus"), "--size", "64x48", "--palette", "labels"]
    cold, imported = wasr_cli("predict", str(root / "images"), "-o", str(tmp_path / "cold"), *common)
    assert cold.returncode == 0, cold.stderr
    assert imported == ["torch", "torchvision"]  # it measured every backend, PyTorch among them
    # whatever auto measured fastest here, let the kept choice be ONNX Runtime (its conversion is kept too)
    [entry_file] = (backend_cache.cache_folder() / "backends").glob("*.json")
    entry = json.loads(entry_file.read_text())
    entry["backend"], entry["agreement"] = "onnxruntime", 1.0
    entry_file.write_text(json.dumps(entry))
    assert len(list((backend_cache.cache_folder() / "converted").glob("*.onnx"))) == 1

    warm, imported = wasr_cli("predict", str(root / "images"), "-o", str(tmp_path / "warm"), *common)
    assert warm.returncode == 0, warm.stderr
    assert "backend auto chose onnxruntime (cached" in warm.stdout and "wrote 3 frames" in warm.stdout
    assert imported == []
    named, imported = wasr_cli("predict", str(root / "images"), "-o", str(tmp_path / "named"), *common,
                               "--backend", "onnxruntime")
    assert named.returncode == 0 and imported == [], named.stderr

    reference, imported = wasr_cli("predict", str(root / "images"), "-o", str(tmp_path / "torch"), *common,
                                   "--backend", "torch")
    assert reference.returncode == 0 and "torch" in imported, reference.stderr
    names = sorted(p.name for p in (tmp_path / "torch").glob("*.png"))
    assert len(names) == 3
    for name in names:
        want = read_mask(tmp_path / "torch" / name)
        for run in ("warm", "named"):
            got = read_mask(tmp_path / run / name)
            assert got.shape == (120, 160) and (got == want).mean() >= 0.999, (run, name)


def test_a_named_cpu_backend_on_auto_device_is_on_the_cpu_without_asking_pytorch(monkeypatch):
    from wasr.inference import backends

    monkeypatch.setattr(backends, "gpu_possible", lambda: True)  # as on a machine with a GPU driver
    assert Detector("wasr_resnet18", backend="onnxruntime", size=SIZE).device == "cpu"
