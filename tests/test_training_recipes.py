"""The paper's and the published recipes, exactly: epochs of 54,325 samples, water-only elastic
deformation, the COCO backbone, Xavier init and conv-only L2, the schedule's total from the
trainer, the published augmentation, and a config that refuses what it cannot use."""

import csv
import functools
import hashlib
import http.server
import threading
import tomllib
from pathlib import Path

import numpy as np
import pytest
import torch
import torchvision
import yaml
from typer.testing import CliRunner

import wasr
from wasr.cli import app
from wasr.data.datasets import IGNORE_INDEX, MaSTr1325
from wasr.data.synthetic import generate_scenes
from wasr.data.synthetic.writers import write_mastr
from wasr.errors import InputError
from wasr.training import augment as aug
from wasr.training.augment import Augment, Sample, elastic_water, shift_scale_rotate
from wasr.training.config import load_config, recipe_names
from wasr.models import Preprocess, get_config
from wasr.training.data import ResumableSampler, TrainingSet, open_dataset
from wasr.training.losses import conv_weights
from wasr.training.module import WaSRTraining
from wasr.training.plan import plan, poly
from wasr.training.trainer import TrainResult, planned_config, train

ROOT = Path(__file__).resolve().parents[1]
IMU_INPUT = Preprocess(get_config("wasr_resnet18_imu"), (64, 48))  # what the tiny recipes train on


@pytest.fixture(scope="module")
def mastr(tmp_path_factory):
    """4 training and 1 validation frames at 64x48."""
    return write_mastr(generate_scenes(3, 5, (64, 48)), tmp_path_factory.mktemp("recipes") / "mastr")


def tiny(root, *extra):
    """The light IMU model on ``root`` at 64x48 on the CPU, without validation, plus ``extra`` overrides."""
    return [f"data.train.root={root}", "data.val=null", "model.name=wasr_resnet18_imu", "model.backbone_weights=null",
            "data.size=[64,48]", "data.workers=0", "trainer.accelerator=cpu", "trainer.devices=1",
            "trainer.progress=false", "trainer.log_every_steps=1", *extra]


# ---- 1. the paper's epoch is 54,325 freshly augmented samples


def test_the_paper_recipe_plans_five_epochs_of_54325_samples():
    paper, published = load_config("wasr_paper"), load_config("wasr_pytorch")
    assert paper.data.samples_per_epoch == 54_325 and published.data.samples_per_epoch is None
    budget = plan(paper, training_images=1299, world_size=1)
    assert (budget.samples_per_epoch, budget.steps_per_epoch, budget.steps) == (54_325, 18_108, 90_540)
    assert budget.rates["backbone"] == pytest.approx((1e-4, 1e-4 * (1 / 90_540) ** 0.9))
    assert plan(published, 1299, 1).steps == 50 * 433 and plan(published, 1299, 4).steps == 50 * 108
    for name in ("deeplabv2", "deeplabv3", "deeplabv3plus", "pspnet", "bisenet", "segnet"):  # they derive from it
        assert load_config(name).data.samples_per_epoch == 54_325


def test_an_epoch_of_more_samples_than_images_draws_each_image_evenly_and_afresh():
    sampler = ResumableSampler(1299, seed=0, samples=54_325)
    sampler.set_epoch(3)
    keys = list(sampler)
    assert len(keys) == len(sampler) == 54_325 and len(set(keys)) == 54_325  # no two draws share a key
    counts = np.bincount([i for *_, i in keys], minlength=1299)
    assert counts.min() == 41 and counts.max() == 42  # 41 whole passes and a part of the 42nd
    assert keys == list(sampler) and keys != list(ResumableSampler(1299, seed=1, samples=54_325))
    sampler.skip = 10_000
    assert list(sampler) == keys[10_000:]  # a resume continues where the epoch stopped
    ranks = [list(ResumableSampler(1299, 0, rank=r, world=2, samples=54_325)) for r in (0, 1)]
    assert len(ranks[0]) == len(ranks[1]) == 27_163


