"""`wasr predict` sources: cameras, streams (a local MJPEG server), videos, folders and globs; --stride,
--max-frames; Ctrl-C finishes the frame in hand and leaves every output complete."""

import json
import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import pytest

from mjpeg_server import MjpegServer
from test_frames import gradient, write_video
from test_video_out import video_codec
from wasr.data.frames import Capture, ImageFiles, open_frames, sequence_name, source_kind
from wasr.errors import InputError
from wasr.imageio import ImageError, write_image
from wasr.outputs import MANIFEST

IN_SUBPROCESS = "WASR_TEST_IN_SUBPROCESS"  # set in the child process a test starts to run itself

LIGHT = ["--random-weights", "--model", "wasr_resnet18", "--size", "64x48", "--backend", "torch"]


def run_predict(*args, **kwargs):
    return subprocess.run([sys.executable, "-m", "wasr", "predict", *map(str, args)], capture_output=True, text=True,
                          **kwargs)


def lines(path):
    return [json.loads(line) for line in Path(path).read_text().splitlines()]


@pytest.mark.parametrize("text, kind, name", [
    ("0", "camera", "camera0"), ("/dev/video2", "camera", "camera2"),
    ("rtsp://10.0.0.5:554/main", "stream", "10.0.0.5_554_main"),
    ("http://127.0.0.1:8080/stream.mjpg", "stream", "127.0.0.1_8080_stream.mjpg"),
    ("frames/*.jpg", "images", "*"), ("some/folder", "images", "folder"),
])
def test_a_source_is_named_by_its_text(text, kind, name):
    assert source_kind(text) == kind
    assert sequence_name(text) == name


def test_a_video_is_a_file_with_a_video_suffix(tmp_path):
    video = write_video(tmp_path / "clip.avi", [gradient(shift=i) for i in range(3)])
    assert source_kind(video) == "video" and source_kind(tmp_path / "absent.avi") == "images"


def test_a_folder_named_as_a_camera_stays_a_folder(tmp_path, monkeypatch):
    monkeypatch.chdir(tmp_path)
    (tmp_path / "1").mkdir()
    assert source_kind("1") == "images" and source_kind("2") == "camera"


def test_a_missing_camera_is_named_before_the_model_is_built(tmp_path):
    with pytest.raises(InputError, match=r"camera /dev/video97: no such device \(/dev/video97 does not exist\)"):
        Capture("/dev/video97")
    with pytest.raises(InputError, match=r"camera 97: no such device \(/dev/video97"):
        open_frames("97")
    start = time.perf_counter()
    result = run_predict("/dev/video97", "--out", tmp_path / "o", *LIGHT)
    assert result.returncode == 2 and "error: camera /dev/video97: no such device" in result.stderr
    assert not (tmp_path / "o").exists()
    assert time.perf_counter() - start < 60  # no model was built (a loose bound: the machine is shared)


def test_a_stream_that_cannot_be_opened_is_named():
    import socket

    with socket.socket() as s:  # a port nobody listens on
        s.bind(("127.0.0.1", 0))
        port = s.getsockname()[1]
    with pytest.raises(ImageError, match=rf"http://127.0.0.1:{port}/x.mjpg: the stream cannot be opened"):
        Capture(f"http://127.0.0.1:{port}/x.mjpg", timeout_s=3)


def test_a_stream_is_live_timed_by_the_clock_with_stride_and_max_frames():
    with MjpegServer(max_frames=60) as server:
        before = time.time()
        frames = list(Capture(server.url, stride=3, max_frames=4))
    assert [f.index for f in frames] == [0, 3, 6, 9] and [f.name for f in frames] == ["00000", "00003", "00006",
                                                                                      "00009"]
    assert all(f.live and f.sequence == sequence_name(server.url) for f in frames)
    assert all(before <= f.time <= time.time() for f in frames) and frames == sorted(frames, key=lambda f: f.time)
    assert frames[0].image.shape == (72, 96, 3)


