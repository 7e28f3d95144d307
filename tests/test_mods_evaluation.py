"""`wasr evaluate --protocol mods` on a synthetic MODS set: the toolkit's numbers and clear errors."""

import csv
import json
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from wasr.evaluation.mods import evaluate_frame
from wasr.evaluation.common import EvaluationError
from wasr.evaluation.mods_dataset import evaluate_mods
from wasr.imageio import ImageError, read_image, write_image

# The public MODS toolkit (bborja/mods_evaluation, modb_evaluation.py at 8f9148b, run with
# DATASET.IMG_WIDTH/HEIGHT 256/192 and this set's sequence mapping; a local copy patched only
# to print with NumPy 2) printed on make_mods_case(seed=0):
#   Water-edge 1 px (+87.8%, -12.2%), water-land detections 100.0%,
#   TPs 14 (5), FPs 19 (18), FNs 12 (5), F1 47.5% (30.3%)
# and wrote these per-frame water-edge errors (results_M.json, "we_rmse"):
TOOLKIT_EDGE_ERRORS = [3.647523, 3.919423, 3.606918, 1.860156, 1.07109, 1.892386] + [0.0] * 12


CASE = Path(__file__).parent / "data" / "toolkit_cases"


@pytest.fixture(scope="module")
def case():
    """make_mods_case(seed=0) as committed (tests/data/toolkit_cases/README.md)."""
    return CASE / "mods", CASE / "mods_predictions"


def test_numbers_equal_the_mods_toolkit(case):
    summary, frames = evaluate_mods(*case, palette="mods")
    assert summary["frames"] == 18
    edge = summary["water_edge"]
    assert edge["error_px"] == 1 and edge["robustness"] == 1.0
    assert round(100 * edge["overshoot"], 1) == 87.8 and round(100 * edge["undershoot"], 1) == 12.2
    o, d = summary["obstacles"]["overall"], summary["obstacles"]["danger_zone"]
    assert (o["tp"], o["fp"], o["fn"], round(100 * o["f1"], 1)) == (14, 19, 12, 47.5)
    assert (d["tp"], d["fp"], d["fn"], round(100 * d["f1"], 1)) == (5, 18, 5, 30.3)
    # the toolkit records 0 for a frame without an annotated edge; here it is None (nothing to score)
    assert [0.0 if f.edge_error is None else round(f.edge_error, 6) for f in frames] == TOOLKIT_EDGE_ERRORS
    assert [f.edge_error is None for f in frames] == [f.edge_hits + f.edge_misses == 0 for f in frames]
    assert sum(f.edge_error is None for f in frames) == 12


def test_parallel_workers_and_label_pngs_give_the_same_numbers(case, tmp_path):
    dataset, predictions = case
    serial, _ = evaluate_mods(dataset, predictions)  # palette detected from the colours
    parallel, _ = evaluate_mods(dataset, predictions, workers=2)
    assert parallel["obstacles"] == serial["obstacles"] and parallel["water_edge"] == serial["water_edge"]
    colours = np.array([[0, 0, 0], [255, 0, 0], [0, 255, 0]])
    for path in predictions.rglob("*.png"):
        rgb = read_image(path)
        labels = np.argmax(np.all(rgb[:, :, None, :] == colours[None, None], axis=3), axis=2).astype(np.uint8)
        write_image(tmp_path / path.relative_to(predictions), labels)
    as_labels, _ = evaluate_mods(dataset, tmp_path)
    assert as_labels["obstacles"] == serial["obstacles"]


def test_cli_writes_summary_csv_and_table(case, tmp_path):
    dataset, predictions = case
    out = tmp_path / "out"
    result = subprocess.run([sys.executable, "-m", "wasr", "evaluate", "--protocol", "mods", "--dataset", str(dataset),
                             "--predictions", str(predictions), "--out", str(out)], capture_output=True, text=True)
    assert result.returncode == 0, result.stderr
    summary = json.loads((out / "summary.json").read_text())
    assert summary["protocol"] == "mods" and summary["frames"] == 18
    assert set(summary["water_edge"]) >= {"error_px", "robustness", "overshoot", "undershoot"}
    assert set(summary["obstacles"]["danger_zone"]) == {"tp", "fp", "fn", "f1"} and 0 <= summary["obstacles"]["overall"]["f1"] <= 1
    rows = list(csv.DictReader((out / "frames.csv").open()))
    assert len(rows) == 18 and {"sequence", "name", "tp", "fp", "fn", "edge_error"} <= set(rows[0])
    assert len(list(csv.DictReader((out / "sequences.csv").open()))) == 3
    assert "47.5%" in result.stdout and "danger zone" in result.stdout


def test_missing_predictions_are_counted_then_skipped_when_asked(case, tmp_path):
    import shutil

    dataset, predictions = case
    partial = tmp_path / "partial"
    shutil.copytree(predictions, partial)
    removed = sorted(partial.rglob("*.png"))[:4]
    for path in removed:
        path.unlink()
    with pytest.raises(EvaluationError, match=r"4 of 18 prediction files are missing, e.g.\n  .*00000000L.png"):
        evaluate_mods(dataset, partial)
    summary, _ = evaluate_mods(dataset, partial, missing="skip")
    assert summary["frames"] == 14 and summary["missing_predictions"] == 4


