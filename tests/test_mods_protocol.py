"""The MODS protocol on hand-built frames, one rule at a time (PROTOCOLS.md, MODS)."""

import numpy as np
import pytest

from wasr.evaluation.mods import evaluate_frame, summarise
from wasr.masks import morph, polygon_mask

W, H = 200, 150
K = np.array([[200.0, 0, 100], [0, 200.0, 60], [0, 0, 1]])
HORIZON = (np.arange(H)[:, None] >= 60).repeat(W, 1).astype(np.uint8)  # 1 below row 60


def frame(obstacles=(), edges=(), exhaustive=1):
    return {"obstacles": [{"id": i + 1, "bbox": list(b), "area": b[2] * b[3], "type": t}
                          for i, (b, t) in enumerate(obstacles)],
            "water_edges": [{"x_axis": [x + 1 for x, _ in e], "y_axis": [y + 1 for _, y in e]} for e in edges],
            "exhaustive": exhaustive}


def sea(edge_row=None, edge_cols=(0, W)):
    """A prediction: sky above row 60, water below, land above ``edge_row`` in ``edge_cols``."""
    p = np.full((H, W), 1, np.uint8)
    p[:60] = 2
    if edge_row is not None:
        p[:edge_row, edge_cols[0]:edge_cols[1]] = 0
    return p


def score(prediction, gt, **kw):
    return evaluate_frame(prediction, gt, None, HORIZON, 0.0, 0.0, K, None, gt.get("exhaustive", 1) == 1, **kw)


def test_a_perfect_prediction_scores_every_obstacle_and_no_edge_error():
    gt = frame([((120, 90, 10, 8), "other"), ((40, 100, 20, 10), "ship")], [[(0, 69), (99, 69)]])
    pred = sea(70, (0, 100))  # land down to row 69, the annotated last land row
    pred[90:98, 120:130] = 0
    pred[100:110, 40:60] = 0
    r = score(pred, gt)
    assert (r.tp, r.fp, r.fn) == (2, 0, 0) and r.edge_misses == 0
    assert r.edge_error == 1.0  # the toolkit's floor: first water row to last obstacle row
    assert score(pred, gt, edge_reference="corrected").edge_error == 0.0
    assert r.tp_danger == 2  # both boxes reach below the 15 m arc (row ~73)
    s = summarise([r])
    assert s.obstacles.f1 == 1.0 and s.water_edge.robustness == 1.0


def test_an_all_water_prediction_misses_everything():
    gt = frame([((120, 90, 10, 8), "other")], [[(0, 69), (99, 69)]])
    r = score(sea(), gt)
    assert (r.tp, r.fp, r.fn) == (0, 0, 1)
    assert r.edge_misses == 99 and r.edge_hits == 0  # columns 1..99 scored (the toolkit skips column 0)
    assert r.edge_error == pytest.approx(70.0)  # a miss scores the edge's row


def test_an_edge_30_px_off_is_a_miss_and_3_px_off_a_hit():
    gt = frame([], [[(0, 69), (99, 69)]])
    far = score(sea(100, (0, 100)), gt)  # predicted land ends 30 rows too low
    assert far.edge_misses == 99 and far.edge_error == pytest.approx(70.0)
    near = score(sea(73, (0, 100)), gt)  # 3 rows too low
    assert near.edge_hits == 99 and near.edge_error == pytest.approx(2.0)
    assert score(sea(73, (0, 100)), gt, edge_reference="corrected").edge_error == pytest.approx(3.0)
    assert near.undershoot_px == 3 * 100 and near.overshoot_px == 0  # all 100 land columns, column 0 too
    high = score(sea(67, (0, 100)), gt)
    assert high.overshoot_px > 0 and high.undershoot_px == 0


def test_one_blob_over_two_buoys_and_a_wide_blob_over_one():
    gt = frame([((50, 100, 10, 10), "other"), ((70, 100, 10, 10), "other")])
    pred = sea()
    pred[100:110, 50:80] = 0  # one blob covering both buoys and the gap
    r = score(pred, gt)
    assert (r.tp, r.fp) == (2, 0)  # (30 - 10 - 10) / (1.1 * 10) < 2: no extra FP
    gt = frame([((100, 100, 10, 10), "other")])
    pred = sea()
    pred[100:110, 60:160] = 0  # 100 px wide over a 10 px buoy
    r = score(pred, gt)
    assert r.tp == 1 and r.fp == int(np.floor((100 - 10) / 11) - 1)  # 7 extra triggers


