"""Training pieces: config, augmentation, data validation, resumable order, optimizer groups."""

import numpy as np
import pytest
import torch

from wasr.data.datasets import IGNORE_INDEX, DatasetError, MaSTr1325
from wasr.data.synthetic import generate_scenes
from wasr.data.synthetic.writers import write_mastr
from wasr.imageio import write_image
from wasr.training.augment import Augment, Sample, elastic_water, hflip, rotate, shift_scale_rotate
from wasr.models import CheckpointError
from wasr.training.checkpointing import AtomicCheckpointIO, changed_settings
from wasr.training.config import load_config, parse_override
from wasr.models import Preprocess, get_config
from wasr.training.data import ResumableSampler, TrainingSet, checked
from wasr.training.history import MetricsHistory
from planted import plant
from wasr.training.module import model_name, parameter_groups


@pytest.fixture(scope="module")
def sample():
    frame = next(generate_scenes(2, 1, (128, 96), facing="coast", obstacles=True))
    labels = frame.labels.copy()
    labels[labels == 4] = IGNORE_INDEX
    return Sample(frame.image, labels, frame.horizon)


def test_config_overrides_and_unknown_settings(tmp_path):
    path = tmp_path / "c.yaml"
    path.write_text("model: {name: wasr_resnet18, backbone_weights: imagenet}\noptim: {lr: 1.0e-5}\n")
    config = load_config(path, ["trainer.epochs=3", "optim.lr=2e-4", "data.train.root=x"])
    assert config.model.name == "wasr_resnet18" and config.trainer.epochs == 3
    assert config.optim.lr == 2e-4 and config.model.backbone_weights == "imagenet"
    assert parse_override("trainer.devices=[0, 1]") == {"trainer": {"devices": [0, 1]}}
    with pytest.raises(ValueError, match="unknown setting 'optim.lrr'"):
        load_config(path, ["optim.lrr=1"])
    path.write_text("optimizer: {lr: 1}\n")
    with pytest.raises(ValueError, match="c.yaml: unknown setting 'optimizer'"):
        load_config(path)
    with pytest.raises(ValueError, match="dotted.name=value"):
        parse_override("epochs")


def test_ablation_switches_pick_the_variant():
    config = load_config(None, ["model.name=wasr_resnet50_imu", "model.imu=false", "model.backbone_weights=null"])
    assert model_name(config) == "wasr_resnet50"  # WaSR_NOIMU
    assert model_name(load_config(None, ["model.name=wasr_resnet18", "model.imu=true",
                                                 "model.backbone_weights=null"])) == "wasr_resnet18_imu"


def test_geometric_augmentation_moves_image_labels_and_horizon_together(sample):
    flipped = hflip(sample, None)
    assert np.array_equal(flipped.labels, sample.labels[:, ::-1]) and np.array_equal(flipped.imu, sample.imu[:, ::-1])
    turned = rotate(sample, np.random.default_rng(0), angles=[15])
    assert (turned.labels[0, 0] == IGNORE_INDEX) and set(np.unique(turned.imu)) <= {0, 1}
    assert set(np.unique(turned.labels)) <= {0, 1, 2, IGNORE_INDEX}
    # the water is still below the horizon after the same warp
    water = turned.labels == 1
    assert turned.imu[water].mean() > 0.95
    moved = shift_scale_rotate(sample, np.random.default_rng(1))
    assert moved.image.shape == sample.image.shape and (moved.labels == IGNORE_INDEX).any()


def test_elastic_deformation_touches_only_the_water(sample):
    out = elastic_water(sample, np.random.default_rng(3), alpha=0.05)
    changed = np.any(out.image != sample.image, axis=2)
    assert changed.any() and not changed[sample.labels != 1].any()
    assert np.array_equal(out.labels, sample.labels)


def test_augmentation_is_a_function_of_its_generator(sample):
    for recipe in ("paper", "pytorch"):
        augment = Augment.from_config({"recipe": recipe})
        donor = lambda rng: sample.image[::-1].copy()  # noqa: E731
        a = augment(sample, np.random.default_rng([5, 1, 7]), donor)
        b = augment(sample, np.random.default_rng([5, 1, 7]), donor)
        assert np.array_equal(a.image, b.image) and np.array_equal(a.labels, b.labels)
    with pytest.raises(ValueError, match="unknown augmentation 'blur'"):
        Augment([{"op": "blur"}])
    with pytest.raises(ValueError, match="unknown augmentation recipe"):
        Augment.from_config({"recipe": "heavy"})


