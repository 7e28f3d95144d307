"""Image files and frame sources: folders, single images, videos; clear errors for bad files."""

import cv2
import numpy as np
import pytest

from wasr.data.frames import open_frames, read_frame_times
from wasr.errors import InputError
from wasr.imageio import ImageError, read_image, read_mask, write_image


def gradient(w=64, h=48, shift=0):
    x = np.linspace(0, 255, w, dtype=np.float32)[None, :, None]
    y = np.linspace(0, 255, h, dtype=np.float32)[:, None, None]
    return np.concatenate([np.broadcast_to(x, (h, w, 1)), np.broadcast_to(y, (h, w, 1)),
                           np.full((h, w, 1), shift, np.float32)], axis=2).astype(np.uint8)


def write_video(path, frames, fps=10.0):
    h, w = frames[0].shape[:2]
    writer = cv2.VideoWriter(str(path), cv2.VideoWriter_fourcc(*"MJPG"), fps, (w, h))
    for frame in frames:
        writer.write(cv2.cvtColor(frame, cv2.COLOR_RGB2BGR))
    writer.release()
    return path


def test_png_round_trip_keeps_rgb_order_and_values(tmp_path):
    image = gradient()
    path = write_image(tmp_path / "a.png", image)
    assert np.array_equal(read_image(path), image)
    mask = (image[..., 0] > 100).astype(np.uint8)
    assert np.array_equal(read_mask(write_image(tmp_path / "m.png", mask)), mask)
    assert sorted(p.name for p in tmp_path.iterdir()) == ["a.png", "m.png"]  # no temporaries left


def test_corrupt_and_missing_images_name_the_file(tmp_path):
    (tmp_path / "broken.jpg").write_bytes(b"\xff\xd8\xff\xe0 not really a jpeg")
    with pytest.raises(ImageError, match="broken.jpg: not a readable image"):
        read_image(tmp_path / "broken.jpg")
    (tmp_path / "empty.png").write_bytes(b"")
    with pytest.raises(ImageError, match="empty.png: not a readable image"):
        read_image(tmp_path / "empty.png")
    with pytest.raises(FileNotFoundError, match="absent.png: image not found"):
        read_image(tmp_path / "absent.png")


def test_a_colour_file_is_not_a_mask(tmp_path):
    write_image(tmp_path / "rgb.png", gradient())
    with pytest.raises(ImageError, match="rgb.png: a mask must be a single-channel 8-bit image, got 3"):
        read_mask(tmp_path / "rgb.png")


def test_folder_frames_come_sorted_with_times_from_names_when_asked(tmp_path):
    for name in ("1700000000.50", "1700000000.00", "1700000000.25"):
        write_image(tmp_path / f"{name}.jpg", gradient())
    (tmp_path / "notes.txt").write_text("not a frame")
    assert [f.time for f in open_frames(tmp_path)] == [None, None, None]  # a number in a name is no time unasked
    frames = list(open_frames(tmp_path, "names"))
    assert [f.name for f in frames] == ["1700000000.00", "1700000000.25", "1700000000.50"]
    assert [f.time for f in frames] == [1700000000.0, 1700000000.25, 1700000000.5]
    assert frames[0].image.shape == (48, 64, 3)


def test_frame_times_file_overrides_names(tmp_path):
    write_image(tmp_path / "frames" / "0001.jpg", gradient())
    (tmp_path / "times.csv").write_text("frame,timestamp\n0001.jpg,12.5\n")
    times = read_frame_times(tmp_path / "times.csv")
    assert times == {"0001": 12.5}
    assert next(iter(open_frames(tmp_path / "frames", times))).time == 12.5
    (tmp_path / "bad.csv").write_text("frame,timestamp\n0001.jpg,soon\n")
    with pytest.raises(ValueError, match="bad.csv, line 2: expected 'frame,timestamp'"):
        read_frame_times(tmp_path / "bad.csv")