def test_video_frames_with_stride_and_max_frames(tmp_path):
    video = write_video(tmp_path / "clip.avi", [gradient(shift=40 * i) for i in range(7)], fps=4.0)
    frames = list(open_frames(video, stride=2, max_frames=3))
    assert [(f.name, f.index, f.time, f.sequence, f.live) for f in frames] == [
        ("00000", 0, 0.0, "clip", False), ("00002", 2, 0.5, "clip", False), ("00004", 4, 1.0, "clip", False)]
    assert [f.image[0, 0, 2] for f in frames] == pytest.approx([0, 80, 160], abs=6)  # the frames kept, in order
    with pytest.raises(InputError, match="stride 0"):
        open_frames(video, stride=0)


def test_folder_and_glob_frames_name_their_subfolder_as_sequence(tmp_path):
    for folder in ("a", "b"):
        for i in range(3):
            write_image(tmp_path / "in" / folder / f"{i}.png", gradient(shift=i))
    frames = ImageFiles(tmp_path / "in", stride=2)
    assert frames.names == ["a/0", "a/2", "b/1"] and frames.indices == [0, 2, 4]
    assert [(f.sequence, f.index, f.live) for f in frames] == [("a", 0, False), ("a", 2, False), ("b", 4, False)]
    globbed = open_frames(str(tmp_path / "in" / "*" / "1.png"), max_frames=1)
    assert isinstance(globbed, ImageFiles) and globbed.names == ["a/1"]
    assert [f.sequence for f in ImageFiles(tmp_path / "in" / "a" / "0.png")] == [""]  # at the root: no sequence


def test_predict_a_video_with_stride_writes_a_line_per_frame_and_an_h264_overlay(tmp_path):
    video = write_video(tmp_path / "clip.avi", [gradient(96, 72, shift=30 * i) for i in range(7)], fps=6.0)
    result = run_predict(video, "--out", tmp_path / "o", *LIGHT, "--stride", 2, "--overlay", "--masks",
                         "--palette", "mods")
    assert result.returncode == 0, result.stderr
    assert "start-up" in result.stdout and "frames/s" in result.stdout and "wall" in result.stdout
    records = lines(tmp_path / "o" / "detections.jsonl")
    assert [(r["frame"], r["index"], r["sequence"]) for r in records] == [(f"{i:05d}", i, "clip") for i in (0, 2, 4, 6)]
    assert [r["time"] for r in records] == pytest.approx([i / 6 for i in (0, 2, 4, 6)])
    assert all("water_edge" in r and "obstacles" in r for r in records)
    info = video_codec(tmp_path / "o" / "clip_overlay.mp4")
    assert info["codec"] == "h264" and info["pix_fmt"] == "yuv420p" and info["frames"] == 4
    assert info["duration_s"] == pytest.approx(3 * 2 / 6, abs=0.01)  # the source's pace over the stride
    assert sorted(p.name for p in (tmp_path / "o" / "clip").glob("*.png")) == [f"{i:05d}.png" for i in (0, 2, 4, 6)]
    manifest = json.loads((tmp_path / "o" / MANIFEST).read_text())
    assert manifest["complete"] and manifest["settings"]["stride"] == 2 and "max_frames" not in manifest["settings"]
    rerun = run_predict(video, "--out", tmp_path / "o", *LIGHT, "--stride", 3, "--overlay")
    assert rerun.returncode == 2 and "stride: 2 -> 3" in rerun.stderr  # another selection is another run


def test_predict_a_folder_with_max_frames_then_more(tmp_path):
    for i in range(5):
        write_image(tmp_path / "in" / f"f{i}.png", gradient(96, 72, shift=40 * i))
    result = run_predict(tmp_path / "in", "--out", tmp_path / "o", *LIGHT, "--max-frames", 2, "--overlay")
    assert result.returncode == 0, result.stderr
    assert [(r["frame"], r["index"], r["time"]) for r in lines(tmp_path / "o" / "detections.jsonl")] == [
        ("f0", 0, None), ("f1", 1, None)]
    assert sorted(p.name for p in (tmp_path / "o").glob("*.png")) == ["f0.png", "f1.png"]


