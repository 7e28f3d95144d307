"""`wasr demo --quick`: every artefact of the demo exists and is well formed; the report renders in Chromium.
The real frames of ``../shared/samples`` are used where that folder lies beside the clone, and skipped otherwise."""

import base64
import json
import re
import shutil
import subprocess
import sys
from html.parser import HTMLParser
from pathlib import Path

import cv2
import numpy as np
import pytest

import wasr
from wasr.training.config import load_config
from wasr.demo.pipeline import DemoSettings, _agreement, cpu_precision, run_demo
from wasr.demo.report import render
from wasr.errors import InputError

ROOT = Path(__file__).resolve().parents[1]
SAMPLES = ROOT.parent / "shared" / "samples"
TF_OUTPUTS = SAMPLES / "tf_outputs"
CHROMIUM = shutil.which("chromium")
CHROMIUM_FLAGS = ["--headless", "--no-sandbox", "--disable-gpu", "--disable-quic", "--no-first-run",
                  "--disable-background-networking", "--disable-component-update", "--disable-sync"]


class Page(HTMLParser):
    """The report's images, SVG charts and table cells."""

    def __init__(self):
        super().__init__()
        self.images, self.svgs, self.cells, self._cell = [], 0, [], None

    def handle_starttag(self, tag, attrs):
        if tag == "img":
            self.images.append(dict(attrs)["src"])
        elif tag == "svg":
            self.svgs += 1
        elif tag == "td":
            self._cell = ""

    def handle_data(self, data):
        if self._cell is not None:
            self._cell += data

    def handle_endtag(self, tag):
        if tag == "td":
            self.cells.append(self._cell)
            self._cell = None


@pytest.fixture(scope="module")
def demo(tmp_path_factory):
    out = tmp_path_factory.mktemp("demo") / "run"
    result = subprocess.run([sys.executable, "-m", "wasr", "demo", "--quick", "--ablation", "--out", str(out),
                             "--samples", str(SAMPLES)], capture_output=True, text=True, cwd=ROOT)
    assert result.returncode == 0, result.stderr[-3000:]
    return out, result.stdout


def _f1(row) -> str:
    """A row's F1 as the demo shows it: "n/a" where nothing was there to score (no obstacle, none found)."""
    return "n/a" if row["f1"] is None else f"{row['f1']:.1%}"


def test_the_demo_writes_data_runs_scores_and_a_report(demo):
    out, stdout = demo
    record = json.loads((out / "demo.json").read_text())
    quick = DemoSettings.quick()
    assert [r["run"] for r in record["rows"]] == ["untrained", "synthetic", "WaSR", "WaSR_NOIMU", "WaSR_NOSEP"]
    assert [r["model"] for r in record["rows"][:2]] == ["untrained (ewasr_resnet18, random weights)",
                                                         "eWaSR, synthetic recipe (no IMU)"]
    assert [(r["network"], r["imu"], r["separation"]) for r in record["rows"]] == [
        ("ewasr_resnet18", False, True), ("ewasr_resnet18", False, True), ("wasr_resnet18_imu", True, True),
        ("wasr_resnet18", False, True), ("wasr_resnet18_imu", True, False)]
    assert [r["steps"] for r in record["rows"]] == [0] + [quick.max_steps] * 4
    frames = quick.test_sequences * quick.test_frames
    for row in record["rows"]:
        summary = json.loads((out / "evaluation" / row["run"] / "summary.json").read_text())
        assert summary["frames"] == frames and summary["protocol"] == "mods"
        assert row["f1"] == summary["obstacles"]["overall"]["f1"]
        assert row["edge_px"] == summary["water_edge"]["error_px"]
        assert len(list((out / "predictions" / row["run"]).rglob("*.png"))) == frames
        # the printed table carries each row's F1
        line = next(x for x in stdout.splitlines() if x.startswith(row["model"] + " "))
        assert _f1(row) in line
    assert not (out / "data" / "mastr").exists(), "the recipe draws its training frames; none are written"
    for row in record["rows"][1:]:
        weights = out / "train" / row["run"] / "final.safetensors"
        model = wasr.build_model(row["network"], weights=weights)
        assert model.config.imu is row["imu"]
        assert record["curves"][row["run"]]["train/loss"], "training losses are logged"
    recipe = load_config(out / "train" / "synthetic" / "recipe.yaml")  # the merged config, rerunnable
    assert (recipe.model.name, recipe.data.train.format, recipe.data.train.frames, recipe.data.size) == (
        "ewasr_resnet18", "synthetic", quick.train_frames, list(quick.train_size))
    assert (recipe.trainer.max_steps, recipe.trainer.max_minutes) == (quick.max_steps, quick.minutes)
    assert "report:" in stdout and str(out / "report.html") in stdout


