"""Nothing to measure is no score: F1 without obstacles, the edge error without an edge, and every
other ratio with nothing to divide are null in summary.json, empty in the CSVs and "n/a" in the
tables and the demo report (MODS, LaRS, MODD2)."""

import csv
import json
import subprocess
import sys

import numpy as np
from scipy.io import savemat

from wasr.data.synthetic import generate_scenes, generate_sequence
from wasr.data.synthetic.writers import write_lars, write_mods
from wasr.imageio import write_image

MODS_COLOURS = np.array([[0, 0, 0], [255, 0, 0], [0, 255, 0]], np.uint8)


def evaluate(*args):
    return subprocess.run([sys.executable, "-m", "wasr", "evaluate", *args], capture_output=True, text=True)


def line(stdout, start):
    """The table line of the printed summary that starts with ``start``."""
    return next(text for text in stdout.splitlines() if text.startswith(start))


def rows(path):
    with path.open(newline="") as f:
        return list(csv.DictReader(f))


def test_mods_open_sea_without_obstacles_scores_null_not_perfect(tmp_path):
    dataset = write_mods([generate_sequence(1, 2, (128, 96), facing="open sea", obstacles=False)], tmp_path / "mods")
    folder = next((dataset / "sequences").iterdir()).name
    for frame in generate_sequence(1, 2, (128, 96), facing="open sea", obstacles=False):
        write_image(tmp_path / "pred" / folder / f"{frame.index:08d}L.png", MODS_COLOURS[frame.semantic])
    out = tmp_path / "out"
    result = evaluate("--dataset", str(dataset), "--predictions", str(tmp_path / "pred"), "--out", str(out))
    assert result.returncode == 0, result.stderr
    summary = json.loads((out / "summary.json").read_text())
    assert summary["frames"] == 2
    for part in ("overall", "danger_zone"):
        assert summary["obstacles"][part] == {"tp": 0, "fp": 0, "fn": 0, "f1": None}
    assert summary["water_edge"] == {"error_px": None, "mean_error_px": None, "robustness": None,
                                     "overshoot": None, "undershoot": None}
    assert summary["sequences"][folder]["obstacles"]["overall"]["f1"] is None
    assert summary["sequences"][folder]["water_edge"]["robustness"] is None
    assert all(r["edge_error"] == "" for r in rows(out / "frames.csv"))
    (sequence,) = rows(out / "sequences.csv")
    assert sequence["obstacles_overall_f1"] == "" and sequence["water_edge_error_px"] == ""
    assert sequence["obstacles_overall_tp"] == "0"
    assert "100.0%" not in result.stdout and "0 px" not in result.stdout
    assert line(result.stdout, "mods").split()[-1] == "n/a"
    assert "n/a (no annotated water edge)" in line(result.stdout, "mods")
    assert line(result.stdout, "  danger zone").split()[-1] == "n/a"


def test_lars_without_obstacles_or_shore_scores_null(tmp_path):
    split = write_lars(generate_scenes(4, 2, (128, 96), facing="open sea", obstacles=False), tmp_path / "val")
    for name in (split / "image_list.txt").read_text().split():
        from wasr.imageio import read_mask

        semantic = read_mask(split / "semantic_masks" / f"{name}.png")
        write_image(tmp_path / "pred" / f"{name}.png", np.where(semantic == 255, 1, semantic).astype(np.uint8))
    out = tmp_path / "out"
    result = evaluate("--protocol", "lars", "--dataset", str(split), "--predictions", str(tmp_path / "pred"),
                      "--out", str(out))
    assert result.returncode == 0, result.stderr
    summary = json.loads((out / "summary.json").read_text())
    o = summary["obstacles"]["overall"]
    assert (o["tp"], o["fp"], o["fn"]) == (0, 0, 0)
    assert o["f1"] is None and o["precision"] is None and o["recall"] is None
    assert summary["water_edge"]["accuracy"] is None  # no shore: no water-edge band to score
    assert summary["segmentation"]["iou"]["obstacle"] is None  # no obstacle pixel, annotated or predicted
    assert summary["segmentation"]["miou"] == 1.0  # the mean of the classes there are
    assert summary["segmentation"]["q"] is None
    cells = line(result.stdout, "lars").split()
    assert cells[-1] == "n/a" and cells[-2] == "n/a" and "n/a/100.0/100.0" in cells


