"""Property-based tests: for arbitrary inputs, post-processing, the three protocols' frame scores and the
readers of masks, predictions, calibrations, IMU logs and mods.json either return a valid result or
raise one of the named input errors (``InputError`` and its subclasses), never IndexError, KeyError or
TypeError. Bounded (few examples each, no deadline): the file runs in seconds."""

import json
import math
import string

import cv2
import numpy as np
import pytest
from hypothesis import HealthCheck, example, given, settings
from hypothesis import strategies as st
from hypothesis.extra import numpy as hnp

from wasr.errors import InputError
from wasr.evaluation import lars, modd2, mods
from wasr.evaluation.predictions import read_prediction
from wasr.geometry.calibration import load_calibration
from wasr.geometry.imu import ImuLog
from wasr.imageio import read_mask
from wasr.mods_format import read_mods_json
from wasr.postprocess import postprocess

# a cast of NaN or an overflow is a wrong number computed silently: it fails the test
pytestmark = pytest.mark.filterwarnings("error::RuntimeWarning")

BOUNDED = settings(max_examples=40, deadline=None, suppress_health_check=[HealthCheck.function_scoped_fixture])
FRAMES = settings(BOUNDED, max_examples=150)  # scoring a tiny frame takes milliseconds

sizes = st.tuples(st.integers(1, 24), st.integers(1, 24))  # (h, w), down to one pixel
finite = st.floats(-1e4, 1e4, allow_nan=False)
anything = st.one_of(st.none(), st.booleans(), st.integers(-5, 5), st.floats(), st.text(max_size=4),
                     st.lists(st.integers(-3, 300), max_size=5))


@st.composite
def labels(draw, values=(0, 1, 2)):
    h, w = draw(sizes)
    return draw(hnp.arrays(np.uint8, (h, w), elements=st.sampled_from(values)))


def boxes(h, w):
    return st.tuples(st.integers(-2, w + 2), st.integers(-2, h + 2), st.integers(0, w + 2), st.integers(0, h + 2))


def mask_like(h, w, values):
    """A mask of the frame's size, now and then of another size."""
    shape = st.just((h, w)) | st.tuples(st.integers(1, 5), st.integers(1, 5))
    return shape.flatmap(lambda s: hnp.arrays(np.uint8, s, elements=st.sampled_from(values)))


@st.composite
def mods_frames(draw):
    """A frame as mods.json holds it (what read_mods_json accepts), its prediction, horizon and camera."""
    prediction = draw(labels())
    h, w = prediction.shape
    horizon = draw(mask_like(h, w, (0, 1)))
    obstacles = [{"id": i, "bbox": list(b), "area": b[2] * b[3],
                  "type": draw(st.sampled_from(("ship", "person", "other", "negative")))}
                 for i, b in enumerate(draw(st.lists(boxes(h, w), max_size=4)))]
    edge_values = st.floats(-3, w + 3) | st.floats()
    edges = [{"x_axis": xs, "y_axis": draw(st.lists(st.floats(-3, h + 3) | st.floats(), min_size=len(xs),
                                                    max_size=len(xs)))}
             for xs in draw(st.lists(st.lists(edge_values, max_size=5), max_size=2))]
    coverage = draw(st.none() | st.just([{"id": o["id"], "p_above_water_edge": 0.5, "expected_coverage": 0.7}
                                         for o in obstacles]))
    focal = st.floats(1, 500) | st.floats()
    K = np.array([[draw(focal), 0, draw(st.floats(-w, 2 * w))], [0, draw(focal), draw(st.floats(-h, 2 * h))],
                  [0, 0, 1]])
    ignore = draw(st.none() | mask_like(h, w, (0, 255)))
    return prediction, {"obstacles": obstacles, "water_edges": edges}, coverage, horizon, K, ignore


ONE_PIXEL_WIDE = (np.zeros((5, 1), np.uint8), {"obstacles": [], "water_edges": []}, None, np.ones((5, 1), np.uint8),
                  np.array([[100.0, 0, 0], [0, 100.0, 2], [0, 0, 1]]), None)


@FRAMES
@given(mods_frames(), st.floats(-30, 30) | st.floats(), st.floats(-30, 30) | st.floats(), st.booleans(),
       st.sampled_from(("toolkit", "corrected")))
@example(ONE_PIXEL_WIDE, 0.0, 0.0, True, "toolkit")  # found by fuzzing: an IndexError on frames 1 px wide
def test_mods_frames_of_any_size_are_scored(frame, roll, pitch, exhaustive, fix):
    prediction, gt, coverage, horizon, K, ignore = frame
    try:
        r = mods.evaluate_frame(prediction, gt, coverage, horizon, roll, pitch, K, None, exhaustive, ignore,
                                horizon_test=fix, overshoot=fix, edge_reference=fix)
    except InputError:
        return
    valid = sum(o["area"] >= mods.AREA_THRESHOLD and o["type"] != "negative" for o in gt["obstacles"])
    assert r.tp + r.fn == valid and min(r.fp, r.fp_danger, r.tp_danger, r.fn_danger) >= 0
    assert r.edge_error is None or r.edge_error >= 0
    assert (r.edge_error is None) == (r.edge_hits + r.edge_misses == 0)
    summary = mods.summarise([r])
    assert summary["obstacles"]["overall"]["f1"] is None or 0 <= summary["obstacles"]["overall"]["f1"] <= 1


