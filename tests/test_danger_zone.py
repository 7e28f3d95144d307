"""The MODS danger zone (PROTOCOLS.md, MODS)."""

import numpy as np
import pytest

from wasr.geometry import danger_zone_arc, danger_zone_mask, horizon_mask, scale_intrinsics

FULL = (1278, 958)
K = np.array([[1012.5, 0.0, 641.3], [0.0, 1012.5, 472.8], [0.0, 0.0, 1.0]])


def top_row(mask, column):
    rows = np.nonzero(mask[:, column])[0]
    return rows.min() if len(rows) else None


@pytest.mark.parametrize("height, range_m", [(1.0, 15.0), (2.0, 15.0), (1.0, 30.0)])
def test_level_zone_reaches_the_row_projected_for_the_range(height, range_m):
    mask = danger_zone_mask(0.0, 0.0, K, FULL, camera_height=height, range_m=range_m)
    expected = int(472.8 + 1012.5 * height / range_m)  # straight ahead, truncated as the toolkit does
    assert top_row(mask, 641) == pytest.approx(expected, abs=1)
    assert mask[expected + 2:, 600:680].all()  # nearer water is in the zone, down to the bottom
    assert not mask[:expected - 1].any()  # nothing beyond the range, anywhere


def test_zone_arc_bends_down_toward_the_image_sides():
    arc = danger_zone_arc(0.0, 0.0, K)
    assert arc.shape == (100, 2)
    centre = arc[np.argmin(np.abs(arc[:, 0] - 641.3)), 1]
    assert arc[0, 1] > centre and arc[-1, 1] > centre  # 40 deg off the heading is nearer the camera


@pytest.mark.parametrize("roll, pitch", [(0, 0), (4, -2), (-7, 3)])
def test_zone_lies_below_the_horizon(roll, pitch):
    zone = danger_zone_mask(roll, pitch, K, FULL)
    water = horizon_mask(roll, pitch, K, FULL)
    assert zone.any() and not (zone & (1 - water)).any()


def test_zone_follows_roll():
    mask = danger_zone_mask(5.0, 0.0, K, FULL)
    assert top_row(mask, 1000) < top_row(mask, 300)  # rolled +5: the far side rises on the right


def test_zone_scales_with_the_image():
    small = (512, 384)
    full = danger_zone_mask(0.0, 1.0, K, FULL)
    direct = danger_zone_mask(0.0, 1.0, scale_intrinsics(K, FULL, small), small)
    assert abs(top_row(direct, 256) - top_row(full, 640) * 384 / 958) <= 1.5


def test_arc_outside_the_image_gives_an_empty_or_full_zone():
    assert danger_zone_mask(0.0, -30.0, K, FULL).max() == 0  # looking up: the zone is out of view
    assert danger_zone_mask(0.0, 75.0, K, FULL).min() == 1  # looking down at the water just ahead


def test_distortion_moves_the_zone_edge():
    barrel = np.array([-0.21, 0.06, 0.0, 0.0, 0.0])
    plain = danger_zone_mask(0.0, 0.0, K, FULL)
    distorted = danger_zone_mask(0.0, 0.0, K, FULL, dist=barrel)
    assert top_row(distorted, 100) < top_row(plain, 100)  # barrel pulls the off-centre arc inward


def test_non_positive_height_or_range_is_refused():
    with pytest.raises(ValueError, match="camera_height"):
        danger_zone_mask(0.0, 0.0, K, FULL, camera_height=0.0)
    with pytest.raises(ValueError, match="range_m"):
        danger_zone_mask(0.0, 0.0, K, FULL, range_m=-5.0)
