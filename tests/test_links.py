"""Links: inside --out a link is a foreign entry (refused, and removed by --overwrite, never followed); in a
source folder each real folder is walked once, so a link back up neither repeats frames nor loops."""

import json
import os

import pytest
from typer.testing import CliRunner

from test_frames import gradient, write_video
from wasr.cli import app
from wasr.imageio import write_image
from wasr.outputs import MANIFEST

LIGHT = ["--random-weights", "--model", "wasr_resnet18", "--size", "64x48", "--backend", "torch"]


def cli(*args):
    return CliRunner().invoke(app, [str(a) for a in args])


@pytest.fixture
def mine(tmp_path):
    """A user's folder of PNGs that no wasr command wrote."""
    folder = tmp_path / "mine"
    for i in range(3):
        write_image(folder / f"{i:05d}.png", gradient(8, 6, shift=i))
    return folder


def contents(folder):
    return {p.name: p.read_bytes() for p in folder.iterdir()}


# -- 1. links inside --out ---------------------------------------------------------------------------------
def test_a_video_runs_masks_are_not_written_or_deleted_through_a_linked_folder(tmp_path, mine):
    video = write_video(tmp_path / "clip.avi", [gradient(96, 72, shift=30 * i) for i in range(2)], fps=5.0)
    before = contents(mine)
    out = tmp_path / "out"
    out.mkdir()
    (out / "clip").symlink_to(mine, target_is_directory=True)
    refused = cli("predict", video, "--out", out, *LIGHT, "--masks")
    assert refused.exit_code == 2, refused.output
    assert f"error: {out}: holds links (clip); wasr never writes or deletes through a link" in refused.output
    assert contents(mine) == before and (out / "clip").is_symlink()
    replaced = cli("predict", video, "--out", out, *LIGHT, "--masks", "--overwrite")
    assert replaced.exit_code == 0, replaced.output
    assert contents(mine) == before  # the link went, never what it pointed to
    assert not (out / "clip").is_symlink() and sorted(p.name for p in (out / "clip").iterdir()) == [
        "00000.png", "00001.png"]


def test_image_outputs_are_not_written_through_a_linked_subfolder(tmp_path, mine):
    frames = tmp_path / "frames"
    write_image(frames / "day" / "00001.jpg", gradient(96, 72))
    out = tmp_path / "out"
    out.mkdir()
    (out / "day").symlink_to(mine, target_is_directory=True)
    (out / "notes.txt").symlink_to(mine / "00000.png")  # a link to a file is a foreign entry too
    before = contents(mine)
    refused = cli("predict", frames, "--out", out, *LIGHT)
    assert refused.exit_code == 2 and "holds links (day, notes.txt)" in refused.output, refused.output
    assert contents(mine) == before
    done = cli("predict", frames, "--out", out, *LIGHT, "--overwrite")
    assert done.exit_code == 0, done.output
    assert contents(mine) == before and not (out / "notes.txt").exists()
    assert (out / "day" / "00001.png").is_file() and not (out / "day").is_symlink()


def test_a_resumed_run_refuses_a_link_made_since(tmp_path, mine):
    frames = tmp_path / "frames"
    write_image(frames / "00001.jpg", gradient(96, 72))
    out = tmp_path / "out"
    assert cli("predict", frames, "--out", out, *LIGHT).exit_code == 0
    (out / "00001.png").unlink()  # the frame is redone
    (out / "00001.png").symlink_to(mine / "00000.png")
    before = contents(mine)
    again = cli("predict", frames, "--out", out, *LIGHT)
    assert again.exit_code == 2 and "holds links (00001.png)" in again.output, again.output
    assert contents(mine) == before


def test_a_video_redone_whole_deletes_only_the_masks_its_manifest_lists(tmp_path):
    video = write_video(tmp_path / "clip.avi", [gradient(96, 72, shift=30 * i) for i in range(2)], fps=5.0)
    out = tmp_path / "out"
    assert cli("predict", video, "--out", out, *LIGHT, "--masks").exit_code == 0
    manifest = json.loads((out / MANIFEST).read_text())
    (out / MANIFEST).write_text(json.dumps(manifest | {"complete": False}))  # as a run stopped early leaves it
    write_image(out / "clip" / "mine.png", gradient(8, 6))  # a user's file, in no manifest
    again = cli("predict", video, "--out", out, *LIGHT, "--masks")
    assert again.exit_code == 0 and "wrote 2 frames" in again.output, again.output
    assert sorted(p.name for p in (out / "clip").iterdir()) == ["00000.png", "00001.png", "mine.png"]