def _run_apart(test: str, tmp_path) -> bool:
    """Run ``test`` in a fresh interpreter (True: it ran there, and passed): a SIGINT sent to the process
    in which the whole suite has loaded OpenCV's and PyAV's FFmpeg, OpenVINO and NNCF once crashed
    it (a segmentation fault in CI)."""
    if os.environ.get(IN_SUBPROCESS):
        return False
    inner = subprocess.run([sys.executable, "-m", "pytest", "-q", "-p", "no:cacheprovider", f"{__file__}::{test}",
                            "--basetemp", str(tmp_path / "inner")], env={**os.environ, IN_SUBPROCESS: "1"},
                           capture_output=True, text=True, timeout=600)
    assert inner.returncode == 0 and "1 passed" in inner.stdout, inner.stdout[-4000:] + inner.stderr[-2000:]
    return True


def interrupt_after_two(done, total):
    if done == 2:
        os.kill(os.getpid(), signal.SIGINT)  # as Ctrl-C would


def test_the_stop_signal_finishes_the_frame_in_hand_and_a_rerun_continues(tmp_path):
    if _run_apart("test_the_stop_signal_finishes_the_frame_in_hand_and_a_rerun_continues", tmp_path):
        return
    from wasr.inference.detector import Detector
    from wasr.inference.predict import predict
    from wasr.inference.spec import PredictSpec

    for i in range(4):
        write_image(tmp_path / "in" / f"f{i}.png", gradient(96, 72, shift=40 * i))
    detector = Detector("wasr_resnet18", backend="torch", size=(64, 48))
    before = signal.getsignal(signal.SIGINT)  # SIG_IGN where the suite runs as a background job
    run = predict(detector, PredictSpec(str(tmp_path / "in"), tmp_path / "o"), progress=interrupt_after_two)
    assert run.interrupted and run.written == 2
    assert [r["frame"] for r in lines(tmp_path / "o" / "detections.jsonl")] == ["f0", "f1"]
    assert signal.getsignal(signal.SIGINT) is before  # the handler is given back
    rest = predict(detector, PredictSpec(str(tmp_path / "in"), tmp_path / "o"))
    assert (rest.skipped, rest.written, rest.interrupted) == (2, 2, False)

    video = write_video(tmp_path / "clip.avi", [gradient(96, 72, shift=30 * i) for i in range(6)], fps=5.0)
    run = predict(detector, PredictSpec(str(video), tmp_path / "v", overlay=True), progress=interrupt_after_two)
    assert run.interrupted and run.written == 2 and not run.failed  # not reported as a truncated file
    assert video_codec(tmp_path / "v" / "clip_overlay.mp4")["frames"] == 2  # finalised, it plays
    assert not json.loads((tmp_path / "v" / MANIFEST).read_text())["complete"]  # stopped early: to be redone
    earlier, during = (tmp_path / "v" / "detections.jsonl").read_text(), []
    redo = predict(detector, PredictSpec(str(video), tmp_path / "v", overlay=True),
                   progress=lambda done, total: during.append((tmp_path / "v" / "detections.jsonl").read_text()))
    assert (redo.written, redo.skipped, redo.interrupted) == (6, 0, False)
    assert during == [earlier] * 6  # the earlier outputs stay until the new ones replace them at the end
    assert len(lines(tmp_path / "v" / "detections.jsonl")) == 6
    assert video_codec(tmp_path / "v" / "clip_overlay.mp4")["frames"] == 6
    done = predict(detector, PredictSpec(str(video), tmp_path / "v", overlay=True))
    assert (done.written, done.skipped) == (0, 6)  # done whole: skipped