def test_training_set_gives_normalised_tensors_at_the_working_size(tmp_path):
    root = write_mastr(generate_scenes(1, 3, (160, 120)), tmp_path / "m")
    data = TrainingSet(MaSTr1325(root, imu=True), Preprocess(get_config("wasr_resnet18_imu"), (128, 96)), None, 0)
    item = data[(0, 0, 1)]
    assert item["image"].shape == (3, 96, 128) and item["image"].dtype == torch.float32
    assert item["labels"].shape == (96, 128) and item["labels"].dtype == torch.int64
    assert item["imu"].shape == (96, 128) and abs(float(item["image"].mean())) < 3


def test_a_broken_set_is_reported_whole_and_can_be_skipped(tmp_path):
    root = write_mastr(generate_scenes(1, 4, (64, 48)), tmp_path / "m")
    write_image(root / "masks" / "0002m.png", np.full((48, 64), 9, np.uint8))
    (root / "masks" / "0003m.png").write_bytes(b"not a png")
    dataset = MaSTr1325(root)
    with pytest.raises(DatasetError, match=r"(?s)training set has 2 bad item\(s\) of 4.*0002m.png: labels 9.*"
                                           r"0003m.png: not a readable image.*data.skip_bad=true"):
        checked(dataset, False, "training")
    kept = checked(dataset, True, "training")
    assert len(kept) == 2


def test_resumable_sampler_order_skip_and_ranks():
    sampler = ResumableSampler(10, seed=3)
    sampler.set_epoch(2)
    full = list(sampler)
    assert len(full) == 10 and {(e, r) for e, r, _ in full} == {(2, 0)} and sorted(i for *_, i in full) == list(range(10))
    sampler.skip = 4
    assert list(sampler) == full[4:]
    sampler.set_epoch(3)
    assert sampler.skip == 0 and list(sampler) != full
    ranks = [list(ResumableSampler(10, 3, rank=r, world=2)) for r in (0, 1)]
    assert len(ranks[0]) == len(ranks[1]) == 5 and not {i for *_, i in ranks[0]} & {i for *_, i in ranks[1]}


def test_parameter_groups_follow_the_published_recipe():
    from wasr import build_model

    model = build_model("wasr_resnet18_imu")
    groups = parameter_groups(model, 1e-6, 10, 20)
    assert [g["lr"] for g in groups] == pytest.approx([1e-6, 1e-5, 2e-5])
    named = {id(p): n for n, p in model.named_parameters()}
    assert all(named[id(p)].startswith("backbone.") for p in groups[0]["params"])
    assert all(named[id(p)].endswith(".bias") and not named[id(p)].startswith("backbone.") for p in groups[2]["params"])
    assert sum(len(g["params"]) for g in groups) == len(list(model.parameters()))
    bn_gamma = "decoder.ffm.bn1.weight"
    assert any(named[id(p)] == bn_gamma for p in groups[1]["params"])


def test_an_impossible_download_names_the_option(monkeypatch, tmp_path):
    import urllib.error

    import torch.hub
    from wasr import build_model

    monkeypatch.setenv("TORCH_HOME", str(tmp_path))

    def offline(*args, **kwargs):
        raise urllib.error.URLError("no route to host")

    monkeypatch.setattr(torch.hub, "download_url_to_file", offline)
    with pytest.raises(ConnectionError, match=r"could not download torchvision's ImageNet weights for resnet18.*"
                                              r"model.backbone_weights"):
        build_model("wasr_resnet18", backbone_weights="imagenet")


def test_published_dataset_yaml_and_plain_folders_load(tmp_path):
    from wasr.data.datasets import ImageFolder
    from wasr.training.data import open_dataset

    root = write_mastr(generate_scenes(6, 5, (64, 48)), tmp_path / "mastr")
    config_file = tmp_path / "mastr1325_val.yaml"  # paths relative to the YAML, as the published recipe has them
    config_file.write_text("image_dir: mastr/images\nmask_dir: mastr/masks\nimu_dir: mastr/imus\n"
                           "image_list: mastr/val_images.txt\n")
    data = MaSTr1325(config_file, imu=True)
    assert data.names == ["0005"] and data[0]["imu"].shape == (48, 64)
    folder = ImageFolder(root / "images", root / "masks", root / "imus")
    assert len(folder) == 5 and folder[2]["labels"].shape == (48, 64)
    entry = {"format": "folder", "image_dir": str(root / "images"), "mask_dir": str(root / "masks")}
    assert len(open_dataset(entry, imu=False)) == 5
    (root / "masks" / "0003m.png").unlink()
    with pytest.raises(FileNotFoundError, match=r"0003.jpg: no label mask \(looked for .*0003m.png and .*0003.png\)"):
        folder[2]
    with pytest.raises(DatasetError, match="data format 'coco'"):
        open_dataset({"format": "coco"}, imu=False)


