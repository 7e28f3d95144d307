"""The horizon line and the IMU mask: camera-IMU projection (Bovcon et al. 2018, RAS).

Conventions (WASR_SPEC.md section 9): roll and pitch in degrees, already corrected by the
rig's mounting offsets; the camera looks along +z with +y pointing down, so the water
plane lies at y = camera height.  A pixel (x, y) is column x and row y of the image with
the pixel centre at integer coordinates, as in OpenCV.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from ..errors import InputError

#: How far ahead, and how far to either side, the far points of the distorted path lie.
FAR_DISTANCE_M = 50_000.0
FAR_ANGLE_DEG = 40.0


def _check_angle(name: str, value: float) -> float:
    value = float(value)
    if not math.isfinite(value):
        raise InputError(f"{name} is {value}: the IMU reading is missing or not a number")
    if abs(value) > 90.0:
        raise InputError(f"{name} of {value:g} degrees is beyond +-90: the camera would be "
                         "upside down or facing backwards (check the units: degrees are expected)")
    return value


def camera_rotation(roll_deg: float, pitch_deg: float) -> np.ndarray:
    """R = Rz(roll)^-1 Ry(0) Rx(pitch): water-plane coordinates into camera coordinates."""
    r = math.radians(_check_angle("roll", roll_deg))
    p = math.radians(_check_angle("pitch", pitch_deg))
    cr, sr, cp, sp = math.cos(r), math.sin(r), math.cos(p), math.sin(p)
    rz_inv = np.array([[cr, sr, 0.0], [-sr, cr, 0.0], [0.0, 0.0, 1.0]])
    rx = np.array([[1.0, 0.0, 0.0], [0.0, cp, -sp], [0.0, sp, cp]])
    return rz_inv @ rx


def _as_intrinsics(K) -> np.ndarray:
    K = np.asarray(K, dtype=np.float64)
    if K.shape != (3, 3) or not np.isfinite(K).all():
        raise InputError(f"K must be a finite 3 x 3 camera matrix, got shape {K.shape}")
    if K[0, 0] <= 0 or K[1, 1] <= 0:
        raise InputError(f"K has focal lengths fx={K[0, 0]:g}, fy={K[1, 1]:g}: both must be positive")
    return K


def _as_distortion(dist) -> np.ndarray | None:
    if dist is None:
        return None
    dist = np.asarray(dist, dtype=np.float64).reshape(-1)
    if not np.isfinite(dist).all():
        raise InputError(f"distortion coefficients must be finite numbers, got {dist.tolist()}")
    if dist.size not in (4, 5, 8, 12, 14):
        raise InputError(f"distortion has {dist.size} coefficients; OpenCV models have 4, 5, 8, 12 or 14")
    return None if not dist.any() else dist


def scale_intrinsics(K, from_size: tuple[int, int], to_size: tuple[int, int]) -> np.ndarray:
    """K for the same camera after the image is resized from ``from_size`` to ``to_size``.

    Sizes are (width, height).  Pixel centres map as a resize does them
    (x' = (x + 0.5) * s - 0.5), so masks agree with images resized by OpenCV or PyTorch.
    Distortion coefficients act on normalised coordinates and stay as they are.
    """
    K = _as_intrinsics(K)
    sx, sy = to_size[0] / from_size[0], to_size[1] / from_size[1]
    scaled = K.copy()
    scaled[0, 0], scaled[0, 1], scaled[1, 1] = K[0, 0] * sx, K[0, 1] * sx, K[1, 1] * sy
    scaled[0, 2] = (K[0, 2] + 0.5) * sx - 0.5
    scaled[1, 2] = (K[1, 2] + 0.5) * sy - 0.5
    return scaled


def project_points(points: np.ndarray, K, dist=None) -> np.ndarray:
    """Camera-frame points (N x 3, z > 0) to pixels (N x 2), with OpenCV's distortion model."""
    K = _as_intrinsics(K)
    dist = _as_distortion(dist)
    points = np.asarray(points, dtype=np.float64).reshape(-1, 3)
    if dist is None:
        uvw = points @ K.T
        return uvw[:, :2] / uvw[:, 2:]
    import cv2

    pixels, _ = cv2.projectPoints(points, np.zeros(3), np.zeros(3), K, dist)
    return pixels.reshape(-1, 2)


@dataclass(frozen=True)
class HorizonLine:
    """The line a*x + b*y + c = 0 with (a, b) of unit length; a*x + b*y + c > 0 is water."""

    a: float
    b: float
    c: float

    @classmethod
    def through(cls, p: np.ndarray, q: np.ndarray, water_normal: np.ndarray) -> "HorizonLine":
        """The line through two pixels, oriented so that ``water_normal`` points to the water."""
        a, b = q[1] - p[1], p[0] - q[0]
        if a * water_normal[0] + b * water_normal[1] < 0:
            a, b = -a, -b
        norm = math.hypot(a, b)
        return cls(float(a / norm), float(b / norm), float(-(a * p[0] + b * p[1]) / norm))

    @property
    def slope(self) -> float:
        """dy/dx in pixels (infinite for a vertical line)."""
        return -self.a / self.b if self.b else math.inf

    def y_at(self, x):
        """The row of the line at column(s) x; not defined for a vertical line."""
        if not self.b:
            raise ValueError("the horizon is vertical: it has no single row per column")
        return -(self.a * np.asarray(x, dtype=np.float64) + self.c) / self.b

    def signed_distance(self, x, y):
        """Pixels from the line, positive on the water side."""
        return self.a * np.asarray(x, dtype=np.float64) + self.b * np.asarray(y, dtype=np.float64) + self.c

    def segment(self, size: tuple[int, int]) -> tuple[tuple[float, float], tuple[float, float]] | None:
        """Where the line crosses the image of ``size`` (W, H): two end points, or None."""
        w, h = size
        box = [(0.0, 0.0), (w - 1.0, 0.0), (w - 1.0, h - 1.0), (0.0, h - 1.0)]
        d = [self.signed_distance(*corner) for corner in box]
        hits = []
        for i in range(4):
            (x0, y0), (x1, y1), d0, d1 = box[i], box[(i + 1) % 4], d[i], d[(i + 1) % 4]
            if d0 == 0:
                hits.append((x0, y0))
            elif d0 * d1 < 0:
                t = d0 / (d0 - d1)
                hits.append((x0 + t * (x1 - x0), y0 + t * (y1 - y0)))
        return (hits[0], hits[1]) if len(hits) >= 2 else None


def horizon_line(roll_deg: float, pitch_deg: float, K, dist=None) -> HorizonLine:
    """The horizon in pixel coordinates.

    Without distortion it is the vanishing line of the water plane, l ~ K^-T R e_y (closed
    form); with distortion it is :func:`far_point_horizon`.
    """
    K = _as_intrinsics(K)
    down = camera_rotation(roll_deg, pitch_deg)[:, 1]  # the plane normal, pointing to the water
    a, b, c = np.linalg.solve(K.T, down)  # K^-T n
    norm = math.hypot(a, b)
    closed = HorizonLine(float(a / norm), float(b / norm), float(c / norm))
    if _as_distortion(dist) is None:
        return closed
    return far_point_horizon(roll_deg, pitch_deg, K, dist)


def far_point_horizon(roll_deg: float, pitch_deg: float, K, dist=None) -> HorizonLine:
    """The line through two far water points (50 km ahead, 40 degrees either side), projected."""
    angle = math.radians(FAR_ANGLE_DEG)
    far = np.array([[-math.sin(angle), 0.0, math.cos(angle)],
                    [math.sin(angle), 0.0, math.cos(angle)]]) * FAR_DISTANCE_M
    rotation = camera_rotation(roll_deg, pitch_deg)
    p, q = project_points(far @ rotation.T, K, dist)
    water = np.linalg.solve(_as_intrinsics(K).T, rotation[:, 1])[:2]  # the side the normal points to
    return HorizonLine.through(p, q, water)


def line_mask(line: HorizonLine, size: tuple[int, int]) -> np.ndarray:
    """uint8 (H, W): 1 on the water side of ``line`` (pixel centres), 0 elsewhere."""
    w, h = size
    if abs(line.b) >= abs(line.a):  # mostly horizontal: a boundary row per column
        boundary = line.y_at(np.arange(w))
        first = np.floor(boundary) + 1.0 if line.b > 0 else np.ceil(boundary) - 1.0
        first = np.clip(first, -1, h).astype(np.int32)
        rows = np.arange(h, dtype=np.int32)[:, None]
        water = rows >= first[None, :] if line.b > 0 else rows <= first[None, :]
    else:  # mostly vertical: a boundary column per row
        boundary = -(line.b * np.arange(h) + line.c) / line.a
        first = np.floor(boundary) + 1.0 if line.a > 0 else np.ceil(boundary) - 1.0
        first = np.clip(first, -1, w).astype(np.int32)
        cols = np.arange(w, dtype=np.int32)[None, :]
        water = cols >= first[:, None] if line.a > 0 else cols <= first[:, None]
    return water.view(np.uint8)


def horizon_mask(roll_deg: float, pitch_deg: float, K, size: tuple[int, int], dist=None) -> np.ndarray:
    """uint8 (H, W) mask of ``size`` = (W, H): 1 below the horizon (water side), 0 above.

    A horizon outside the image gives an all-water or all-sky mask; at a roll near +-90
    degrees the line is near-vertical and the water side is left or right.
    """
    return line_mask(horizon_line(roll_deg, pitch_deg, K, dist), size)