@pytest.mark.skipif(not TF_OUTPUTS.is_dir(), reason="../shared/samples/tf_outputs is not beside the clone")
def test_the_demo_scores_its_model_on_the_real_frames_against_the_tf_wasr(demo):
    from wasr.evaluation.agreement import mask_agreement

    out, stdout = demo
    agreement = json.loads((out / "demo.json").read_text())["agreement"]
    detector = wasr.Detector("ewasr_resnet18", weights=out / "train" / "synthetic" / "final.safetensors",
                             backend="torch", device="cpu", size=DemoSettings.quick().train_size)
    again = mask_agreement(detector, TF_OUTPUTS)  # the trained model at its training size
    assert agreement["size"] == [128, 96] and len(agreement["frames"]) == len(again.frames) == 5
    assert agreement["iou"] == again.iou and agreement["miou"] == pytest.approx(again.miou)
    assert f"real frames against the TF WaSR's masks: {again.line()}" in stdout
    sheet = cv2.imread(str(out / agreement["file"]))
    assert sheet.shape == (3 * 192, 5 * 256, 3)  # a column per frame: frame, TF WaSR mask, ours


def test_the_report_is_self_contained_and_shows_every_artefact(demo):
    out, _ = demo
    record = json.loads((out / "demo.json").read_text())
    text = (out / "report.html").read_text()
    page = Page()
    page.feed(text)
    samples = record["samples"].get("items", [])
    sheets = 0 if "skipped" in record["agreement"] else 1
    assert len(page.images) == len(record["gallery"]) + len(samples) + sheets == (
        DemoSettings.quick().gallery + len(samples) + sheets)
    for src in page.images:
        assert src.startswith("data:image/png;base64,")
        picture = cv2.imdecode(np.frombuffer(base64.b64decode(src.split(",", 1)[1]), np.uint8), cv2.IMREAD_COLOR)
        assert picture is not None and picture.shape[2] == 3
    assert page.svgs == 4  # loss, validation IoU, F1 and edge error per sequence
    precision = record["settings"]["precision"]
    assert precision == cpu_precision()  # as the training recipes were written, and the report says
    assert ("in bfloat16 mixed precision" if precision == "bf16-mixed" else "per model on the CPU, in float32") in text
    assert not re.search(r"""(src|href)=["']?(http|//)""", text), "nothing is fetched from the network"
    for row in record["rows"]:
        assert row["model"] in page.cells and _f1(row) in page.cells
    for name in record["sequences"]["synthetic"]:
        assert name in page.cells
    gallery = record["gallery"][0]
    assert (out / gallery["file"]).is_file()
    if SAMPLES.is_dir():
        assert len(samples) == 6 and "Real frames" in text
    else:
        assert "Skipped" in text
    assert "<h2>Real frames against the TF WaSR</h2>" in text
    if TF_OUTPUTS.is_dir():
        a = record["agreement"]
        i = page.cells.index("mIoU")  # the last row of the section's table
        assert page.cells[i - 6:i + 2] == [
            "obstacle", f"{a['iou']['obstacle']:.3f}", "water", f"{a['iou']['water']:.3f}",
            "sky", f"{a['iou']['sky']:.3f}", "mIoU", f"{a['miou']:.3f}"]
        assert "agreement with it, not accuracy" in text and "mIoU &ge; 0.80" in text
    else:
        assert "tf_outputs not found: no agreement with the TF WaSR measured" in text


def test_without_the_tf_wasr_frames_the_report_says_the_measure_was_skipped(demo, tmp_path):
    out, _ = demo
    record = json.loads((out / "demo.json").read_text())
    record["agreement"] = {"skipped": f"{tmp_path}/tf_outputs not found: no agreement with the TF WaSR measured"}
    text = render(record, out)
    assert f"Skipped: {tmp_path}/tf_outputs not found: no agreement with the TF WaSR measured." in text
    assert "mIoU" not in text and "not accuracy" not in text
    assert _agreement(None, None, tmp_path / "tf_outputs", tmp_path) == record["agreement"]  # what it records
    assert not (tmp_path / "agreement.png").exists()


