"""`wasr horizon`, run as a user runs it, and the library call behind it."""

import json
import subprocess
import sys

import numpy as np
import pytest

from test_frames import gradient, write_video
from wasr.data.horizon_masks import AngleOptions, fixed_angles, write_horizon_masks, write_source_masks
from wasr.errors import InputError
from wasr.geometry import Calibration, horizon_mask
from wasr.data.frames import open_frames
from wasr.imageio import read_image, read_mask, write_image

K_FULL = [[1012.5, 0.0, 641.3], [0.0, 1012.5, 472.8], [0.0, 0.0, 1.0]]


def run(*args):
    return subprocess.run([sys.executable, "-m", "wasr", "horizon", *map(str, args)],
                          capture_output=True, text=True)


@pytest.fixture
def calibration(tmp_path):
    path = tmp_path / "camera.json"
    path.write_text(json.dumps({"fx": 1012.5, "fy": 1012.5, "cx": 641.3, "cy": 472.8,
                                "width": 1278, "height": 958}))
    return path


@pytest.fixture
def frames(tmp_path):
    folder = tmp_path / "seq" / "frames"
    for i in range(3):
        write_image(folder / f"{10.0 + i * 0.5:.2f}.jpg", gradient(128, 96, shift=50 * i))
    return folder


def expected(roll, pitch, size=(128, 96)):
    K = Calibration(np.array(K_FULL), size=(1278, 958)).for_size(size).K
    return horizon_mask(roll, pitch, K, size)


def test_fixed_angles_write_mastr_style_masks_and_overlays(tmp_path, calibration, frames):
    result = run(frames, "-c", calibration, "--roll", 4, "--pitch", -1.5, "--overlay-dir", tmp_path / "check",
                 "--out", tmp_path / "seq" / "imus")
    assert result.returncode == 0, result.stderr
    masks = sorted((tmp_path / "seq" / "imus").glob("*.png"))
    assert [m.name for m in masks] == ["10.00.png", "10.50.png", "11.00.png"]
    for path in masks:
        mask = read_mask(path)
        assert mask.shape == (96, 128) and set(np.unique(mask)) == {0, 1}
        assert np.array_equal(mask, expected(4, -1.5))  # K scaled from 1278x958 to the frames
    overlay = read_image(tmp_path / "check" / "10.50.jpg")
    assert overlay.shape == (96, 128, 3)
    assert np.abs(overlay.astype(int) - read_image(frames / "10.50.jpg")).max() > 100  # the line is drawn
    assert "wrote 3 masks" in result.stdout


def test_imu_log_is_interpolated_at_frame_times_with_offsets(tmp_path, calibration, frames):
    log = tmp_path / "imu.csv"
    log.write_text("timestamp,roll,pitch\n9.0,0,0\n11.0,8,-4\n")
    out = tmp_path / "masks"
    result = run(frames, "-c", calibration, "--imu-log", log, "--max-gap", 2, "--roll-offset", 1, "--pitch-offset", -1,
                 "--out", out, "--frame-times", "names")
    assert result.returncode == 0, result.stderr
    # frame 10.50 s: roll 6, pitch -3 from the log; minus the offsets: 5, -2
    assert np.array_equal(read_mask(out / "10.50.png"), expected(5.0, -2.0))
    assert np.array_equal(read_mask(out / "10.00.png"), expected(3.0, -1.0))


def test_video_frames_take_their_times_from_the_frame_rate(tmp_path, calibration):
    video = write_video(tmp_path / "run.avi", [gradient(128, 96, shift=20 * i) for i in range(4)], fps=2.0)
    log = tmp_path / "imu.csv"
    log.write_text("timestamp,roll,pitch\n100.0,0,0\n102.0,-10,6\n")
    out = tmp_path / "run_imus"
    result = run(video, "-c", calibration, "--imu-log", log, "--max-gap", 2, "--clock-offset", 100.0, "--out", out)
    assert result.returncode == 0, result.stderr
    assert sorted(p.name for p in out.glob("*.png")) == ["00000.png", "00001.png", "00002.png", "00003.png"]
    assert np.array_equal(read_mask(out / "00003.png"), expected(-7.5, 4.5))  # t = 1.5 s


def test_mods_json_angles_by_sequence_folder(tmp_path, calibration):
    folder = tmp_path / "sequences" / "kope100-00006790-00007090" / "frames"
    write_image(folder / "00006790L.jpg", gradient(128, 96))
    mods = tmp_path / "mods.json"
    mods.write_text(json.dumps({"dataset": {"sequences": [{
        "path": "/kope100-00006790-00007090/frames/", "num_frames": 1,
        "frames": [{"image_file_name": "00006790L.jpg", "roll": 2.0, "pitch": 3.0}]}]}}))
    result = run(folder, "-c", calibration, "--mods-json", mods, "--offsets", "toolkit", "--out", folder.parent / "imus")
    assert result.returncode == 0, result.stderr
    mask = read_mask(folder.parent / "imus" / "00006790L.png")
    offset_roll, offset_pitch = np.degrees(0.039), np.degrees(-0.073)
    assert np.array_equal(mask, expected(2.0 - offset_roll, 3.0 - offset_pitch))