def test_nothing_to_train_on_is_an_error_even_with_skip_bad(tmp_path):
    empty = tmp_path / "empty"
    (empty / "images").mkdir(parents=True)
    (empty / "masks").mkdir()
    with pytest.raises(DatasetError, match=rf"the training set \({empty}\) has no items"):
        checked(MaSTr1325(empty), True, "training")
    root = write_mastr(generate_scenes(1, 2, (64, 48)), tmp_path / "m")
    for mask in (root / "masks").glob("*.png"):
        mask.write_bytes(b"not a png")
    with pytest.raises(DatasetError, match=rf"(?s)the validation set \({root}\): all its 2 item\(s\) are bad, so "
                                           r"data.skip_bad=true leaves none:.*0001m.png: not a readable image"):
        checked(MaSTr1325(root), True, "validation")


def test_metrics_history_keeps_the_rows_before_the_resumed_step(tmp_path):
    logs = tmp_path / "logs"
    logs.mkdir()
    earlier = "epoch,step,train/loss\n" + "".join(f"0,{s},{s / 10}\n" for s in range(6)) + "0,6,0.6"  # cut by a kill
    (logs / "metrics.csv").write_text(earlier)
    history = MetricsHistory(logs, resumed_at=4)
    history.log_metrics({"train/loss": torch.tensor(9.0), "epoch": 0}, step=4)
    history.log_metrics({"val/miou": 0.5, "epoch": 0}, step=4)  # a new column widens the header
    history.log_metrics({"train/loss": 8.0, "epoch": 1}, step=5)
    history.log_hyperparams({"config": {"seed": 0}})
    assert (logs / "metrics.csv").read_text() == ("epoch,step,train/loss,val/miou\n0,0,0.0,\n0,1,0.1,\n0,2,0.2,\n"
                                                  "0,3,0.3,\n0,4,9.0,\n0,4,,0.5\n1,5,8.0,\n")
    assert (logs / "hparams.yaml").read_text() == "config:\n  seed: 0\n"
    MetricsHistory(logs).log_metrics({"train/loss": 1.0, "epoch": 0}, step=0)  # a new run starts anew
    assert (logs / "metrics.csv").read_text() == "epoch,step,train/loss\n0,0,1.0\n"


def test_lightning_loads_checkpoints_as_tensors_only_whatever_it_asks(tmp_path):
    io = AtomicCheckpointIO()
    state = {"global_step": 3, "state_dict": {"w": torch.arange(4.0)}, "loops": {"fit_loop": {"epoch": 1}}}
    io.save_checkpoint(state, tmp_path / "last.ckpt")
    assert sorted(p.name for p in tmp_path.iterdir()) == ["last.ckpt"]  # no temporary left
    loaded = io.load_checkpoint(tmp_path / "last.ckpt", weights_only=False)  # what Lightning 2.5 asks for
    assert loaded["global_step"] == 3 and torch.equal(loaded["state_dict"]["w"], torch.arange(4.0))
    marker = tmp_path / "was_run"
    plant(tmp_path / "planted.ckpt", marker, global_step=3)
    with pytest.raises(CheckpointError, match=r"planted\.ckpt: refused to load: the file holds Python objects "
                                              r"besides tensors \(io\.open\)"):
        io.load_checkpoint(tmp_path / "planted.ckpt", weights_only=False)
    assert not marker.exists()


def test_a_resume_may_change_only_how_long_and_where_it_runs():
    saved = load_config(None, ["data.train.root=/data/a", "optim.lr=1e-4", "trainer.epochs=5",
                               "model.backbone_weights=null"])
    again = load_config(None, ["data.train.root=/data/a", "optim.lr=1e-4", "trainer.epochs=9", "data.workers=8",
                               "trainer.devices=2", "model.backbone_weights=null", "output=/elsewhere"])
    assert changed_settings(saved.to_dict(), again.to_dict()) == []
    other = load_config(None, ["data.train.root=/data/b", "optim.lr=1e-5", "trainer.epochs=5", "data.batch_size=6",
                               "model.backbone_weights=null"])
    assert changed_settings(saved.to_dict(), other.to_dict()) == [
        "data.train.root: '/data/a' then, '/data/b' now", "data.batch_size: 3 then, 6 now",
        "optim.lr: 0.0001 then, 1e-05 now"]
    dropped = load_config(None, ["data.train.root=/data/a", "optim.lr=1e-4", "trainer.epochs=5", "data.val=null",
                                 "model.backbone_weights=null"])
    assert changed_settings(saved.to_dict(), dropped.to_dict()) == [
        "data.val: {'format': 'mastr', 'root': None, 'split': 'val'} then, None now"]