@FRAMES
@given(labels(), st.lists(st.tuples(finite | st.floats(), finite | st.floats()), min_size=2, max_size=6),
       st.lists(st.tuples(finite, finite, st.floats(-10, 300), st.floats(-10, 300) | st.floats()), max_size=4),
       st.booleans())
def test_modd2_frames_are_scored_for_any_edge_and_boxes(prediction, edge, obstacles, boat):
    boat_mask = np.ones((3, 3), np.uint8) if boat else None
    try:
        r = modd2.evaluate_frame(prediction, np.array(edge), np.array(obstacles).reshape(-1, 4), boat_mask=boat_mask)
    except InputError:
        return
    assert min(r.tp, r.fp, r.fn) >= 0 and r.tp + r.fn <= len(obstacles) and math.isfinite(r.rmse)


@st.composite
def lars_frames(draw):
    semantic = draw(labels((0, 1, 2, 4, 255)))
    h, w = semantic.shape
    shape = draw(st.just((h, w, 3)) | st.tuples(st.integers(1, 5), st.integers(1, 5), st.just(3)))
    panoptic = draw(hnp.arrays(np.uint8, shape, elements=st.sampled_from((0, 1, 3, 5, 11, 14))))
    segments = [{"id": draw(st.integers(0, 2 ** 20)), "category_id": draw(st.sampled_from((1, 3, 5, 11, 14, 19)))}
                for _ in range(draw(st.integers(0, 3)))]
    return draw(labels((0, 1, 2, 255))), semantic, panoptic, segments


@FRAMES
@given(lars_frames())
def test_lars_frames_of_any_size_are_scored(frame):
    prediction, semantic, panoptic, segments = frame
    try:
        r = lars.evaluate_frame(prediction, semantic, panoptic, segments)
    except InputError:
        assert panoptic.shape[:2] != semantic.shape
        return
    assert min(r.tp, r.fn, r.fp, r.we_correct) >= 0 and r.we_correct <= r.we_area
    assert (r.intersection <= r.union).all()
    summary = lars.summarise([r])
    assert summary["segmentation"]["miou"] is None or 0 <= summary["segmentation"]["miou"] <= 1


@FRAMES
@given(labels((0, 1, 2, 3, 255)), st.none() | st.tuples(st.integers(1, 2000), st.integers(1, 2000)))
def test_postprocess_any_label_map(label_map, size):
    scene = postprocess(label_map, size)
    h, w = label_map.shape
    assert scene.water.shape == (h, w) and scene.water_edge.shape == (w,)
    out_w, out_h = size or (w, h)
    for o in scene.obstacles:
        x, y, bw, bh = o.bbox
        assert 0 <= x and 0 <= y and x + bw <= out_w + 1e-6 and y + bh <= out_h + 1e-6 and o.pixels >= 1
    json.dumps(scene.to_dict())


# readers: arbitrary files are either read or refused with an InputError

def _png(path, array) -> None:
    ok, data = cv2.imencode(".png", array)
    assert ok
    path.write_bytes(data.tobytes())


images = st.one_of(
    hnp.arrays(st.sampled_from((np.uint8, np.uint16)), st.tuples(st.integers(1, 12), st.integers(1, 12))),
    hnp.arrays(st.sampled_from((np.uint8, np.uint16)),
               st.tuples(st.integers(1, 12), st.integers(1, 12), st.sampled_from((3, 4)))))


@BOUNDED
@given(images | st.binary(max_size=64), st.sampled_from(("auto", "lars", "mods", "modd2")),
       st.sampled_from(("error", "wrong")))
def test_masks_and_predictions_are_read_or_refused(tmp_path, content, palette, outside):
    path = tmp_path / "p.png"
    if isinstance(content, bytes):
        path.write_bytes(content)
    else:
        _png(path, content)
    try:
        mask = read_mask(path)
        assert mask.dtype == np.uint8 and mask.ndim == 2
    except InputError:
        pass
    try:
        prediction = read_prediction(path, palette, outside)
    except InputError:
        return
    assert prediction.dtype == np.uint8 and prediction.ndim == 2
    assert set(np.unique(prediction).tolist()) <= ({0, 1, 2, 255} if outside == "wrong" else {0, 1, 2})


calibration_values = st.one_of(anything, st.lists(finite, min_size=9, max_size=9),
                               st.lists(st.lists(st.floats(), min_size=3, max_size=3), min_size=3, max_size=3))