@pytest.mark.parametrize("args, message", [
    ([], "give the angles one way"),
    (["--roll", 1, "--imu-log", "x.csv"], "give the angles one way"),
    (["--roll", 120], "roll of 120 degrees is beyond"),
    (["--imu-log", "{log}", "--frame-times", "names"], "frame time 10.000 s is outside the IMU log"),
    (["--imu-log", "{log}"], "frame 10.00 has no time: give a frame-times CSV"),
])
def test_bad_requests_fail_with_a_reason(tmp_path, calibration, frames, args, message):
    log = tmp_path / "late.csv"
    log.write_text("timestamp,roll,pitch\n50,0,0\n60,0,0\n")
    args = [str(a).format(log=log) for a in args]
    result = run(frames, "-c", calibration, *args, "--out", tmp_path / "masks")
    assert result.returncode == 2 and message in result.stderr, result.stderr


def test_a_corrupt_frame_is_named_and_earlier_masks_are_kept(tmp_path, calibration, frames):
    (frames / "10.75.jpg").write_bytes(b"garbage")
    result = run(frames, "-c", calibration, "--roll", 0, "--pitch", 0, "--out", frames.parent / "imus")
    assert result.returncode == 2 and "10.75.jpg: not a readable image" in result.stderr
    assert sorted(p.name for p in (frames.parent / "imus").glob("*.png")) == ["10.00.png", "10.50.png"]


def test_library_call_reports_progress_and_angles(tmp_path, frames):
    seen = []
    camera = Calibration(np.array(K_FULL), size=(1278, 958))
    run_ = write_horizon_masks(open_frames(frames), camera, fixed_angles(1.0, 2.0), tmp_path / "out",
                               progress=lambda done, total: seen.append((done, total)))
    assert seen == [(1, 3), (2, 3), (3, 3)]
    assert run_.frames == [("10.00", 1.0, 2.0), ("10.50", 1.0, 2.0), ("11.00", 1.0, 2.0)]


def test_a_datasets_own_masks_are_never_replaced(tmp_path, calibration, frames):
    imus = frames.parent / "imus"
    write_image(imus / "10.00.png", np.ones((96, 128), np.uint8))  # shipped with the dataset
    refused = run(frames, "-c", calibration, "--roll", 0, "--pitch", 0, "--overwrite", "--out", imus)
    assert refused.returncode == 2 and "no wasr command wrote" in refused.stderr and "10.00.png" in refused.stderr
    assert read_mask(imus / "10.00.png").min() == 1 and len(list(imus.glob("*.png"))) == 1
    out = tmp_path / "mine"
    assert run(frames, "-c", calibration, "--roll", 0, "--pitch", 0, "--out", out).returncode == 0
    again = run(frames, "-c", calibration, "--roll", 3, "--pitch", 0, "--out", out)
    assert again.returncode == 2 and "--overwrite" in again.stderr
    assert run(frames, "-c", calibration, "--roll", 3, "--pitch", 0, "--out", out, "--overwrite").returncode == 0
    assert np.array_equal(read_mask(out / "10.00.png"), expected(3, 0))


def test_a_nested_folder_gets_masks_with_the_names_predict_looks_for(tmp_path, calibration):
    import wasr

    for day in ("day1", "day2"):
        for i in range(2):
            write_image(tmp_path / "trip" / day / f"{i:05d}.jpg", gradient(128, 96, shift=50 * i))
    result = run(tmp_path / "trip", "-c", calibration, "--roll", 1, "--pitch", 0.5, "--out", tmp_path / "imus")
    assert result.returncode == 0 and "wrote 4 masks" in result.stdout, result.stderr
    masks = sorted(p.relative_to(tmp_path / "imus").as_posix() for p in (tmp_path / "imus").rglob("*.png"))
    assert masks == ["day1/00000.png", "day1/00001.png", "day2/00000.png", "day2/00001.png"]
    globbed = run(str(tmp_path / "trip" / "*" / "00001.jpg"), "-c", calibration, "--roll", 1, "--pitch", 0.5,
                  "--out", tmp_path / "globbed")
    assert globbed.returncode == 0 and "wrote 2 masks" in globbed.stdout, globbed.stderr
    weights = wasr.save_weights(wasr.build_model("wasr_resnet18_imu"), tmp_path / "imu.safetensors")
    predicted = subprocess.run([sys.executable, "-m", "wasr", "predict", str(tmp_path / "trip"), "--out",
                                str(tmp_path / "pred"), "--weights", str(weights), "--size", "64x48", "--backend",
                                "torch", "--imu-dir", str(tmp_path / "imus")], capture_output=True, text=True)
    assert predicted.returncode == 0 and "wrote 4 frames" in predicted.stdout, predicted.stderr


