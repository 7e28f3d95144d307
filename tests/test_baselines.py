"""The paper's comparison networks: their contract, the published `deeplab` layout, and the whole
pipeline (`wasr train`, `wasr export`, `wasr predict`, `wasr evaluate`) on each of them."""

import csv
import json
import math
import re

import pytest
import torch
import torch.nn.functional as F
from typer.testing import CliRunner

import wasr
from wasr.cli import app
from wasr.data.synthetic import generate_scenes, generate_sequence
from wasr.data.synthetic.writers import write_mastr, write_mods
from wasr.models import fitting_models
from wasr.models.checkpoints import load_strict
from wasr.models.blocks import adaptive_average
from wasr.models.segnet import VGGEncoder, unpool
from wasr.training.config import load_config
from wasr.training.module import WaSRTraining, parameter_groups

PAPER = ["deeplabv2", "deeplabv3", "deeplabv3plus", "pspnet", "bisenet", "segnet"]
# The same classes with ResNet-18 encoders where the paper's is ResNet-101 (BiSeNet's is ResNet-18
# already; SegNet's VGG16 has no lighter form): what the pipeline tests run on two CPUs.
LIGHT = ["deeplabv2_resnet18", "deeplabv3_resnet18", "deeplabv3plus_resnet18", "pspnet_resnet18", "bisenet", "segnet"]
# name: (parameters, logits stride, aux channels and stride or None)
PAPER_NETWORKS = {
    "deeplabv2": (42_721_356, 8, (1024, 8)),
    "deeplabv3": (58_626_371, 8, (1024, 8)),
    "deeplabv3plus": (59_339_683, 4, (1024, 16)),
    "pspnet": (65_575_491, 8, (1024, 8)),
    "bisenet": (12_181_955, 8, (256, 16)),
    "segnet": (29_441_027, 1, None),
}


def cli(*args):
    result = CliRunner().invoke(app, [str(a) for a in args])
    assert result.exit_code == 0, (result.output, result.exception)
    return result.output