def test_repeated_draws_of_an_image_are_augmented_differently(mastr):
    data = TrainingSet(MaSTr1325(mastr, "train"), Preprocess(get_config("wasr_resnet18"), (64, 48)),
                       Augment.from_config({"recipe": "paper"}), 0)
    draws = [data[(0, r, 1)]["image"] for r in range(6)]
    assert sum(not torch.equal(draws[0], d) for d in draws[1:]) >= 3
    assert torch.equal(data[(0, 2, 1)]["image"], draws[2])  # and each is a function of its key


def test_a_run_of_samples_per_epoch_steps_and_logs_every_groups_rate(mastr, tmp_path):
    """8 draws of 4 images in batches of 2: 4 steps; the last one at the end of the per-step poly decay."""
    config = load_config("wasr_paper", tiny(mastr, f"output={tmp_path / 'run'}", "data.samples_per_epoch=8",
                                            "data.batch_size=2", "trainer.epochs=1", "augment.recipe=none"))
    result = train(config)
    assert result.steps == plan(config, 4, 1).steps == 4
    with open(tmp_path / "run" / "logs" / "metrics.csv") as f:
        rows = [r for r in csv.DictReader(f) if r.get("lr/backbone")]
    assert len(rows) == 4
    for group in ("backbone", "decoder_weights", "decoder_biases"):
        assert [float(r[f"lr/{group}"]) for r in rows] == pytest.approx([1e-4 * poly(k, 4, 0.9) for k in range(4)])


# ---- 2. elastic deformation paints water with water only


def test_elastic_deformation_paints_the_water_with_water_colours_only():
    rng = np.random.default_rng(0)
    h, w = 96, 128
    labels = np.full((h, w), 1, np.uint8)
    labels[:30] = 2  # sky
    labels[30:40, :50] = 0  # shore
    labels[55:70, 60:75] = 0  # a buoy
    image = np.empty((h, w, 3), np.uint8)
    image[labels == 1] = rng.integers((10, 50, 110), (31, 71, 131), ((labels == 1).sum(), 3))
    image[labels == 2] = (200, 220, 250)
    image[labels == 0] = (90, 160, 40)
    image[55:70, 60:75] = (255, 0, 255)  # vivid magenta
    sample = Sample(image, labels, None)
    water = labels == 1
    low, high = image[water].min(0), image[water].max(0)
    changed = 0
    for seed in range(40):
        out = elastic_water(sample, np.random.default_rng(seed), alpha=0.05)
        assert np.array_equal(out.labels, labels) and np.array_equal(out.image[~water], image[~water])
        pixels = out.image[water].astype(int)
        assert (pixels >= low).all() and (pixels <= high).all(), f"seed {seed}: a colour from outside the water"
        assert not (np.abs(pixels - (255, 0, 255)).sum(1) < 200).any()
        changed += np.any(out.image != image, axis=2)[water].mean()
    assert changed / 40 > 0.5  # the water does move


# ---- 3. the COCO backbone, Xavier init of the new layers, L2 on convolution weights


def fake_coco(path: Path, arch: str = "resnet50") -> dict:
    """A DeepLabV3 state dict of torchvision's layout, every tensor a constant (its key's number),
    stored as one element broadcast to the shape (a few kilobytes)."""
    builder = getattr(torchvision.models.segmentation, f"deeplabv3_{arch}")
    with torch.device("meta"):
        layout = builder(weights=None, weights_backbone=None, aux_loss=True).state_dict()
    state = {k: (torch.zeros((), dtype=v.dtype) if v.dtype == torch.int64
                 else torch.full((), float(i) / 1000).expand(v.shape)) for i, (k, v) in enumerate(layout.items())}
    torch.save(state, path)
    return state


def assert_encoder_holds(model, state):
    encoder = model.backbone.state_dict()
    assert set(encoder) == {k.removeprefix("backbone.") for k in state if k.startswith("backbone.")}
    for key, value in encoder.items():
        assert torch.equal(value, state[f"backbone.{key}"].expand(value.shape).to(value.dtype)), key


class _Quiet(http.server.SimpleHTTPRequestHandler):
    def log_message(self, *args):
        pass


