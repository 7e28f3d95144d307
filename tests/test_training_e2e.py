"""`wasr train` end to end on synthetic data: the loss falls, a kill mid-epoch is resumed exactly,
with the whole metrics history and one best checkpoint; unsafe or mismatched resumes are refused."""

import csv
import os
import re
import shutil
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
from wasr.models.described import training_size
from planted import plant

CONFIG = "cpu_smoke"  # the recipe shipped with wasr


@pytest.fixture(scope="module")
def synth(tmp_path_factory):
    return write_mastr(generate_scenes(0, 24, (128, 96)), tmp_path_factory.mktemp("data") / "synth")


def command(synth, out, *extra):
    return [sys.executable, "-m", "wasr", "train", "--config", CONFIG, f"data.train.root={synth}",
            f"data.val.root={synth}", f"output={out}", "trainer.progress=false", "trainer.epochs=2",
            "trainer.checkpoint_every_steps=1", *extra]


def rows(out):
    with open(out / "logs" / "metrics.csv") as f:
        return list(csv.DictReader(f))


def losses(out):
    return [float(r["train/loss"]) for r in rows(out) if r.get("train/loss")]


def same_history(a, b):
    """The same rows (epoch, step, which metrics) with the same values, to float32 round-off."""
    assert [(r["epoch"], r["step"], sorted(k for k in r if r[k])) for r in a] == \
        [(r["epoch"], r["step"], sorted(k for k in r if r[k])) for r in b]
    return all(abs(float(x[k]) - float(y[k])) < 1e-5 for x, y in zip(a, b) for k in x if x[k])


def same_weights(a, b):
    a, b = load_file(a), load_file(b)
    return a.keys() == b.keys() and max((a[k].double() - b[k].double()).abs().max().item() for k in a) < 1e-5


def step_of(checkpoint):
    try:
        return torch.load(checkpoint, weights_only=True, map_location="cpu", mmap=True)["global_step"]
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
    assert "💡" not in done.stderr and "deprecated" not in done.stderr, done.stderr  # logged at debug instead
    assert sorted(p.name for p in (reference / "logs").iterdir()) == ["hparams.yaml", "metrics.csv"]
    assert not (reference / "tensorboard").exists()  # trainer.logger csv: the history alone

    run = tmp_path / "killed"
    process = subprocess.Popen(command(synth, run), stdout=subprocess.DEVNULL, stderr=subprocess.PIPE)
    deadline = time.time() + 120
    while time.time() < deadline and process.poll() is None:  # kill inside a training step
        try:
            if len(losses(run)) >= 3:
                break
        except (FileNotFoundError, ValueError, KeyError):  # not yet written, or a line half-written
            pass
        time.sleep(0.02)
    os.kill(process.pid, signal.SIGKILL)
    process.wait()
    killed_at = step_of(run / "checkpoints" / "last.ckpt")
    assert 2 <= killed_at < 10 and not (run / "final.safetensors").exists()
    stale = run / "checkpoints" / ".last.ckpt.tmp-999999999"  # as a kill while writing leaves it
    stale.write_bytes(b"half a checkpoint")
    again = subprocess.run(command(synth, run), capture_output=True, text=True)
    assert again.returncode == 2 and "give --resume to continue it" in again.stderr
    resumed = subprocess.run(command(synth, run, "--resume"), capture_output=True, text=True)
    assert resumed.returncode == 0, resumed.stderr[-3000:]
    assert step_of(run / "checkpoints" / "last.ckpt") == 10
    assert not stale.exists()

    # exactly the same run: same weights, same metrics history, the same one best checkpoint
    assert same_weights(reference / "final.safetensors", run / "final.safetensors")
    assert same_history(rows(run), rows(reference))
    assert sorted(os.listdir(run / "checkpoints")) == ["best.ckpt", "epoch000.ckpt", "epoch001.ckpt", "last.ckpt"]
    assert same_weights(reference / "best.safetensors", run / "best.safetensors")

    model = wasr.build_model("wasr_resnet18_imu", weights=run / "final.safetensors").eval()
    frame = next(generate_scenes(0, 1, (128, 96)))
    image = torch.from_numpy(((frame.image / 255 - model.config.mean) / model.config.std).transpose(2, 0, 1))
    with torch.inference_mode():
        logits = model(image[None].float(), torch.from_numpy(frame.horizon)[None])["logits"]
    assert logits.shape == (1, 3, 24, 32)
    assert len(set(logits.argmax(1).unique().tolist())) >= 2
    best = wasr.build_model("wasr_resnet18_imu", weights=run / "best.safetensors")
    assert sum(p.numel() for p in best.parameters()) == 13_834_220


def test_a_moved_run_trained_longer_keeps_its_history_and_its_best(synth, tmp_path):
    first = subprocess.run(command(synth, tmp_path / "a", "trainer.epochs=1"), capture_output=True, text=True)
    assert first.returncode == 0, first.stderr[-3000:]
    run = (tmp_path / "a").rename(tmp_path / "b")
    longer = subprocess.run(command(synth, run, "--resume"), capture_output=True, text=True)  # 2 epochs
    assert longer.returncode == 0, longer.stderr[-3000:]
    history = rows(run)
    assert [int(r["step"]) for r in history if r["train/loss"]] == list(range(10))  # both runs, each step once
    scores = {int(r["epoch"]): float(r["val/iou_obstacle"]) for r in history if r["val/iou_obstacle"]}
    assert sorted(scores) == [0, 1] and len(history) == 12
    assert sorted(os.listdir(run / "checkpoints")) == ["best.ckpt", "epoch000.ckpt", "epoch001.ckpt", "last.ckpt"]
    best = max(scores, key=scores.get)  # the best over both runs, whichever epoch it was
    recorded = torch.load(run / "checkpoints" / "best.ckpt", weights_only=True, mmap=True)
    assert recorded["epoch"] == best
    wasr.save_weights(wasr.build_model("wasr_resnet18_imu", weights=run / "checkpoints" / f"epoch{best:03d}.ckpt"),
                      tmp_path / "epoch.safetensors")
    assert same_weights(run / "best.safetensors", tmp_path / "epoch.safetensors")


