"""``wasr predict`` writes what it wrote before the one-loop redesign (tests/golden_cases.py): the same
masks, detections, water edges and metric ranges for a folder with horizon masks, a video with
fixed angles and a camera height, a ROS 2 bag with Image, Imu and CameraInfo, a temporal model
over two folder sequences, and a MODS layout.

Another CPU may round a few logits the other way: masks must agree on 99.9% of their pixels, and a
frame's record must equal the golden one wherever its mask is the same to the pixel (every frame,
on the machine that made the golden files)."""

import math

import pytest

from golden_cases import CASES, load, outputs, run


def _mask_key(case: str, record: dict) -> str:
    """The mask a detections.jsonl record belongs to (see golden_cases.outputs)."""
    if case.startswith("bag"):
        return f"synthetic.wasr.mcap/{record['frame']}"
    return f"{record['sequence']}/{record['frame']}" if case.startswith("video") else record["frame"]


def _same(a, b) -> bool:
    """Equal JSON values, floats to 1e-6 relative (the printed rounding)."""
    if isinstance(a, dict):
        return isinstance(b, dict) and a.keys() == b.keys() and all(_same(a[k], b[k]) for k in a)
    if isinstance(a, list):
        return isinstance(b, list) and len(a) == len(b) and all(map(_same, a, b))
    if isinstance(a, float) or isinstance(b, float):
        return a is not None and b is not None and math.isclose(a, b, rel_tol=1e-6, abs_tol=1e-9)
    return a == b


@pytest.mark.parametrize("case", sorted(CASES))
def test_predict_outputs_match_the_golden_files(case, tmp_path):
    result = run(case, tmp_path / "out")
    assert result.returncode == 0, result.stderr
    masks, records = outputs(tmp_path / "out")
    golden_masks, golden_records = load(case)

    assert sorted(masks) == sorted(golden_masks)
    pixels = sum(m.size for m in golden_masks.values())
    differ = sum(int((masks[k] != m).sum()) for k, m in golden_masks.items())
    assert differ <= 0.001 * pixels, f"{differ} of {pixels} mask pixels differ from the golden masks"

    ids = ("frame", "index", "time", "sequence", "stamp", "frame_id", "size")
    assert [{k: r.get(k) for k in ids} for r in records] == [{k: r.get(k) for k in ids} for r in golden_records]
    identical = [r for r in golden_records if (masks[_mask_key(case, r)] == golden_masks[_mask_key(case, r)]).all()]
    assert len(identical) * 2 >= len(golden_records), "most frames' masks moved: not a rounding difference"
    by_key = {_mask_key(case, r): r for r in records}
    for record in identical:
        assert _same(by_key[_mask_key(case, record)], record), f"{case}: frame {record['frame']} differs"


def test_the_golden_runs_exercise_what_they_claim():
    """The golden files hold metric ranges, several sequences and obstacles: a comparison of empty
    outputs would pass whatever the code did."""
    _, video = load("video_angles_metres")
    _, bag = load("bag_imu_camera_info")
    for records in (video, bag):
        assert all("edge_distance_m" in r for r in records)
        assert any(o["range_m"] is not None for r in records for o in r["obstacles"])
    _, temporal = load("temporal_folder")
    assert len({r["sequence"] for r in temporal}) == 2
    masks, _ = load("mods_layout")
    assert len(masks) == 6 and all(len(set(m.ravel().tolist()) - {255}) >= 2 for m in masks.values())
    for case in CASES:
        masks, _ = load(case)
        assert {0, 1, 2} <= set().union(*(set(m.ravel().tolist()) for m in masks.values())), case