def test_a_live_source_is_refused(tmp_path, calibration):
    result = run("rtsp://127.0.0.1:9/x", "-c", calibration, "--roll", 0, "--pitch", 0, "--out", tmp_path / "m")
    assert result.returncode == 2 and "a live source has no end to write masks for" in result.stderr


def test_write_source_masks_is_wasr_horizon_and_refuses_what_it_refuses(tmp_path, calibration, frames):
    run_ = write_source_masks(str(frames), calibration, AngleOptions(roll=4, pitch=-1.5), frames.parent / "imus")
    assert run_.out_dir == frames.parent / "imus" and len(run_.frames) == 3
    assert run_.lines()[1] == "roll 4.00 to 4.00 deg, pitch -1.50 to -1.50 deg (after offsets 0.000, 0.000)"
    with pytest.raises(InputError, match="a live source has no end to write masks for"):
        write_source_masks("rtsp://127.0.0.1:9/x", calibration, AngleOptions(roll=0, pitch=0), tmp_path / "m")
    with pytest.raises(InputError, match="give the angles one way"):
        write_source_masks(str(frames), calibration, AngleOptions(), out=tmp_path / "none")
    assert not (tmp_path / "none").exists()


def test_the_output_folder_is_required(tmp_path, calibration, frames):
    result = run(frames, "-c", calibration, "--roll", 0, "--pitch", 0)
    assert result.returncode == 2 and "Missing option '--out'" in result.stderr
    assert not (frames.parent / "imus").exists() and sorted(p.name for p in frames.parent.iterdir()) == ["frames"]


def test_a_numbered_frame_is_not_a_time_unless_asked(tmp_path, calibration):
    folder = tmp_path / "numbered"
    for i in (8, 9):
        write_image(folder / f"{i:05d}.jpg", gradient(128, 96))
    log = tmp_path / "imu.csv"
    log.write_text("timestamp,roll,pitch\n0,0,0\n10,10,0\n")
    untimed = run(folder, "-c", calibration, "--imu-log", log, "--out", tmp_path / "a")
    assert untimed.returncode == 2 and "frame 00008 has no time" in untimed.stderr, untimed.stderr
    timed = run(folder, "-c", calibration, "--imu-log", log, "--max-gap", 20, "--frame-times", "names",
                "--out", tmp_path / "b")
    assert timed.returncode == 0, timed.stderr
    assert np.array_equal(read_mask(tmp_path / "b" / "00008.png"), expected(8.0, 0.0))  # 00008 read as 8.0 s
    write_image(folder / "dawn.jpg", gradient(128, 96))
    named = run(folder, "-c", calibration, "--imu-log", log, "--frame-times", "names", "--out", tmp_path / "c")
    assert named.returncode == 2 and "frame dawn: --frame-times names reads each file name as its time in " \
                                     "seconds, and 'dawn' is not a number" in named.stderr, named.stderr
    assert not (tmp_path / "c").exists()


def test_a_variable_frame_rate_video_takes_each_frames_presentation_time(tmp_path, calibration):
    from wasr.videoio import H264Writer

    times = [0.0, 0.1, 0.5, 0.6, 1.7]  # a phone's recording: the frame rate it states (4.5 fps) fits none
    with H264Writer(tmp_path / "vfr.mp4", fps=10) as writer:
        for i, t in enumerate(times):
            writer.write(gradient(128, 96, shift=30 * i), t)
    assert [f.time for f in open_frames(tmp_path / "vfr.mp4")] == pytest.approx(times)
    assert [f.time for f in open_frames(tmp_path / "vfr.mp4", stride=2)] == pytest.approx(times[::2])
    log = tmp_path / "imu.csv"
    log.write_text("timestamp,roll,pitch\n0,0,0\n2,20,0\n")
    result = run(tmp_path / "vfr.mp4", "-c", calibration, "--imu-log", log, "--max-gap", 3, "--out", tmp_path / "m")
    assert result.returncode == 0, result.stderr
    for i, t in enumerate(times):  # roll 10 deg per second of media time
        assert np.array_equal(read_mask(tmp_path / "m" / f"{i:05d}.png"), expected(10.0 * t, 0.0)), t