def test_the_stop_signal_stops_a_bag_and_a_mods_run_cleanly(tmp_path):
    if _run_apart("test_the_stop_signal_stops_a_bag_and_a_mods_run_cleanly", tmp_path):
        return
    pytest.importorskip("mcap_ros2")
    from wasr.data.rosbag import Bag
    from wasr.data.synthetic import generate_sequence
    from wasr.data.synthetic.writers import ROSBAG_TOPICS, write_mods, write_rosbag
    from wasr.inference.detector import Detector
    from wasr.inference.predict import predict
    from wasr.inference.sources.bag import BagOptions
    from wasr.inference.spec import PredictSpec

    detector = Detector("wasr_resnet18_imu", backend="torch", size=(64, 48))
    bag = write_rosbag(generate_sequence(4, 4, (64, 48)), tmp_path / "run.mcap")
    options = BagOptions(ROSBAG_TOPICS["image"], ROSBAG_TOPICS["imu"], ROSBAG_TOPICS["camera_info"])
    before = signal.getsignal(signal.SIGINT)
    run = predict(detector, PredictSpec(bag, tmp_path / "b", bag=options), progress=interrupt_after_two)
    assert run.interrupted and run.written == 2
    assert Bag(tmp_path / "b" / "run.wasr.mcap").counts["/wasr/labels"] == 2  # finalised with the frames done
    assert [(r["frame"], r["index"]) for r in lines(tmp_path / "b" / "detections.jsonl")] == [("00000", 0), ("00001", 1)]
    assert not json.loads((tmp_path / "b" / MANIFEST).read_text())["complete"]
    assert signal.getsignal(signal.SIGINT) is before
    redo = predict(detector, PredictSpec(bag, tmp_path / "b", bag=options))
    assert (redo.written, redo.skipped, redo.interrupted) == (4, 0, False)  # a stopped bag is redone whole
    assert predict(detector, PredictSpec(bag, tmp_path / "b", bag=options)).skipped == 4  # a finished one is skipped

    dataset = write_mods([generate_sequence(5, 4, (64, 48))], tmp_path / "mods")
    run = predict(detector, PredictSpec(dataset, tmp_path / "m", layout="mods"), progress=interrupt_after_two)
    assert run.interrupted and run.written == 2 and len(list((tmp_path / "m").rglob("*.png"))) == 2
    rest = predict(detector, PredictSpec(dataset, tmp_path / "m", layout="mods"))
    assert (rest.skipped, rest.written, rest.interrupted) == (2, 2, False)  # MODS continues per frame


def _wait_for_lines(path, count, process, seconds=300):
    deadline = time.monotonic() + seconds
    while time.monotonic() < deadline and process.poll() is None:
        if path.is_file() and len(path.read_text().splitlines()) >= count:
            return True
        time.sleep(0.2)
    return False