@pytest.mark.parametrize("name", PAPER)
def test_the_paper_networks_keep_the_output_contract(name):
    parameters, stride, aux = PAPER_NETWORKS[name]
    with torch.device("meta"):  # shapes only: the ResNet-101 networks cost nothing to build here
        model = wasr.build_model(name)
        out = model(torch.zeros(2, 3, 384, 512))
    assert sum(p.numel() for p in model.parameters()) == parameters
    assert out["logits"].shape == (2, 3, 384 // stride, 512 // stride)
    if aux is None:
        assert "aux" not in out and not model.config.aux
    else:
        assert out["aux"].shape == (2, aux[0], 384 // aux[1], 512 // aux[1])
    assert not model.config.imu and model.config.encoder == ("vgg16_bn" if name == "segnet" else
                                                              "resnet18" if name == "bisenet" else "resnet101")
    assert load_config(name).model.name == name  # the shipped recipe of the same name


def test_deeplabv3_is_torchvisions_network():
    from torchvision.models.segmentation import deeplabv3_resnet101

    with torch.device("meta"):
        reference = deeplabv3_resnet101(weights=None, weights_backbone=None, num_classes=3, aux_loss=False)
        ours = wasr.build_model("deeplabv3")
    theirs = {k.replace("classifier.", "decoder.", 1): v.shape for k, v in reference.state_dict().items()}
    assert {k: v.shape for k, v in ours.state_dict().items()} == theirs


class _PublishedDeepLab(torch.nn.Module):
    """The published PyTorch WaSR's `deeplab`: torchvision's deeplabv3_resnet101 with a 3-class last
    layer, its backbone re-wrapped to return layer4 as 'out' and layer3 as 'aux', its classifier
    kept as `decoder`."""

    def __init__(self):
        super().__init__()
        from torchvision.models._utils import IntermediateLayerGetter
        from torchvision.models.segmentation import deeplabv3_resnet101

        net = deeplabv3_resnet101(weights=None, weights_backbone=None, num_classes=21, aux_loss=False)
        net.classifier[-1] = torch.nn.Conv2d(256, 3, 1)
        self.backbone = IntermediateLayerGetter(net.backbone, {"layer4": "out", "layer3": "aux"})
        self.decoder = net.classifier

    def forward(self, x):
        features = self.backbone(x)
        return {"out": self.decoder(features["out"]), "aux": features["aux"]}


def test_published_deeplab_checkpoints_load_into_deeplabv3(tmp_path):
    torch.manual_seed(0)
    published = _PublishedDeepLab().eval()
    state = published.state_dict()
    path = tmp_path / "deeplab.pth"  # the published loader takes a state dict, or one under 'model'
    torch.save({"model": state}, path)
    assert fitting_models(state) == ["deeplabv3"]
    model = wasr.build_model("deeplabv3", weights=path).eval()
    x = torch.randn(1, 3, 64, 96)
    with torch.inference_mode():
        expected, out = published(x), model(x)
    assert torch.equal(out["logits"], expected["out"]) and torch.equal(out["aux"], expected["aux"])
    state.pop("decoder.4.bias")
    with pytest.raises(wasr.CheckpointError, match=r"missing keys \(1\): decoder.4.bias"):
        load_strict(model, state, "deeplab.pth", "deeplabv3")


def test_pooling_and_unpooling_equal_torch_and_export():
    x = torch.randn(2, 4, 13, 17)
    for bins in (1, 2, 3, 6):
        assert torch.allclose(adaptive_average(x, bins, bins), F.adaptive_avg_pool2d(x, bins), atol=1e-6)
    x = torch.relu(torch.randn(2, 4, 12, 16))
    x[:, :, :4] = 0  # ties: all-zero cells keep the first position, as max_unpool2d does
    pooled, indices = F.max_pool2d(x, 2, 2, return_indices=True)
    values = torch.randn_like(pooled)
    assert torch.equal(unpool(values, indices, x.shape[-2:]), F.max_unpool2d(values, indices, 2, 2))


def test_parameter_groups_split_at_the_backbone():
    with torch.device("meta"):
        model = wasr.build_model("bisenet")
    backbone, weights, biases = parameter_groups(model, 1e-4, 10, 20)
    named = {id(p): n for n, p in model.named_parameters()}
    assert {named[id(p)] for p in backbone["params"]} == {f"backbone.{n}" for n, _ in model.backbone.named_parameters()}
    assert any(named[id(p)].startswith("spatial.") for p in weights["params"])  # BiSeNet's spatial path is head
    assert all(named[id(p)].endswith(".bias") for p in biases["params"]) and biases["lr"] == pytest.approx(2e-3)


def test_segnet_refuses_the_separation_loss_and_bad_sizes():
    config = load_config("segnet", ["model.backbone_weights=null", "loss.separation_weight=0.01"])
    with pytest.raises(ValueError, match="segnet hands on no encoder features for the separation loss: "
                                         "set loss.separation_weight: 0"):
        WaSRTraining(config)
    with torch.device("meta"):
        model = wasr.build_model("segnet")
        with pytest.raises(ValueError, match=r"multiples of 32 \(five 2x2 poolings are undone by unpooling\); "
                                             r"use a height of 64 or 96 and a width of 96"):
            model(torch.zeros(1, 3, 75, 96))


def test_segnet_takes_torchvision_vgg16_bn_weights(tmp_path):
    torch.manual_seed(1)
    features = VGGEncoder().state_dict()  # torchvision's vgg16_bn keys: features.N..., and its classifier
    torch.save({**features, "classifier.6.weight": torch.zeros(3, 4096)}, tmp_path / "vgg16_bn.pth")
    from torchvision.models import vgg16_bn

    with torch.device("meta"):
        assert {k: v.shape for k, v in features.items()} == {
            k: v.shape for k, v in vgg16_bn(weights=None).state_dict().items() if k.startswith("features.")}
    model = wasr.build_model("segnet", backbone_weights=tmp_path / "vgg16_bn.pth")
    assert all(torch.equal(v, features[k]) for k, v in model.backbone.state_dict().items())


def test_an_impossible_download_names_the_encoder(monkeypatch, tmp_path):
    import urllib.error

    import torch.hub

    def offline(*args, **kwargs):
        raise urllib.error.URLError("no route to host")

    monkeypatch.setenv("TORCH_HOME", str(tmp_path))
    monkeypatch.setattr(torch.hub, "download_url_to_file", offline)
    with pytest.raises(ConnectionError, match=r"ImageNet weights for vgg16_bn.*model.backbone_weights"):
        wasr.build_model("segnet", backbone_weights="imagenet")


def test_models_lists_the_baselines():
    listed = cli("models", "deeplab*").splitlines()[1:]
    assert [line.split()[:2] for line in listed] == [
        ["deeplabv2", "resnet101"], ["deeplabv2_resnet18", "resnet18"], ["deeplabv3", "resnet101"],
        ["deeplabv3_resnet18", "resnet18"], ["deeplabv3plus", "resnet101"], ["deeplabv3plus_resnet18", "resnet18"]]
    assert "58,626,371" in listed[2]


@pytest.fixture(scope="module")
def data(tmp_path_factory):
    root = tmp_path_factory.mktemp("baselines")
    mastr = write_mastr(generate_scenes(0, 5, (96, 64)), root / "mastr")
    mods = write_mods([generate_sequence(4, 2, (160, 120))], root / "mods")
    return mastr, mods


@pytest.mark.parametrize("name", LIGHT)
def test_each_baseline_trains_exports_predicts_and_is_evaluated(name, data, tmp_path):
    """Batch size 1: global pooling then batch norm (ASPP image pooling, the 1x1 pyramid bin, ARMs) trains."""
    mastr, mods = data
    recipe = name.removesuffix("_resnet18")
    run = tmp_path / "run"
    cli("train", "--config", recipe, f"model.name={name}", "model.backbone_weights=null",
        f"data.train.root={mastr}", "data.val.root=null", "data.size=[64,64]", "data.batch_size=1",
        "data.workers=0", f"output={run}", "trainer.max_steps=2", "trainer.accelerator=cpu", "trainer.devices=1",
        "trainer.progress=false", "trainer.checkpoint_every_steps=0", "trainer.log_every_steps=1")
    with open(run / "logs" / "metrics.csv") as f:
        losses = [float(r["train/loss"]) for r in csv.DictReader(f) if r.get("train/loss")]
    assert len(losses) == 2 and all(math.isfinite(v) and v > 0 for v in losses)
    weights = run / "final.safetensors"
    assert wasr.build_model(name, weights=weights).config.name == name

    exported = cli("export", "--model", name, "--weights", weights, "--size", "64x64", "--out", tmp_path / "m.onnx")
    error, agreement = re.search(r"relative error (\S+), argmax agreement (\S+)%", exported).groups()
    # SegNet's unpooling is not continuous: a float difference that flips which of two near-equal
    # values is a cell's maximum moves that cell's value (the argmax agreement stays ~100%; 1.27e-2 measured)
    assert float(error) < (3e-2 if name == "segnet" else 1e-4) and float(agreement) >= 99.5

    predictions = tmp_path / "pred"
    cli("predict", mods, "--source-layout", "mods", "--model", name, "--weights", weights, "--out", predictions,
        "--size", "64x64", "--backend", "torch")
    assert len(list(predictions.rglob("*.png"))) == 2
    # the MODS layout is written in the MODS palette; an untrained network may paint a frame all obstacle
    # (one colour, which no palette detection can tell), so the palette is given
    cli("evaluate", "--dataset", mods, "--predictions", predictions, "--palette", "mods", "--out", tmp_path / "eval")
    summary = json.loads((tmp_path / "eval" / "summary.json").read_text())
    assert summary["frames"] == 2 and 0 <= summary["obstacles"]["overall"]["f1"] <= 1
