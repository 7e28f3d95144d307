"""`wasr evaluate` on the inputs a user really has: a real MODS download (no sequence mapping in it),
dataset files whose names climb out, and broken annotation or calibration files. Each ends in a
clear error naming the file and the entry (exit 2), never a traceback or a made-up score."""

import json
import math
import shutil
from pathlib import Path

import numpy as np
import pytest
from typer.testing import CliRunner

from wasr.cli import app
from wasr.data.datasets import MaSTr1325
from wasr.errors import InputError
from wasr.geometry import mods_offsets
from wasr.imageio import write_image
from wasr.data.mods import sequence_folder

CASE = Path(__file__).parent / "data" / "toolkit_cases"
FIRST = "synth01-00000000-00000005"
REAL = "kope100-00006790-00007090"  # seq01 in the toolkit's table


def evaluate(*args):
    return CliRunner().invoke(app, ["evaluate", "--workers", "1", *map(str, args)])


def mods_copy(tmp_path) -> tuple[Path, Path]:
    dataset, predictions = tmp_path / "mods", tmp_path / "pred"
    shutil.copytree(CASE / "mods", dataset)
    shutil.copytree(CASE / "mods_predictions", predictions)
    return dataset, predictions


def edit_json(path: Path, change) -> None:
    data = json.loads(path.read_text())
    change(data)
    path.write_text(json.dumps(data))


def frames_of(data):
    return data["dataset"]["sequences"][0]["frames"]


def as_real_download(tmp_path) -> tuple[Path, Path]:
    """The fixture's first sequence as a real MODS folder has it: a toolkit sequence name, the calibration
    of its prefix, and no sequence_mapping.txt or imu_offsets.json."""
    dataset, predictions = mods_copy(tmp_path)
    edit_json(dataset / "mods.json", lambda d: d["dataset"].update(
        sequences=[{**d["dataset"]["sequences"][0], "path": f"/{REAL}/frames/"}]))
    edit_json(dataset / "dextr_coverage.json", lambda d: d.update(sequences=d["sequences"][:1]))
    for name in ("sequence_mapping.txt", "imu_offsets.json"):
        (dataset / name).unlink()
    (dataset / "sequences" / FIRST).rename(dataset / "sequences" / REAL)
    (dataset / "calibration" / "calibration-synth01.yaml").rename(dataset / "calibration" / "calibration-kope100.yaml")
    (predictions / FIRST).rename(predictions / REAL)
    return dataset, predictions


# 1. a real MODS folder has no sequence mapping: the package carries the toolkit's

def test_a_real_mods_folder_without_a_mapping_gets_the_toolkits_offsets(tmp_path):
    dataset, predictions = as_real_download(tmp_path)
    result = evaluate("--dataset", dataset, "--predictions", predictions, "--out", tmp_path / "out")
    assert result.exit_code == 0, result.stderr  # today: "sequence mapping not found"
    summary = json.loads((tmp_path / "out" / "summary.json").read_text())
    o, d = summary["obstacles"]["overall"], summary["obstacles"]["danger_zone"]
    # the fixture's first sequence as the toolkit scored it with seq01's offsets; none would give (0, 5, 0)
    assert (o["tp"], o["fp"], o["fn"]) == (5, 6, 7) and (d["tp"], d["fp"], d["fn"]) == (1, 5, 3)
    none = evaluate("--dataset", dataset, "--predictions", predictions, "--offsets", "none", "--out", tmp_path / "n")
    d = json.loads((tmp_path / "n" / "summary.json").read_text())["obstacles"]["danger_zone"]
    assert none.exit_code == 0 and (d["tp"], d["fp"], d["fn"]) == (0, 5, 0)


def test_a_sequence_missing_from_the_toolkits_table_is_named_with_the_choices(tmp_path):
    dataset, predictions = mods_copy(tmp_path)
    mapping = (dataset / "sequence_mapping.txt").rename(tmp_path / "mapping.txt")
    result = evaluate("--dataset", dataset, "--predictions", predictions, "--out", tmp_path / "out")
    assert result.exit_code == 2
    message = " ".join(result.stderr.split())
    assert f"sequence {FIRST} is not in the MODS toolkit's sequence mapping (its 94 sequences)" in message
    assert "--mapping FILE" in message and "--offsets file" in message and "--offsets none" in message
    given = evaluate("--dataset", dataset, "--predictions", predictions, "--mapping", mapping, "--out", tmp_path / "m")
    assert given.exit_code == 0 and "47.5%" in given.stdout  # the toolkit's figures with its seq01..03 offsets
    file = evaluate("--dataset", dataset, "--predictions", predictions, "--offsets", "file", "--out", tmp_path / "f")
    assert file.exit_code == 0, file.stderr
    both = evaluate("--dataset", dataset, "--predictions", predictions, "--offsets", "none", "--mapping", mapping,
                    "--out", tmp_path / "b")
    assert both.exit_code == 2 and "give one or the other" in both.stderr


