"""Synthetic training for real water (issue 29): the synthetic training set, the recipe, and the measure
of agreement with another model's masks of real frames."""

from __future__ import annotations

import json
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest
from typer.testing import CliRunner

from wasr.cli import app
from wasr.data.synthetic import IGNORE, generate_scenes
from wasr.data.synthetic.writers import write_mastr
from wasr.data.synthetic.dataset import IGNORE_INDEX, SyntheticScenes
from wasr.errors import InputError
from wasr.evaluation.agreement import TF_SAMPLES, agreement_sheet, mask_agreement
from wasr.imageio import write_image
from wasr.models import get_config
from wasr.palettes import PALETTES
from wasr.training.config import load_config
from wasr.training.data import open_dataset

ROOT = Path(__file__).resolve().parents[1]
COLOURS = np.array(PALETTES["modd2"], np.uint8)


class FixedDetector:
    """A detector whose masks are given: the arithmetic of the measure, checked by hand."""

    def __init__(self, masks: dict[int, np.ndarray]):
        self.config, self.masks = get_config("ewasr_resnet18"), masks

    def detect(self, image):
        class Found:
            labels = self.masks[int(image[0, 0, 0])]
        return Found()


def reference_folder(root: Path, frames: dict[str, tuple[np.ndarray, np.ndarray]]) -> Path:
    for name, (image, labels) in frames.items():
        write_image(root / "images" / f"{name}.png", image)
        write_image(root / "masks" / f"{name}.png", COLOURS[labels])
    return root


def test_the_measure_sums_intersections_and_unions_over_the_frames(tmp_path):
    truth_a = np.array([[2, 2, 2, 2], [0, 0, 1, 1], [1, 1, 1, 1]], np.uint8)
    truth_b = np.array([[2, 2, 2, 2], [2, 2, 1, 1], [1, 1, 1, 1]], np.uint8)
    ours_a = np.array([[2, 2, 2, 0], [0, 1, 1, 1], [1, 1, 1, 1]], np.uint8)  # obstacle: 1 of 3, water 6 of 7
    ours_b = np.array([[2, 2, 2, 2], [2, 2, 1, 1], [1, 1, 1, 1]], np.uint8)  # equal, no obstacle in either
    images = {n: np.full((3, 4, 3), n, np.uint8) for n in (10, 20)}
    folder = reference_folder(tmp_path, {"a": (images[10], truth_a), "b": (images[20], truth_b)})
    agreement = mask_agreement(FixedDetector({10: ours_a, 20: ours_b}), folder)
    assert agreement.iou == pytest.approx({"obstacle": 1 / 3, "water": 12 / 13, "sky": 9 / 10})
    assert agreement.miou == pytest.approx((1 / 3 + 12 / 13 + 9 / 10) / 3)
    assert [f.name for f in agreement.frames] == ["a", "b"]
    assert agreement.frames[1].iou == {"obstacle": None, "water": 1.0, "sky": 1.0}
    assert agreement.line() == "mIoU 0.719 over 2 frames (obstacle 0.333, water 0.923, sky 0.900)"
    sheet = agreement_sheet(agreement, width=8)
    assert sheet.shape == (3 * 6, 2 * 8, 3)  # a column per frame: frame, reference, ours
    assert (sheet[6:12, :8] == COLOURS[np.repeat(np.repeat(truth_a, 2, 0), 2, 1)]).all()


def test_a_frame_without_its_mask_or_with_a_mask_of_another_size_is_named(tmp_path):
    image = np.zeros((3, 4, 3), np.uint8)
    folder = reference_folder(tmp_path, {"a": (image, np.ones((3, 4), np.uint8))})
    write_image(folder / "images" / "b.png", image)
    with pytest.raises(InputError, match=r"masks/b\.png: missing; every frame in .*/images needs its mask there"):
        mask_agreement(FixedDetector({}), folder)
    write_image(folder / "masks" / "b.png", COLOURS[np.ones((6, 8), np.uint8)])
    with pytest.raises(InputError, match=r"masks/b\.png: the mask is 8x6 but its frame b\.png is 4x3"):
        mask_agreement(FixedDetector({0: np.ones((3, 4), np.uint8)}), folder)
    with pytest.raises(InputError, match="no frames"):
        mask_agreement(FixedDetector({}), tmp_path / "nothing")