def test_coco_weights_download_through_torchvision_once_and_land_in_the_encoder(tmp_path, monkeypatch):
    served = tmp_path / "served"
    served.mkdir()
    raw = tmp_path / "raw.pth"
    state = fake_coco(raw)
    digest = hashlib.sha256(raw.read_bytes()).hexdigest()[:8]  # torch hub checks it against the file name
    name = f"deeplabv3_resnet50_coco-{digest}.pth"
    raw.rename(served / name)
    server = http.server.ThreadingHTTPServer(("127.0.0.1", 0), functools.partial(_Quiet, directory=str(served)))
    thread = threading.Thread(target=server.serve_forever, daemon=True)
    thread.start()
    weights = torchvision.models.get_weight("DeepLabV3_ResNet50_Weights.COCO_WITH_VOC_LABELS_V1")
    monkeypatch.setattr(weights.value, "url", f"http://127.0.0.1:{server.server_address[1]}/{name}")
    monkeypatch.setenv("TORCH_HOME", str(tmp_path / "torch"))
    try:
        model = wasr.build_model("wasr_resnet50", backbone_weights="coco")
    finally:
        server.shutdown()
        server.server_close()
    assert_encoder_holds(model, state)
    assert (tmp_path / "torch" / "hub" / "checkpoints" / name).is_file()
    again = wasr.build_model("wasr_resnet50", backbone_weights="coco")  # the server is gone: from the cache
    assert_encoder_holds(again, state)


def test_a_local_deeplabv3_file_starts_the_encoder_offline(tmp_path):
    state = fake_coco(tmp_path / "deeplabv3_resnet50_coco.pth")
    model = wasr.build_model("wasr_resnet50_imu", backbone_weights=tmp_path / "deeplabv3_resnet50_coco.pth")
    assert_encoder_holds(model, state)


def test_coco_is_the_published_start_and_refused_where_torchvision_has_none():
    assert load_config("wasr_pytorch").model.backbone_weights == "coco"
    assert load_config("wasr_paper").model.backbone_weights == "imagenet"
    message = r"model.backbone_weights: torchvision has COCO \(DeepLabV3\) weights for the resnet50, resnet101, " \
              r"mobilenet_v3_large encoders only, and wasr_resnet18_imu's encoder is resnet18; use imagenet, a local file or null"
    with pytest.raises(InputError, match=message):
        wasr.build_model("wasr_resnet18_imu", backbone_weights="coco")
    with pytest.raises(InputError, match=message):
        load_config("wasr_pytorch", ["model.name=wasr_resnet18_imu"])
    with pytest.raises(InputError, match="vgg16_bn"):
        load_config("segnet", ["model.backbone_weights=coco"])


def test_xavier_init_starts_the_new_layers_only(mastr):
    modules = {}
    for init in ("default", "xavier"):
        torch.manual_seed(0)
        modules[init] = WaSRTraining(load_config("wasr_paper", tiny(mastr, f"model.decoder_init={init}")))
    plain, xavier = (dict(modules[k].model.named_parameters()) for k in ("default", "xavier"))
    encoder = [k for k in plain if k.startswith("backbone.")]
    assert encoder and all(torch.equal(plain[k], xavier[k]) for k in encoder)
    convs = [(name, m) for name, m in modules["xavier"].model.named_modules()
             if isinstance(m, torch.nn.Conv2d) and not name.startswith("backbone")]
    assert len(convs) > 5
    for name, conv in convs:
        fan_in = conv.weight[0].numel()
        fan_out = conv.weight.shape[0] * conv.weight[0, 0].numel()
        bound = (6 / (fan_in + fan_out)) ** 0.5
        assert conv.weight.abs().max() <= bound and conv.weight.abs().max() > 0.8 * bound, name
        assert conv.bias is None or not conv.bias.any(), name
        assert not torch.equal(conv.weight, plain[f"{name}.weight"]), name