# -- 2. links in a source folder ---------------------------------------------------------------------------
@pytest.fixture
def looped(tmp_path):
    """Two frames, one in a subfolder; links back to the folder itself and a second name for the subfolder."""
    frames = tmp_path / "frames"
    write_image(frames / "00001.jpg", gradient(96, 72))
    write_image(frames / "day" / "00002.jpg", gradient(96, 72, shift=9))
    (frames / "again").symlink_to(".", target_is_directory=True)
    (frames / "alias").symlink_to("day", target_is_directory=True)
    (frames / "day" / "up").symlink_to("..", target_is_directory=True)
    return frames


def frame_names(out):
    return sorted(json.loads(line)["frame"] for line in (out / "detections.jsonl").read_text().splitlines())


def test_a_folder_with_links_back_up_gives_each_frame_once(tmp_path, looped):
    out = tmp_path / "out"
    result = cli("predict", looped, "--out", out, *LIGHT)
    assert result.exit_code == 0 and "wrote 2 frames" in result.output, result.output
    assert frame_names(out) == ["00001", "day/00002"]  # the real folder's name, not the link's


def test_a_recursive_glob_through_links_gives_each_frame_once(tmp_path, looped):
    out = tmp_path / "out"
    result = cli("predict", f"{looped}/**/*.jpg", "--out", out, *LIGHT)
    assert result.exit_code == 0 and "wrote 2 frames" in result.output, result.output
    assert frame_names(out) == ["00001", "day/00002"]


def test_a_folder_linked_from_outside_is_walked(tmp_path):
    elsewhere = tmp_path / "elsewhere"
    write_image(elsewhere / "00003.jpg", gradient(96, 72))
    frames = tmp_path / "frames"
    write_image(frames / "00001.jpg", gradient(96, 72))
    (frames / "cam2").symlink_to(elsewhere, target_is_directory=True)
    (elsewhere / "back").symlink_to(frames, target_is_directory=True)  # a loop through the outside folder
    out = tmp_path / "out"
    result = cli("predict", frames, "--out", out, *LIGHT)
    assert result.exit_code == 0, result.output
    assert frame_names(out) == ["00001", "cam2/00003"]


def test_a_walk_is_bounded_in_depth(tmp_path):
    deep = tmp_path / "frames" / os.path.join(*["d"] * 65)  # wasr.data.frames.MAX_DEPTH is 64
    write_image(deep / "00001.jpg", gradient(96, 72))
    result = cli("predict", tmp_path / "frames", "--out", tmp_path / "out", *LIGHT)
    assert result.exit_code == 2, result.output
    assert f"error: {tmp_path / 'frames'}: folders more than 64 deep" in result.output


def test_a_training_image_folder_follows_folder_links_once(tmp_path, looped):
    from wasr.data.datasets import ImageFolder

    write_image(tmp_path / "elsewhere" / "00003.jpg", gradient(96, 72))
    (looped / "cam2").symlink_to(tmp_path / "elsewhere", target_is_directory=True)
    assert [f.as_posix() for f in ImageFolder(looped).files] == ["00001.jpg", "cam2/00003.jpg", "day/00002.jpg"]


def test_a_lock_file_that_is_a_link_is_never_truncated(tmp_path, mine):
    frames = tmp_path / "frames"
    write_image(frames / "00001.jpg", gradient(96, 72))
    out = tmp_path / "out"
    out.mkdir()
    (out / ".wasr.lock").symlink_to(mine / "00000.png")
    before = contents(mine)
    refused = cli("predict", frames, "--out", out, *LIGHT)
    assert refused.exit_code == 2 and "holds links (.wasr.lock)" in refused.output, refused.output
    assert contents(mine) == before
    assert cli("predict", frames, "--out", out, *LIGHT, "--overwrite").exit_code == 0
    assert contents(mine) == before and not (out / ".wasr.lock").is_symlink()
