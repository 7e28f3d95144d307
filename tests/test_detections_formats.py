"""What people's tools read of a prediction run: each obstacle's confidence, ``--min-area``, the COCO file
of ``--coco FILE`` (loaded by pycocotools) and ``frame`` as text in every detections.jsonl."""

import json

import numpy as np
import pytest
from typer.testing import CliRunner

from wasr.cli import app
from wasr.data.synthetic import generate_scenes
from wasr.errors import InputError
from wasr.imageio import write_image
from wasr.inference.detector import Detector
from wasr.inference.predict import predict
from wasr.inference.spec import PredictSpec
from wasr.outputs import MANIFEST
from wasr.postprocess import postprocess


@pytest.fixture(scope="module")
def detector():
    return Detector("wasr_resnet18", backend="torch", size=(64, 48))


@pytest.fixture(scope="module")
def frames(tmp_path_factory):
    folder = tmp_path_factory.mktemp("frames") / "in"
    for k, scene in enumerate(generate_scenes(2, 3, (96, 72))):
        write_image(folder / ("sub" if k == 2 else "") / f"{k:03d}.png", scene.image)
    return folder


def records(out):
    return [json.loads(line) for line in (out / "detections.jsonl").read_text().splitlines()]


def test_confidence_is_the_mean_obstacle_probability_over_the_box():
    labels = np.full((40, 60), 1, np.uint8)
    labels[:10] = 2
    labels[20:26, 30:40] = 0  # an obstacle in the water: its box is 10 x 6 at (30, 20)
    probability = np.zeros((40, 60))
    probability[20:23, 30:40] = 0.9
    probability[23:26, 30:40] = 0.5
    probability[26:, :] = 1.0  # below the box: not counted
    scene = postprocess(labels).score(probability)
    (obstacle,) = scene.obstacles
    assert obstacle.bbox == [30.0, 20.0, 10.0, 6.0] and obstacle.confidence == pytest.approx(0.7)
    assert scene.to_dict()["obstacles"][0]["confidence"] == 0.7
    scaled = postprocess(labels, output_size=(120, 80)).score(probability)  # boxes in output pixels, scaled back
    assert scaled.obstacles[0].confidence == pytest.approx(0.7)


def test_a_detector_gives_every_obstacle_its_confidence_from_its_probabilities(detector, frames):
    image = str(frames / "000.png")
    detection = detector.detect(image, probabilities=True, min_area=0)
    assert detection.scene.obstacles
    obstacle_probability = detection.probabilities[0]  # wasr_resnet18: class 0 is the obstacle
    for o in detection.scene.obstacles:
        x, y, w, h = (int(v) for v in o.bbox)
        assert o.confidence == pytest.approx(float(obstacle_probability[y:y + h, x:x + w].mean()), rel=1e-5)
    again = detector.detect(image, min_area=0)  # without probabilities asked for: the same confidences
    assert [o.confidence for o in again.scene.obstacles] == pytest.approx([o.confidence for o in
                                                                          detection.scene.obstacles])
    batch = detector.detect_batch([image])[0]
    assert [o.confidence for o in batch.scene.obstacles] == pytest.approx(
        [o.confidence for o in detector.detect(image).scene.obstacles])


def test_min_area_drops_the_smaller_boxes_and_is_a_setting_of_the_run(detector, frames, tmp_path):
    every = predict(detector, PredictSpec(frames, tmp_path / "every", min_area=0))
    large = predict(detector, PredictSpec(frames, tmp_path / "large", min_area=400))
    assert every.written == large.written == 3
    areas = [o["area"] for r in records(tmp_path / "every") for o in r["obstacles"]]
    kept = [o["area"] for r in records(tmp_path / "large") for o in r["obstacles"]]
    assert min(areas) < 400 and sorted(kept) == sorted(a for a in areas if a >= 400)
    assert json.loads((tmp_path / "large" / MANIFEST).read_text())["settings"]["min_area"] == 400
    with pytest.raises(InputError, match="--min-area -1: give the smallest obstacle box's area in pixels"):
        PredictSpec(frames, tmp_path / "x", min_area=-1)
    result = CliRunner().invoke(app, ["predict", str(frames), "--out", str(tmp_path / "cli"), "--random-weights",
                                      "--model", "wasr_resnet18", "--min-area", "-1"])
    assert result.exit_code == 2 and "error: --min-area -1: give the smallest obstacle box's area in pixels" in \
        result.output


def test_the_coco_file_loads_in_pycocotools_and_holds_every_frame_of_a_resumed_run(detector, frames, tmp_path):
    from pycocotools.coco import COCO
    from pycocotools.cocoeval import COCOeval

    coco_file = tmp_path / "coco" / "obstacles.json"
    spec = PredictSpec(frames, tmp_path / "out", min_area=0, coco=coco_file)
    assert predict(detector, spec).written == 3
    lines = records(tmp_path / "out")
    dataset = COCO(str(coco_file))
    assert [(i["file_name"], i["width"], i["height"], i["frame"]) for i in dataset.dataset["images"]] == [
        (f"{r['frame']}.png", 96, 72, r["frame"]) for r in lines]
    assert sorted(dataset.dataset["images"][0]) == ["file_name", "frame", "height", "id", "width"]
    assert dataset.loadCats(dataset.getCatIds()) == [{"id": 1, "name": "obstacle", "supercategory": "obstacle"}]
    for image, record in zip(dataset.dataset["images"], lines):
        found = dataset.loadAnns(dataset.getAnnIds(imgIds=[image["id"]]))
        assert [(a["bbox"], a["score"], a["category_id"]) for a in found] == [
            (o["bbox"], o["confidence"], 1) for o in record["obstacles"]]
    results = dataset.loadRes(dataset.dataset["annotations"])  # the annotations are a COCO results list too
    assert len(results.getAnnIds()) == sum(len(r["obstacles"]) for r in lines) > 0
    evaluation = COCOeval(dataset, results, "bbox")  # the detections scored against themselves
    evaluation.evaluate()
    evaluation.accumulate()
    evaluation.summarize()
    assert evaluation.stats[0] == pytest.approx(1.0)

    coco_file.unlink()
    again = predict(detector, spec)  # every frame done: the file is made again from detections.jsonl
    assert (again.written, again.skipped) == (0, 3)
    assert json.loads(coco_file.read_text())["images"] == dataset.dataset["images"]


def test_coco_is_refused_where_a_run_writes_no_obstacles(tmp_path):
    with pytest.raises(InputError, match="--coco .*: --source-layout mods writes only the masks"):
        PredictSpec(tmp_path, tmp_path / "out", layout="mods", coco=tmp_path / "c.json")


def test_frame_is_text_in_every_detections_file(detector, frames, tmp_path):
    """Images name their frames by text; videos and bags too (tests/test_sources.py, tests/test_predict_bag.py)."""
    predict(detector, PredictSpec(frames, tmp_path / "images"))
    assert [r["frame"] for r in records(tmp_path / "images")] == ["000", "001", "sub/002"]


def test_a_ros2_node_takes_the_same_min_area_and_edge_tolerance_defaults():
    from wasr.inference.ros2 import NodeSpec
    from wasr.postprocess import EDGE_TOLERANCE, MIN_AREA

    assert (NodeSpec().min_area, NodeSpec().edge_tolerance) == (MIN_AREA, EDGE_TOLERANCE) == (25.0, 1.0)
    assert PredictSpec(".", "out").min_area == MIN_AREA
    with pytest.raises(InputError, match="--min-area -2: give the smallest obstacle box's area in pixels"):
        NodeSpec(min_area=-2)
