"""Training data for temporal models (WaSR-T): the frames before each image, read from the
published layouts, written by `wasr synth`, augmented as their image is."""

import csv
import dataclasses
import re
import shutil

import numpy as np
import pytest
import torch
from typer.testing import CliRunner

import wasr
from wasr.cli import app
from wasr.data.datasets import DatasetError, LaRS, MaSTr1325, lars_context_name
from wasr.data.synthetic import generate_scenes, generate_sequence
from wasr.data.synthetic.writers import write_lars, write_mastr
from wasr.errors import InputError
from wasr.imageio import ImageError, read_image, write_image
from wasr.models import Preprocess, get_config
from wasr.training.augment import Augment, Sample
from wasr.training.config import load_config
from wasr.training.data import TrainingSet, checked, open_dataset
from wasr.training.module import WaSRTraining
from wasr.training.plan import plan

SIZE = (64, 48)
T = 3


def temporal(name="wasr_resnet18", context=T):
    """A card that takes ``context`` frames before the image (the data side needs no temporal network)."""
    return dataclasses.replace(get_config(name), context=context)


@pytest.fixture(scope="module")
def sequence(tmp_path_factory):
    """Eight consecutive frames of one world, as JPEG files 00000.jpg ... 00007.jpg."""
    folder = tmp_path_factory.mktemp("sequence")
    frames = list(generate_sequence(3, 8, SIZE))
    for frame in frames:
        write_image(folder / f"{frame.name}.jpg", frame.image)
        write_image(folder / f"{frame.name}m.png", frame.labels)
    return folder


def mastr_from_sequence(sequence, root, targets=(5, 7)):
    """A MaSTr1325 folder in the published WaSR-T layout: frame i of the sequence is image
    ``f<i>``, and images_hist/f<i>_<k-1>.jpg is the frame k steps before it."""
    for i in targets:
        for folder, suffix, target in (("images", ".jpg", f"f{i}.jpg"), ("masks", "m.png", f"f{i}m.png")):
            (root / folder).mkdir(parents=True, exist_ok=True)
            shutil.copy(sequence / f"{i:05d}{suffix}", root / folder / target)
        (root / "images_hist").mkdir(exist_ok=True)
        for k in range(1, 6):
            shutil.copy(sequence / f"{i - k:05d}.jpg", root / "images_hist" / f"f{i}_{k - 1}.jpg")
    return root


def test_mastr_context_frames_are_the_frames_before_oldest_first(sequence, tmp_path):
    root = mastr_from_sequence(sequence, tmp_path / "mastr")
    data = MaSTr1325(root, context=T)
    assert data.names == ["f5", "f7"]
    item = data[1]
    expected = [read_image(sequence / f"{i:05d}.jpg") for i in (4, 5, 6)]  # t-3, t-2, t-1
    assert len(item["context"]) == T
    assert all(np.array_equal(got, want) for got, want in zip(item["context"], expected))
    assert "context" not in MaSTr1325(root)[0]  # a one-frame model reads none


def test_the_published_dataset_file_names_the_context_folder_and_its_length(sequence, tmp_path):
    root = mastr_from_sequence(sequence, tmp_path / "ds")
    (root / "images_hist").rename(root / "context")
    (root / "list.txt").write_text("f7\n")
    config = root / "mastr1325_train.yaml"
    config.write_text("image_dir: images\nmask_dir: masks\nimage_list: list.txt\nimage_hist_dir: context\n"
                      "image_hist_len: 5\n")
    item = MaSTr1325(config, context=5)[0]
    assert np.array_equal(item["context"][0], read_image(sequence / "00002.jpg"))  # t-5
    with pytest.raises(DatasetError, match="image_hist_len is 5, fewer than the 6 context frames"):
        MaSTr1325(config, context=6)
    with pytest.raises(DatasetError, match=r"images_hist: no folder of context frames; a temporal model takes "
                                           r"the 3 frames before each image \(MaSTr1325's are the published "
                                           r"mastr1325_context.zip"):
        MaSTr1325(root, context=3)


def test_a_missing_or_odd_context_frame_is_an_error_naming_the_file(sequence, tmp_path):
    root = mastr_from_sequence(sequence, tmp_path / "mastr")
    (root / "images_hist" / "f7_1.jpg").unlink()
    write_image(root / "images_hist" / "f5_0.jpg", np.zeros((10, 12, 3), np.uint8))
    data = MaSTr1325(root, context=T)
    with pytest.raises(ImageError, match=r"f5_0.jpg: the context frame is 12x10 but its image is 64x48"):
        data[0]
    with pytest.raises(FileNotFoundError, match=r"images_hist/f7_1.jpg: context frame t-2 of f7 not found"):
        data[1]
    entry = {"format": "mastr", "root": str(root), "split": None}
    with pytest.raises(DatasetError, match=r"2 bad item\(s\) of 2:\n.*f5_0.jpg.*\n.*f7_1.jpg"):
        checked(open_dataset(entry, imu=False, context=T), False, "training")
    (root / "images_hist" / "f7_1.jpg").write_bytes((sequence / "00005.jpg").read_bytes())
    kept = checked(open_dataset(entry, imu=False, context=T), True, "training")  # skip_bad drops f5
    assert [kept.dataset.names[i] for i in kept.indices] == ["f7"]
    assert MaSTr1325(root, context=1)[1]["context"][0].shape == (48, 64, 3)  # f7_0 is there


