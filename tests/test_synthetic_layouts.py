"""Synthetic datasets written in the real layouts, read back through the project's loaders."""

import json
import subprocess
import sys

import numpy as np
import pytest

from wasr.data.datasets import IGNORE_INDEX, LaRS, MaSTr1325, MODS, DatasetError
from wasr.data.frames import open_frames
from wasr.data.synthetic import IGNORE, generate_scenes, generate_sequence
from wasr.data.synthetic.writers import write_lars, write_layout, write_mastr, write_mods, write_sheet, write_video
from wasr.errors import InputError
from wasr.imageio import ImageError, read_image, read_mask, write_image

SMALL = (256, 192)


@pytest.fixture(scope="module")
def mastr(tmp_path_factory):
    root = tmp_path_factory.mktemp("mastr")
    return write_mastr(generate_scenes(5, 6, SMALL), root, val_every=3), list(generate_scenes(5, 6, SMALL))


@pytest.fixture(scope="module")
def mods(tmp_path_factory):
    root = tmp_path_factory.mktemp("mods")
    sequences = [list(generate_sequence(8, 3, SMALL)), list(generate_sequence(9, 2, SMALL, facing="harbour",
                                                                              obstacles=True))]
    return write_mods(sequences, root), sequences


def test_mastr_layout_and_loader(mastr):
    root, frames = mastr
    assert (root / "train_images.txt").read_text().split() == ["0001", "0002", "0004", "0005"]
    assert (root / "val_images.txt").read_text().split() == ["0003", "0006"]
    assert "image_list: train_images.txt" in (root / "mastr1325_train.yaml").read_text()
    data = MaSTr1325(root, "val", imu=True)
    item = data[0]
    truth = frames[2]
    assert item["name"] == "0003" and item["image"].shape == (192, 256, 3)
    expected = truth.labels.copy()
    expected[expected == IGNORE] = IGNORE_INDEX
    assert np.array_equal(item["labels"], expected)  # masks are lossless PNG; 4 becomes the ignore index
    assert np.array_equal(item["imu"], truth.horizon)
    assert np.abs(item["image"].astype(int) - truth.image).mean() < 4  # JPEG
    assert len(MaSTr1325(root)) == 6


def test_mastr_loader_names_bad_masks(mastr, tmp_path):
    root, _ = mastr
    import shutil

    copy = tmp_path / "m"
    shutil.copytree(root, copy)
    write_image(copy / "masks" / "0001m.png", np.full((10, 10), 1, np.uint8))
    with pytest.raises(ImageError, match=r"0001m.png: the mask is 10x10 but its image is 256x192"):
        MaSTr1325(copy)[0]
    write_image(copy / "masks" / "0002m.png", np.full((192, 256), 7, np.uint8))
    with pytest.raises(ImageError, match=r"0002m.png: labels 7 are not MaSTr1325 ids \(0 obstacle"):
        MaSTr1325(copy)[1]
    (copy / "imus" / "0004.png").unlink()
    with pytest.raises(FileNotFoundError, match="0004.png: IMU \\(horizon\\) mask not found"):
        MaSTr1325(copy, imu=True)[3]
    (copy / "images" / "0005.jpg").unlink()
    with pytest.raises(DatasetError, match="1 listed images are missing, e.g. 0005.jpg"):
        MaSTr1325(copy, "train")
    with pytest.raises(DatasetError, match="not a MaSTr1325 folder"):
        MaSTr1325(tmp_path)


def test_mods_layout_matches_the_toolkit(mods):
    root, sequences = mods
    data = json.loads((root / "mods.json").read_text())["dataset"]
    assert data["num_seq"] == 2
    seq = data["sequences"][0]
    folder = seq["path"].strip("/").split("/")[0]
    assert folder == "synth01-00000000-00000002" and seq["num_frames"] == 3
    frame = seq["frames"][1]
    assert set(frame) >= {"image_file_name", "roll", "pitch", "exhaustive", "obstacles", "water_edges"}
    assert (root / "sequences" / folder / "frames" / frame["image_file_name"]).is_file()
    assert (root / "sequences" / folder / "imus" / "00000001L.png").is_file()
    assert (root / "calibration" / "calibration-synth01.yaml").is_file()
    assert (root / "sequence_mapping.txt").read_text().splitlines()[1].endswith(" seq02")
    truth = sequences[0][1]
    assert frame["roll"] == pytest.approx(truth.imu_roll)  # raw IMU, as in MODS
    coverage = json.loads((root / "dextr_coverage.json").read_text())["sequences"][1]["frames"][0]["obstacles"]
    assert {c["id"] for c in coverage} == {o["id"] for o in data["sequences"][1]["frames"][0]["obstacles"]}
    assert all(0 < c["expected_coverage"] <= 1 and 0 <= c["p_above_water_edge"] <= 1 for c in coverage)


def test_mods_loader_returns_zero_based_edges_and_the_calibration(mods):
    root, sequences = mods
    data = MODS(root)
    assert len(data) == 5
    item = data[3]  # second sequence, first frame
    truth = sequences[1][0]
    assert item["sequence"] == "synth02-00000000-00000001" and item["name"] == "00000000L"
    assert len(item["water_edges"]) == len(truth.water_edges)
    for got, want in zip(item["water_edges"], truth.water_edges):  # MODS marks the last land row
        assert np.allclose(got, want - [0, 1])
    assert np.allclose(item["calibration"].K, truth.K) and item["calibration"].size == SMALL
    assert np.array_equal(item["imu"], truth.horizon)
    assert [o["bbox"] for o in item["obstacles"]] == [o.bbox for o in truth.obstacles]


