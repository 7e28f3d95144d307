"""Reading and writing images and masks, with errors that name the file.

Reads refuse an image of more than :data:`MAX_PIXELS` pixels before decoding it: its size
comes from the file's header (:mod:`wasr.image_header`: PNG, JPEG, BMP, TIFF, WebP, GIF, PNM,
Sun raster, JPEG 2000, Radiance HDR, AVIF, OpenEXR), read as the decoder reads it; data whose
header states no size (another format, or a header cut short or garbled) is refused undecoded.  Writes are atomic (:func:`wasr.files.write_bytes_atomic`): an
interrupted run never leaves a half-written image.
"""

from __future__ import annotations

from contextlib import contextmanager
from contextvars import ContextVar
from pathlib import Path

import numpy as np

from .errors import InputError
from .files import write_bytes_atomic
from .image_header import HeaderError, header_size

#: The most pixels an image, mask or video frame may have (64 megapixels: 192 MB as RGB, and
#: several times that while it is converted and resized).  Set it higher to read larger ones.
MAX_PIXELS = 64_000_000


class ImageError(InputError):
    """A file that is not a readable image or mask."""


_LIMIT: ContextVar[int | None] = ContextVar("max_pixels", default=None)


@contextmanager
def pixel_limit(max_pixels: int | None):
    """Within it, reads refuse images of more than ``max_pixels`` pixels (None: :data:`MAX_PIXELS`)."""
    token = _LIMIT.set(max_pixels)
    try:
        yield
    finally:
        _LIMIT.reset(token)


def check_pixels(width: int, height: int, source) -> None:
    """Refuse a ``width`` x ``height`` image of ``source`` with more than the limit's pixels (:func:`pixel_limit`,
    else :data:`MAX_PIXELS`)."""
    limit = _LIMIT.get() or MAX_PIXELS
    if width * height > limit:
        raise ImageError(f"{source}: {width}x{height} pixels ({width * height / 1e6:g} megapixels) is over the "
                         f"limit of {limit / 1e6:g} megapixels; to read it, raise the limit (wasr predict "
                         "--max-pixels, or wasr.imageio.MAX_PIXELS)")


def decode(data: np.ndarray, flags, source) -> np.ndarray:
    """cv2.imdecode of encoded bytes with ``flags``, sized from their header first and refused undecoded when
    it states no size or one over the limit (:func:`check_pixels`); errors name ``source``."""
    import cv2

    try:
        size = header_size(data)
    except HeaderError as e:
        raise ImageError(f"{source}: not a readable image ({e}); refused before decoding") from None
    if size is None:
        raise ImageError(f"{source}: not a readable image (empty, corrupt or an unsupported format)")
    check_pixels(*size, source)
    image = cv2.imdecode(data, flags)
    if image is None:
        raise ImageError(f"{source}: not a readable image (empty, corrupt or an unsupported format)")
    return image


def read_raw(path, flags) -> np.ndarray:
    """:func:`decode` of a file with ``flags``; errors name the file."""
    path = Path(path)
    if not path.is_file():
        raise FileNotFoundError(f"{path}: image not found")
    return decode(np.fromfile(path, dtype=np.uint8), flags, path)


def read_image(path) -> np.ndarray:
    """An RGB uint8 array (H, W, 3); grey and 16-bit files are converted."""
    import cv2

    image = read_raw(path, cv2.IMREAD_COLOR)
    return cv2.cvtColor(image, cv2.COLOR_BGR2RGB)


def read_mask(path) -> np.ndarray:
    """A single-channel uint8 label or 0/1 mask (H, W), read without any conversion."""
    import cv2

    mask = read_raw(path, cv2.IMREAD_UNCHANGED)
    if mask.ndim != 2 or mask.dtype != np.uint8:
        raise ImageError(f"{path}: a mask must be a single-channel 8-bit image, "
                         f"got {mask.shape[2] if mask.ndim == 3 else 1} channel(s) of {mask.dtype}")
    return mask


def write_image(path, image: np.ndarray, quality: int = 95) -> Path:
    """Write an RGB (H, W, 3) or single-channel (H, W) uint8 array; the suffix picks the format."""
    import cv2

    path = Path(path)
    image = np.ascontiguousarray(image)
    if image.dtype != np.uint8 or image.ndim not in (2, 3):
        raise ValueError(f"{path}: expected a uint8 (H, W) or (H, W, 3) array, got {image.dtype} {image.shape}")
    if image.ndim == 3:
        image = cv2.cvtColor(image, cv2.COLOR_RGB2BGR)
    params = [cv2.IMWRITE_JPEG_QUALITY, quality] if path.suffix.lower() in (".jpg", ".jpeg") else []
    ok, encoded = cv2.imencode(path.suffix or ".png", image, params)
    if not ok:
        raise ValueError(f"{path}: OpenCV cannot write the format {path.suffix!r}")
    write_bytes_atomic(path, encoded.tobytes())
    return path

