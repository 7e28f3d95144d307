"""The command line, run as a user runs it."""

import os
import subprocess
import sys
from pathlib import Path

import torch

import wasr


def run(*args):
    return subprocess.run([sys.executable, "-m", "wasr", *args], capture_output=True, text=True)


def test_models_lists_names_and_parameter_counts():
    result = run("models", "*_imu")
    assert result.returncode == 0, result.stderr
    lines = result.stdout.splitlines()
    assert [line.split()[0] for line in lines[1:]] == wasr.list_models("*_imu")
    assert "84,563,636" in result.stdout and "wasr_resnet50 " not in result.stdout
    script = Path(sys.executable).with_name("wasr")  # the installed console script
    assert subprocess.run([str(script), "models", "*_imu"], capture_output=True,
                          text=True).stdout == result.stdout


def test_inspect_tells_which_model_a_checkpoint_fits(tmp_path):
    path = wasr.save_weights(wasr.build_model("wasr_resnet18"), tmp_path / "w.safetensors")
    result = run("inspect", str(path))
    assert result.returncode == 0, result.stderr
    assert "fits: wasr_resnet18\n" in result.stdout and "architecture: wasr_resnet18" in result.stdout
    torch.save({"x": torch.zeros(1)}, tmp_path / "other.pth")
    result = run("inspect", str(tmp_path / "other.pth"))
    assert result.returncode == 1 and "fits none" in result.stdout
    result = run("inspect", str(tmp_path / "absent.pth"))
    assert result.returncode == 2 and "absent.pth: checkpoint file not found" in result.stderr


def test_a_bad_size_is_explained(tmp_path):
    result = run("export", "--model", "wasr_resnet18", "--random-weights", "--size", "161x96", "--out", str(tmp_path / "m.onnx"))
    assert result.returncode == 2
    assert "multiples of 8" in result.stderr and "height of 96 and a width of 160 or 168" in result.stderr
    assert not (tmp_path / "m.onnx").exists()
    result = run("export", "--model", "wasr_resnet18", "--random-weights", "--size", "big", "--out", str(tmp_path / "m.onnx"))
    assert result.returncode == 2 and "WIDTHxHEIGHT" in result.stderr


def test_version_and_one_spelling_for_each_option():
    version = run("--version")
    assert version.returncode == 0 and version.stdout.strip() == f"wasr {wasr.__version__}"
    wide = {**os.environ, "COLUMNS": "250"}
    helps = {name: " ".join(subprocess.run([sys.executable, "-m", "wasr", name, "--help"], capture_output=True,
                                           text=True, env=wide).stdout.split())
             for name in ("predict", "horizon", "synth")}
    assert "<lars|mods|modd2|labels>" in helps["predict"] and "<tree|mods>" in helps["predict"]
    assert "<mastr|mods|lars|video|rosbag>" in helps["synth"] and "<deg|rad>" in helps["horizon"]
    for name in ("predict", "horizon"):  # the camera, the angles and the output folder are spelt alike
        for option in ("--calib", "-c", "--imu-log", "--mods-json", "--offsets", "--out", "-o"):
            assert option in helps[name], (name, option)
    assert "--overlay-dir" in helps["horizon"] and "--calibration" not in helps["horizon"]
