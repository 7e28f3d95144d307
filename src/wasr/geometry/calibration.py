"""Camera calibration files: OpenCV FileStorage YAML (MODD2, MODS), plain YAML/JSON, ROS.

Accepted layouts:

- OpenCV FileStorage (``%YAML:1.0``) as MODD2 and MODS ship it: ``M1`` (K) and ``D1``
  (distortion); ``camera_matrix`` / ``distortion_coefficients`` are read too, and the
  image size from ``imageSize``, ``image_size`` or ``image_width`` + ``image_height``.
- Plain YAML or JSON for your own camera: ``fx``, ``fy``, ``cx``, ``cy``, optional
  ``distortion`` (OpenCV order k1, k2, p1, p2[, k3, ...]) and ``width`` + ``height``.
- A ROS ``camera_info`` YAML: ``camera_matrix: {data: [...]}``, ``distortion_coefficients``,
  ``image_width``, ``image_height``.
"""

from __future__ import annotations

import json
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from .horizon import _as_distortion, _as_intrinsics, scale_intrinsics
from ..errors import InputError

_K_KEYS = ("M1", "camera_matrix", "K")
_D_KEYS = ("D1", "distortion_coefficients", "D")


class CalibrationError(InputError):
    """A calibration file that cannot be read or lacks what is needed."""


@dataclass(frozen=True)
class Calibration:
    """Intrinsics ``K`` (3 x 3), OpenCV ``dist`` (or None) and the ``size`` (W, H) they are for.

    ``exact``: the camera is for images of exactly ``size`` (a CameraInfo describes the images
    it comes with), never resized ones."""

    K: np.ndarray
    dist: np.ndarray | None = None
    size: tuple[int, int] | None = None
    source: str = field(default="", compare=False)
    exact: bool = field(default=False, compare=False)

    def __post_init__(self):
        object.__setattr__(self, "K", _as_intrinsics(self.K))
        object.__setattr__(self, "dist", _as_distortion(self.dist))

    def for_size(self, size: tuple[int, int]) -> "Calibration":
        """This camera for images resized to ``size`` (W, H), the same scale in x and y.

        Refused (:class:`CalibrationError`): a calibration of no known size, frames of another
        aspect ratio (a 16:9 calibration on 4:3 frames, a rotated image: more than a pixel off a
        uniform resize), and for an ``exact`` camera any other size."""
        size = (int(size[0]), int(size[1]))
        if self.size == size:
            return self
        where = self.source or "the calibration"
        if self.size is None:
            raise CalibrationError(f"{where}: it names no image size, so it cannot be fitted to frames of "
                                   f"{size[0]}x{size[1]}; add the size it was made at (width and height, or "
                                   "imageSize)")
        (width, height), (w, h) = self.size, size
        if self.exact:
            raise CalibrationError(f"{where}: the camera is for images of {width}x{height}, the frame is {w}x{h}")
        if abs(height * w / width - h) > 1 and abs(width * h / height - w) > 1:
            raise CalibrationError(f"{where}: made for {width}x{height} (aspect {width / height:.3f}), the frame is "
                                   f"{w}x{h} (aspect {w / h:.3f}): not a resize of the calibrated image (cropped, "
                                   "rotated or another camera mode); calibrate the camera at this size")
        return Calibration(scale_intrinsics(self.K, self.size, size), self.dist, size, self.source)


_ABSENT = object()


def _opencv_storage(path: Path) -> dict:
    """The calibration entries of an OpenCV FileStorage file; an entry that is there but null is None."""
    import cv2

    def node(name):
        n = storage.getNode(name)
        if n.empty():
            return _ABSENT
        if n.isNone():
            return None
        if n.isSeq():
            return [n.at(i).real() for i in range(n.size())]
        if n.isMap():
            return n.mat()
        return n.string() if n.isString() else n.real()

    try:  # a truncated or malformed file raises cv2.error (or, from the constructor, a SystemError around it)
        storage = cv2.FileStorage(str(path), cv2.FILE_STORAGE_READ)
        try:
            values = {key: node(key) for key in (*_K_KEYS, *_D_KEYS, "imageSize", "image_size",
                                                "image_width", "image_height")}
        finally:
            storage.release()
    except (cv2.error, SystemError) as e:
        reason = str(e.__cause__ or e).strip().splitlines()[-1].split(" error: ")[-1]
        raise CalibrationError(f"{path}: not a readable OpenCV FileStorage file (truncated or malformed: "
                               f"{reason})") from None
    return {k: v for k, v in values.items() if v is not _ABSENT}


