"""The MODS danger zone: the water within a radius of the boat, as the MODS toolkit draws it.

Following bborja/mods_evaluation (``danger_zone_to_mask``): 100 points on a semicircle of
``range_m`` on the water plane (40 to 140 degrees around the heading) are rotated by the
camera rotation, moved down by the camera height and projected with K and the distortion;
the visible points, truncated to integers, are joined to both image sides at their end
rows and the polygon is filled down to the image bottom.
"""

from __future__ import annotations

import math

import numpy as np

from .horizon import camera_rotation, project_points

ARC_DEGREES = (40.0, 140.0)
ARC_POINTS = 100


def danger_zone_arc(roll_deg: float, pitch_deg: float, K, dist=None, camera_height: float = 1.0,
                    range_m: float = 15.0) -> np.ndarray:
    """The arc's pixels (N x 2, float) for the points in front of the camera."""
    if not camera_height > 0 or not range_m > 0:
        raise ValueError(f"camera_height ({camera_height}) and range_m ({range_m}) must be positive")
    angles = np.radians(np.linspace(*ARC_DEGREES, ARC_POINTS))
    water = np.stack([-np.cos(angles) * range_m, np.zeros_like(angles), np.sin(angles) * range_m], axis=1)
    points = water @ camera_rotation(roll_deg, pitch_deg).T + np.array([0.0, camera_height, 0.0])
    points = points[points[:, 2] > 0]
    return project_points(points, K, dist) if len(points) else np.zeros((0, 2))


def _whole_image_in_zone(roll_deg, pitch_deg, K, size, camera_height, range_m) -> bool:
    """For an arc that misses the image: does the bottom-centre pixel see water inside the range?"""
    w, h = size
    ray = np.linalg.solve(np.asarray(K, dtype=np.float64), np.array([(w - 1) / 2, h - 1.0, 1.0]))
    rotation = camera_rotation(roll_deg, pitch_deg)
    ray_water = rotation.T @ ray  # the ray in water-plane axes, camera at height h above it
    offset = rotation.T @ np.array([0.0, camera_height, 0.0])
    if ray_water[1] <= 1e-12:
        return False  # the ray never meets the water
    t = (offset[1]) / ray_water[1]
    hit = t * ray_water - offset
    return bool(math.hypot(hit[0], hit[2]) < range_m)


def danger_zone_mask(roll_deg: float, pitch_deg: float, K, size: tuple[int, int], dist=None,
                     camera_height: float = 1.0, range_m: float = 15.0) -> np.ndarray:
    """uint8 (H, W) mask of ``size`` = (W, H): 1 inside the danger zone.

    When no point of the arc falls inside the image (a case the toolkit does not handle),
    the mask is all ones if the bottom-centre pixel sees water closer than ``range_m`` and
    all zeros otherwise.
    """
    import cv2

    w, h = size
    mask = np.zeros((h, w), dtype=np.uint8)
    arc = danger_zone_arc(roll_deg, pitch_deg, K, dist, camera_height, range_m)
    near = arc[(arc[:, 0] >= 0) & (arc[:, 0] < w + 1) & (arc[:, 1] >= 0) & (arc[:, 1] < h + 1)]  # no NaN, no overflow
    pixels = near.astype(np.int64)  # truncation toward zero, as int() in the toolkit
    visible = pixels[(pixels[:, 0] > 0) & (pixels[:, 0] <= w) & (pixels[:, 1] > 0) & (pixels[:, 1] <= h)]
    if not len(visible):
        if _whole_image_in_zone(roll_deg, pitch_deg, K, size, camera_height, range_m):
            mask[:] = 1
        return mask
    polygon = np.concatenate([[[0, h], [0, visible[0, 1]]], visible,
                              [[w, visible[-1, 1]], [w, h], [0, h]]]).astype(np.int32)
    cv2.fillPoly(mask, [polygon], color=1)
    return mask
