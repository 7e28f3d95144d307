"""Videos that play: H.264 (yuv420p, even size) in MP4, checked by decoding it and by headless Chromium;
overlays carry a legend and the frame's time."""

import shutil

import numpy as np
import pytest

from test_frames import gradient
from wasr.data.frames import Frame
from wasr.inference.sinks.files import frame_caption
from wasr.postprocess import postprocess
from wasr.videoio import H264Writer
from wasr.viz import OVERLAY_LEGEND, WATER_TINT, detection_overlay

CHROMIUM = shutil.which("chromium")
CHROMIUM_FLAGS = ["--no-sandbox", "--disable-gpu", "--disable-quic", "--no-first-run",
                  "--disable-background-networking", "--disable-component-update", "--disable-sync",
                  "--autoplay-policy=no-user-gesture-required"]


def video_codec(path) -> dict:
    """What a video file holds, read by decoding it: ``codec``, ``pix_fmt``, ``width``, ``height``,
    ``frames`` (decoded) and ``duration_s``."""
    import av

    with av.open(str(path)) as container:
        stream = container.streams.video[0]
        frames = [frame for frame in container.decode(stream)]
        context = stream.codec_context
        duration = float(frames[-1].time) if frames and frames[-1].time is not None else 0.0
        return {"codec": context.name, "pix_fmt": context.pix_fmt, "width": context.width, "height": context.height,
                "frames": len(frames), "duration_s": duration}


def clip(path, size=(97, 71), frames=12, times=None):
    with H264Writer(path, fps=12.0) as writer:
        for i in range(frames):
            writer.write(gradient(*size, shift=20 * i), None if times is None else times[i])
    return path


def test_frames_of_odd_size_become_an_even_yuv420p_h264_file(tmp_path):
    path = clip(tmp_path / "a.mp4")
    assert video_codec(path) == {"codec": "h264", "pix_fmt": "yuv420p", "width": 98, "height": 72, "frames": 12,
                                 "duration_s": pytest.approx(11 / 12, abs=0.002)}
    assert [p.name for p in tmp_path.iterdir()] == ["a.mp4"]  # no temporary left
    import av

    with av.open(str(path)) as container:  # the picture survives the encoding (padding repeats the edge)
        first = next(container.decode(video=0)).to_ndarray(format="rgb24")
    assert np.abs(first[:71, :97].astype(int) - gradient(97, 71)).mean() < 6
    assert np.abs(first[:, 97].astype(int) - first[:, 96]).mean() < 6


def test_a_live_source_keeps_its_pace_and_a_failed_writer_leaves_nothing(tmp_path):
    times = [1.7e9 + t for t in (0.0, 0.1, 0.35, 0.35, 0.9)]  # a repeated stamp still gets its own frame
    path = clip(tmp_path / "live.mp4", frames=5, times=times)
    info = video_codec(path)
    assert info["frames"] == 5 and info["duration_s"] == pytest.approx(0.9, abs=0.002)
    with pytest.raises(ValueError, match="a frame of 64x48 in a video of 98x72"):
        with H264Writer(tmp_path / "bad.mp4") as writer:
            writer.write(gradient(97, 71))
            writer.write(gradient(64, 48))
    assert sorted(p.name for p in tmp_path.iterdir()) == ["live.mp4"]
    assert H264Writer(tmp_path / "none.mp4").close() is None and not (tmp_path / "none.mp4").exists()


def test_an_overlay_carries_a_legend_and_the_frame_time():
    image = np.full((240, 320, 3), 128, np.uint8)
    labels = np.full((240, 320), 2, np.uint8)
    labels[120:] = 1
    scene = postprocess(labels)
    plain = detection_overlay(image, labels, scene)
    timed = detection_overlay(image, labels, scene, caption="frame 7  1.25 s")
    for _, colour in OVERLAY_LEGEND:  # a swatch of each colour in the top left corner
        assert (plain[:60, :40] == colour).all(axis=2).sum() >= 9, colour
    assert (timed[200:] != plain[200:]).any() and (timed[:200, 100:] == plain[:200, 100:]).all()
    assert frame_caption(Frame("x", 7, 1.25, image)) == "frame 7  1.25 s"
    assert frame_caption(Frame("x", 3, 1766318400.5, image, live=True)) == "frame 3  2025-12-21 12:00:00.500 UTC"
    assert frame_caption(Frame("x", 0, None, image)) == "frame 0"


def test_the_overlay_tints_the_water_and_leaves_the_rest_alone():
    image = np.random.default_rng(4).integers(0, 256, (240, 320, 3), dtype=np.uint8)[:, ::-1]  # every value, any layout
    labels = np.full((240, 320), 2, np.uint8)
    labels[120:] = 1
    out = detection_overlay(image, labels, postprocess(labels))
    want = (image[125:] * 0.65 + np.array(WATER_TINT) * 0.35).astype(np.uint8)  # below the edge line
    assert np.array_equal(out[125:], want)
    assert np.array_equal(out[80:115], image[80:115])  # the sky between the legend and the edge


@pytest.mark.slow
@pytest.mark.skipif(CHROMIUM is None, reason="Debian's chromium is not installed (make test installs it)")
def test_headless_chromium_plays_the_video(tmp_path):
    from playwright.sync_api import sync_playwright

    clip(tmp_path / "a.mp4", size=(160, 120), frames=24)
    (tmp_path / "page.html").write_text('<video id="v" src="a.mp4" muted playsinline></video>')
    with sync_playwright() as p:
        browser = p.chromium.launch(executable_path=CHROMIUM, args=CHROMIUM_FLAGS)
        page = browser.new_page()
        page.goto((tmp_path / "page.html").as_uri(), wait_until="load")
        played = page.evaluate("""async () => {
            const v = document.getElementById('v');
            const error = () => v.error ? 'error ' + v.error.code + ' ' + v.error.message : null;
            await v.play().catch(e => null);
            for (let i = 0; i < 100 && !v.ended && !v.error; i++) await new Promise(r => setTimeout(r, 100));
            return {error: error(), ended: v.ended, width: v.videoWidth, height: v.videoHeight,
                    duration: v.duration, time: v.currentTime,
                    decoded: v.getVideoPlaybackQuality().totalVideoFrames};
        }""")
        browser.close()
    assert played["error"] is None, played
    assert (played["width"], played["height"]) == (160, 120) and played["duration"] == pytest.approx(2.0, abs=0.1)
    assert played["ended"] and played["decoded"] >= 20, played