def _text_mapping(path: Path, text: str) -> dict:
    try:
        if path.suffix.lower() == ".json":
            data = json.loads(text)
        else:
            import yaml

            data = yaml.safe_load(text)
    except (json.JSONDecodeError, ValueError) as e:
        raise CalibrationError(f"{path}: not valid JSON ({e})") from None
    except Exception as e:  # yaml.YAMLError
        raise CalibrationError(f"{path}: not valid YAML ({e})") from None
    if not isinstance(data, dict):
        raise CalibrationError(f"{path}: expected a mapping of calibration values, got {type(data).__name__}")
    return data


def _shown(value) -> str:
    """A value read from a calibration file, as the message quotes it."""
    return repr(np.asarray(value).reshape(-1).tolist() if isinstance(value, np.ndarray) else value)


def _matrix(value, path: Path, name: str) -> np.ndarray:
    if isinstance(value, dict):  # ROS style {rows, cols, data}
        value = value.get("data")
    try:
        matrix = np.asarray(value, dtype=np.float64)
    except (TypeError, ValueError):
        raise CalibrationError(f"{path}: {name} is not a list of numbers") from None
    if value is None or not np.isfinite(matrix).all():
        raise CalibrationError(f"{path}: {name} holds values that are not finite numbers ({_shown(value)}); "
                               "a calibration without them cannot place the horizon")
    return matrix


def _size(data: dict, path: Path) -> tuple[int, int] | None:
    """The image size (W, H) the calibration is for, when the file gives one: positive whole numbers."""
    for keys in (("imageSize",), ("image_size",), ("image_width", "image_height"), ("width", "height")):
        if not all(k in data for k in keys):
            continue
        values = [data[k] for k in keys]
        try:
            size = np.asarray(values[0] if len(keys) == 1 else values, dtype=np.float64).reshape(-1)
        except (TypeError, ValueError):
            size = np.zeros(0)
        if size.size != 2 or not np.isfinite(size).all() or (size <= 0).any() or (size != np.round(size)).any():
            raise CalibrationError(f"{path}: {' and '.join(keys)} must be the image size [width, height] in pixels, "
                                   f"two positive whole numbers; got {_shown(values[0] if len(keys) == 1 else values)}")
        return int(size[0]), int(size[1])
    return None


def load_calibration(path) -> Calibration:
    """Read a calibration file (see the module docstring for the layouts)."""
    path = Path(path)
    if not path.is_file():
        raise FileNotFoundError(f"{path}: calibration file not found")
    text = path.read_text(errors="replace")
    data = _opencv_storage(path) if text.lstrip().startswith("%YAML") else _text_mapping(path, text)
    if all(k in data for k in ("fx", "fy", "cx", "cy")):
        try:
            fx, fy, cx, cy = (float(data[k]) for k in ("fx", "fy", "cx", "cy"))
        except (TypeError, ValueError):
            raise CalibrationError(f"{path}: fx, fy, cx and cy must be numbers") from None
        if not np.isfinite([fx, fy, cx, cy]).all():
            raise CalibrationError(f"{path}: fx, fy, cx and cy must be finite numbers, got {fx}, {fy}, {cx}, {cy}")
        K = np.array([[fx, 0.0, cx], [0.0, fy, cy], [0.0, 0.0, 1.0]])
    else:
        key = next((k for k in _K_KEYS if k in data), None)
        if key is None:
            raise CalibrationError(f"{path}: no camera matrix: expected M1 (OpenCV/MODS), "
                                   "camera_matrix (ROS) or fx, fy, cx, cy")
        K = _matrix(data[key], path, key)
        if K.size != 9:
            raise CalibrationError(f"{path}: {key} has {K.size} values, a camera matrix has 9")
        K = K.reshape(3, 3)
    dist_key = next((k for k in ("distortion", *_D_KEYS) if k in data), None)
    dist = _matrix(data[dist_key], path, dist_key).reshape(-1) if dist_key else None
    size = _size(data, path)
    try:
        return Calibration(K, dist, size, source=str(path))
    except ValueError as e:
        raise CalibrationError(f"{path}: {e}") from None
