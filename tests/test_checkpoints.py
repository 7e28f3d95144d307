"""Loading and saving weights: strict, safe, and self-explaining."""

import json
import os
from pathlib import Path

import pytest
import torch
import torchvision
from safetensors import safe_open

import wasr
from wasr import CheckpointError
from wasr import files
from reference import seeded_state_dict
from planted import plant

LIGHT = "wasr_resnet18_imu"


def same_tensors(a: dict, b: dict) -> bool:
    return list(a) == list(b) and all(a[k].dtype == b[k].dtype and torch.equal(a[k], b[k]) for k in a)


@pytest.fixture(scope="module")
def light_model():
    torch.manual_seed(0)
    return wasr.build_model(LIGHT)


def test_published_pth_round_trips_through_safetensors_unchanged(tmp_path):
    original = seeded_state_dict("wasr_resnet50_imu", salt=5)
    torch.save(original, tmp_path / "published.pth")
    model = wasr.build_model("wasr_resnet50_imu", weights=tmp_path / "published.pth")
    saved = wasr.save_weights(model, tmp_path / "ours.safetensors")
    with safe_open(str(saved), framework="pt") as f:
        written = {k: f.get_tensor(k) for k in f.keys()}
    assert same_tensors({k: written[k] for k in original}, original)
    reloaded = wasr.build_model("wasr_resnet50_imu", weights=saved)
    assert same_tensors(reloaded.state_dict(), original)


def test_saved_file_carries_the_model_metadata(tmp_path, light_model):
    path = wasr.save_weights(light_model, tmp_path / "light.safetensors")
    _, metadata = wasr.models.read_state_dict(path)
    assert metadata["architecture"] == LIGHT
    assert json.loads(metadata["classes"]) == ["obstacle", "water", "sky"]
    assert json.loads(metadata["mean"]) == [0.485, 0.456, 0.406]
    assert json.loads(metadata["std"]) == [0.229, 0.224, 0.225]
    assert json.loads(metadata["size"]) == [512, 384]
    assert json.loads(metadata["imu"]) is True
    assert sorted(os.listdir(tmp_path)) == ["light.safetensors"]  # no temporary left


def test_interrupted_save_keeps_the_previous_file(tmp_path, light_model, monkeypatch):
    target = tmp_path / "weights.safetensors"
    target.write_bytes(b"previous checkpoint")

    def dies_before_the_rename(source, destination):
        assert Path(source).read_bytes()[8:9] == b"{"  # the new file was written in full
        raise OSError("disk full")

    monkeypatch.setattr(files.os, "replace", dies_before_the_rename)
    with pytest.raises(OSError, match="disk full"):
        wasr.save_weights(light_model, target)
    assert target.read_bytes() == b"previous checkpoint"
    assert sorted(os.listdir(tmp_path)) == ["weights.safetensors"]


def test_lightning_and_ddp_checkpoints_load(tmp_path, light_model):
    state = light_model.state_dict()
    lightning = {"epoch": 3, "global_step": 120, "pytorch-lightning_version": "2.5.0",
                 "state_dict": {f"model.{k}": v for k, v in state.items()},
                 "optimizer_states": [{"state": {}, "param_groups": [{"lr": 1e-6}]}],
                 "hyper_parameters": {"model": LIGHT, "lambda1": 0.01}}
    torch.save(lightning, tmp_path / "last.ckpt")
    torch.save({f"module.{k}": v for k, v in state.items()}, tmp_path / "ddp.pth")
    for name in ("last.ckpt", "ddp.pth"):
        loaded = wasr.build_model(LIGHT, weights=tmp_path / name)
        assert same_tensors(loaded.state_dict(), state), name


def test_imu_weights_into_the_plain_model_name_the_variant_they_fit(tmp_path):
    path = tmp_path / "wasr_rn50_imu.pth"
    torch.save(seeded_state_dict("wasr_resnet50_imu"), path)
    with pytest.raises(CheckpointError) as error:
        wasr.build_model("wasr_resnet50", weights=path)
    message = str(error.value)
    assert f"{path} does not fit wasr_resnet50:" in message
    assert "missing keys (1): decoder.arm2.1.bias" in message
    assert "unexpected keys (17): decoder.aspp1.convs.0.0.weight" in message
    assert "decoder.arm1.conv1.weight: file 2049x2049x1x1, model 2048x2048x1x1" in message
    assert "The file fits wasr_resnet50_imu: build_model('wasr_resnet50_imu'" in message