def test_false_positives_count_only_on_exhaustive_frames():
    pred = sea()
    pred[110:120, 30:40] = 0
    assert score(pred, frame([])).fp == 1
    assert score(pred, frame([], exhaustive=0)).fp == 0


def test_tiny_objects_are_ignored_on_both_sides():
    gt = frame([((100, 100, 4, 4), "other")])  # 16 px: no GT obstacle
    pred = sea()
    pred[100:104, 100:104] = 0  # 16 px blob: erased
    pred[120:125, 20:25] = 0  # exactly 25 px: survives the erasing yet is no FP (> 25 needed)
    r = score(pred, gt)
    assert (r.tp, r.fp, r.fn) == (0, 0, 0)


def test_negative_boxes_clear_predictions_around_them():
    pred = sea()
    pred[110:120, 30:40] = 0
    r = score(pred, frame([((32, 112, 5, 5), "negative")]))
    assert (r.tp, r.fp, r.fn) == (0, 0, 0)


def test_a_box_straddling_the_edge_removes_its_columns_from_the_edge_score():
    gt = frame([((40, 50, 20, 40), "ship")], [[(0, 69), (99, 69)]])
    pred = sea(70, (0, 100))
    pred[50:90, 40:60] = 0
    r = score(pred, gt)
    assert r.edge_hits == 99 - 20  # the ship's 20 columns are not scored
    assert r.fp == 0


def test_overshoot_quirk_stops_only_at_the_blob_labelled_one():
    pred = sea()
    pred[1:64, :100] = 0  # predicted land ends at row 63, above the annotated last land row (69)
    pred[0:6, 150:160] = 0  # starts on row 0: the first blob in raster order, label 1
    gt = frame([], [[(0, 69), (99, 69)]])
    corrected = score(pred, gt, overshoot="corrected")
    assert corrected.overshoot_px == 7 * 100  # rows 63..69 of the 100 land columns
    toolkit = score(pred, gt)
    assert toolkit.overshoot_px == 69 * 100  # no blob 1 above the edge: the toolkit runs up to row 1


def test_horizon_test_quirk_uses_the_transposed_box():
    pred = sea()
    pred[62:67, 20:100] = 0  # a blob just below the horizon
    pred[100:108, 60:68] = 0
    gt = frame([((60, 100, 8, 8), "other")])  # a GT obstacle below it, within 50 px of the horizon
    pred[100:108, 60:68] = 1  # ...and not detected
    toolkit = score(pred, gt)
    corrected = score(pred, gt, horizon_test="corrected")
    # the toolkit tests the sky in rows 20:100 (so it finds sky) and then the GT boxes below
    # row 100 in columns 62:67, which hold the obstacle: the blob is not counted
    assert (toolkit.fp, corrected.fp) == (0, 1)
    assert toolkit.fn == corrected.fn == 1


def test_polygon_fill_matches_scikit_image():
    draw = pytest.importorskip("skimage.draw")
    rng = np.random.default_rng(0)
    for _ in range(100):
        shape = (int(rng.integers(5, 40)), int(rng.integers(5, 40)))
        n = int(rng.integers(3, 10))
        r, c = rng.integers(-5, shape[0] + 5, n), rng.integers(-5, shape[1] + 5, n)
        expected = np.zeros(shape, bool)
        rr, cc = draw.polygon(r, c, shape)
        expected[rr, cc] = True
        assert np.array_equal(polygon_mask(r, c, shape), expected)


@pytest.mark.parametrize("size", [5, 27, 101])
def test_column_morphology_matches_opencv(size):
    import cv2

    from wasr.masks import ellipse

    rng = np.random.default_rng(size)
    for _ in range(20):
        h, w = int(rng.integers(20, 160)), int(rng.integers(20, 160))
        start = np.clip(np.cumsum(rng.integers(-3, 4, w)) + rng.integers(0, h), 0, h)
        mask = (np.arange(h)[:, None] >= start[None, :]).astype(np.uint8)
        assert np.array_equal(morph(mask, size, "dilate"), cv2.dilate(mask, ellipse(size)))
        assert np.array_equal(morph(mask, size, "erode"), cv2.erode(mask, ellipse(size)))
        land = np.ascontiguousarray(mask[::-1])  # 1s above 0s
        assert np.array_equal(morph(land, size, "dilate"), cv2.dilate(land, ellipse(size)))
        assert np.array_equal(morph(land, size, "erode"), cv2.erode(land, ellipse(size)))
    noisy = (rng.random((30, 30)) > 0.5).astype(np.uint8)  # not a horizon mask: OpenCV does it
    assert np.array_equal(morph(noisy, 5, "dilate"), cv2.dilate(noisy, ellipse(5)))