def test_modd2_without_obstacles_scores_null_and_one_frame_has_no_std(tmp_path):
    from wasr.evaluation.modd2 import SEQUENCES

    truth = tmp_path / "annotationsV2" / SEQUENCES[0] / "ground_truth"
    truth.mkdir(parents=True)
    xs = np.linspace(1, 1278, 30)
    savemat(truth / "00004501L.mat", {"annotations": {"sea_edge": np.stack([xs, np.full_like(xs, 374.0)], 1),
                                                      "obstacles": np.zeros((0, 4))}})
    prediction = np.ones((384, 512), np.uint8)
    prediction[:150] = 2
    write_image(tmp_path / "pred" / "seq01" / "00004501L_pred.png", MODS_COLOURS[prediction])
    out = tmp_path / "out"
    result = evaluate("--protocol", "modd2", "--dataset", str(tmp_path), "--predictions", str(tmp_path / "pred"),
                      "--out", str(out))
    assert result.returncode == 0, result.stderr
    summary = json.loads((out / "summary.json").read_text())
    assert summary["obstacles"]["overall"] == {"tp": 0, "fp": 0, "fn": 0, "f1": None}
    assert summary["water_edge"]["std_px"] is None and summary["water_edge"]["error_px"] < 3
    assert line(result.stdout, "modd2").split()[-1] == "n/a" and "(n/a)" in line(result.stdout, "modd2")


def test_the_demo_report_draws_no_bar_for_an_undefined_score(tmp_path):
    from wasr.demo.charts import bar_chart
    from wasr.demo.report import render, summary_table

    chart = bar_chart({"synth01": {"synthetic": None, "untrained": 0.25}}, "obstacle F1 per sequence", "F1")
    assert chart.count("<rect") == 1 and ">n/a</text>" in chart
    assert bar_chart({"synth01": {"synthetic": None}}, "F1", "F1").count("<rect") == 0

    figures = {"f1": None, "edge_px": None}  # a sequence's figures in demo.json
    row = {"model": "eWaSR, synthetic recipe (no IMU)", "run": "synthetic", "network": "ewasr_resnet18",
           "imu": False, "separation": True, "steps": 3, "edge_px": None, "robustness": None,
           "tp": 0, "fp": 0, "fn": 0, "f1": None, "f1_danger": None}
    record = {"settings": {"recipe": "synthetic", "train_frames": 4, "samples_per_epoch": None, "train_size": [64, 48],
                           "test_sequences": 1, "test_frames": 2, "test_size": [64, 48], "model": "ewasr_resnet18",
                           "minutes": 0.1, "precision": "32-true"},
              "main": "synthetic", "rows": [row], "curves": {}, "train_seconds": {"synthetic": 6.0},
              "sequences": {"synthetic": {"synth01-00000000-00000001": figures}},
              "gallery": [{"file": "x.png", "sequence": "synth01", "frame": "00000000L", "tp": 0, "fp": 0, "fn": 0,
                           "edge_px": None}],
              "samples": {"skipped": "no samples"}, "agreement": {"skipped": "no tf_outputs"}, "timings": {},
              "machine": {"processor": "cpu", "cores": 2, "platform": "linux", "torch": "2"}}
    write_image(tmp_path / "x.png", np.zeros((4, 4, 3), np.uint8))
    page = render(record, tmp_path)
    assert "100.0%" not in page and "<td>n/a</td>" in page and "edge n/a" in page
    assert page.count(">n/a</text>") == 2  # the F1 and the edge-error charts: a label, no bar
    assert summary_table([row]).splitlines()[1].split()[-1] == "n/a"