def test_video_frames_are_numbered_and_timed_by_the_frame_rate(tmp_path):
    path = write_video(tmp_path / "clip.avi", [gradient(shift=40 * i) for i in range(5)], fps=4.0)
    source = open_frames(path)
    frames = list(source)
    assert source.fps == 4.0 and open_frames(write_image(tmp_path / "still.png", gradient())).fps is None
    assert len(source) == 5 and [f.name for f in frames] == ["00000", "00001", "00002", "00003", "00004"]
    assert [f.time for f in frames] == [0.0, 0.25, 0.5, 0.75, 1.0]
    assert abs(int(frames[3].image[..., 2].mean()) - 120) < 12  # RGB order kept through the codec


def test_bad_sources_are_named(tmp_path):
    with pytest.raises(InputError, match="no images"):
        open_frames(tmp_path)
    with pytest.raises(FileNotFoundError, match="no such image, folder or matching files"):
        open_frames(tmp_path / "missing")
    (tmp_path / "junk.mp4").write_bytes(b"\x00" * 100)
    with pytest.raises(ImageError, match="junk.mp4: not a readable video"):
        open_frames(tmp_path / "junk.mp4")


def test_frame_times_are_keyed_by_the_path_below_the_source(tmp_path):
    """Two subfolders may hold frames of the same file name: each gets its own time."""
    for folder in ("a", "b"):
        write_image(tmp_path / "in" / folder / "00001.png", gradient())
    (tmp_path / "times.csv").write_text("frame,timestamp\na/00001.png,10.5\nb/00001,20.25\n")
    times = read_frame_times(tmp_path / "times.csv")
    assert times == {"a/00001": 10.5, "b/00001": 20.25}
    assert [(f.name, f.time) for f in open_frames(tmp_path / "in", times)] == [("a/00001", 10.5), ("b/00001", 20.25)]
    (tmp_path / "twice.csv").write_text("frame,timestamp\na/00001.png,10.5\nb/00001.png,11\na/00001,12\n")
    with pytest.raises(InputError, match=r"twice.csv, line 4: frame a/00001 has a time already \(line 2\)"):
        read_frame_times(tmp_path / "twice.csv")
    (tmp_path / "numbers.csv").write_text("1700000000.250,3\n")  # a numeric name keeps its digits
    assert read_frame_times(tmp_path / "numbers.csv") == {"1700000000.250": 3.0}


def test_frame_times_that_miss_a_frame_are_an_error_not_a_fallback_to_its_name(tmp_path):
    """A frame the CSV does not name got its file name as its time (0001 -> 1 s) without a word."""
    for name in ("0001", "0002"):
        write_image(tmp_path / "in" / f"{name}.png", gradient())
    times = {"0001": 100.0, "elsewhere": 5.0}
    with pytest.raises(InputError, match=r"no row for 1 of the 2 frames \(first: 0002\)"):
        open_frames(tmp_path / "in", times)
    video = write_video(tmp_path / "clip.avi", [gradient(shift=30 * i) for i in range(3)], fps=5.0)
    with pytest.raises(InputError, match="frame 00001: the frame-times file has no row for it"):
        list(open_frames(video, {"00000": 7.0}))


def test_a_recursive_listing_leaves_out_outputs_inside_the_source(tmp_path):
    from wasr.outputs import MANIFEST

    for name in ("f0", "sub/f1", "pred/f0", "imus/f0", "old/f0"):
        write_image(tmp_path / "in" / f"{name}.png", gradient())
    (tmp_path / "in" / "old" / MANIFEST).write_text("{}")  # an earlier run's outputs
    exclude = (tmp_path / "in" / "pred", tmp_path / "in" / "imus")
    assert open_frames(tmp_path / "in", exclude=exclude).names == ["f0", "sub/f1"]
    assert open_frames(str(tmp_path / "in" / "**" / "*.png"), exclude=exclude).names == ["f0", "sub/f1"]
    (tmp_path / "in" / MANIFEST).write_text("{}")  # the source itself may be a wasr output (wasr synth's)
    assert len(open_frames(tmp_path / "in", exclude=exclude)) == 2
