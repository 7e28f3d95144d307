"""Frames over the pixel limit are refused from their header, before any pixel is decoded."""

import io
import struct
import subprocess
import sys
import zlib
from pathlib import Path

import cv2
import numpy as np
import pytest

import wasr
from wasr import imageio
from wasr.data.frames import open_frames
from wasr.image_header import HeaderError, header_size
from wasr.imageio import ImageError, read_image, read_mask, write_image

# (suffix, OpenCV write parameters, channels, float): every format the header reader knows that OpenCV writes
ENCODED = [(".png", [], 3, False), (".png", [], 1, False), (".jpg", [], 3, False),
           (".jpg", [cv2.IMWRITE_JPEG_PROGRESSIVE, 1], 3, False), (".bmp", [], 3, False), (".bmp", [], 1, False),
           (".tiff", [], 3, False), (".webp", [cv2.IMWRITE_WEBP_QUALITY, 80], 3, False),
           (".webp", [cv2.IMWRITE_WEBP_QUALITY, 101], 3, False), (".gif", [], 3, False),
           (".pbm", [], 1, False), (".pgm", [], 1, False), (".ppm", [], 3, False), (".pam", [], 3, False),
           (".pfm", [], 3, True), (".sr", [], 3, False), (".jp2", [], 3, False), (".hdr", [], 3, True),
           (".avif", [], 3, False)]


@pytest.mark.parametrize("suffix, params, channels, real", ENCODED)
@pytest.mark.parametrize("size", [(130, 70), (67, 131)])
def test_the_header_size_is_the_decoded_size(suffix, params, channels, real, size):
    rng = np.random.default_rng(0)
    image = rng.integers(0, 255, (size[1], size[0], channels)[:3 if channels > 1 else 2], dtype=np.uint8)
    image = image.astype(np.float32) / 255 if real else image
    try:
        ok, encoded = cv2.imencode(suffix, image, params)
    except cv2.error:
        ok = False
    if not ok:
        pytest.skip(f"this OpenCV writes no {suffix}")
    decoded = cv2.imdecode(encoded, cv2.IMREAD_UNCHANGED)
    assert header_size(encoded) == size == (decoded.shape[1], decoded.shape[0])


def test_headers_written_by_pillow_are_read_too():
    from PIL import Image

    image = Image.new("RGB", (91, 45), (10, 20, 30))
    for kind, options in (("WEBP", {"exif": b"Exif\x00\x00"}), ("TIFF", {"compression": "tiff_lzw"}),
                          ("BMP", {}), ("GIF", {}), ("JPEG2000", {"irreversible": False})):
        buffer = io.BytesIO()
        image.save(buffer, kind, **options)
        assert header_size(buffer.getvalue()) == (91, 45), kind


def test_what_is_no_known_format_gives_no_size_and_a_header_that_states_none_is_an_error():
    for data in (b"", b"not an image at all", b"\x89PN"):
        assert header_size(data) is None, data
    png = cv2.imencode(".png", np.zeros((5, 7), np.uint8))[1].tobytes()
    for data, kind in ((png[:20], "PNG"), (b"\xff\xd8\xff\xd9", "JPEG"), (b"P6\n", "PNM"),
                       (b"II*\x00\xff\xff\xff\xff", "TIFF"), (b"GIF89a\x00\x00\x05\x00", "GIF")):
        with pytest.raises(HeaderError, match=f"its {kind} header states no image size"):
            header_size(data)


def one_colour_png(path: Path, width: int, height: int) -> Path:
    """A real grey PNG of ``width`` x ``height`` in a few hundred KB, written row by row."""
    def chunk(kind, data):
        return struct.pack(">I", len(data)) + kind + data + struct.pack(">I", zlib.crc32(kind + data))

    compressor, row, parts = zlib.compressobj(9), b"\x00" * (width + 1), []
    for _ in range(height):
        parts.append(compressor.compress(row))
    parts.append(compressor.flush())
    path.write_bytes(b"\x89PNG\r\n\x1a\n" + chunk(b"IHDR", struct.pack(">IIBBBBB", width, height, 8, 0, 0, 0, 0))
                     + chunk(b"IDAT", b"".join(parts)) + chunk(b"IEND", b""))
    return path