def test_the_l2_term_covers_the_convolution_weights_only(mastr, monkeypatch):
    from wasr.training import module as lightning_module
    from wasr.training.losses import l2_penalty

    covered = []

    def spy(parameters, weight):
        covered.extend(parameters)
        return l2_penalty(covered, weight)

    monkeypatch.setattr(lightning_module, "l2_penalty", spy)
    module = WaSRTraining(load_config("wasr_paper", tiny(mastr)))
    batch = next(iter(torch.utils.data.DataLoader(TrainingSet(MaSTr1325(mastr, "train", imu=True),
                                                                          IMU_INPUT, None, 0), batch_size=2)))
    module._loss(batch)
    kernels = {id(m.weight) for m in module.model.modules() if isinstance(m, torch.nn.Conv2d)}
    assert {id(p) for p in covered} == kernels == {id(p) for p in conv_weights(module.model)}
    names = {id(p): n for n, p in module.model.named_parameters()}
    assert not any(names[id(p)].endswith(".bias") or "bn" in names[id(p)] for p in covered)
    assert len(kernels) < len(names)  # batch-norm scales and offsets and biases are left out


# ---- 5. the published augmentation


def resolved(steps) -> list:
    """Each step as (name, p, every parameter with the defaults filled in); groups as ("all", p, [...])."""
    import inspect

    out = []
    for operation, p, params in steps:
        if isinstance(operation, Augment):
            out.append(("all", p, resolved(operation.steps)))
            continue
        defaults = {k: v.default for k, v in inspect.signature(operation).parameters.items()
                    if v.default is not inspect.Parameter.empty}
        values = {k: tuple(v) if isinstance(v, (list, tuple)) else v for k, v in {**defaults, **params}.items()}
        out.append((operation.__name__, p, values))
    return out


def test_the_pytorch_recipe_is_the_published_composition():
    """lojzezust/WaSR datasets/transforms.py with albumentations 1.0's defaults written out."""
    published = [
        ("hflip", 0.5, {}),  # HorizontalFlip()
        ("shift_scale_rotate", 0.7, {"shift": 0.0625, "scale": (1.0, 1.3), "angle": 15}),  # scale_limit=[0, 0.3]
        ("all", 0.5, [("color_jitter", 0.7, {"brightness": 0.2, "contrast": 0.2, "saturation": 0.2, "hue": 0.05}),
                      ("gamma", 1.0, {"limit": (70, 120)})]),
        ("all", 0.3, [("gauss_noise", 0.5, {"variance": (10.0, 50.0)}),
                      ("iso_noise", 0.5, {"color_shift": (0.01, 0.05), "intensity": (0.1, 0.5)})]),
    ]
    assert resolved(Augment.from_config({"recipe": "pytorch"}).steps) == published


def test_the_pytorch_recipe_applies_each_transform_as_often_as_the_published_one(monkeypatch, mastr):
    calls = []

    def recording(name, operation):
        @functools.wraps(operation)
        def run(sample, rng, **params):
            calls[-1].add(name)
            return operation(sample, rng, **params)
        return run

    for name, operation in list(aug.OPERATIONS.items()):
        monkeypatch.setitem(aug.OPERATIONS, name, recording(name, operation))
    augment = Augment.from_config({"recipe": "pytorch"})
    item = MaSTr1325(mastr, "train", imu=True)[0]
    sample = Sample(item["image"], item["labels"], item["imu"])
    for seed in range(3000):
        calls.append(set())
        augment(sample, np.random.default_rng([seed, 0, 0]))
    share = {name: np.mean([name in c for c in calls]) for name in aug.OPERATIONS}
    expected = {"hflip": 0.5, "shift_scale_rotate": 0.7, "color_jitter": 0.35, "gamma": 0.5,
                "gauss_noise": 0.15, "iso_noise": 0.15, "rotate": 0, "elastic_water": 0, "color_transfer": 0}
    assert share == pytest.approx(expected, abs=0.03)
    assert all("gamma" in c for c in calls if "color_jitter" in c)  # the colour group runs together


def test_shift_scale_rotate_fills_like_the_published_code():
    image = np.full((48, 64, 3), 128, np.uint8)
    sample = Sample(image, np.ones((48, 64), np.uint8), np.ones((48, 64), np.uint8))
    corners = []
    for seed in range(50):
        out = shift_scale_rotate(sample, np.random.default_rng(seed))
        outside = out.labels == IGNORE_INDEX  # brought in from outside the frame: ignore labels (no class)
        assert np.array_equal(outside, out.imu == 0)  # a horizon mask of 0, as the published code fills it
        black = np.all(out.image == 0, axis=2)
        assert outside[black].all() and (out.image[outside] < 128).all()  # a black image there
        corners.append(outside.any())
    assert np.mean(corners) > 0.5


