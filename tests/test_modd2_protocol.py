"""The MODD2 protocol on hand-built frames, one rule at a time (PROTOCOLS.md, MODD2)."""

import json
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st
from scipy.io import savemat

from wasr.evaluation.common import EvaluationError
from wasr.evaluation.modd2 import SEQUENCES, detect, evaluate_frame, evaluate_modd2, summarise
from wasr.imageio import write_image

SX, SY = 1278 / 512, 958 / 384


def sea(horizon=150):
    p = np.ones((384, 512), np.uint8)
    p[:horizon] = 2
    return p


def edge_at(row, land=None):
    """A sea edge at 1278x958 along prediction row ``row`` (MATLAB 1-based x, y)."""
    xs = np.linspace(1, 1278, 30)
    return np.stack([xs, np.full_like(xs, row * SY)], 1)


def box(x, y, w, h):
    """A prediction-pixel box as a full-size obstacle annotation [x, y, w, h]."""
    return [x * SX, y * SY, w * SX, h * SY]


def test_a_detected_buoy_is_a_true_positive():
    p = sea()
    p[240:252, 300:310] = 0
    r = evaluate_frame(p, edge_at(150), [box(300, 240, 10, 12)])
    assert (r.tp, r.fp, r.fn) == (1, 0, 0) and r.rmse * 958 < 3


def test_a_blob_far_from_any_obstacle_is_a_false_positive_and_a_missed_one_a_false_negative():
    p = sea()
    p[300:310, 100:112] = 0
    r = evaluate_frame(p, edge_at(150), [box(400, 240, 10, 12)])
    assert (r.tp, r.fp, r.fn) == (0, 1, 1)


def test_two_detections_of_one_obstacle_are_one_true_positive():
    p = sea()
    p[240:252, 300:314] = 0
    p[240:252, 326:340] = 0  # too far apart to merge; each overlaps the GT box with IoU 0.35
    r = evaluate_frame(p, edge_at(150), [box(300, 240, 40, 12)])
    assert (r.tp, r.fp, r.fn) == (1, 0, 0)


def test_an_obstacle_attached_to_the_shore_counts_through_the_dent():
    p = sea()
    p[:160, :200] = 0  # land
    p[160:185, 150:170] = 0  # a boat touching the land: no detection, but the water is dented
    edge = np.stack([np.linspace(1, 1278, 30), np.where(np.linspace(1, 1278, 30) < 200 * SX, 160 * SY, 150 * SY)], 1)
    r = evaluate_frame(p, edge, [box(150, 162, 20, 22)])
    assert (r.tp, r.fn) == (1, 0)


def test_detections_on_large_obstacles_or_above_the_edge_are_ignored():
    p = sea()
    p[120:200, 250:290] = 0  # a ship straddling the edge: a large obstacle, not scored
    r = evaluate_frame(p, edge_at(150), [box(250, 120, 40, 80)])
    assert (r.tp, r.fp, r.fn) == (0, 0, 0)


def test_tiny_obstacles_are_removed_with_the_detections_on_them():
    p = sea()
    p[250:252, 300:302] = 0
    r = evaluate_frame(p, edge_at(150), [[300 * SX, 250 * SY, 3, 3]])  # 9 px^2 at full size
    assert (r.tp, r.fp, r.fn) == (0, 0, 0)


def test_boat_parts_are_water():
    p = sea()
    p[360:, 200:300] = 0  # the bow in view
    boat = np.zeros((958, 1278), np.uint8)
    boat[int(355 * SY):, int(195 * SX):int(305 * SX)] = 1
    assert evaluate_frame(p, edge_at(150), []).fp == 1
    assert evaluate_frame(p, edge_at(150), [], boat_mask=boat).fp == 0


def test_sky_holes_follow_the_toolkit_unless_corrected():
    p = sea(100)
    p[330:, 200:260] = 2  # sky predicted in the water, touching only the bottom border
    water, _ = detect(p)
    assert water[350, 230]  # the toolkit's fills turn that sky into water
    water, _ = detect(p, sky_holes="enclosed")
    assert not water[350, 230]


def test_edge_error_and_summary():
    p = sea(150)
    near = evaluate_frame(p, edge_at(150), [])
    off = evaluate_frame(sea(160), edge_at(150), [])
    assert near.rmse * 958 < 3 and off.rmse * 958 == pytest.approx(10 * SY, abs=3)
    s = summarise([near, off])
    assert s["water_edge"]["error_px"] == pytest.approx((near.rmse + off.rmse) / 2 * 958)
    assert s["water_edge"]["std_px"] == pytest.approx(np.std([near.rmse, off.rmse], ddof=1) * 958)
    assert s["obstacles"]["overall"]["f1"] is None  # nothing to find, nothing found: undefined, not perfect