def test_lars_context_frames_come_from_images_seq(sequence, tmp_path):
    root = tmp_path / "lars"
    for folder in ("images", "semantic_masks", "images_seq"):
        (root / folder).mkdir(parents=True)
    for i in range(8):  # LaRS keeps each image's sequence, the image itself included
        shutil.copy(sequence / f"{i:05d}.jpg", root / "images_seq" / f"harbour_01_{i:05d}.jpg")
    shutil.copy(sequence / "00007.jpg", root / "images" / "harbour_01_00007.jpg")
    write_image(root / "semantic_masks" / "harbour_01_00007.png", np.ones((48, 64), np.uint8))
    (root / "image_list.txt").write_text("harbour_01_00007\n")
    item = LaRS(root, context=T)[0]
    assert all(np.array_equal(got, read_image(sequence / f"{i:05d}.jpg")) for got, i in zip(item["context"], (4, 5, 6)))
    with pytest.raises(DatasetError, match=r"LaRS image 'harbour_01_00007': no frame 8 before frame 7"):
        LaRS(root, context=8)[0]
    shutil.copy(root / "images" / "harbour_01_00007.jpg", root / "images" / "nonumber.jpg")
    (root / "image_list.txt").write_text("nonumber\n")
    with pytest.raises(DatasetError, match=r"LaRS image 'nonumber': a name of <sequence>_<frame number> is needed"):
        LaRS(root, masks=False, context=T)[0]
    with pytest.raises(DatasetError, match=r"data format folder has no context frames"):
        open_dataset({"format": "folder", "image_dir": str(root / "images")}, imu=False, context=T)


def test_a_lars_context_name_keeps_the_width_of_the_frame_number():
    assert [lars_context_name("seq_000120", 1), lars_context_name("harbour_01_00007", 3),
            lars_context_name("a_12", 2)] == ["seq_000119.jpg", "harbour_01_00004.jpg", "a_10.jpg"]


def test_synth_writes_the_frames_before_each_scene_in_both_layouts(tmp_path):
    runner = CliRunner()
    out = tmp_path / "m"
    result = runner.invoke(app, ["synth", "--layout", "mastr", "--out", str(out), "--frames", "3", "--size",
                                 "64x48", "--context", str(T)])
    assert result.exit_code == 0, result.output
    assert sorted(p.name for p in (out / "images_hist").iterdir()) == [f"{n}_{k}.jpg" for n in ("0001", "0002", "0003")
                                                                        for k in range(T)]
    assert "image_hist_dir: images_hist\nimage_hist_len: 3\n" in (out / "mastr1325_train.yaml").read_text()
    plain = write_mastr(generate_scenes(0, 3, SIZE), tmp_path / "plain")
    assert (out / "images" / "0002.jpg").read_bytes() == (plain / "images" / "0002.jpg").read_bytes()  # same scenes
    item = MaSTr1325(out / "mastr1325_train.yaml", context=T)[1]
    gaps = [np.abs(frame.astype(int) - item["image"]).mean() for frame in item["context"]]
    assert gaps[0] > gaps[1] > gaps[2] > 0  # consecutive frames of the scene's world, oldest first
    lars = write_lars(generate_scenes(0, 2, SIZE, context=2), tmp_path / "l")
    assert LaRS(lars).names == ["0001_00002", "0002_00002"]
    lars_set = TrainingSet(open_dataset({"format": "lars", "root": str(lars)}, imu=False, context=2),
                           Preprocess(temporal(context=2), (32, 24)), Augment.from_config({"recipe": "pytorch"}), 0)
    assert lars_set[(0, 0, 1)]["context"].shape == (2, 3, 24, 32)
    refused = runner.invoke(app, ["synth", "--layout", "mods", "--out", str(tmp_path / "x"), "--context", "2"])
    assert refused.exit_code == 2 and "the mods layout is a sequence already" in refused.output
    assert not (tmp_path / "x").exists()


