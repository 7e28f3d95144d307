"""The LaRS semantic protocol on a synthetic LaRS split: the evaluator's numbers and clear errors."""

import json
import shutil
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

from wasr.evaluation.common import EvaluationError
from wasr import LarsOptions, evaluate
from wasr.evaluation.lars import evaluate_frame

# The public LaRS evaluator (lojzezust/lars_evaluator, evaluate.py at 204edd4, semantic mode,
# default v1.0.0 settings) on make_lars_case(seed=1) printed:
TOOLKIT = {"IoU_obstacle": 80.64855413951837, "IoU_water": 93.17341839856982, "IoU_sky": 99.75418500036872,
           "mIoU": 91.19205251281896, "WE_acc": 87.56567425569177, "TP": 12, "FN": 3, "FP": 90,
           "F1": 20.51282051282051, "Q": 18.70606205391158}


CASE = Path(__file__).parent / "data" / "toolkit_cases"


@pytest.fixture(scope="module")
def case():
    """make_lars_case(seed=1) as committed (tests/data/toolkit_cases/README.md)."""
    return CASE / "lars", CASE / "lars_predictions"


def test_numbers_equal_the_lars_evaluator(case):
    result = evaluate("lars", *case)
    scores, frames = result.summary.scores, result.frames
    seg, obstacles = scores.segmentation, scores.obstacles
    assert 100 * seg.iou["obstacle"] == pytest.approx(TOOLKIT["IoU_obstacle"], abs=1e-9)
    assert 100 * seg.iou["water"] == pytest.approx(TOOLKIT["IoU_water"], abs=1e-9)
    assert 100 * seg.iou["sky"] == pytest.approx(TOOLKIT["IoU_sky"], abs=1e-9)
    assert 100 * seg.miou == pytest.approx(TOOLKIT["mIoU"], abs=1e-9)
    assert 100 * scores.water_edge.accuracy == pytest.approx(TOOLKIT["WE_acc"], abs=1e-9)
    assert (obstacles.tp, obstacles.fn, obstacles.fp) == (TOOLKIT["TP"], TOOLKIT["FN"], TOOLKIT["FP"])
    assert 100 * obstacles.f1 == pytest.approx(TOOLKIT["F1"], abs=1e-9)
    assert 100 * seg.q == pytest.approx(TOOLKIT["Q"], abs=1e-9)  # mIoU x F1 / 100, in percent
    assert len(frames) == 8


def test_a_perfect_prediction_scores_full_marks(case, tmp_path):
    from wasr.imageio import read_mask, write_image

    split, _ = case
    for name in (split / "image_list.txt").read_text().split():
        labels = read_mask(split / "semantic_masks" / f"{name}.png")
        write_image(tmp_path / f"{name}.png", np.where(labels == 255, 0, labels).astype(np.uint8))
    scores = evaluate("lars", split, tmp_path).summary.scores
    assert scores.segmentation.miou == 1.0 and scores.water_edge.accuracy == 1.0
    assert scores.obstacles.fn == 0 and scores.obstacles.fp == 0


def test_cli_lars_summary(case, tmp_path):
    split, predictions = case
    result = subprocess.run([sys.executable, "-m", "wasr", "evaluate", "--protocol", "lars", "--dataset", str(split),
                             "--predictions", str(predictions), "--out", str(tmp_path)], capture_output=True, text=True)
    assert result.returncode == 0, result.stderr
    summary = json.loads((tmp_path / "summary.json").read_text())
    assert summary["protocol"] == "lars" and set(summary["segmentation"]) == {"miou", "iou", "q"}
    assert "mIoU" in result.stdout and "91.2" in result.stdout


def test_missing_and_broken_inputs(case, tmp_path):
    split, predictions = case
    partial = tmp_path / "p"
    shutil.copytree(predictions, partial)
    (partial / "0003.png").unlink()
    with pytest.raises(EvaluationError, match=r"1 of 8 prediction files are missing, e.g.\n  .*0003.png"):
        evaluate("lars", split, partial)
    assert evaluate("lars", split, partial, LarsOptions(missing="skip")).summary.scores.frames == 7
    broken = tmp_path / "split"
    shutil.copytree(split, broken)
    (broken / "panoptic_annotations.json").write_text("[]")
    with pytest.raises(EvaluationError, match="not a LaRS panoptic annotation file"):
        evaluate("lars", broken, predictions)
    with pytest.raises(EvaluationError, match="not a LaRS split folder"):
        evaluate("lars", tmp_path / "none", predictions)


def test_unknown_colours_count_as_wrong():
    semantic = np.ones((40, 60), np.uint8)
    semantic[:15] = 2
    panoptic = np.zeros((40, 60, 3), np.uint8)
    panoptic[..., 0] = np.where(semantic == 1, 3, 5)
    prediction = semantic.copy()
    prediction[30:, :] = 255  # not a class
    frame = evaluate_frame(prediction, semantic, panoptic, [])
    assert frame.intersection[1] == 15 * 60 and frame.union[1] == 25 * 60


def test_the_fixture_generator_still_makes_a_scoreable_split(tmp_path):
    from lars_cases import make_lars_case

    scores = evaluate("lars", *make_lars_case(tmp_path, frames=2)).summary.scores
    assert scores.frames == 2 and 0 < scores.segmentation.miou <= 1


def test_parallel_workers_give_the_same_numbers(case):
    serial = evaluate("lars", *case).summary
    parallel = evaluate("lars", *case, LarsOptions(workers=2)).summary
    assert parallel == serial