def test_resnet50_weights_into_resnet101_name_resnet50(tmp_path):
    path = tmp_path / "r50.pth"
    torch.save(seeded_state_dict("wasr_resnet50"), path)
    with pytest.raises(CheckpointError, match=r"(?s)missing keys \(\d+\): backbone\.layer3\.6\..*fits wasr_resnet50:"):
        wasr.build_model("wasr_resnet101", weights=path)


def test_safetensors_of_another_variant_says_what_it_holds(tmp_path, light_model):
    path = wasr.save_weights(light_model, tmp_path / "light.safetensors")
    with pytest.raises(CheckpointError, match=r"(?s)The file says it holds 'wasr_resnet18_imu'.*fits wasr_resnet18_imu"):
        wasr.build_model("wasr_resnet34_imu", weights=path)


def test_foreign_state_dict_fits_nothing(tmp_path):
    torch.save({"conv.weight": torch.zeros(3, 3)}, tmp_path / "other.pth")
    with pytest.raises(CheckpointError, match="fits none of the registered models"):
        wasr.build_model(LIGHT, weights=tmp_path / "other.pth")


def test_pickled_code_is_refused_and_never_run(tmp_path):
    marker = tmp_path / "was_run"
    plant(tmp_path / "evil.pth", marker, model={"w": torch.zeros(1)})
    with pytest.raises(CheckpointError, match=r"evil\.pth: refused to load: the file holds Python objects"):
        wasr.build_model(LIGHT, weights=tmp_path / "evil.pth")
    assert not marker.exists()


def test_corrupt_and_missing_files_are_named(tmp_path, light_model):
    (tmp_path / "garbage.pth").write_bytes(b"not a checkpoint" * 16)
    with pytest.raises(CheckpointError, match=r"garbage\.pth: not a readable PyTorch or safetensors"):
        wasr.build_model(LIGHT, weights=tmp_path / "garbage.pth")
    path = wasr.save_weights(light_model, tmp_path / "cut.safetensors")
    path.write_bytes(path.read_bytes()[:5000])
    with pytest.raises(CheckpointError, match=r"cut\.safetensors: not a readable safetensors file"):
        wasr.build_model(LIGHT, weights=path)
    with pytest.raises(FileNotFoundError, match=r"nowhere\.pth: checkpoint file not found"):
        wasr.build_model(LIGHT, weights=tmp_path / "nowhere.pth")
    torch.save({"model": {"w": torch.zeros(1), "epoch": 3}}, tmp_path / "mixed.pth")
    with pytest.raises(CheckpointError, match=r"mixed\.pth: entries that are not tensors: epoch"):
        wasr.build_model(LIGHT, weights=tmp_path / "mixed.pth")


def test_save_weights_needs_a_registry_model(tmp_path):
    with pytest.raises(TypeError, match="needs a model made by wasr.build_model"):
        wasr.save_weights(torch.nn.Linear(2, 2), tmp_path / "x.safetensors")


def test_backbone_weights_from_a_torchvision_file(tmp_path):
    net = torchvision.models.resnet18()
    torch.save(net.state_dict(), tmp_path / "resnet18.pth")  # includes fc.*, which is dropped
    model = wasr.build_model("wasr_resnet18", backbone_weights=tmp_path / "resnet18.pth")
    expected = {k: v for k, v in net.state_dict().items() if not k.startswith("fc.")}
    assert same_tensors(model.backbone.state_dict(), expected)
    torch.save(torchvision.models.resnet34().state_dict(), tmp_path / "resnet34.pth")
    with pytest.raises(CheckpointError, match=r"resnet34\.pth does not fit the resnet18 encoder"):
        wasr.build_model("wasr_resnet18", backbone_weights=tmp_path / "resnet34.pth")


def test_imagenet_backbone_comes_through_torchvision_weights(tmp_path, monkeypatch):
    """torchvision's weights API, offline: a file already in the hub cache is used as is."""
    monkeypatch.setenv("TORCH_HOME", str(tmp_path))
    url = torchvision.models.ResNet18_Weights.IMAGENET1K_V1.url
    cache = tmp_path / "hub" / "checkpoints"
    cache.mkdir(parents=True)
    net = torchvision.models.resnet18()
    torch.save(net.state_dict(), cache / url.rsplit("/", 1)[1])
    model = wasr.build_model("wasr_resnet18_imu", backbone_weights="imagenet")
    expected = {k: v for k, v in net.state_dict().items() if not k.startswith("fc.")}
    assert same_tensors(model.backbone.state_dict(), expected)


def test_weights_and_backbone_weights_together_are_refused(tmp_path):
    with pytest.raises(ValueError, match="not both"):
        wasr.build_model(LIGHT, weights=tmp_path / "a.pth", backbone_weights="imagenet")