def test_gamma_is_an_integer_percentage_as_albumentations_draws_it():
    levels = np.arange(256, dtype=np.uint8).reshape(16, 16, 1).repeat(3, axis=2)
    seen = []
    for seed in range(300):
        out = aug.gamma(Sample(levels, None, None), np.random.default_rng(seed)).image
        match = [g for g in range(70, 121) if np.array_equal(out, (255 * (levels / 255) ** (g / 100)).astype(np.uint8))]
        assert match, seed
        seen.append(match[0])
    assert min(seen) <= 72 and max(seen) >= 118


# ---- 6. the config: checked names, types and ranges; paths; shipped recipes; --print-config


@pytest.mark.parametrize("override, message", [
    ("data.train.mask_sufix=m", "unknown setting 'data.train.mask_sufix' for format mastr (known: format, root, split)"),
    ("data.val.splitt=val", "unknown setting 'data.val.splitt' for format mastr (known: format, root, split)"),
    ("data.train={format: folder, image_dir: a, mask_suffx: m}",
     "unknown setting 'data.train.mask_suffx' for format folder (known: format, image_dir, mask_dir, imu_dir, "
     "mask_suffix)"),
    ("data.batch_size=0", "data.batch_size: must be an integer >= 1, got 0"),
    ("data.batch_size=x", "data.batch_size: must be an integer >= 1, got 'x'"),
    ("data.batch_size=2.5", "data.batch_size: must be an integer >= 1, got 2.5"),
    ("trainer.epochs=-5", "trainer.epochs: must be an integer >= 1, got -5"),
    ("optim.lr=-1e-4", "optim.lr: must be a number > 0, got -0.0001"),
    ("optim.momentum=1.5", "optim.momentum: must be a number >= 0 and <= 1, got 1.5"),
    ("data.size=[512]", "data.size: must be [width, height]: two positive integers, got [512]"),
    ("trainer.sync_batchnorm=maybe", "trainer.sync_batchnorm: must be true or false, got 'maybe'"),
    ("data.samples_per_epoch=0", "data.samples_per_epoch: must be an integer >= 1 or null, got 0"),
    ("optim.schedule=weekly", "optim.schedule: must be one of 'epoch', 'step', got 'weekly'"),
    ("augment.ops=[{op: gamma, limits: [1, 2]}]", "augment.ops: must be a list of augmentation steps "
     "(augmentation 'gamma': unknown parameter 'limits' (known: limit))"),
    ("model.name=wasr_resnet18_imuu", "model.name: unknown model 'wasr_resnet18_imuu'"),
])
def test_a_bad_setting_is_an_error_naming_it(override, message, mastr):
    with pytest.raises(InputError) as error:
        load_config("wasr_pytorch", [f"data.train.root={mastr}", override])
    assert message in str(error.value)
    result = CliRunner().invoke(app, ["train", "--config", "wasr_pytorch", override, "--print-config"])
    assert result.exit_code == 2 and f"error: {message}" in " ".join(result.output.split())


def test_relative_paths_resolve_against_the_file_or_the_working_directory(tmp_path, monkeypatch):
    write_mastr(generate_scenes(5, 5, (64, 48)), tmp_path / "recipes" / "beside")
    write_mastr(generate_scenes(5, 10, (64, 48)), tmp_path / "work" / "here")
    (tmp_path / "recipes" / "mine.yaml").write_text("model: {backbone_weights: null}\n"
                                                    "data:\n  train: {format: mastr, root: beside, split: null}\n")
    monkeypatch.chdir(tmp_path / "work")
    config = load_config(tmp_path / "recipes" / "mine.yaml", ["data.val.root=here", "data.val.split=null"])
    assert len(open_dataset(config.data.train.to_dict(), imu=False)) == 5  # the YAML's path: beside the file
    assert len(open_dataset(config.data.val.to_dict(), imu=False)) == 10  # the override's: the working directory
    shipped = load_config("cpu_smoke")  # a shipped recipe's paths: the working directory too
    assert shipped.data.train.root == "runs/synth-mastr"