@pytest.mark.slow
@pytest.mark.skipif(CHROMIUM is None, reason="Debian's chromium is not installed (make test installs it)")
def test_the_report_renders_in_chromium_without_console_errors(demo, tmp_path):
    from playwright.sync_api import sync_playwright

    out, _ = demo
    messages, errors = [], []
    with sync_playwright() as p:
        browser = p.chromium.launch(executable_path=CHROMIUM, args=CHROMIUM_FLAGS[1:])
        page = browser.new_page(viewport={"width": 1200, "height": 900})
        page.on("console", lambda m: messages.append(m) if m.type in ("error", "warning") else None)
        page.on("pageerror", errors.append)
        page.on("requestfailed", lambda r: errors.append(r.url))
        page.goto((out / "report.html").as_uri(), wait_until="load")
        broken = page.evaluate("[...document.images].filter(i => !i.complete || i.naturalWidth === 0).length")
        images = page.evaluate("document.images.length")
        shot = page.screenshot(path=str(tmp_path / "report.png"), full_page=True)
        browser.close()
    assert not errors and not messages, [m.text for m in messages] + [str(e) for e in errors]
    assert images >= DemoSettings.quick().gallery and broken == 0
    picture = cv2.imdecode(np.frombuffer(shot, np.uint8), cv2.IMREAD_COLOR)
    assert picture.shape[1] == 1200 and picture.shape[0] > 1500  # the whole page, not one screen
    assert picture.std() > 20  # not a blank page


@pytest.mark.slow
@pytest.mark.skipif(CHROMIUM is None, reason="Debian's chromium is not installed (make test installs it)")
def test_make_screenshot_writes_a_picture_of_the_report(demo, tmp_path):
    out, _ = demo
    shutil.copytree(out, tmp_path / "demo", ignore=shutil.ignore_patterns("data", "train", "predictions"))
    subprocess.run(["make", "-s", "-C", str(ROOT), "screenshot", f"DEMO={tmp_path / 'demo'}"], check=True,
                   capture_output=True, timeout=120)
    picture = cv2.imread(str(tmp_path / "demo" / "report.png"))
    assert picture is not None and picture.shape[:2] == (4000, 1280) and picture.std() > 20


def test_scored_boxes_are_drawn_in_the_papers_colours():
    from wasr.postprocess import postprocess
    from wasr.viz import SCORED_COLOURS, scored_overlay

    labels = np.full((60, 80), 1, np.uint8)
    labels[:20] = 2
    image = np.zeros((60, 80, 3), np.uint8)
    picture = scored_overlay(image, labels, postprocess(labels), tp=[[5, 30, 15, 40]], fp=[[30, 30, 40, 40]],
                             fn=[[55, 30, 65, 40]])
    for (x1, y1, _, _), kind in (((5, 30, 15, 40), "tp"), ((30, 30, 40, 40), "fp"), ((55, 30, 65, 40), "fn")):
        assert tuple(picture[y1 + 5, x1]) == SCORED_COLOURS[kind]  # left side of each box
    assert tuple(picture[20, 70]) == (255, 64, 200)  # the water edge (first water row) in pink
    assert tuple(picture[50, 30]) == tuple((np.array((41, 167, 224)) * 0.4).astype(np.uint8))  # water tint


def test_the_demo_leaves_global_warning_filters_and_logger_levels_as_it_found_them():
    import logging
    import warnings

    from wasr.demo.pipeline import _quiet_lightning

    logger = logging.getLogger("lightning.pytorch")
    logger.setLevel(logging.DEBUG)
    filters = list(warnings.filters)
    with _quiet_lightning():
        assert logger.level == logging.WARNING
    assert logger.level == logging.DEBUG and warnings.filters == filters


def test_run_demo_refuses_what_wasr_demo_refuses_before_any_work(tmp_path):
    with pytest.raises(InputError, match="minutes 0.01: give a training budget of at least 0.05 minutes"):
        DemoSettings.quick(minutes=0.01)
    with pytest.raises(InputError, match="workers 0: give at least 1 process"):
        run_demo(tmp_path / "demo", DemoSettings.quick(), workers=0)
    assert not (tmp_path / "demo").exists()


def test_run_demo_refuses_a_tf_wasr_frame_without_its_mask_before_training(tmp_path):
    frames = tmp_path / "samples" / "tf_outputs"
    (frames / "masks").mkdir(parents=True)
    (frames / "images").mkdir()
    cv2.imwrite(str(frames / "images" / "a.png"), np.zeros((4, 4, 3), np.uint8))
    with pytest.raises(InputError, match=f"^{frames}/masks/a.png: missing; every frame in {frames}/images needs its "
                                         "mask there$"):
        run_demo(tmp_path / "demo", DemoSettings.quick(samples=tmp_path / "samples"))
    assert not (tmp_path / "demo").exists()