@pytest.mark.parametrize("recipe", ["pytorch", "paper"])
def test_context_frames_take_their_images_augmentation(recipe, sequence):
    image = read_image(sequence / "00007.jpg")
    labels = np.ones(image.shape[:2], np.uint8)  # water below, sky above: the elastic water has some to move
    labels[:10] = 2
    donor = lambda rng: read_image(sequence / f"{int(rng.integers(8)):05d}.jpg")  # noqa: E731
    augment = Augment.from_config({"recipe": recipe})
    others = tuple(read_image(sequence / f"{i:05d}.jpg") for i in (4, 5, 6))
    changed = 0
    for seed in range(40):
        same = augment(Sample(image, labels, None, (image, image)), np.random.default_rng(seed), donor)
        assert all(np.array_equal(frame, same.image) for frame in same.context), seed  # the same draws
        alone = augment(Sample(image, labels, None), np.random.default_rng(seed), donor)
        assert np.array_equal(alone.image, same.image) and np.array_equal(alone.labels, same.labels)
        moved = augment(Sample(image, labels, None, others), np.random.default_rng(seed), donor)
        for frame, out in zip(others, moved.context):
            again = augment(Sample(frame, labels, None), np.random.default_rng(seed), donor).image
            assert np.array_equal(out, again), seed  # each frame as its image would be
        changed += not np.array_equal(moved.image, image)
    assert changed > 20


def test_hflip_mirrors_every_context_frame():
    frames = tuple(np.random.default_rng(i).integers(0, 255, (6, 8, 3), dtype=np.uint8) for i in range(3))
    out = Augment([{"op": "hflip", "p": 1.0}])(Sample(frames[0], None, None, frames[1:]), np.random.default_rng(0))
    assert all(np.array_equal(o, f[:, ::-1]) for o, f in zip((out.image, *out.context), frames))


def test_the_training_set_hands_on_the_context_frames_as_a_tensor(sequence, tmp_path):
    root = mastr_from_sequence(sequence, tmp_path / "mastr")
    preprocess = Preprocess(temporal(), (32, 24))
    plain = TrainingSet(MaSTr1325(root, context=T), preprocess, None, 0)[1]
    assert plain["context"].shape == (T, 3, 24, 32) and plain["context"].dtype == torch.float32
    for got, i in zip(plain["context"], (4, 5, 6)):
        want = preprocess.normalise(preprocess.resize(read_image(sequence / f"{i:05d}.jpg")))
        assert torch.equal(got, torch.from_numpy(want))
    augmented = TrainingSet(MaSTr1325(root, context=T), preprocess, Augment.from_config({"recipe": "pytorch"}), 0)
    batch = torch.utils.data.default_collate([augmented[(0, 0, 0)], augmented[(0, 0, 1)]])
    assert batch["context"].shape == (2, T, 3, 24, 32) and batch["image"].shape == (2, 3, 24, 32)
    assert "context" not in TrainingSet(MaSTr1325(root), Preprocess(get_config("wasr_resnet18"), (32, 24)),
                                        None, 0)[0]


# ---- training WaSR-T: the recipe, the context through the LightningModule, a run on the CPU


@pytest.fixture
def one_thread():
    """One intra-op thread while a test trains: on a CPU shared with other jobs PyTorch's default
    (a thread a core) spins against them; a smoke step took 30-40 s so, 1 s with one thread."""
    threads = torch.get_num_threads()
    torch.set_num_threads(1)
    yield
    torch.set_num_threads(threads)


def test_the_wasrt_recipe_is_the_published_one():
    """lojzezust/WaSR-T train.py defaults and README command, wasr_t/train.py LitModel defaults."""
    config = load_config("wasrt_paper")
    published = {
        ("model", "name"): "wasrt_resnet101", ("model", "backbone_weights"): "coco",  # pretrained=True
        ("model", "backbone_grad_steps"): 2, ("data", "batch_size"): 2, ("trainer", "epochs"): 100,
        ("optim", "lr"): 1e-6, ("optim", "decoder_lr_mult"): 10, ("optim", "bias_lr_mult"): 20,
        ("optim", "alpha"): 0.9, ("optim", "momentum"): 0.9, ("optim", "weight_decay"): 1e-6,
        ("optim", "poly_power"): 0.9, ("optim", "schedule"): "epoch", ("loss", "separation_weight"): 0.01,
        ("loss", "gamma"): 2.0, ("loss", "normalization"): "all_pixels", ("loss", "l2"): 0.0,
        ("augment", "recipe"): "pytorch", ("trainer", "precision"): "32-true", ("trainer", "sync_batchnorm"): True,
        ("data", "samples_per_epoch"): None, ("data", "size"): None,
    }
    assert {key: getattr(getattr(config, key[0]), key[1]) for key in published} == published
    card = get_config("wasrt_resnet101")
    assert card.context == 5 and card.size == (512, 384)  # --hist-len 5, --size 512 384
    assert plan(config, 1324, 1).steps == 662 * 100 and plan(config, 1324, 4).steps == 165 * 100