def test_the_recipes_ship_inside_the_package_and_are_called_by_name(tmp_path, monkeypatch):
    folder = Path(wasr.__file__).parent / "recipes"
    names = {"wasr_pytorch", "wasr_paper", "cpu_smoke", "ewasr", "deeplabv2", "deeplabv3", "deeplabv3plus",
             "pspnet", "bisenet", "segnet", "wasrt_paper", "wasrt_cpu_smoke", "synthetic"}
    assert set(recipe_names()) == names == {p.stem for p in folder.glob("*.yaml")}
    package_data = tomllib.loads((ROOT / "pyproject.toml").read_text())["tool"]["setuptools"]["package-data"]
    assert {p.stem for pattern in package_data["wasr"] for p in folder.parent.glob(pattern)} == names
    assert not (ROOT / "configs").exists()  # one copy of each recipe
    monkeypatch.chdir(tmp_path)
    assert load_config("wasr_paper") == load_config("wasr_paper.yaml")
    as_file = load_config(folder / "wasr_paper.yaml")  # a path still works (its paths: beside the file)
    assert as_file.data.train.root == str(folder / "data" / "mastr1325")
    with pytest.raises(FileNotFoundError, match="wasr_papr: no such training config file, nor a recipe of wasr "
                                                r"\(recipes: bisenet, cpu_smoke,"):
        load_config("wasr_papr")


def test_print_config_shows_the_merged_config_and_both_budgets(mastr):
    for recipe, samples, steps in (("wasr_paper", "54,325 (drawn afresh each epoch)", "18,108 per epoch x 5 epochs "
                                    "= 90,540"), ("wasr_pytorch", "4 (one pass)", "1 per epoch x 50 epochs = 50")):
        result = CliRunner().invoke(app, ["train", "--config", recipe, f"data.train.root={mastr}", "data.val=null",
                                          "trainer.accelerator=cpu", "--print-config"])
        assert result.exit_code == 0, result.output
        printed = yaml.safe_load(result.output)
        assert printed == load_config(recipe, [f"data.train.root={mastr}", "data.val=null",
                                               "trainer.accelerator=cpu"]).to_dict()
        assert f"# samples per epoch   {samples}" in result.output
        assert f"# optimizer steps     {steps}" in result.output
        assert "# training images     4" in result.output
    assert "#   decoder_biases    2e-05          5.915e-07" in result.output  # 2e-5 * (1 - 49 / 50) ** 0.9
    refused = CliRunner().invoke(app, ["train", "--config", "wasr_pytorch", f"data.train.root={mastr}",
                                       "trainer.strategy=ddpp", "--print-config"])
    assert refused.exit_code == 2 and "error: trainer (accelerator auto, devices auto, strategy ddpp): You " \
        "selected an invalid strategy name" in " ".join(refused.output.split())


# ---- done when: one step of the published recipe agrees with the published LitModel


def published_focal_loss(logits, onehot, gamma=2.0):
    """lojzezust/WaSR wasr/loss.py ``focal_loss`` (target_scale='labels'), re-written: logits resized
    bilinearly to the labels (upsampling: no antialiasing), softmax, summed over classes, mean over pixels."""
    logits = torch.nn.functional.interpolate(logits, size=onehot.shape[-2:], mode="bilinear", align_corners=False)
    p = torch.softmax(logits, 1)
    return (-onehot * torch.log(p + 1e-9) * (1.0 - p) ** gamma).sum(1).mean()


def published_separation_loss(features, onehot):
    """lojzezust/WaSR wasr/loss.py ``water_obstacle_separation_loss``, re-written."""
    mask = torch.nn.functional.interpolate(onehot, size=features.shape[-2:], mode="area")
    water, obstacles = mask[:, 1:2], mask[:, 0:1]
    n_water = water.sum((0, 2, 3), keepdim=True).clamp(min=1.0)
    n_obstacles = obstacles.sum((0, 2, 3), keepdim=True)
    if n_obstacles.squeeze() < 5 or n_water.squeeze() < 5:
        return torch.tensor(0.0)
    mean = (water * features).sum((0, 2, 3), keepdim=True) / n_water
    variance = (water * features - mean * water).pow(2).sum((0, 2, 3), keepdim=True) / n_water
    spread = (obstacles * features - mean * obstacles).pow(2).sum((0, 2, 3), keepdim=True)
    return (n_obstacles * variance / (spread + 0.01)).mean()