def test_the_carried_table_is_the_toolkits(tmp_path):
    from wasr.data.mods import read_sequence_mapping, toolkit_sequence_mapping

    table = toolkit_sequence_mapping()
    assert len(table) == 94 and sorted(table.values()) == list(range(1, 95))
    assert table[REAL] == 1 and table["kope103-00028030-00030100"] == 32 and table["stru02-00118250-00118800"] == 94
    assert mods_offsets(table["stru02-00118250-00118800"]).pitch == pytest.approx(math.degrees(-0.063))
    bad = tmp_path / "mapping.txt"
    bad.write_text(f"{REAL} seq01\nkope100-00011830-00012500 2\n")
    with pytest.raises(InputError, match=r"mapping.txt, line 2: expected '<sequence folder> seqNN', got"):
        read_sequence_mapping(bad)


# 4. names read from dataset files never resolve outside the dataset

@pytest.mark.parametrize("path", ["/../frames/", "/./frames/", "//", "/..\\..\\x/frames/"])
def test_a_sequence_path_that_climbs_out_is_refused(tmp_path, path):
    dataset, predictions = mods_copy(tmp_path)
    edit_json(dataset / "mods.json", lambda d: d["dataset"]["sequences"][1].update(path=path))
    result = evaluate("--dataset", dataset, "--predictions", predictions, "--out", tmp_path / "out")
    assert result.exit_code == 2 and f"sequence 2, path {path!r}" in result.stderr.replace("\n", " ")
    assert "refused" in result.stderr
    from wasr.inference.predict import prepare  # the write side reads the same entries: refused first
    from wasr.inference.spec import PredictSpec
    from wasr.models import get_config

    with pytest.raises(InputError, match="sequence 2, path"):
        prepare(PredictSpec(dataset, tmp_path / "written", layout="mods"), get_config("wasr_resnet18_imu"))
    assert not (tmp_path / "written").exists() and not (tmp_path / "frames").exists()


def test_sequence_folder_takes_only_a_plain_name():
    assert sequence_folder({"path": f"/{REAL}/frames/"}) == REAL
    for path in ("/../frames/", "", "/", "..", "/./", "C:/x", None, 3):
        with pytest.raises(InputError, match="path"):
            sequence_folder({"id": 7, "path": path})


def test_an_image_name_that_climbs_out_is_refused(tmp_path):
    dataset, predictions = mods_copy(tmp_path)
    edit_json(dataset / "mods.json", lambda d: frames_of(d)[2].update(image_file_name="../../../00000002L.jpg"))
    result = evaluate("--dataset", dataset, "--predictions", predictions, "--out", tmp_path / "out")
    assert result.exit_code == 2
    assert f"sequence {FIRST}, frame 2: image_file_name: '../../../00000002L.jpg'" in result.stderr.replace("\n", " ")


def test_lars_names_that_climb_out_are_refused(tmp_path):
    split = tmp_path / "val"
    shutil.copytree(CASE / "lars", split)
    lines = (split / "image_list.txt").read_text().splitlines()
    (split / "image_list.txt").write_text("\n".join(lines[:2] + ["../../etc/0003"] + lines[3:]) + "\n")
    result = evaluate("--protocol", "lars", "--dataset", split, "--predictions", CASE / "lars_predictions",
                      "--out", tmp_path / "o")
    assert result.exit_code == 2 and "image_list.txt, line 3: '../../etc/0003' is not a name inside" in result.stderr
    shutil.copy(CASE / "lars" / "image_list.txt", split / "image_list.txt")
    edit_json(split / "panoptic_annotations.json", lambda d: d["images"][1].update(file_name="/tmp/0002.jpg"))
    result = evaluate("--protocol", "lars", "--dataset", split, "--predictions", CASE / "lars_predictions",
                      "--out", tmp_path / "o")
    assert result.exit_code == 2 and "images[1].file_name: '/tmp/0002.jpg' is not a name inside" in result.stderr


