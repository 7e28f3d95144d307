"""The horizon line, the IMU mask and K scaling (WASR_SPEC.md section 9)."""

import math

import cv2
import numpy as np
import pytest

from wasr.geometry import (camera_rotation, far_point_horizon, horizon_line, horizon_mask,
                           line_mask, project_points, scale_intrinsics)
from wasr.geometry.horizon import HorizonLine

FULL = (1278, 958)
K_FULL = np.array([[1012.5, 0.0, 641.3], [0.0, 1012.5, 472.8], [0.0, 0.0, 1.0]])
BARREL = np.array([-0.21, 0.06, 0.0008, -0.0004, -0.008])


def dense_mask(line: HorizonLine, size) -> np.ndarray:
    """The definition, evaluated at every pixel centre: a*x + b*y + c > 0."""
    ys, xs = np.mgrid[0:size[1], 0:size[0]]
    return (line.a * xs + line.b * ys + line.c > 0).astype(np.uint8)


def test_rotation_is_orthonormal_and_identity_at_zero():
    assert np.allclose(camera_rotation(0, 0), np.eye(3))
    R = camera_rotation(7.5, -4.0)
    assert np.allclose(R @ R.T, np.eye(3)) and np.isclose(np.linalg.det(R), 1.0)


def test_level_camera_puts_the_horizon_on_the_principal_row():
    line = horizon_line(0.0, 0.0, K_FULL)
    assert np.allclose(line.y_at([0, 641.3, 1277]), 472.8)
    mask = horizon_mask(0.0, 0.0, K_FULL, FULL)
    assert mask.shape == (958, 1278) and mask.dtype == np.uint8
    assert (mask[:473] == 0).all() and (mask[473:] == 1).all()


def test_positive_roll_tilts_the_line_by_minus_tan_roll():
    assert horizon_line(3.0, 0.0, K_FULL).slope == pytest.approx(-math.tan(math.radians(3.0)), rel=1e-12)
    anisotropic = K_FULL.copy()
    anisotropic[1, 1] *= 1.1
    assert horizon_line(3.0, 1.0, anisotropic).slope == pytest.approx(-1.1 * math.tan(math.radians(3.0)))


def test_positive_pitch_raises_the_horizon_by_f_tan_pitch():
    line = horizon_line(0.0, 4.0, K_FULL)
    assert line.y_at(641.3) == pytest.approx(472.8 - 1012.5 * math.tan(math.radians(4.0)))


@pytest.mark.parametrize("roll, pitch", [(0, 0), (3, 0), (-8.5, 2.2), (14, -6), (0.4, 11)])
def test_closed_form_and_projected_far_points_agree(roll, pitch):
    closed = horizon_line(roll, pitch, K_FULL)
    projected = far_point_horizon(roll, pitch, K_FULL)
    xs = np.arange(FULL[0])
    assert np.abs(closed.y_at(xs) - projected.y_at(xs)).max() < 0.01
    # OpenCV's projection (the path lens distortion takes), with distortion too small to matter
    through_cv2 = far_point_horizon(roll, pitch, K_FULL, dist=[1e-12, 0, 0, 0, 0])
    assert np.abs(closed.y_at(xs) - through_cv2.y_at(xs)).max() < 0.01


def test_distorted_horizon_passes_through_the_distorted_far_points():
    roll, pitch = 4.0, -2.0
    line = horizon_line(roll, pitch, K_FULL, BARREL)
    R = camera_rotation(roll, pitch)
    for side in (-1, 1):
        point = R @ (np.array([side * math.sin(math.radians(40)), 0, math.cos(math.radians(40))]) * 5e4)
        pixel, _ = cv2.projectPoints(point[None], np.zeros(3), np.zeros(3), K_FULL, BARREL)
        assert abs(line.signed_distance(*pixel.reshape(2))) < 1e-6
    # barrel distortion pulls the far points toward the centre: the line moves, the side does not
    assert line.y_at(641.3) != pytest.approx(horizon_line(roll, pitch, K_FULL).y_at(641.3), abs=0.5)
    assert line.b > 0  # water stays below