def published_training(model, batches_per_epoch, epochs=50, lr=1e-6, separation=0.01):
    """lojzezust/WaSR wasr/train.py ``LitModel`` re-written: its parameter groups (``backbone*``; names
    with 'weight'; the rest), RMSprop(momentum 0.9, alpha 0.9, weight decay 1e-6) at lr, 10 lr, 20 lr,
    and LambdaLR((1 - epoch / epochs) ** 0.9) stepped once an epoch; loss focal + 0.01 separation."""
    groups = [[], [], []]
    for name, parameter in model.named_parameters():
        groups[0 if name.startswith("backbone") else 1 if "weight" in name else 2].append(parameter)
    optimizer = torch.optim.RMSprop([{"params": groups[0], "lr": lr}, {"params": groups[1], "lr": lr * 10},
                                     {"params": groups[2], "lr": lr * 20}], momentum=0.9, alpha=0.9, weight_decay=1e-6)
    scheduler = torch.optim.lr_scheduler.LambdaLR(optimizer, lambda epoch: (1 - epoch / epochs) ** 0.9)
    for batches in batches_per_epoch:
        for batch in batches:
            labels = batch["labels"]
            onehot = torch.stack([labels == c for c in range(3)], 1).float()  # ignore: no class, all zeros
            out = model(batch["image"], batch["imu"].bool())
            loss = published_focal_loss(out["logits"], onehot) + separation * published_separation_loss(out["aux"],
                                                                                                        onehot)
            optimizer.zero_grad()
            loss.backward()
            optimizer.step()
        scheduler.step()
    return model


def test_the_published_recipe_steps_as_the_published_litmodel(tmp_path):
    """Two epochs of one step each (the second at the per-epoch decayed rate), same start, same batches."""
    from safetensors.torch import load_file

    root = write_mastr(generate_scenes(8, 3, (64, 48), obstacles=True), tmp_path / "mastr")
    start = wasr.save_weights(wasr.build_model("wasr_resnet18_imu"), tmp_path / "start.safetensors")
    config = load_config("wasr_pytorch", tiny(root, "data.train.split=null", f"model.weights={start}",
                                              "model.backbone_weights=null", "augment.recipe=none",
                                              "trainer.epochs=2", f"output={tmp_path / 'run'}"))
    result = train(config)
    assert result.steps == 2
    train_set = TrainingSet(MaSTr1325(root, None, imu=True), IMU_INPUT, None, config.seed)
    epochs = []
    for epoch in range(2):  # the batches WaSRData gave: its sampler's order, one batch of 3
        sampler = ResumableSampler(len(train_set), config.seed)
        sampler.set_epoch(epoch)
        epochs.append([torch.utils.data.default_collate([train_set[key] for key in sampler])])
    onehot = torch.stack([epochs[0][0]["labels"] == c for c in range(3)], 1).float()
    with torch.no_grad():
        aux = wasr.build_model("wasr_resnet18_imu", weights=start)(epochs[0][0]["image"], epochs[0][0]["imu"])["aux"]
    assert published_separation_loss(aux, onehot) > 0  # the separation term takes part
    reference = published_training(wasr.build_model("wasr_resnet18_imu", weights=start), epochs, epochs=2).state_dict()
    ours = load_file(result.final_weights)
    before = load_file(start)
    assert ours.keys() == reference.keys()
    moved = 0
    for key, value in reference.items():
        assert torch.allclose(ours[key], value, rtol=1e-6, atol=1e-9), key  # bitwise equal on this CPU
        moved += not torch.equal(value, before[key])
    assert moved > 100


def test_planned_config_and_a_results_lines_are_what_wasr_train_prints(mastr, tmp_path):
    config = load_config("wasr_pytorch", [f"data.train.root={mastr}", "data.val=null", "trainer.accelerator=cpu"])
    text = planned_config(config)
    assert yaml.safe_load(text) == config.to_dict() and "\n# plan\n# training images     4\n" in text
    with pytest.raises(InputError, match="strategy ddpp"):
        planned_config(config.model_copy(update={"trainer": config.trainer.model_copy(update={"strategy": "ddpp"})}))
    result = TrainResult(tmp_path, tmp_path / "final.safetensors", None, None, {"val/iou": 0.5, "train/loss": 2.0})
    assert result.lines() == [f"final weights   {tmp_path / 'final.safetensors'}", "val/iou           0.5000"]