def test_mods_loader_names_what_is_missing(mods, tmp_path):
    import shutil

    root, _ = mods
    copy = tmp_path / "mods"
    shutil.copytree(root, copy)
    (copy / "calibration" / "calibration-synth02.yaml").unlink()
    with pytest.raises(DatasetError, match="calibration-synth02.yaml: calibration of sequence synth02-"):
        MODS(copy)
    (copy / "sequences" / "synth01-00000000-00000002" / "frames" / "00000001L.jpg").unlink()
    with pytest.raises(DatasetError, match="1 frames listed in mods.json are missing, e.g. 00000001L.jpg"):
        MODS(copy)


def test_lars_layout_and_panoptic_masks(tmp_path):
    frames = list(generate_scenes(12, 3, SMALL, obstacles=True))
    root = write_lars(frames, tmp_path / "lars" / "train")
    data = LaRS(root)
    assert len(data) == 3
    for item, truth in zip(data, frames):
        expected = truth.labels.copy()
        expected[expected == IGNORE] = IGNORE_INDEX
        assert np.array_equal(item["labels"], expected)
        panoptic = read_image(root / "panoptic_masks" / f"{truth.name}.png")
        instance = panoptic[..., 1].astype(int) + 256 * panoptic[..., 2].astype(int)
        assert np.array_equal(instance, truth.instances)
        ids = panoptic[..., 0].astype(int) + 256 * panoptic[..., 1].astype(int) + 65536 * panoptic[..., 2].astype(int)
        segments = json.loads((root / "panoptic_annotations.json").read_text())["annotations"]
        listed = {s["id"] for a in segments if a["file_name"] == f"{truth.name}.png" for s in a["segments_info"]}
        assert set(np.unique(ids)) - {0} <= listed
        assert set(np.unique(panoptic[..., 0])) <= {0, 1, 3, 5, 11, 12, 13, 14, 15, 19}
    annotations = json.loads((root / "panoptic_annotations.json").read_text())
    assert len(annotations["annotations"]) == 3
    assert {c["id"] for c in annotations["categories"]} >= {1, 3, 5, 11, 14, 15}


def test_video_with_its_imu_log_reproduces_the_horizon_through_wasr_horizon(tmp_path):
    frames = list(generate_sequence(21, 6, SMALL, fps=5.0))
    video = write_video(frames, tmp_path / "run.mp4", fps=5.0)
    assert len(open_frames(video)) == 6
    truth = json.loads((tmp_path / "run_truth.json").read_text())
    offsets = truth["imu_offsets"]
    result = subprocess.run([sys.executable, "-m", "wasr", "horizon", str(video), "-c",
                             str(tmp_path / "run_calibration.yaml"), "--imu-log", str(tmp_path / "run_imu.csv"),
                             "--roll-offset", str(offsets["roll"]), "--pitch-offset", str(offsets["pitch"]),
                             "--out", str(tmp_path / "run_imus")],
                            capture_output=True, text=True)
    assert result.returncode == 0, result.stderr
    for frame in frames:
        mask = read_mask(tmp_path / "run_imus" / f"{frame.name}.png")
        disagree = (mask != frame.horizon).mean()
        assert disagree < 0.01  # only the IMU noise (0.15 degrees) separates them


def test_synth_cli_writes_layouts_and_guards_folders(tmp_path):
    def synth(*args):
        return subprocess.run([sys.executable, "-m", "wasr", "synth", *map(str, args)], capture_output=True, text=True)

    out = tmp_path / "set"
    result = synth("--layout", "mastr", "--out", out, "--frames", 3, "--seed", 2, "--size", "128x96")
    assert result.returncode == 0, result.stderr
    assert len(MaSTr1325(out)) == 3 and MaSTr1325(out)[0]["image"].shape == (96, 128, 3)
    again = synth("--layout", "mastr", "--out", out, "--frames", 3)
    assert again.returncode == 2 and "is not empty" in again.stderr and "give --overwrite" in again.stderr
    assert synth("--layout", "mastr", "--out", out, "--frames", 2, "--overwrite").returncode == 0
    bad = synth("--layout", "coco", "--out", tmp_path / "x")
    assert bad.returncode == 2 and "mastr" in bad.stderr
    result = synth("--layout", "mods", "--out", tmp_path / "mods", "--frames", 2, "--num-sequences", 2, "--size", "128x96")
    assert result.returncode == 0 and len(MODS(tmp_path / "mods")) == 4


def test_write_layout_is_wasr_synth_and_refuses_what_it_refuses(tmp_path):
    seen = []
    assert write_layout("mods", tmp_path / "m", frames=2, size=(64, 48), sequences=2,
                        progress=lambda done, total: seen.append((done, total))) == 4
    assert len(MODS(tmp_path / "m")) == 4 and seen[-1] == (4, 4)
    for kwargs, message in (({"layout": "coco"}, "layout 'coco': choose mastr, mods, lars, video, rosbag"),
                            ({"layout": "mods", "context": 2}, "the mods layout is a sequence already"),
                            ({"layout": "video", "frames": 0}, "frames 0, sequences 2, size 512x384, context 0: "
                                                               "the counts and the size must be positive"),
                            ({"layout": "mastr", "size": (0, 48)}, "size 0x48"),
                            ({"layout": "lars", "context": -1}, "the context 0 or more")):
        with pytest.raises(InputError, match=message):
            write_layout(out=tmp_path / "x", **kwargs)
    assert not (tmp_path / "x").exists()
    with pytest.raises(InputError, match="is not empty"):
        write_layout("mods", tmp_path / "m", frames=1, size=(64, 48))
    with pytest.raises(InputError, match="at least one scene"):
        write_sheet(tmp_path / "sheet.png", frames=0)