@pytest.mark.parametrize("roll, pitch", [(0, 0), (5, 3), (-30, 10), (60, -5), (-89.9, 0), (90, 0), (-90, 4)])
def test_fast_mask_matches_the_per_pixel_definition(roll, pitch):
    size = (320, 240)
    K = scale_intrinsics(K_FULL, FULL, size)
    line = horizon_line(roll, pitch, K)
    assert np.array_equal(line_mask(line, size), dense_mask(line, size))


def test_extreme_roll_gives_a_vertical_horizon_with_water_on_the_low_side():
    line = horizon_line(90.0, 0.0, K_FULL)
    assert abs(line.b) < 1e-12 and abs(line.slope) > 1e12
    mask = horizon_mask(90.0, 0.0, K_FULL, FULL)
    assert mask[:, 0].max() == 0 and mask[:, -1].min() == 1  # rolled +90: water to the right
    mirrored = horizon_mask(-90.0, 0.0, K_FULL, FULL)
    assert mirrored[:, 0].min() == 1 and mirrored[:, -1].max() == 0
    with pytest.raises(ValueError, match="vertical"):
        HorizonLine(1.0, 0.0, -5.0).y_at(0)


def test_horizon_outside_the_image_gives_all_sky_or_all_water():
    assert horizon_mask(0.0, -45.0, K_FULL, FULL).max() == 0  # looking up: sky only
    assert horizon_mask(0.0, 60.0, K_FULL, FULL).min() == 1  # looking down: water only
    assert horizon_mask(0.0, 90.0, K_FULL, FULL).min() == 1
    assert horizon_line(0.0, -45.0, K_FULL).segment(FULL) is None


def test_segment_ends_on_the_image_border():
    (x0, y0), (x1, y1) = horizon_line(3.0, 1.0, K_FULL).segment(FULL)
    assert (x0, x1) == pytest.approx((1277.0, 0.0)) or (x0, x1) == pytest.approx((0.0, 1277.0))


def test_mask_from_scaled_k_agrees_with_the_resized_full_mask():
    small = (512, 384)
    K_small = scale_intrinsics(K_FULL, FULL, small)
    for roll, pitch in [(0, 0), (3, 0), (-6, 2.5), (12, -4)]:
        full = horizon_mask(roll, pitch, K_FULL, FULL)
        resized = cv2.resize(full, small, interpolation=cv2.INTER_NEAREST)
        direct = horizon_mask(roll, pitch, K_small, small)
        differ = direct != resized
        assert differ.sum() <= small[0]  # at most a pixel per column, only along the line
        line = horizon_line(roll, pitch, K_small)
        ys, xs = np.nonzero(differ)
        assert (np.abs(line.signed_distance(xs, ys)) < 1.5).all()


def test_scaling_k_maps_pixel_centres_and_inverts():
    K_small = scale_intrinsics(K_FULL, FULL, (512, 384))
    assert K_small[0, 0] == pytest.approx(1012.5 * 512 / 1278)
    assert K_small[0, 2] == pytest.approx((641.3 + 0.5) * 512 / 1278 - 0.5)
    assert np.allclose(scale_intrinsics(K_small, (512, 384), FULL), K_FULL)
    # a projected point lands where the resize puts it
    point = np.array([[0.8, 0.6, 20.0]])
    full_px = project_points(point, K_FULL)[0]
    small_px = project_points(point, K_small)[0]
    assert small_px == pytest.approx((full_px + 0.5) * np.array([512 / 1278, 384 / 958]) - 0.5)


@pytest.mark.parametrize("roll, pitch, message", [
    (91.0, 0.0, "roll of 91 degrees is beyond \\+-90"),
    (0.0, -120.0, "pitch of -120 degrees is beyond \\+-90"),
    (math.nan, 0.0, "roll is nan: the IMU reading is missing"),
    (0.0, math.inf, "pitch is inf"),
])
def test_impossible_angles_are_refused(roll, pitch, message):
    with pytest.raises(ValueError, match=message):
        horizon_mask(roll, pitch, K_FULL, FULL)


def test_bad_intrinsics_and_distortion_are_refused():
    with pytest.raises(ValueError, match="3 x 3"):
        horizon_line(0, 0, np.eye(2))
    with pytest.raises(ValueError, match="focal lengths"):
        horizon_line(0, 0, np.diag([0.0, 1.0, 1.0]))
    with pytest.raises(ValueError, match="3 coefficients"):
        horizon_line(0, 0, K_FULL, dist=[0.1, 0.0, 0.0])