# -- issue 26, item 10: recipes that say everything, the published split lists ---------------------------
def _dotted(config: dict, prefix: str = "") -> set[str]:
    return {name for key, value in config.items() for name in (
        _dotted(value, f"{prefix}{key}.") if isinstance(value, dict) and key not in ("train", "val")
        else {f"{prefix}{key}"})}


@pytest.mark.parametrize("recipe", recipe_names())
def test_every_recipe_states_every_setting(recipe):
    from wasr.training.config import TrainingConfig, _recipe

    stated, every = _dotted(yaml.safe_load(_recipe(recipe).read_text())), _dotted(TrainingConfig().to_dict())
    assert stated == every, sorted(stated ^ every)


def test_the_ewasr_recipe_trains_on_one_gpu_as_the_published_one(mastr):
    result = CliRunner().invoke(app, ["train", "--config", "ewasr", f"data.train.root={mastr}", "data.val=null",
                                      "--print-config"])
    assert result.exit_code == 0, result.output
    trainer = yaml.safe_load(result.output)["trainer"]
    assert trainer["devices"] == 1 and trainer["num_nodes"] == 1


def test_a_config_naming_no_recipe_must_say_where_the_encoder_starts(mastr, tmp_path):
    refused = CliRunner().invoke(app, ["train", f"data.train.root={mastr}", "data.val=null", "--print-config"])
    assert refused.exit_code == 2 and "error: model.backbone_weights: a config that names no recipe must say where " \
                                      "the encoder starts" in " ".join(refused.output.split())
    (tmp_path / "mine.yaml").write_text(f"data: {{train: {{format: mastr, root: {mastr}}}, val: null}}\n")
    assert CliRunner().invoke(app, ["train", "--config", str(tmp_path / "mine.yaml"), "--print-config"]).exit_code == 2
    stated = CliRunner().invoke(app, ["train", "--config", str(tmp_path / "mine.yaml"), "model.backbone_weights=null",
                                      "--print-config"])
    assert stated.exit_code == 0, stated.output
    printed = yaml.safe_load(stated.output)
    published = load_config("wasr_pytorch", [f"data.train.root={mastr}", "data.val=null"])
    for group in ("optim", "loss", "augment"):  # the defaults: the published recipe's optimizer, loss, augmentation
        assert printed[group] == published.to_dict()[group]


def test_the_published_split_lists_ship_with_the_package(tmp_path):
    from wasr.data.datasets import split_list

    train, val = split_list(tmp_path, "train"), split_list(tmp_path, "val")
    assert len(train) == len(set(train)) == 1299 and len(val) == 26 and not set(train) & set(val)
    assert train[:2] == ["0001", "0002"] and val[0] == "0028" and val[-1] == "old_0241"
    pyproject = tomllib.loads((Path(__file__).parents[1] / "pyproject.toml").read_text())
    assert "splits/*.txt" in pyproject["tool"]["setuptools"]["package-data"]["wasr.data"]
    root = tmp_path / "mastr1325"  # a MaSTr1325 folder as it is downloaded: no split lists in it
    for folder in ("images", "masks", "imus"):
        (root / folder).mkdir(parents=True)
    for name in val:
        (root / "images" / f"{name}.jpg").write_bytes(b"")
        (root / "masks" / f"{name}m.png").write_bytes(b"")
    result = CliRunner().invoke(app, ["train", "--config", "cpu_smoke", f"data.train.root={root}",
                                      "data.train.split=val", "data.val=null", "--print-config"])
    assert result.exit_code == 0, result.output
    assert "# training images     26" in result.output
    missing = CliRunner().invoke(app, ["train", "--config", "cpu_smoke", f"data.train.root={root}", "data.val=null",
                                       "--print-config"])
    assert missing.exit_code == 2 and "1299 listed images are missing, e.g. 0001.jpg" in missing.output
