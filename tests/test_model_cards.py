"""Model cards: one record per model that training, inference, export and the CLI read; the one
preprocessing; published weights from a server; models with other classes; model plugins."""

from __future__ import annotations

import hashlib
import http.server
import json
import os
import subprocess
import sys
import threading
from pathlib import Path

import numpy as np
import pytest
import torch
from torch import nn
from typer.testing import CliRunner

import wasr
from wasr.cli import app
from wasr.data.datasets import MaSTr1325
from wasr.data.synthetic import generate_scenes
from wasr.data.synthetic.writers import write_mastr
from wasr.imageio import read_image, read_mask, write_image
from wasr.inference.auto import generated_probes
from wasr.inference.detector import Detector
from wasr.errors import InputError
from wasr.models import (CheckpointError, LabelClass, ModelCard, Preprocess, PublishedWeights, build_model,
                         describe_models, get_config, list_models, registry)
from wasr.models.card import WASR_CLASSES
from wasr.palettes import PALETTES
from wasr.training.data import TrainingSet
from wasr.viz import colorize


# ---- the cards


@pytest.mark.parametrize("name", list_models())
def test_each_card_tells_what_its_model_takes_and_returns(name):
    card = get_config(name)
    if card.pair is not None:
        other = get_config(card.pair)
        assert other.pair == name and other.imu != card.imu
        assert (other.family, other.encoder, other.classes, other.size) == (card.family, card.encoder, card.classes,
                                                                            card.size)
    width, height = card.size
    with torch.device("meta"):
        model = build_model(name)
        out = model(torch.zeros(2, 3, height, width), torch.zeros(2, height, width) if card.imu else None)
    assert model.config is card
    assert tuple(out["logits"].shape) == (2, len(card.classes), height // card.output_stride,
                                          width // card.output_stride)
    assert ("aux" in out) == card.aux


def test_the_size_rule_and_the_working_size_live_on_the_card():
    card = get_config("wasr_resnet18")
    assert (card.size, card.size_multiple) == ((512, 384), 8)
    with pytest.raises(ValueError, match=r"multiples of 8 \(the stride-4 map must be twice the stride-8 map\).*"
                                         r"height of 96 and a width of 160 or 168 \(the working size is 384x512\)"):
        Preprocess(card, (161, 96))
    small = card.derive("small", size=(256, 192))
    with pytest.raises(ValueError, match="working size is 192x256"):
        small.check_size(100, 64)
    assert get_config("segnet").size_multiple == 32 and get_config("deeplabv3").size_multiple == 1
    assert Detector("wasr_resnet18", backend="torch").size == (512, 384)  # None: the card's


def test_a_card_refuses_what_cannot_work():
    with pytest.raises(ValueError, match="class 'boat' counts as 'ship'; choose obstacle, water, sky"):
        get_config("wasr_resnet18").derive("x", classes=WASR_CLASSES + (LabelClass("boat", (1, 2, 3), "ship"),))
    with pytest.raises(ValueError, match="some class must count as water and some as obstacle"):
        get_config("wasr_resnet18").derive("x", classes=(LabelClass("sky", (1, 2, 3), "sky"),))
    with pytest.raises(ValueError, match=r"size \(100, 60\) must be \(width, height\), multiples of 8"):
        get_config("wasr_resnet18").derive("x", size=(100, 60))


def test_wasr_models_prints_the_table_and_a_whole_card():
    runner = CliRunner()
    table = runner.invoke(app, ["models", "wasr_resnet101*"])
    assert table.exit_code == 0, table.output
    rows = table.output.splitlines()
    assert rows[0].split()[:4] == ["name", "encoder", "imu", "family"]
    assert rows[2].split() == ["wasr_resnet101_imu", "resnet101", "yes", "wasr", "3", "512x384", "4", "84,563,636",
                               "wasr_rn101_imu.pth"]
    card = runner.invoke(app, ["models", "wasr_resnet101_imu"])
    assert card.exit_code == 0, card.output
    for text in ("0 obstacle (247, 195, 37), 1 water (41, 167, 224), 2 sky (90, 75, 164)",
                 "mean (0.485, 0.456, 0.406), std (0.229, 0.224, 0.225); working size 512x384",
                 "logits at stride 4", "the variant without it: wasr_resnet101",
                 "https://github.com/lojzezust/WaSR/releases/download/weights/wasr_rn101_imu.pth",
                 "sha256 none published", "licence Apache-2.0",
                 "MODD2: water_edge_px 9.6, water_edge_std_px 18.5, tp 6166, fp 679, fn 151, f1_percent 93.7",
                 "f1_percent 91.4", "parameters    84,563,636"):
        assert text in card.output, text


def test_describe_models_is_wasr_models_and_an_unknown_name_is_an_input_error():
    table = describe_models("wasr_resnet101*").splitlines()
    assert [row.split()[0] for row in table[1:]] == list_models("wasr_resnet101*")
    with pytest.raises(InputError, match="no model matches 'none_such\\*'; models: wasr_resnet101, "):
        describe_models("none_such*")  # a pattern that matches none is said, not an empty table
    parameters = sum(p.numel() for p in build_model("wasr_resnet18").parameters())
    assert describe_models("wasr_resnet18").endswith(f"\n  parameters    {parameters:,}")
    with pytest.raises(InputError, match="unknown model 'wasr_resnet18_imuu'. Did you mean"):
        get_config("wasr_resnet18_imuu")


def test_saved_weights_carry_the_card(tmp_path):
    path = wasr.save_weights(build_model("wasr_resnet18_imu"), tmp_path / "w.safetensors")
    _, metadata = wasr.models.read_state_dict(path)
    card = {k: json.loads(v) for k, v in metadata.items() if k not in ("format", "format_version", "architecture")}
    assert card["classes"] == ["obstacle", "water", "sky"] and card["counts_as"] == card["classes"]
    assert card["colours"] == [list(c) for c in PALETTES["lars"]] and card["size"] == [512, 384]
    assert card["pair"] == "wasr_resnet18" and card["output_stride"] == 4 and card["size_multiple"] == 8


#: Where a size literal may stay: a default that is no model's (the generator's, the demo's test set).
OWN_SIZES = {"data/synthetic/scene.py", "demo/pipeline.py"}


def test_what_a_model_expects_is_typed_only_on_its_card():
    package = Path(wasr.__file__).parent
    for path in package.rglob("*.py"):
        relative = path.relative_to(package).as_posix()
        if relative == "models/card.py":
            continue
        text = path.read_text()
        for literal in ("0.485", "0.229", "removesuffix(\"_imu\")", "removesuffix('_imu')", "NUM_CLASSES"):
            assert literal not in text, f"{relative} re-types {literal}: read the model card"
        if relative not in OWN_SIZES:
            assert "(512, 384)" not in text, f"{relative} re-types the working size: read the model card"


# ---- one preprocessing


@pytest.mark.parametrize("size", [(200, 150), (48, 40)], ids=["shrunk", "enlarged"])
def test_the_training_set_and_the_detector_give_the_same_input(tmp_path, size):
    """The same frame read by TrainingSet (no augmentation) and by the Detector: the same tensors, bit for bit."""
    root = write_mastr(generate_scenes(7, 2, size), tmp_path / "m")
    card = get_config("wasr_resnet18_imu")
    training = TrainingSet(MaSTr1325(root, imu=True), Preprocess(card, (64, 48)), None, 0)
    detector = Detector("wasr_resnet18_imu", backend="torch", size=(64, 48))
    for index, name in enumerate(MaSTr1325(root).names):
        item = training[index]
        image, horizon = read_image(root / "images" / f"{name}.jpg"), read_mask(root / "imus" / f"{name}.png")
        x, imu = detector.preprocess.inputs([image], [horizon])
        assert np.array_equal(item["image"].numpy(), x[0])
        assert np.array_equal(item["imu"].numpy(), imu[0])
    frame = next(generate_scenes(1, 1, size))
    numpy = Preprocess(card, (64, 48)).normalise(Preprocess(card, (64, 48)).resize(frame.image))
    assert isinstance(numpy, np.ndarray) and numpy.shape == (3, 48, 64)
    assert np.array_equal(numpy, detector.preprocess.inputs([frame.image])[0][0])


def test_the_formula_is_the_cards_mean_and_std():
    card = get_config("wasr_resnet18").derive("grey", mean=(0.5, 0.5, 0.5), std=(0.25, 0.5, 1.0))
    pixels = np.full((2, 2, 3), 255, np.uint8)
    out = Preprocess(card, (8, 8)).normalise(pixels)
    assert out.shape == (3, 2, 2) and np.allclose(out[:, 0, 0], [2.0, 1.0, 0.5])


# ---- published weights from a server


class Tiny(nn.Module):
    """A registry model of two 1x1 convolutions: the weights a test server hands out."""

    def __init__(self, card, imagenet=False):
        super().__init__()
        self.config = card
        self.backbone = nn.Conv2d(3, 4, 1)
        self.head = nn.Conv2d(4, len(card.classes), 1)

    def forward(self, image, imu_mask=None, state=None):
        features = self.backbone(image)
        return {"logits": self.head(features), "aux": features, "state": None}


@pytest.fixture
def server(tmp_path):
    """An HTTP server on 127.0.0.1 serving ``tmp_path/served``; ``server.hits`` counts the requests."""
    folder = tmp_path / "served"
    folder.mkdir()
    hits = []

    class Handler(http.server.SimpleHTTPRequestHandler):
        def __init__(self, *args, **kwargs):
            super().__init__(*args, directory=str(folder), **kwargs)

        def do_GET(self):
            hits.append(self.path)
            super().do_GET()

        def log_message(self, *args):
            pass

    httpd = http.server.ThreadingHTTPServer(("127.0.0.1", 0), Handler)
    thread = threading.Thread(target=httpd.serve_forever, daemon=True)
    thread.start()
    httpd.folder, httpd.hits, httpd.url = folder, hits, f"http://127.0.0.1:{httpd.server_address[1]}"
    yield httpd
    httpd.shutdown()
    httpd.server_close()


def publish(monkeypatch, server, state, digest="right", name="tiny_published"):
    """Serve ``state`` as tiny.pth and register a Tiny card whose weights are there."""
    path = server.folder / "tiny.pth"
    torch.save(state, path)
    sha = hashlib.sha256(path.read_bytes()).hexdigest() if digest == "right" else digest
    card = ModelCard(name, "tiny", "conv", weights=PublishedWeights(f"{server.url}/tiny.pth", sha, "a test server",
                                                                     "none"))
    monkeypatch.setitem(registry._REGISTRY, name, (card, Tiny))
    return card


@pytest.fixture
def hub(tmp_path, monkeypatch):
    monkeypatch.setenv("TORCH_HOME", str(tmp_path / "torch"))
    return tmp_path / "torch" / "hub" / "checkpoints"


def test_published_weights_are_downloaded_once_checked_and_reused(monkeypatch, server, hub):
    torch.manual_seed(0)
    state = Tiny(get_config("wasr_resnet18")).state_dict()
    publish(monkeypatch, server, state)
    model = build_model("tiny_published", weights="published")
    assert all(torch.equal(model.state_dict()[k], v) for k, v in state.items())
    assert (hub / "tiny.pth").is_file() and server.hits == ["/tiny.pth"]
    again = Detector("tiny_published", weights="published", backend="torch", size=(16, 16))
    assert server.hits == ["/tiny.pth"]  # the cached file
    assert again.weights == hub / "tiny.pth"
    assert again.weights_digest == hashlib.sha256((server.folder / "tiny.pth").read_bytes()).hexdigest()
    with pytest.raises(ValueError, match=r"weights 'published'.*name the model \(--model\)"):
        wasr.models.model_of("published")


def test_a_wrong_digest_deletes_the_download_and_names_both(monkeypatch, server, hub):
    publish(monkeypatch, server, Tiny(get_config("wasr_resnet18")).state_dict(), digest="ab" * 32)
    actual = hashlib.sha256((server.folder / "tiny.pth").read_bytes()).hexdigest()
    with pytest.raises(CheckpointError, match=rf"the download .*tiny.pth.* has SHA-256 {actual}, but the card of "
                                              rf"tiny_published says {'ab' * 32}: the file was deleted"):
        build_model("tiny_published", weights="published")
    assert not hub.exists() or not list(hub.iterdir())


def test_weights_without_a_digest_must_fit_the_layout_dtypes_included(monkeypatch, server, hub):
    state = {k: v.double() for k, v in Tiny(get_config("wasr_resnet18")).state_dict().items()}
    publish(monkeypatch, server, state, digest=None)
    with pytest.raises(CheckpointError, match=r"dtype mismatches \(4\): backbone.weight: file torch.float64, "
                                              r"model torch.float32"):
        build_model("tiny_published", weights="published")
    assert build_model("tiny_published", weights=hub / "tiny.pth")  # a file given by path converts, as before


def test_an_unreachable_server_names_the_url_and_the_way_offline(monkeypatch, server, hub):
    card = publish(monkeypatch, server, {})
    (server.folder / "tiny.pth").unlink()
    with pytest.raises(ConnectionError, match=rf"from {card.weights.url} .*give its path as weights=PATH"):
        build_model("tiny_published", weights="published")
    with pytest.raises(CheckpointError, match="wasr_resnet18 has no published weights"):
        build_model("wasr_resnet18", weights="published")


# ---- other classes


BOATS = get_config("wasr_resnet18").derive(
    "boats_resnet18", classes=WASR_CLASSES + (LabelClass("boat", (255, 0, 0), "obstacle"),
                                              LabelClass("buoy", (255, 255, 0), "obstacle")))


@pytest.fixture
def boats(monkeypatch):
    monkeypatch.setitem(registry._REGISTRY, BOATS.name, (BOATS, wasr.models.WaSR))
    return BOATS


def boat_folder(root: Path) -> Path:
    """Generated frames whose ships are labelled boat (3) and other floating things buoy (4)."""
    for frame in generate_scenes(11, 4, (64, 48), obstacles=True):
        labels = frame.labels.copy()
        for obstacle in frame.obstacles:
            labels[(frame.instances == obstacle.id) & (labels == 0)] = 3 if obstacle.type == "ship" else 4
        write_image(root / "images" / f"{frame.name}.png", frame.image)
        write_image(root / "masks" / f"{frame.name}m.png", labels)
    return root


def test_a_model_with_five_classes_trains_and_predicts(tmp_path, boats):
    from wasr.training.config import load_config
    from wasr.training.trainer import train

    data = boat_folder(tmp_path / "boats")
    entry = f"{{format: folder, image_dir: {data / 'images'}, mask_dir: {data / 'masks'}}}"
    result = train(load_config("cpu_smoke", [
        f"model.name={boats.name}", f"data.train={entry}", f"data.val={entry}", "data.size=[64,48]",
        "trainer.max_steps=2", "trainer.epochs=1", f"output={tmp_path / 'run'}", "trainer.progress=false"]))
    logged = (tmp_path / "run" / "logs" / "metrics.csv").read_text().splitlines()[0].split(",")
    assert {"val/iou_boat", "val/iou_buoy", "val/iou_obstacle"} <= set(logged)
    detector = Detector(boats.name, weights=result.final_weights, backend="torch", size=(64, 48))
    assert detector.runner()(*generated_probes(detector.preprocess, 1)[0])[0].shape == (1, 5, 12, 16)

    classifier = detector.net.decoder.aspp.convs[0][0]  # a branch of the summed ASPP classifier
    with torch.no_grad():
        classifier.bias[3] += 1e4  # every pixel a boat
    frame = next(generate_scenes(2, 1, (80, 60)))
    found = detector.detect(frame.image)
    assert (found.labels == 3).all()
    assert not found.scene.water.any()  # a boat is no water
    assert np.array_equal(colorize(found.labels, boats.colours())[0, 0], [255, 0, 0])
    assert np.array_equal(colorize(found.labels, boats.colours("mods"))[0, 0], PALETTES["mods"][0])


def test_predictions_of_other_classes_are_written_through_the_card(tmp_path, boats):
    from wasr.inference.predict import predict
    from wasr.inference.spec import PredictSpec

    source = tmp_path / "frames"
    for frame in generate_scenes(3, 2, (64, 48)):
        write_image(source / f"{frame.name}.png", frame.image)
    detector = Detector(boats.name, backend="torch", size=(64, 48))
    with torch.no_grad():
        detector.net.decoder.aspp.convs[0][0].bias[4] += 1e4  # every pixel a buoy
    for palette, expected in (("labels", 4), ("lars", PALETTES["lars"][0]), ("mods", PALETTES["mods"][0])):
        predict(detector, PredictSpec(str(source), tmp_path / palette, palette=palette))
        written = read_image(tmp_path / palette / "0001.png") if palette != "labels" else \
            read_mask(tmp_path / palette / "0001.png")
        assert (written.reshape(-1, written.shape[-1] if written.ndim == 3 else 1) == expected).all(), palette


def test_a_package_registers_its_models_for_every_command(tmp_path):
    """A plugin: a module named under the entry-point group wasr.models registers a card on import."""
    (tmp_path / "boats_plugin.py").write_text(
        "from wasr.models import LabelClass, WaSR, get_config, register_model\n"
        "from wasr.models.card import WASR_CLASSES\n"
        "register_model(get_config('wasr_resnet18').derive('boats_resnet18', classes=WASR_CLASSES + (\n"
        "    LabelClass('boat', (255, 0, 0), 'obstacle'), LabelClass('buoy', (255, 255, 0), 'obstacle'))), WaSR)\n")
    info = tmp_path / "boats_plugin-0.1.dist-info"
    info.mkdir()
    (info / "METADATA").write_text("Metadata-Version: 2.1\nName: boats-plugin\nVersion: 0.1\n")
    (info / "entry_points.txt").write_text("[wasr.models]\nboats = boats_plugin\n")
    env = {**os.environ, "PYTHONPATH": f"{tmp_path}:{Path(wasr.__file__).parents[1]}"}
    result = subprocess.run([sys.executable, "-m", "wasr", "models", "boats_resnet18"], capture_output=True,
                            text=True, env=env)
    assert result.returncode == 0, result.stderr
    assert "3 boat (255, 0, 0) (counts as obstacle), 4 buoy (255, 255, 0) (counts as obstacle)" in result.stdout
    assert "weights       none published" in result.stdout and "IMU input     no\n" in result.stdout
    (tmp_path / "boats_plugin.py").write_text("raise RuntimeError('broken')\n")
    broken = subprocess.run([sys.executable, "-m", "wasr", "models"], capture_output=True, text=True, env=env)
    assert broken.returncode != 0 and "the model plugin 'boats' (boats_plugin" in broken.stderr


def test_wasr_predict_runs_published_weights(tmp_path, server):
    """`wasr predict --weights published` with a plugin's card whose weights a local server publishes."""
    torch.manual_seed(0)
    torch.save(Tiny(get_config("wasr_resnet18")).state_dict(), server.folder / "tiny.pth")
    digest = hashlib.sha256((server.folder / "tiny.pth").read_bytes()).hexdigest()
    (tmp_path / "tiny_plugin.py").write_text(
        "from torch import nn\n"
        "from wasr.models import ModelCard, PublishedWeights, register_model\n"
        "class Tiny(nn.Module):\n"
        "    def __init__(self, card, imagenet=False):\n"
        "        super().__init__()\n"
        "        self.config, self.backbone, self.head = card, nn.Conv2d(3, 4, 1), nn.Conv2d(4, 3, 1)\n"
        "    def forward(self, image, imu_mask=None, state=None):\n"
        "        return {'logits': self.head(self.backbone(image)), 'state': None}\n"
        f"register_model(ModelCard('tiny_published', 'tiny', 'conv', aux=False, weights=PublishedWeights(\n"
        f"    '{server.url}/tiny.pth', '{digest}', 'a test server', 'none')), Tiny)\n")
    info = tmp_path / "tiny_plugin-0.1.dist-info"
    info.mkdir()
    (info / "METADATA").write_text("Metadata-Version: 2.1\nName: tiny-plugin\nVersion: 0.1\n")
    (info / "entry_points.txt").write_text("[wasr.models]\ntiny = tiny_plugin\n")
    for frame in generate_scenes(1, 2, (64, 48)):
        write_image(tmp_path / "frames" / f"{frame.name}.png", frame.image)
    env = {**os.environ, "PYTHONPATH": f"{tmp_path}:{Path(wasr.__file__).parents[1]}",
           "TORCH_HOME": str(tmp_path / "torch")}
    result = subprocess.run([sys.executable, "-m", "wasr", "predict", str(tmp_path / "frames"), "--out",
                             str(tmp_path / "pred"), "--model", "tiny_published", "--weights", "published",
                             "--backend", "torch"], capture_output=True, text=True, env=env)
    assert result.returncode == 0, result.stderr
    assert "wrote 2 frames" in result.stdout and server.hits == ["/tiny.pth"]
    assert (tmp_path / "torch" / "hub" / "checkpoints" / "tiny.pth").is_file()
    assert json.loads((tmp_path / "pred" / ".wasr-outputs.json").read_text())["settings"]["weights"] == digest
    no_model = subprocess.run([sys.executable, "-m", "wasr", "predict", str(tmp_path / "frames"), "--out",
                               str(tmp_path / "other"), "--weights", "published"], capture_output=True, text=True,
                              env=env)
    assert no_model.returncode == 2 and "name the model (--model)" in no_model.stderr
