"""eWaSR: the published layout, parity with the published code, export at any size, its recipe.

The layouts and fixtures in tests/data/reference were made by tests/make_ewasr_fixtures.py
from the published code (tersekmatija/eWaSR at 443bd4a) in float64.
"""

import warnings

import numpy as np
import onnx
import pytest
import torch
import torch.nn.functional as F
from typer.testing import CliRunner

import wasr
from reference import meta_model, parity_fixture, relative_error, seeded_state_dict
from wasr.cli import app
from wasr.data.synthetic import generate_scenes
from wasr.data.synthetic.writers import write_mastr
from wasr.errors import InputError
from wasr.inference.export import export_network
from wasr.models import model_of
from wasr.models.blocks import adaptive_average
from wasr.training.config import load_config
from wasr.training.module import parameter_groups
from wasr.training.plan import plan

VARIANTS = ("ewasr_resnet18", "ewasr_resnet18_imu")
FIXTURES = [(name, case, salt) for name in VARIANTS for case, salt in (("", 0), ("_salt3_160x224", 3))]


def aux_statistics(aux):
    per_channel = aux.double().transpose(0, 1).flatten(1)
    return per_channel.mean(1), per_channel.std(1)


def run(model, fixture):
    with torch.inference_mode():
        return model(torch.from_numpy(fixture["image"]), torch.from_numpy(fixture["imu_mask"]))


# ---- 1. the registry, the card, the published layout


def test_the_cards_pair_the_variants_and_name_the_published_weights():
    assert wasr.list_models("ewasr_*") == list(VARIANTS)
    plain, imu = (wasr.get_config(n) for n in VARIANTS)
    assert (plain.imu, plain.pair, imu.imu, imu.pair) == (False, "ewasr_resnet18_imu", True, "ewasr_resnet18")
    assert imu.weights.url == "https://github.com/tersekmatija/eWaSR/releases/download/0.1.0/ewasr_resnet18_imu.pth"
    assert (plain.weights.file_name, imu.weights.sha256) == ("ewasr_resnet18.pth", None)
    assert (imu.size, imu.size_multiple, imu.output_stride, imu.encoder) == ((512, 384), 32, 4, "resnet18")
    text = imu.describe()
    assert "f1_drop_vs_wasr_percent 0.52" in text and "arXiv 2304.11249" in text and "Apache-2.0" in text


def test_the_layout_check_and_inspect_tell_the_variants_apart(tmp_path):
    for name in VARIANTS:
        torch.save(seeded_state_dict(name), tmp_path / f"{name}.pth")
        result = CliRunner().invoke(app, ["inspect", str(tmp_path / f"{name}.pth")])
        assert result.exit_code == 0, result.output
        assert "373 tensors" in result.output and f"fits: {name}\n" in result.output
        assert model_of(tmp_path / f"{name}.pth") == name
    with pytest.raises(wasr.CheckpointError, match="fits ewasr_resnet18: "):
        wasr.build_model("ewasr_resnet18_imu", weights=tmp_path / "ewasr_resnet18.pth")


# ---- 2. parity with the published code (float64 fixtures)


