"""`wasr train` end to end on synthetic data: the loss falls, a kill mid-epoch is resumed exactly."""

import csv
import os
import signal
import subprocess
import sys
import time

import numpy as np
import pytest
import torch
from safetensors.torch import load_file

import wasr
from wasr.data.synthetic import generate_scenes
from wasr.data.synthetic.writers import write_mastr

CONFIG = "cpu_smoke"  # the recipe shipped with wasr


@pytest.fixture(scope="module")
def synth(tmp_path_factory):
    return write_mastr(generate_scenes(0, 24, (128, 96)), tmp_path_factory.mktemp("data") / "synth")


def command(synth, out, *extra):
    return [sys.executable, "-m", "wasr", "train", "--config", CONFIG, f"data.train.root={synth}",
            f"data.val.root={synth}", f"output={out}", "trainer.progress=false", "trainer.epochs=2",
            "trainer.checkpoint_every_steps=1", *extra]


def losses(out):
    with open(out / "logs" / "metrics.csv") as f:
        return [float(r["train/loss"]) for r in csv.DictReader(f) if r.get("train/loss")]


def step_of(checkpoint):
    try:
        return torch.load(checkpoint, weights_only=True, map_location="cpu")["global_step"]
    except (FileNotFoundError, RuntimeError, EOFError):
        return -1


def test_train_kill_resume_and_predict(synth, tmp_path):
    reference = tmp_path / "uninterrupted"
    done = subprocess.run(command(synth, reference), capture_output=True, text=True)
    assert done.returncode == 0, done.stderr[-3000:]
    history = losses(reference)
    assert len(history) == 10  # 20 training images in batches of 4: 5 steps per epoch, 2 epochs
    assert np.mean(history[-3:]) < np.mean(history[:3])
    assert "final weights" in done.stdout and (reference / "checkpoints" / "epoch000.ckpt").is_file()

    run = tmp_path / "killed"
    process = subprocess.Popen(command(synth, run), stdout=subprocess.DEVNULL, stderr=subprocess.PIPE)
    deadline = time.time() + 120
    while step_of(run / "checkpoints" / "last.ckpt") < 2 and time.time() < deadline and process.poll() is None:
        time.sleep(0.05)
    os.kill(process.pid, signal.SIGKILL)
    process.wait()
    killed_at = step_of(run / "checkpoints" / "last.ckpt")
    assert 2 <= killed_at < 10 and killed_at % 5 and not (run / "final.safetensors").exists()
    again = subprocess.run(command(synth, run), capture_output=True, text=True)
    assert again.returncode == 2 and "give --resume to continue it" in again.stderr
    resumed = subprocess.run(command(synth, run, "--resume"), capture_output=True, text=True)
    assert resumed.returncode == 0, resumed.stderr[-3000:]
    assert step_of(run / "checkpoints" / "last.ckpt") == 10

    # exactly the same run: same weights as the one that was never interrupted
    a, b = load_file(reference / "final.safetensors"), load_file(run / "final.safetensors")
    assert a.keys() == b.keys()
    assert max((a[k].double() - b[k].double()).abs().max().item() for k in a) < 1e-5

    model = wasr.build_model("wasr_resnet18_imu", weights=run / "final.safetensors").eval()
    frame = next(generate_scenes(0, 1, (128, 96)))
    image = torch.from_numpy(((frame.image / 255 - model.config.mean) / model.config.std).transpose(2, 0, 1))
    with torch.inference_mode():
        logits = model(image[None].float(), torch.from_numpy(frame.horizon)[None])["logits"]
    assert logits.shape == (1, 3, 24, 32)
    assert len(set(logits.argmax(1).unique().tolist())) >= 2
    best = wasr.build_model("wasr_resnet18_imu", weights=run / "best.safetensors")
    assert sum(p.numel() for p in best.parameters()) == 13_834_220


def test_resume_without_a_checkpoint_says_so(synth, tmp_path):
    result = subprocess.run(command(synth, tmp_path / "none", "--resume"), capture_output=True, text=True)
    assert result.returncode == 2 and "no checkpoint to resume from" in result.stderr


def test_mixed_precision_run_without_validation_or_imu(synth, tmp_path):
    out = tmp_path / "bf16"
    cmd = command(synth, out, "trainer.precision=bf16-mixed", "trainer.max_steps=2", "data.val.root=null",
                  "model.imu=false", "loss.separation_weight=0")  # WaSR_NOIMU and WaSR_NOWS switches together
    result = subprocess.run(cmd, capture_output=True, text=True)
    assert result.returncode == 0, result.stderr[-3000:]
    assert all(np.isfinite(losses(out))) and len(losses(out)) == 2
    assert not (out / "best.safetensors").exists()  # no validation, no best
    model = wasr.build_model("wasr_resnet18", weights=out / "final.safetensors")
    assert model.config.name == "wasr_resnet18"