def test_ctrl_c_stops_a_stream_run_with_every_output_complete(tmp_path):
    out = tmp_path / "o"
    with MjpegServer(fps=15.0, max_frames=4000, lifetime_s=400) as server:
        process = subprocess.Popen([sys.executable, "-m", "wasr", "predict", server.url, "--out", str(out), *LIGHT,
                                    "--overlay", "--masks"], stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
        try:
            started = _wait_for_lines(out / "detections.jsonl", 3, process)
            process.send_signal(signal.SIGINT)
            stdout, stderr = process.communicate(timeout=120)
        finally:
            if process.poll() is None:
                process.kill()
        recorded = (out / "detections.jsonl").read_text()
        again = run_predict(server.url, "--out", out, *LIGHT, "--overlay", "--masks", "--max-frames", 2, timeout=120)
        assert again.returncode == 2 and "--overwrite" in again.stderr, again.stderr  # another recording
        assert (out / "detections.jsonl").read_text() == recorded  # the first one is kept whole
    assert started, stderr
    assert process.returncode == 0, stderr
    assert "wrote" in stdout and "start-up" in stdout and "frames/s" in stdout
    name = sequence_name(server.url)
    records = lines(out / "detections.jsonl")
    assert len(records) >= 3 and all(r["sequence"] == name for r in records)
    assert [r["index"] for r in records] == sorted({r["index"] for r in records})
    assert all(isinstance(r["time"], float) and r["time"] > 1.6e9 for r in records)  # the wall clock
    info = video_codec(out / f"{name}_overlay.mp4")
    assert info["codec"] == "h264" and info["frames"] == len(records)
    assert len(list((out / name).glob("*.png"))) == len(records)
    manifest = json.loads((out / MANIFEST).read_text())
    assert manifest["complete"] and f"{name}_overlay.mp4" in manifest["files"]
    assert "detections.jsonl" in manifest["files"] and not list(out.glob(".*tmp-*"))


@pytest.mark.skipif(__import__("torch").cuda.is_available(), reason="this machine has a CUDA GPU")
def test_device_cuda_without_a_gpu_is_an_error(tmp_path):
    write_image(tmp_path / "in" / "a.png", gradient())
    result = run_predict(tmp_path / "in", "--out", tmp_path / "o", *LIGHT, "--device", "cuda")
    assert result.returncode == 2 and "error: device 'cuda': PyTorch sees no CUDA GPU here" in result.stderr


def test_a_stream_that_stops_delivering_is_a_failure_not_an_end(tmp_path):
    """A camera or stream that closes (or times out) midway is said, with exit status 1; the frames read are kept."""
    with MjpegServer(fps=20.0, max_frames=5) as server:
        result = run_predict(server.url, "--out", tmp_path / "o", *LIGHT, "--masks", timeout=300)
    assert result.returncode == 1, result.stderr
    records = lines(tmp_path / "o" / "detections.jsonl")
    assert 0 < len(records) <= 5
    assert f"failed: {server.url}: the stream stopped delivering frames after {len(records)}" in result.stderr
    assert len(list((tmp_path / "o" / sequence_name(server.url)).glob("*.png"))) == len(records)
    with MjpegServer(fps=20.0, max_frames=60) as server:  # --max-frames reached: a normal end
        enough = run_predict(server.url, "--out", tmp_path / "p", *LIGHT, "--max-frames", 2, timeout=300)
    assert enough.returncode == 0 and "failed" not in enough.stderr, enough.stderr


@pytest.fixture
def web_server(tmp_path):
    """A plain HTTP file server on 127.0.0.1 for ``tmp_path / "www"``: yields its base URL."""
    import functools
    import threading
    from http.server import SimpleHTTPRequestHandler, ThreadingHTTPServer

    class Quiet(SimpleHTTPRequestHandler):
        def log_message(self, *args):
            pass

    (tmp_path / "www").mkdir()
    server = ThreadingHTTPServer(("127.0.0.1", 0), functools.partial(Quiet, directory=str(tmp_path / "www")))
    threading.Thread(target=server.serve_forever, daemon=True).start()
    try:
        yield f"http://127.0.0.1:{server.server_address[1]}"
    finally:
        server.shutdown()
        server.server_close()


def test_a_video_file_on_a_web_server_is_a_video_not_a_live_stream(tmp_path, web_server):
    write_video(tmp_path / "www" / "clip.avi", [gradient(96, 72, shift=30 * i) for i in range(5)], fps=5.0)
    url = f"{web_server}/clip.avi"
    assert source_kind(url) == "video" and sequence_name(url) == "clip"
    assert source_kind(f"{web_server}/stream.mjpg") == "stream" and source_kind("rtsp://cam/a.mp4") == "stream"
    result = run_predict(url, "--out", tmp_path / "o", *LIGHT, "--stride", 2, timeout=300)
    assert result.returncode == 0, result.stderr
    records = lines(tmp_path / "o" / "detections.jsonl")
    assert [(r["frame"], r["time"]) for r in records] == [("00000", 0.0), ("00002", 0.4), ("00004", 0.8)]  # media time
    assert json.loads((tmp_path / "o" / MANIFEST).read_text())["settings"]["source"] == url
    again = run_predict(url, "--out", tmp_path / "o", *LIGHT, "--stride", 2, timeout=300)
    assert again.returncode == 0 and "skipped 3 already done" in again.stdout, again.stdout + again.stderr


def test_a_video_rerun_with_the_same_settings_keeps_the_finished_outputs(tmp_path):
    video = write_video(tmp_path / "clip.avi", [gradient(96, 72, shift=30 * i) for i in range(4)], fps=5.0)
    out = tmp_path / "o"
    assert run_predict(video, "--out", out, *LIGHT, "--overlay", "--masks").returncode == 0
    before = {p.relative_to(out).as_posix(): (p.stat().st_mtime_ns, p.read_bytes())
              for p in out.rglob("*") if p.is_file() and not p.name.startswith(".wasr")}
    assert set(before) == {"detections.jsonl", "clip_overlay.mp4", *(f"clip/0000{i}.png" for i in range(4))}
    again = run_predict(video, "--out", out, *LIGHT, "--overlay", "--masks")
    assert again.returncode == 0 and "wrote 0 frames" in again.stdout and "skipped 4 already done" in again.stdout
    after = {p.relative_to(out).as_posix(): (p.stat().st_mtime_ns, p.read_bytes())
             for p in out.rglob("*") if p.is_file() and not p.name.startswith(".wasr")}
    assert after == before  # untouched


def test_predict_serves_a_stream_run_to_a_foxglove_client(tmp_path):
    """`wasr predict URL --foxglove 127.0.0.1:PORT`: a client on 127.0.0.1 is served the run's channels while it
    runs, each message logged at its frame's time (a stream's: the wall clock); the files on disk as without it."""
    pytest.importorskip("foxglove")
    aiohttp = pytest.importorskip("aiohttp")
    import asyncio
    import socket
    import struct

    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        port = s.getsockname()[1]

    async def client():
        for _ in range(200):
            try:
                async with aiohttp.ClientSession() as session, session.ws_connect(
                        f"ws://127.0.0.1:{port}", protocols=["foxglove.sdk.v1"]) as ws:
                    channels = {}
                    while len(channels) < 4:
                        message = json.loads((await ws.receive(timeout=30)).data)
                        if message["op"] == "advertise":
                            channels |= {c["topic"]: c for c in message["channels"]}
                    await ws.send_str(json.dumps({"op": "subscribe", "subscriptions": [
                        {"id": 3, "channelId": channels["/wasr/water_edge"]["id"]}]}))
                    while True:
                        message = await ws.receive(timeout=60)
                        if message.type == aiohttp.WSMsgType.BINARY and message.data[0] == 1:
                            return channels, struct.unpack_from("<IQ", message.data, 1)
            except aiohttp.ClientConnectorError:
                await asyncio.sleep(0.1)  # not serving yet
        raise AssertionError("the live view never served")

    out = tmp_path / "o"
    with MjpegServer(fps=15.0, max_frames=4000, lifetime_s=400) as server:
        before = time.time_ns()
        process = subprocess.Popen([sys.executable, "-m", "wasr", "predict", server.url, "--out", str(out), *LIGHT,
                                    "--foxglove", f"127.0.0.1:{port}"], stdout=subprocess.PIPE,
                                   stderr=subprocess.PIPE, text=True)
        try:
            assert process.stdout.readline().strip().endswith(f"Foxglove live view on ws://127.0.0.1:{port}")
            channels, (subscription, log_time) = asyncio.run(client())
            process.send_signal(signal.SIGINT)
            stdout, stderr = process.communicate(timeout=120)
        finally:
            if process.poll() is None:
                process.kill()
    assert process.returncode == 0, stderr
    assert set(channels) == {"/wasr/image", "/wasr/overlay", "/wasr/obstacles", "/wasr/water_edge"}
    assert subscription == 3 and before < log_time < time.time_ns()
    records = lines(out / "detections.jsonl")
    assert records and sorted(p.name for p in out.iterdir() if not p.name.startswith(".")) == ["detections.jsonl"]
    assert log_time in {round(r["time"] * 1e9) for r in records}  # the message was one of the run's frames


def test_predict_refuses_a_foxglove_address_that_is_none(tmp_path):
    write_image(tmp_path / "a.png", gradient())
    result = run_predict(tmp_path / "a.png", "--out", tmp_path / "o", *LIGHT, "--foxglove", "localhost:port")
    assert result.returncode == 2 and "error: --foxglove 'localhost:port': give [HOST:]PORT" in result.stderr
    assert not (tmp_path / "o").exists()