@pytest.mark.parametrize("name,case,salt", FIXTURES)
def test_a_published_checkpoint_reproduces_the_published_logits(tmp_path, name, case, salt):
    fixture = parity_fixture(name + case)
    path = tmp_path / f"{name}.pth"
    torch.save({"model": seeded_state_dict(name, salt)} if salt else seeded_state_dict(name, salt), path)
    out = run(wasr.build_model(name, weights=path).eval(), fixture)
    batch, _, height, width = fixture["image"].shape
    assert out["logits"].dtype == torch.float32 and out["logits"].shape == (batch, 3, height // 4, width // 4)
    assert relative_error(out["logits"], fixture["logits"]) < 1e-4
    mean, std = aux_statistics(out["aux"])
    assert relative_error(mean, fixture["aux_channel_mean"]) < 1e-4
    assert relative_error(std, fixture["aux_channel_std"]) < 1e-4


def test_the_imu_mask_matters_to_the_imu_variant():
    fixture = parity_fixture("ewasr_resnet18_imu")
    model = wasr.build_model("ewasr_resnet18_imu").eval()
    model.load_state_dict(seeded_state_dict("ewasr_resnet18_imu"))
    fixture["imu_mask"] = np.flip(fixture["imu_mask"], 1).copy()
    assert relative_error(run(model, fixture)["logits"], parity_fixture("ewasr_resnet18_imu")["logits"]) > 1e-3


SLIPS = {
    "other weights (salt 1)": lambda m, n: m.load_state_dict(seeded_state_dict(n, 1)),
    "tokens at layer4's size, not half of it": lambda m, n: setattr(m.decoder, "token_stride", 1),
    "layer2 not enriched": lambda m, n: setattr(m.decoder, "metaformers_skip2", torch.nn.Identity()),
}


@pytest.mark.parametrize("slip", sorted(SLIPS))
@pytest.mark.parametrize("name", VARIANTS)
def test_parity_fails_for_a_slipped_architecture(name, slip):
    fixture = parity_fixture(name)
    model = wasr.build_model(name).eval()
    model.load_state_dict(seeded_state_dict(name))
    SLIPS[slip](model, name)
    assert relative_error(run(model, fixture)["logits"], fixture["logits"]) > 1e-2


@pytest.mark.parametrize("size,bins", [((13, 10), (7, 5)), ((6, 8), (3, 4)), ((40, 56), (3, 4)), ((5, 7), (5, 7))])
def test_the_token_pooling_has_adaptive_average_poolings_bins(size, bins):
    x = torch.randn(2, 3, *size, dtype=torch.float64)
    assert torch.allclose(adaptive_average(x, *bins), F.adaptive_avg_pool2d(x, bins), rtol=0, atol=1e-12)


def test_inputs_are_checked_as_for_wasr():
    imu = wasr.build_model("ewasr_resnet18_imu").eval()
    with pytest.raises(ValueError, match="ewasr_resnet18_imu needs imu_mask.*use 'ewasr_resnet18'"):
        imu(torch.zeros(1, 3, 64, 64))
    with pytest.raises(InputError, match=r"input size 80x96 .* multiples of 32 \(ResNet-18's stride-32 map.*"
                                         r"use a height of 64 or 96 and a width of 96"):
        imu(torch.zeros(1, 3, 80, 96), torch.zeros(1, 80, 96))


# ---- 3. ONNX at any size, checked against PyTorch


def resizes(path):
    return [{a.name: onnx.helper.get_attribute_value(a) for a in node.attribute}
            for node in onnx.load(str(path)).graph.node if node.op_type == "Resize"]


@pytest.mark.parametrize("size", [(256, 192), (224, 160), (160, 96)])
def test_ewasr_exports_at_any_size_without_an_antialiased_resize(tmp_path, size):
    net = wasr.build_model("ewasr_resnet18_imu").eval()
    net.load_state_dict(seeded_state_dict("ewasr_resnet18_imu", 5))
    report = export_network(net, tmp_path / "ewasr.onnx", size)
    assert report.relative_error < 1e-4 and report.argmax_agreement > 0.999
    found = resizes(report.path)
    assert len(found) == 8  # the tokens to each of the four maps, three maps to layer1's size, the mask
    assert all(not r.get("antialias", 0) and r["mode"] in (b"nearest", b"linear") for r in found)


def test_wasr_export_cli_writes_ewasr_checked_against_pytorch(tmp_path):
    torch.save(seeded_state_dict("ewasr_resnet18_imu", 2), tmp_path / "published.pth")
    result = CliRunner().invoke(app, ["export", "--model", "ewasr_resnet18_imu", "--weights",
                                      str(tmp_path / "published.pth"), "--size", "224x160", "--dynamic-size",
                                      "--out", str(tmp_path / "e.onnx")])
    assert result.exit_code == 0, result.output
    error = float(result.output.split("relative error ")[1].split(",")[0])
    assert error < 1e-4 and "argmax agreement 100.00%" in result.output
    import onnxruntime as ort

    session = ort.InferenceSession(str(tmp_path / "e.onnx"), providers=["CPUExecutionProvider"])
    net = wasr.build_model("ewasr_resnet18_imu", weights=tmp_path / "published.pth").eval()
    image, mask = torch.randn(1, 3, 96, 288), (torch.rand(1, 96, 288) > 0.5).float()
    with torch.inference_mode():
        reference = net(image, mask)["logits"].numpy()
    logits = session.run(None, {"image": image.numpy(), "imu_mask": mask.numpy()})[0]  # another size
    assert logits.shape == (1, 3, 24, 72) and relative_error(logits, reference) < 1e-4


# ---- 4. the published recipe


def test_the_ewasr_recipe_is_the_published_one():
    config = load_config("ewasr")
    assert (config.model.name, config.model.backbone_weights) == ("ewasr_resnet18_imu", "imagenet")
    assert config.optim.to_dict() == {"lr": 1e-6, "decoder_lr_mult": 10, "bias_lr_mult": 20, "alpha": 0.9,
                                      "momentum": 0.9, "weight_decay": 1e-6, "poly_power": 0.9, "schedule": "epoch"}
    assert (config.data.batch_size, config.trainer.epochs, config.loss.separation_weight,
            config.augment.recipe, config.trainer.sync_batchnorm) == (4, 100, 0.01, "pytorch", True)
    budget = plan(config, training_images=1299, world_size=1)
    assert (budget.steps_per_epoch, budget.steps) == (324, 32_400)


def test_layer_scales_train_with_the_biases_as_published():
    model = meta_model("ewasr_resnet18_imu")
    backbone, weights, biases = parameter_groups(model, 1e-6, 10, 20)
    names = {id(p): n for n, p in model.named_parameters()}
    scales = [names[id(p)] for p in biases["params"] if "layer_scale" in names[id(p)]]
    assert len(scales) == 16 and biases["lr"] == pytest.approx(2e-5)
    assert all(names[id(p)].endswith(".weight") for p in weights["params"])


def test_wasr_train_config_ewasr_trains_on_synthetic_data(tmp_path):
    root = write_mastr(generate_scenes(4, 5, (64, 64)), tmp_path / "mastr")
    out = tmp_path / "run"
    result = CliRunner().invoke(app, [
        "train", "--config", "ewasr", f"data.train.root={root}", f"data.val.root={root}", "data.size=[64,64]",
        "model.backbone_weights=null", "data.batch_size=2", "data.val_batch_size=2", "data.workers=0",
        "trainer.epochs=1", "trainer.accelerator=cpu", "trainer.devices=1", "trainer.progress=false",
        "trainer.log_every_steps=1", f"output={out}"])
    assert result.exit_code == 0, result.output
    assert (out / "checkpoints" / "last.ckpt").is_file()
    assert model_of(out / "final.safetensors") == "ewasr_resnet18_imu"
    model = wasr.build_model("ewasr_resnet18_imu", weights=out / "final.safetensors").eval()
    with warnings.catch_warnings(), torch.inference_mode():
        warnings.simplefilter("ignore")
        logits = model(torch.zeros(1, 3, 64, 64), torch.ones(1, 64, 64))["logits"]
    assert logits.shape == (1, 3, 16, 16) and torch.isfinite(logits).all()