def test_a_planted_checkpoint_is_refused_on_resume_and_never_run(synth, tmp_path):
    out, marker = tmp_path / "planted", tmp_path / "was_run"
    (out / "checkpoints").mkdir(parents=True)
    plant(out / "checkpoints" / "last.ckpt", marker, global_step=3)
    # PyTorch 2.4/2.5 (which pyproject allows) default torch.load to weights_only=False; this asks any
    # PyTorch for that old default wherever a caller does not say
    env = {**os.environ, "TORCH_FORCE_NO_WEIGHTS_ONLY_LOAD": "1"}
    result = subprocess.run(command(synth, out, "--resume"), capture_output=True, text=True, env=env)
    assert result.returncode == 2, result.stderr[-3000:]
    assert "last.ckpt: refused to load: the file holds Python objects besides tensors" in result.stderr
    assert "Traceback" not in result.stderr and not marker.exists()


def test_a_resume_with_other_settings_is_refused(synth, tmp_path):
    out = tmp_path / "run"
    first = subprocess.run(command(synth, out, "trainer.max_steps=1"), capture_output=True, text=True)
    assert first.returncode == 0, first.stderr[-3000:]
    result = subprocess.run(command(synth, out, "--resume", "optim.lr=0.5", "data.batch_size=2"),
                            capture_output=True, text=True)
    assert result.returncode == 2, result.stderr[-3000:]
    assert "the run was started with other settings" in result.stderr
    assert "optim.lr: 0.0001 then, 0.5 now" in result.stderr and "data.batch_size: 4 then, 2 now" in result.stderr
    assert f"model.weights={out / 'checkpoints' / 'last.ckpt'}" in result.stderr
    longer = subprocess.run(command(synth, out, "--resume", "trainer.max_steps=2"), capture_output=True, text=True)
    assert longer.returncode == 0, longer.stderr[-3000:]  # trainer.* may change
    assert step_of(out / "checkpoints" / "last.ckpt") == 2 and len(losses(out)) == 2


def test_nothing_to_train_or_validate_on_is_an_error(synth, tmp_path):
    broken = tmp_path / "broken"
    shutil.copytree(synth, broken)
    for mask in (broken / "masks").glob("*.png"):
        mask.write_bytes(b"not a png")
    empty = tmp_path / "empty"
    for folder in ("images", "masks", "imus"):
        (empty / folder).mkdir(parents=True)
    cases = {"all bad": ([f"data.train.root={broken}", "data.skip_bad=true"],
                         rf"the training set \({broken}\): all its 20 item\(s\) are bad, so data.skip_bad=true "
                         "leaves none"),
             "empty": ([f"data.train.root={empty}", "data.train.split=null"],
                       rf"the training set \({empty}\) has no items"),
             "validation all bad": ([f"data.val.root={broken}", "data.skip_bad=true"],
                                    rf"the validation set \({broken}\): all its 4 item\(s\) are bad")}
    for name, (settings, message) in cases.items():
        out = tmp_path / name.replace(" ", "_")
        result = subprocess.run(command(synth, out, *settings), capture_output=True, text=True)
        assert result.returncode == 2, (name, result.stderr[-3000:])
        assert re.search(message, result.stderr), (name, result.stderr[-3000:])
        assert not (out / "final.safetensors").exists(), name


def test_resume_without_a_checkpoint_says_so(synth, tmp_path):
    result = subprocess.run(command(synth, tmp_path / "none", "--resume"), capture_output=True, text=True)
    assert result.returncode == 2 and "no checkpoint to resume from" in result.stderr


def test_mixed_precision_run_without_validation_or_imu(synth, tmp_path):
    out = tmp_path / "bf16"
    cmd = command(synth, out, "trainer.precision=bf16-mixed", "trainer.max_steps=2", "data.val.root=null",
                  "model.imu=false", "loss.separation_weight=0",  # WaSR_NOIMU and WaSR_NOWS switches together
                  "trainer.progress=true")  # stderr is a pipe: progress lines, not Lightning's bar
    result = subprocess.run(cmd, capture_output=True, text=True, env={**os.environ, "WASR_PROGRESS_SECONDS": "0.001"})
    assert result.returncode == 0, result.stderr[-3000:]
    assert re.search(r"^training: [12]/2 steps", result.stderr, re.M) and "training: done, 2 steps in " in result.stderr
    assert "it/s]" not in result.stderr  # no tqdm bar in the log
    assert training_size(out / "final.safetensors") == (128, 96)  # the recipe's data.size
    assert all(np.isfinite(losses(out))) and len(losses(out)) == 2
    assert not (out / "best.safetensors").exists()  # no validation, no best
    model = wasr.build_model("wasr_resnet18", weights=out / "final.safetensors")
    assert model.config.name == "wasr_resnet18"