@settings(max_examples=30, deadline=None)
@given(st.integers(0, 2**31 - 1), st.lists(st.tuples(st.integers(0, 480), st.integers(160, 360), st.integers(3, 25),
                                                      st.integers(3, 20)), max_size=4))
def test_random_predictions_never_crash(seed, boxes):
    rng = np.random.default_rng(seed)
    p = rng.choice([0, 1, 2], size=(96, 128), p=[0.1, 0.7, 0.2]).astype(np.uint8)
    r = evaluate_frame(p, edge_at(150), [box(*b) for b in boxes])
    assert r.tp >= 0 and r.fp >= 0 and r.fn >= 0 and r.tp + r.fn <= len(boxes) and np.isfinite(r.rmse)


def make_dataset(root):
    sequence = SEQUENCES[0]
    truth = root / "annotationsV2" / sequence / "ground_truth"
    truth.mkdir(parents=True)
    for frame in (4501, 4502):
        savemat(truth / f"{frame:08d}L.mat", {"annotations": {"sea_edge": edge_at(150),
                                                               "obstacles": np.array([box(300, 240, 10, 12)])}})
        p = sea()
        p[240:252, 300:310] = 0
        colours = np.array([[0, 0, 0], [255, 0, 0], [0, 255, 0]], np.uint8)
        write_image(root / "predictions" / "seq01" / "M" / f"{frame:08d}L_pred.png", colours[p])
    return root


def test_dataset_and_cli(tmp_path):
    root = make_dataset(tmp_path)
    summary, frames = evaluate_modd2(root, root / "predictions", method="M")
    assert summary["frames"] == 2 and summary["obstacles"]["overall"]["tp"] == 2
    out = tmp_path / "out"
    result = subprocess.run([sys.executable, "-m", "wasr", "evaluate", "--protocol", "modd2", "--dataset", str(root),
                             "--predictions", str(root / "predictions"), "--method", "M", "--out", str(out)],
                            capture_output=True, text=True)
    assert result.returncode == 0, result.stderr
    saved = json.loads((out / "summary.json").read_text())
    assert set(saved["water_edge"]) == {"error_px", "std_px"} and "mu_edg" in result.stdout
    (root / "predictions" / "seq01" / "M" / "00004502L_pred.png").unlink()
    with pytest.raises(EvaluationError, match="1 of 2 prediction files are missing"):
        evaluate_modd2(root, root / "predictions", method="M")
    (root / "annotationsV2" / SEQUENCES[0] / "ground_truth" / "00004501L.mat").write_bytes(b"junk")
    with pytest.raises(EvaluationError, match="00004501L.mat: not a MODD2 annotation file"):
        evaluate_modd2(root, root / "predictions", method="M", missing="skip")
    with pytest.raises(EvaluationError, match="not a MODD2 folder"):
        evaluate_modd2(tmp_path / "nowhere", root)


# The MODD2 toolkit's functions (bborja/modd 875e1a5: filter_sea_edge, poly2mask, filter_obstacles,
# postprocess_output_image, evaluate_detections_modd2, as perform_evaluation_on_sequence.m calls them)
# run in GNU Octave 7.3 with its image package (no-op shims for MATLAB Coder's coder.cstructname and
# coder.varsize) on tests/data/toolkit_cases/modd2: per frame (TP, FP, FN).
OCTAVE_COUNTS = {
    "seq01": [(1, 1, 0), (1, 2, 0), (1, 3, 0), (1, 0, 0), (0, 0, 1), (1, 1, 0)],
    "seq02": [(0, 1, 0), (0, 1, 0), (0, 0, 0), (0, 3, 0), (0, 3, 0)],
}


def test_detections_and_matches_equal_the_modd2_code_run_in_octave():
    case = Path(__file__).parent / "data" / "toolkit_cases"
    summary, frames = evaluate_modd2(case / "modd2", case / "modd2_predictions", method="M", palette="modd2")
    by_sequence = {}
    for f in frames:
        by_sequence.setdefault(f"seq{SEQUENCES.index(f.name.split('/')[0]) + 1:02d}", []).append((f.tp, f.fp, f.fn))
    assert by_sequence == OCTAVE_COUNTS
    assert (summary["obstacles"]["overall"]["tp"], summary["obstacles"]["overall"]["fp"],
            summary["obstacles"]["overall"]["fn"]) == (5, 15, 1)