@pytest.mark.parametrize("override, message", [
    ("model.backbone_grad_steps=0", "model.backbone_grad_steps: must be an integer >= 1 or null, got 0"),
    ("model.backbone_grad_steps=7", "model.backbone_grad_steps: 7 is more than wasrt_resnet101's frame and its "
                                    "5 context frames (6)"),
    ("model.name=wasr_resnet18", "model.backbone_grad_steps: wasr_resnet18 takes no context frames"),
])
def test_backbone_grad_steps_is_checked(override, message):
    with pytest.raises(InputError, match=re.escape(message)):
        load_config("wasrt_paper", [override])


@pytest.mark.parametrize("steps", [1, 2, 6])
def test_the_encoder_learns_from_the_frame_and_the_latest_context_frames_only(steps, sequence, tmp_path, one_thread):
    """--backbone-grad-steps N: gradients reach the encoder through the frame and its N - 1
    most recent context frames (wasr_t/wasr_t.py, forward_unrolled)."""
    root = mastr_from_sequence(sequence, tmp_path / "mastr")
    config = load_config("wasrt_cpu_smoke", [f"data.train.root={root}", "data.train.split=null", "data.val=null",
                                             f"model.backbone_grad_steps={steps}", f"output={tmp_path / 'run'}"])
    module = WaSRTraining(config)
    assert module.model.backbone_grad_steps == steps
    data = TrainingSet(MaSTr1325(root, context=5), Preprocess(module.model.config, (64, 48)), None, 0)
    batch = torch.utils.data.default_collate([data[0], data[1]])
    batch["context"].requires_grad_(True)
    module.train()
    _, parts = module._loss(batch)
    parts["loss"].backward()
    grad = batch["context"].grad
    grad = torch.zeros_like(batch["context"]) if grad is None else grad  # none of them reached
    reached = [bool(grad[:, i].abs().sum() > 0) for i in range(5)]  # oldest first
    assert reached == [i >= 5 - (steps - 1) for i in range(5)]


def test_wasrt_trains_on_synthetic_frames_with_context_on_the_cpu(tmp_path, one_thread):
    runner = CliRunner()
    data = tmp_path / "synth"
    made = runner.invoke(app, ["synth", "--layout", "mastr", "--out", str(data), "--frames", "12", "--size",
                               "128x96", "--context", "5"])
    assert made.exit_code == 0, made.output
    out = tmp_path / "run"
    result = runner.invoke(app, ["train", "--config", "wasrt_cpu_smoke", f"data.train.root={data}",
                                 f"data.val.root={data}", f"output={out}", "trainer.progress=false"])
    assert result.exit_code == 0, result.output
    with open(out / "logs" / "metrics.csv") as f:
        rows = list(csv.DictReader(f))
    history = [float(r["train/loss"]) for r in rows if r.get("train/loss")]
    assert len(history) == 10  # 10 training images (2 validate) in batches of 2, 2 epochs
    assert np.mean(history[-3:]) < np.mean(history[:3])
    assert any(r.get("val/iou_obstacle") for r in rows)
    assert (out / "checkpoints" / "last.ckpt").is_file() and (out / "best.safetensors").is_file()
    model = wasr.build_model("wasrt_mobilenet_v3", weights=out / "final.safetensors").eval()
    item = TrainingSet(MaSTr1325(data, "val", context=5), Preprocess(model.config, (64, 48)), None, 0)[0]
    with torch.inference_mode():
        logits = model(item["image"][None], context=item["context"][None])["logits"]
    assert logits.shape == (1, 3, 12, 16) and torch.isfinite(logits).all()


@pytest.mark.parametrize("name", ["wasrt_resnet101", "wasrt_mobilenet_v3"])
def test_wasrt_learning_rate_groups_are_the_published_ones(name):
    """wasr_t/train.py configure_optimizers: names starting with ``backbone`` at lr, other names
    holding ``weight`` at 10 lr, the rest at 20 lr; the temporal context module is decoder."""
    from wasr.training.module import parameter_groups

    model = wasr.build_model(name)
    ours = {group["name"]: {id(p) for p in group["params"]}
            for group in parameter_groups(model, 1e-6, 10, 20)}
    published = {"backbone": set(), "decoder_weights": set(), "decoder_biases": set()}
    for key, parameter in model.named_parameters():
        group = "backbone" if key.startswith("backbone") else "decoder_weights" if "weight" in key else "decoder_biases"
        published[group].add(id(parameter))
    assert ours == published
    assert any("tcm" in key or "temporal" in key for key, _ in model.named_parameters() if not key.startswith("backbone"))