def test_a_mastr_split_list_that_climbs_out_is_refused(tmp_path):
    root = tmp_path / "mastr"
    (root / "images").mkdir(parents=True)
    (root / "masks").mkdir()
    write_image(tmp_path / "secret.jpg", np.zeros((8, 8, 3), np.uint8))  # beside the dataset, reachable by '..'
    (root / "train_images.txt").write_text("../../secret\n")
    with pytest.raises(InputError, match=r"train_images.txt, line 1: '../../secret' is not a name inside"):
        MaSTr1325(root, "train")


# 8. broken files are errors naming the file and the field, not tracebacks

CALIBRATION = CASE / "mods" / "calibration" / "calibration-synth01.yaml"


@pytest.mark.parametrize("change, message", [
    (lambda t: t.replace("data: [ 256, 192 ]", "data: [ 0, 0 ]"), "imageSize must be the image size"),
    (lambda t: t.split("imageSize")[0] + "imageSize: null\n", "imageSize must be the image size"),
    (lambda t: t[:len(t) // 2], "not a readable OpenCV FileStorage file (truncated or malformed"),
    (lambda t: t.replace("data: [ 0., 0., 0., 0., 0. ]", "data: [ .nan, 0., 0., 0., 0. ]"),
     "D1 holds values that are not finite numbers"),
    (lambda t: t.replace("data: [ 0., 0., 0., 0., 0. ]", "data: [ 0., .inf, 0., 0., 0. ]"),
     "D1 holds values that are not finite numbers"),
    (lambda t: t.replace("207.41275870678177, 0., 125", ".nan, 0., 125"), "M1 holds values that are not finite"),
])
def test_a_broken_calibration_is_named(tmp_path, change, message):
    dataset, predictions = mods_copy(tmp_path)
    target = dataset / "calibration" / CALIBRATION.name
    target.write_text(change(CALIBRATION.read_text()))
    result = evaluate("--dataset", dataset, "--predictions", predictions, "--out", tmp_path / "out")
    assert result.exit_code == 2, result.stdout  # today: tracebacks, or exit 0 with a wrong danger zone
    assert f"calibration-synth01.yaml: {message}" in " ".join(result.stderr.split())
    assert not (tmp_path / "out").exists()


@pytest.mark.parametrize("change, message", [
    (lambda d: frames_of(d)[0].pop("roll"), "frame 00000000L: roll/pitch missing or not a number"),
    (lambda d: frames_of(d)[1].update(pitch="3"), "frame 00000001L: roll/pitch missing"),
    (lambda d: frames_of(d)[0]["obstacles"][0].pop("bbox"), "frame 00000000L, obstacle 0: bbox is 'missing'"),
    (lambda d: frames_of(d)[0]["obstacles"][1].update(bbox=[1, 2, 3]), "obstacle 1: bbox is [1, 2, 3]"),
    (lambda d: frames_of(d)[0]["obstacles"][1].update(bbox=[-4, 2, 3, 3]), "obstacle 1: bbox is [-4, 2, 3, 3]"),
    (lambda d: frames_of(d)[0]["obstacles"][0].pop("area"), "obstacle 0: area is 'missing'"),
    (lambda d: frames_of(d)[0]["obstacles"][0].update(type=None), "obstacle 0: type is None"),
    (lambda d: frames_of(d)[0].update(obstacles={"a": 1}), "frame 00000000L: obstacles is not a list"),
    (lambda d: frames_of(d)[0]["water_edges"][0].update(x_axis="1 2 3"), "frame 00000000L, water edge 0: expected"),
    (lambda d: frames_of(d)[0]["water_edges"][0]["y_axis"].pop(), "water edge 0: expected x_axis and y_axis"),
    (lambda d: frames_of(d)[0].update(water_edges=None), "water_edges is not a list"),
    (lambda d: frames_of(d)[3].pop("image_file_name"), "frame 3: image_file_name: expected a name"),
    (lambda d: d["dataset"]["sequences"][0].pop("frames"), f"sequence {FIRST}: frames is missing"),
    (lambda d: d["dataset"]["sequences"].append(7), "sequence 3: expected an object, got int"),
    (lambda d: d["dataset"].update(sequences={"x": 1}), "expected dataset.sequences, a list"),
])
def test_a_malformed_mods_json_is_named(tmp_path, change, message):
    dataset, predictions = mods_copy(tmp_path)
    edit_json(dataset / "mods.json", change)
    result = evaluate("--dataset", dataset, "--predictions", predictions, "--out", tmp_path / "out")
    assert result.exit_code == 2, (result.stdout, result.exception)  # today: KeyError/TypeError tracebacks
    assert "mods.json: " in result.stderr and message in " ".join(result.stderr.split())


@pytest.mark.parametrize("change, message", [
    (lambda d: d["sequences"].pop(), "expected sequences, one entry per sequence of mods.json (3); it has 2"),
    (lambda d: d["sequences"][1]["frames"].pop(), "sequence 1: expected frames, one entry per frame of mods.json (6)"),
    (lambda d: d["sequences"][0]["frames"][2]["obstacles"][0].pop("expected_coverage"),
     "sequence 0, frame 2: expected obstacles, a list of objects with id, p_above_water_edge and expected_coverage"),
    (lambda d: d.clear(), "expected sequences"),
])
def test_a_dextr_coverage_file_that_does_not_fit_mods_json_is_named(tmp_path, change, message):
    dataset, predictions = mods_copy(tmp_path)
    edit_json(dataset / "dextr_coverage.json", change)
    result = evaluate("--dataset", dataset, "--predictions", predictions, "--out", tmp_path / "out")
    assert result.exit_code == 2, (result.stdout, result.exception)
    assert f"dextr_coverage.json: {message}" in " ".join(result.stderr.split())


@pytest.mark.parametrize("change, message", [
    (lambda d: d["annotations"][0]["segments_info"][3].pop("category_id"),
     "annotations[0].segments_info[3]: expected integers id and category_id"),
    (lambda d: d["annotations"][1]["segments_info"][0].update(id="4"), "annotations[1].segments_info[0]"),
    (lambda d: d["annotations"][2].pop("segments_info"), "annotations[2]: segments_info is missing"),
    (lambda d: d["annotations"][2].update(image_id=99), "annotations[2]: expected the image_id of one of the images"),
    (lambda d: d["images"][0].pop("file_name"), "images[0]: expected id and file_name"),
])
def test_a_malformed_lars_annotation_file_is_named(tmp_path, change, message):
    split = tmp_path / "val"
    shutil.copytree(CASE / "lars", split)
    edit_json(split / "panoptic_annotations.json", change)
    result = evaluate("--protocol", "lars", "--dataset", split, "--predictions", CASE / "lars_predictions",
                      "--out", tmp_path / "o")
    assert result.exit_code == 2, (result.stdout, result.exception)  # today: KeyError tracebacks
    assert "panoptic_annotations.json: not a LaRS panoptic annotation file" in result.stderr
    assert message in " ".join(result.stderr.split())


def test_an_out_that_names_a_file_is_refused_before_the_evaluation(tmp_path):
    dataset, _ = mods_copy(tmp_path)
    (tmp_path / "empty").mkdir()  # the evaluation itself would stop at this: no predictions
    out = tmp_path / "results.json"
    out.write_text("keep me")
    for target in (out, out / "sub"):
        result = evaluate("--dataset", dataset, "--predictions", tmp_path / "empty", "--out", target)
        assert result.exit_code == 2 and f"--out {target}: {out} is a file" in " ".join(result.stderr.split())
    assert out.read_text() == "keep me"


# 12. found by fuzzing: frames one pixel wide

def test_frames_one_pixel_wide_are_scored(tmp_path):
    from wasr.data.synthetic.writers import write_calibration

    folder, h = "narrow-00000000-00000001", 40
    frames = [{"id": i, "image_file_name": f"{i:08d}L.jpg", "roll": 0.0, "pitch": 0.0, "exhaustive": 1,
               "obstacles": [], "water_edges": []} for i in range(2)]
    (tmp_path / "mods").mkdir()
    (tmp_path / "mods" / "mods.json").write_text(json.dumps({"dataset": {"sequences": [
        {"id": 1, "path": f"/{folder}/frames/", "exhaustive": 1, "frames": frames}]}}))
    write_calibration(tmp_path / "mods" / "calibration" / "calibration-narrow.yaml",
                      np.array([[50.0, 0, 0], [0, 50.0, 20], [0, 0, 1]]), (1, h))
    prediction = np.zeros((h, 1, 3), np.uint8)
    prediction[:20] = (0, 255, 0)  # sky, then an obstacle column: a blob the FP stage looks at
    for frame in frames:
        stem = frame["image_file_name"][:-4]
        write_image(tmp_path / "mods" / "sequences" / folder / "imus" / f"{stem}.png",
                    (np.arange(h)[:, None] >= 20).astype(np.uint8))
        write_image(tmp_path / "pred" / folder / f"{stem}.png", prediction)
    result = evaluate("--dataset", tmp_path / "mods", "--predictions", tmp_path / "pred", "--offsets", "none",
                      "--out", tmp_path / "out")
    assert result.exit_code == 0, (result.stderr, result.exception)  # today: IndexError
    summary = json.loads((tmp_path / "out" / "summary.json").read_text())
    assert summary["frames"] == 2 and summary["obstacles"]["overall"]["tp"] == 0


# what a new user gets wrong next: named, with the fix

def test_a_wrong_folder_or_a_misspelt_sequence_is_named(tmp_path):
    dataset, predictions = mods_copy(tmp_path)
    result = evaluate("--dataset", dataset, "--predictions", tmp_path / "nowhere", "--out", tmp_path / "o")
    assert result.exit_code == 2 and "nowhere: the predictions folder does not exist" in result.stderr
    (predictions / FIRST).rename(predictions / "synth1-00000000-00000005")
    result = evaluate("--dataset", dataset, "--predictions", predictions, "--out", tmp_path / "o")
    assert result.exit_code == 2 and "6 of 18 prediction files are missing" in result.stderr
    assert "holds synth1-00000000-00000005, which belong to no frame of the dataset" in result.stderr
    result = evaluate("--dataset", CASE / "lars", "--predictions", CASE / "lars_predictions", "--out", tmp_path / "o")
    assert result.exit_code == 2 and "it has image_list.txt: a LaRS folder (--protocol lars)" in result.stderr
    result = evaluate("--dataset", dataset / "sequences", "--predictions", predictions, "--out", tmp_path / "o")
    assert result.exit_code == 2 and f"its parent {dataset} has mods.json" in result.stderr


def test_missing_horizon_masks_and_an_ignore_mask_of_another_size_are_named(tmp_path):
    dataset, predictions = mods_copy(tmp_path)
    ignore = dataset / "sequences" / "synth02-00000000-00000005" / "ignore_mask.png"
    write_image(ignore, np.zeros((100, 100), np.uint8))
    result = evaluate("--dataset", dataset, "--predictions", predictions, "--out", tmp_path / "o")
    assert result.exit_code == 2 and f"{ignore}: the ignore mask is 100x100 but the frames are 256x192" in " ".join(
        result.stderr.split())
    shutil.rmtree(dataset / "sequences" / FIRST / "imus")
    result = evaluate("--dataset", dataset, "--predictions", predictions, "--out", tmp_path / "o")
    assert result.exit_code == 2 and "6 horizon masks (imus/) of the frames to score are missing" in result.stderr


def test_a_rerun_replaces_the_earlier_evaluation_and_keeps_what_others_wrote(tmp_path):
    dataset, predictions = mods_copy(tmp_path)
    out = tmp_path / "eval"
    assert evaluate("--dataset", dataset, "--predictions", predictions, "--out", out).exit_code == 0
    assert (out / "sequences.csv").is_file()
    lars = evaluate("--protocol", "lars", "--dataset", CASE / "lars", "--predictions", CASE / "lars_predictions",
                    "--out", out)
    assert lars.exit_code == 0, lars.output
    assert not (out / "sequences.csv").exists()  # the MODS run's table is not left beside LaRS scores
    assert json.loads((out / "summary.json").read_text())["protocol"] == "lars"
    (out / "notes.txt").write_text("mine")
    refused = evaluate("--dataset", dataset, "--predictions", predictions, "--out", out)
    assert refused.exit_code == 2 and "notes.txt" in refused.stderr
    assert json.loads((out / "summary.json").read_text())["protocol"] == "lars"  # nothing was touched


def test_a_rerun_that_fails_keeps_the_earlier_evaluation(tmp_path):
    dataset, predictions = mods_copy(tmp_path)
    out = tmp_path / "eval"
    assert evaluate("--dataset", dataset, "--predictions", predictions, "--out", out).exit_code == 0
    before = {name: (out / name).read_bytes() for name in ("summary.json", "frames.csv", "sequences.csv")}
    (tmp_path / "empty").mkdir()
    failed = evaluate("--dataset", dataset, "--predictions", tmp_path / "empty", "--out", out)
    assert failed.exit_code == 2
    assert {name: (out / name).read_bytes() for name in before} == before  # nothing lost to the failed run