@BOUNDED
@given(st.dictionaries(st.sampled_from(("fx", "fy", "cx", "cy", "M1", "D1", "K", "D", "camera_matrix",
                                        "distortion", "imageSize", "width", "height", "image_width", "image_height")),
                       calibration_values, max_size=7),
       st.sampled_from((".yaml", ".json", ".storage", ".txt")), st.integers(0, 400),
       st.text(alphabet=string.printable, max_size=60))
def test_calibrations_are_read_or_refused(tmp_path, data, kind, cut, text):
    path = tmp_path / f"camera{'.yaml' if kind in ('.storage', '.txt') else kind}"
    if kind == ".txt":  # any text, sometimes headed as an OpenCV file
        path.write_text(("%YAML:1.0\n" if cut % 2 else "") + text)
    elif kind == ".storage":  # an OpenCV FileStorage file, possibly cut short
        storage = cv2.FileStorage(str(path), cv2.FILE_STORAGE_WRITE)
        for key, value in data.items():
            try:
                storage.write(key, np.asarray(value, np.float64))
            except (TypeError, ValueError, cv2.error):
                storage.write(key, str(value))
        storage.release()
        path.write_text(path.read_text()[:cut] if cut < 300 else path.read_text())
    else:
        path.write_text(json.dumps(data) if kind == ".json" else "\n".join(f"{k}: {json.dumps(v)}" for k, v in data.items()))
    try:
        camera = load_calibration(path)
    except InputError:
        return
    assert camera.K.shape == (3, 3) and np.isfinite(camera.K).all()
    assert camera.dist is None or np.isfinite(camera.dist).all()
    assert camera.size is None or min(camera.size) > 0


csv_cells = st.one_of(st.sampled_from(("", "nan", "inf", "-1e400", "x", "1", "2.5", "-3")), finite.map(str))


@BOUNDED
@given(st.one_of(st.lists(st.lists(csv_cells, max_size=4), max_size=6).map(
                     lambda rows: "timestamp,roll,pitch\n" + "\n".join(",".join(r) for r in rows)),
                 st.text(alphabet=string.printable, max_size=80)),
       st.sampled_from(("deg", "rad")), st.floats(-5, 5))
def test_imu_logs_are_read_or_refused(tmp_path, text, units, when):
    path = tmp_path / "imu.csv"
    path.write_text(text)
    try:
        log = ImuLog.from_csv(path, units)
    except InputError:
        return
    assert np.isfinite(log.roll).all() and np.isfinite(log.pitch).all() and (np.diff(log.times) > 0).all()
    try:
        roll, pitch = log.at(when)
    except InputError:
        return
    assert np.isfinite(roll).all() and np.isfinite(pitch).all()


json_values = st.recursive(anything | st.dictionaries(st.text(max_size=3), anything, max_size=3),
                           lambda children: st.lists(children, max_size=3) | st.dictionaries(
                               st.sampled_from(("dataset", "sequences", "path", "frames", "image_file_name", "roll",
                                                "pitch", "obstacles", "bbox", "area", "type", "water_edges",
                                                "x_axis", "y_axis", "exhaustive", "id")), children, max_size=5),
                           max_leaves=12)


def _mutated(base: dict, path: list, value):
    """``base`` with the entry at ``path`` (keys or list indices, as far as they reach) set to ``value``."""
    node = base
    for key in path[:-1]:
        if isinstance(node, dict) and key in node:
            node = node[key]
        elif isinstance(node, list) and isinstance(key, int) and key < len(node):
            node = node[key]
        else:
            break
    if isinstance(node, dict):
        node[path[-1] if not isinstance(path[-1], int) else "id"] = value
    elif isinstance(node, list) and node:
        node[min(path[-1], len(node) - 1) if isinstance(path[-1], int) else 0] = value
    return base


VALID = {"dataset": {"sequences": [{"id": 1, "path": "/kope100-00006790-00007090/frames/", "exhaustive": 1, "frames": [
    {"image_file_name": "00006790L.jpg", "roll": 1.0, "pitch": -2.0, "exhaustive": 1,
     "obstacles": [{"id": 1, "bbox": [10, 20, 5, 6], "area": 30, "type": "ship"}],
     "water_edges": [{"x_axis": [1, 50], "y_axis": [30, 31]}]}]}]}}
KEYS = ("dataset", "sequences", 0, "frames", 0, "path", "image_file_name", "roll", "pitch", "obstacles", "bbox",
        "area", "type", "water_edges", "x_axis", "y_axis", "exhaustive")


@BOUNDED
@given(json_values | st.lists(st.sampled_from(KEYS), min_size=1, max_size=7).flatmap(
    lambda path: json_values.map(lambda value: _mutated(json.loads(json.dumps(VALID)), path, value))))
def test_mods_json_is_read_or_refused(tmp_path, data):
    path = tmp_path / "mods.json"
    path.write_text(json.dumps(data))
    try:
        sequences = read_mods_json(path)
    except InputError:
        return
    for seq in sequences:  # what the readers then use is there, with the right types
        for frame in seq["frames"]:
            mods.prepare_annotations(frame)
            assert isinstance(frame["image_file_name"], str) and math.isfinite(frame["roll"] + frame["pitch"])