def test_the_synthetic_format_reads_the_generator_s_frames_with_the_ignore_band_as_ignore():
    scenes = SyntheticScenes(5, 3, (96, 72), imu=True)
    assert len(scenes) == 5 and getattr(scenes, "generated")
    item, frame = scenes[2], next(generate_scenes(3, 1, (96, 72), start=2))
    assert item["image"].tobytes() == frame.image.tobytes() and item["name"] == frame.name
    assert (item["labels"] == np.where(frame.labels == IGNORE, IGNORE_INDEX, frame.labels)).all()
    assert (item["imu"] == frame.horizon).all()
    with pytest.raises(IndexError):
        scenes[5]
    config = load_config("synthetic", ["data.train.frames=7", "data.train.seed=3"])
    opened = open_dataset(config.data.train.to_dict(), imu=False, size=(96, 72))
    assert len(opened) == 7 and opened[2]["image"].tobytes() == frame.image.tobytes()
    with pytest.raises(InputError, match="unknown setting 'data.train.root' for format synthetic"):
        load_config("synthetic", ["data.train.root=x"])


def test_the_synthetic_recipe_trains_from_the_generator_alone(tmp_path):
    out = tmp_path / "run"
    settings = [f"output={out}", "data.size=[96,64]", "data.train.frames=6", "data.val.frames=2",
                "data.samples_per_epoch=null", "trainer.max_steps=2", "trainer.progress=false",
                "trainer.checkpoint_every_steps=0", "model.name=wasr_resnet18"]  # eWaSR's checkpoints: 0.7 GB each
    shown = CliRunner().invoke(app, ["train", "--config", "synthetic", *settings, "--print-config"])
    assert shown.exit_code == 0, shown.output
    assert "format: synthetic" in shown.output and "frames: 6" in shown.output
    assert "6 (one pass)" in shown.output
    result = CliRunner().invoke(app, ["train", "--config", "synthetic", *settings])
    assert result.exit_code == 0, result.output
    assert (out / "final.safetensors").is_file()
    metrics = (out / "logs" / "metrics.csv").read_text()
    assert "val/miou" in metrics  # validated on generated frames
    # the intended use: fine-tune the synthetic model on a small set of real frames (here files in MaSTr1325's layout)
    real = write_mastr(generate_scenes(5, 4, (96, 64)), tmp_path / "mine")
    tuned = tmp_path / "tuned"
    result = CliRunner().invoke(app, ["train", "--config", "synthetic", *settings, f"output={tuned}",
                                      f"model.weights={out / 'final.safetensors'}",
                                      f"data.train={{format: mastr, root: {real}, split: train}}", "data.val=null",
                                      "trainer.max_steps=1"])
    assert result.exit_code == 0, result.output
    assert (tuned / "final.safetensors").is_file()


@pytest.mark.skipif(not (ROOT / TF_SAMPLES).is_dir(), reason="../shared/samples is not beside the clone")
def test_the_benchmark_scores_the_real_frames_and_writes_its_record(tmp_path):
    out = tmp_path / "bench"
    done = subprocess.run([sys.executable, str(ROOT / "benchmarks" / "sim2real.py"), "--random-weights",
                           "--frames", str(ROOT / TF_SAMPLES), "--out", str(out), "data.size=[128,96]"],
                          capture_output=True, text=True, cwd=tmp_path)
    assert done.returncode == 0, done.stderr
    record = json.loads((out / "sim2real.json").read_text())
    assert record["size"] == [128, 96] and "steps" not in record and len(record["frames"]) == 5
    assert 0 <= record["miou"] < 0.5 and record["miou"] == pytest.approx(np.mean(list(record["iou"].values())))
    assert f"**{record['miou']:.3f}**" in done.stdout
    assert (out / "sim2real.png").stat().st_size > 10_000
    stale = out / "sim2real.json"  # a rerun that fails leaves no earlier record behind
    failed = subprocess.run([sys.executable, str(ROOT / "benchmarks" / "sim2real.py"), "--weights", str(tmp_path / "x"),
                             "--frames", str(ROOT / TF_SAMPLES), "--out", str(out)], capture_output=True, text=True)
    assert failed.returncode != 0 and not stale.exists() and not (out / "sim2real.png").exists()
    refused = subprocess.run([sys.executable, str(ROOT / "benchmarks" / "sim2real.py"), "--frames", str(tmp_path / "no"),
                              "--out", str(tmp_path / "none")], capture_output=True, text=True, cwd=tmp_path)
    assert refused.returncode != 0 and "no frames (.jpg, .png) to score" in refused.stderr
    assert not (tmp_path / "none").exists()  # refused before any training