def test_readers_refuse_over_the_limit_and_the_limit_can_be_raised(tmp_path, monkeypatch):
    big = one_colour_png(tmp_path / "big.png", 10000, 10000)
    assert big.stat().st_size < 1_000_000
    for reader in (read_image, read_mask):
        with pytest.raises(ImageError, match=r"big\.png: 10000x10000 pixels \(100 megapixels\) is over the limit "
                                             r"of 64 megapixels; to read it, raise the limit \(wasr predict "
                                             r"--max-pixels, or wasr\.imageio\.MAX_PIXELS\)"):
            reader(big)
    small = write_image(tmp_path / "small.png", np.zeros((100, 200), np.uint8))
    monkeypatch.setattr(imageio, "MAX_PIXELS", 19_999)
    with pytest.raises(ImageError, match=r"small\.png: 200x100 pixels .* limit of 0\.019999 megapixels"):
        read_mask(small)
    monkeypatch.setattr(imageio, "MAX_PIXELS", 20_000)
    assert read_mask(small).shape == (100, 200)


def test_a_video_over_the_limit_is_refused_before_its_frames(tmp_path, monkeypatch):
    path = str(tmp_path / "clip.avi")
    writer = cv2.VideoWriter(path, cv2.VideoWriter_fourcc(*"MJPG"), 10, (64, 48))
    for _ in range(3):
        writer.write(np.zeros((48, 64, 3), np.uint8))
    writer.release()
    assert len(open_frames(path)) == 3
    monkeypatch.setattr(imageio, "MAX_PIXELS", 3000)
    with pytest.raises(ImageError, match=r"clip\.avi: 64x48 pixels"):
        open_frames(path)


PEAK_RSS = ("import resource, subprocess, sys; code = subprocess.run(sys.argv[1:]).returncode; "
            "print(resource.getrusage(resource.RUSAGE_CHILDREN).ru_maxrss); sys.exit(code)")  # kB, the command's


def predict(tmp_path, source, *options):
    """``wasr predict`` as a user runs it, on a small model, into a new folder; (result, peak RSS in MB)."""
    weights = tmp_path / "w.safetensors"
    if not weights.exists():
        wasr.save_weights(wasr.build_model("wasr_resnet18"), weights)
    out = tmp_path / f"out{len(list(tmp_path.glob('out*')))}"
    command = [sys.executable, "-m", "wasr", "predict", str(source), "--out", str(out), "--model",
               "wasr_resnet18", "--weights", str(weights), "--size", "64x48", "--backend", "torch", *options]
    result = subprocess.run([sys.executable, "-c", PEAK_RSS, *command], capture_output=True, text=True)
    return result, int(result.stdout.split()[-1]) / 1024


def test_predict_refuses_a_huge_frame_in_little_memory_and_max_pixels_raises_the_limit(tmp_path):
    frames = tmp_path / "frames"
    frames.mkdir()
    write_image(frames / "a.png", np.full((96, 128, 3), 90, np.uint8))
    one_colour_png(frames / "b.png", 10000, 10000)  # 300 MB as RGB, a few hundred KB on disk
    result, peak = predict(tmp_path, frames)
    assert result.returncode != 0 and "b.png: 10000x10000 pixels (100 megapixels) is over the limit" in result.stderr
    (frames / "b.png").unlink()
    result, _ = predict(tmp_path, frames, "--max-pixels", "12000")
    assert result.returncode != 0
    assert "a.png: 128x96 pixels (0.012288 megapixels) is over the limit of 0.012 megapixels" in result.stderr
    result, baseline = predict(tmp_path, frames, "--max-pixels", "12288")
    assert result.returncode == 0, result.stderr[-2000:]
    assert peak < baseline + 100, (peak, baseline)  # decoding it takes 300 MB, converting it as much again


def test_an_openexr_header_gives_its_data_window():
    def attribute(name, kind, value):
        return name + b"\x00" + kind + b"\x00" + struct.pack("<i", len(value)) + value

    header = (b"\x76\x2f\x31\x01" + struct.pack("<i", 2) + attribute(b"compression", b"compression", b"\x00")
              + attribute(b"dataWindow", b"box2i", struct.pack("<iiii", 10, 20, 10 + 639, 20 + 479)) + b"\x00")
    assert header_size(header) == (640, 480)
    with pytest.raises(HeaderError, match="its OpenEXR header"):
        header_size(header[:40])