def test_bad_inputs_are_named(case, tmp_path):
    dataset, predictions = case
    one = next(predictions.rglob("*.png"))
    bad = tmp_path / "preds"
    for path in predictions.rglob("*.png"):
        target = bad / path.relative_to(predictions)
        write_image(target, np.full((192, 256, 3), 77, np.uint8) if path == one else read_image(path))
    with pytest.raises(Exception, match="match no known palette"):
        evaluate_mods(dataset, bad)
    write_image(bad / one.relative_to(predictions), np.zeros((100, 100), np.uint8))
    with pytest.raises(EvaluationError, match=r"the mask is 100x100 but the frame is 256x192"):
        evaluate_mods(dataset, bad)
    broken = tmp_path / "broken"
    broken.mkdir()
    (broken / "mods.json").write_text("{not json")
    with pytest.raises(EvaluationError, match="mods.json: not a MODS annotation file"):
        evaluate_mods(broken, predictions)
    (broken / "mods.json").write_text('{"dataset": {"sequences": []}}')
    with pytest.raises(EvaluationError, match="lists no sequences"):
        evaluate_mods(broken, predictions)
    with pytest.raises(EvaluationError, match="not a MODS folder"):
        evaluate_mods(tmp_path / "nowhere", predictions)


def test_a_set_in_two_palettes_names_the_odd_file(case, tmp_path):
    from wasr.evaluation.predictions import PALETTES

    dataset, predictions = case
    files = sorted(predictions.rglob("*.png"))
    mods, lars = (np.array(PALETTES[name], np.uint8) for name in ("mods", "lars"))
    for path in files:
        rgb = read_image(path)
        if path == files[-1]:  # the same labels in the LaRS colours
            labels = np.argmax(np.all(rgb[:, :, None, :] == mods[None, None], axis=3), axis=2)
            rgb = lars[labels]
        write_image(tmp_path / path.relative_to(predictions), rgb)
    first = sorted((tmp_path / files[0].parent.name).glob("*.png"))[0]
    with pytest.raises(ImageError, match=rf"{files[-1].name}: its colours are the lars palette, but the set's "
                                              rf"are mods \(detected from {first}\)"):
        evaluate_mods(dataset, tmp_path)


W, H = 120, 90
K = np.array([[120.0, 0, 60], [0, 120.0, 36], [0, 0, 1]])
HORIZON = (np.arange(H)[:, None] >= 36).repeat(W, 1).astype(np.uint8)

boxes = st.lists(st.tuples(st.integers(0, W - 12), st.integers(45, H - 12), st.integers(2, 12), st.integers(2, 12)),
                 max_size=5)


@settings(max_examples=40, deadline=None)
@given(st.integers(0, 2**31 - 1), boxes, st.integers(38, 60))
def test_random_masks_never_crash_and_account_for_every_obstacle(seed, gt_boxes, edge_row):
    rng = np.random.default_rng(seed)
    prediction = rng.choice([0, 1, 2], size=(H, W), p=[0.2, 0.6, 0.2]).astype(np.uint8)
    gt = {"obstacles": [{"id": i, "bbox": [x, y, w, h], "area": w * h, "type": "other"}
                        for i, (x, y, w, h) in enumerate(gt_boxes)],
          "water_edges": [{"x_axis": [1, 40], "y_axis": [edge_row, edge_row]}]}
    r = evaluate_frame(prediction, gt, None, HORIZON, 0.0, 0.0, K, None, True)
    valid = sum(w * h >= 25 for _, _, w, h in gt_boxes)
    assert r.tp + r.fn == valid and r.fp >= 0 and r.edge_error >= 0


@settings(max_examples=40, deadline=None)
@given(st.lists(st.tuples(st.integers(0, 10), st.integers(0, 3)), min_size=1, max_size=4), st.integers(40, 55))
def test_a_perfect_prediction_scores_f1_one_and_no_edge_error(cells, edge_row):
    prediction = np.ones((H, W), np.uint8)
    prediction[:36] = 2
    prediction[:edge_row + 1, :50] = 0  # land down to the annotated last land row
    obstacles = []
    for i, (cx, cy) in enumerate(set(cells)):
        x, y = 55 + cx * 6, 62 + cy * 7  # 5x5 boxes on a grid, apart from each other
        prediction[y:y + 5, x:x + 5] = 0
        obstacles.append({"id": i, "bbox": [x, y, 5, 5], "area": 25, "type": "other"})
    gt = {"obstacles": obstacles, "water_edges": [{"x_axis": [1, 50], "y_axis": [edge_row + 1, edge_row + 1]}]}
    r = evaluate_frame(prediction, gt, None, HORIZON, 0.0, 0.0, K, None, True, edge_reference="corrected")
    assert (r.tp, r.fp, r.fn) == (len(obstacles), 0, 0)
    assert r.edge_error == 0 and r.edge_misses == 0


def test_the_fixture_generator_still_makes_a_scoreable_set(tmp_path):
    from mods_cases import make_mods_case

    summary, _ = evaluate_mods(*make_mods_case(tmp_path, sequences=1, frames=2))
    assert summary["frames"] == 2 and summary["water_edge"]["error_px"] >= 0
