"""The synthetic scene generator: determinism, complete and consistent ground truth."""

from dataclasses import replace

import cv2
import numpy as np
import pytest

from wasr.data.synthetic import IGNORE, generate_scenes, generate_sequence, make_world, render_frame
from wasr.geometry import horizon_line, horizon_mask

SMALL = (256, 192)


@pytest.fixture(scope="module")
def scenes():
    return list(generate_scenes(7, 16, SMALL))


def test_same_seed_same_bytes_other_seed_other_frames():
    a = [f.image.tobytes() + f.labels.tobytes() for f in generate_scenes(3, 3, SMALL)]
    b = [f.image.tobytes() + f.labels.tobytes() for f in generate_scenes(3, 3, SMALL)]
    c = [f.image.tobytes() for f in generate_scenes(4, 3, SMALL)]
    assert a == b and a[0][:SMALL[0] * SMALL[1] * 3] != c[0]
    s1 = [f.image.tobytes() for f in generate_sequence(3, 3, SMALL)]
    assert s1 == [f.image.tobytes() for f in generate_sequence(3, 3, SMALL)]
    # a frame depends on its seed and index only, not on how many frames are asked for
    assert next(generate_scenes(3, 1, SMALL, start=2)).image.tobytes() == a[2][:SMALL[0] * SMALL[1] * 3]


def test_frames_have_every_array_at_the_requested_size():
    frame = next(generate_scenes(1, 1, (1278, 958)))
    assert frame.image.shape == (958, 1278, 3) and frame.image.dtype == np.uint8
    for array in (frame.labels, frame.semantic, frame.instances, frame.horizon):
        assert array.shape == (958, 1278)
    assert frame.sea_edge.shape == (1278,)


def test_every_pixel_is_labelled_and_the_ignore_band_is_thin(scenes):
    for f in scenes:
        assert set(np.unique(f.semantic)) <= {0, 1, 2}
        assert set(np.unique(f.labels)) <= {0, 1, 2, IGNORE}
        band = f.labels == IGNORE
        assert band.mean() < 0.05
        assert (f.labels[~band] == f.semantic[~band]).all()
        assert not band[f.instances > 0].any()  # obstacles are never blurred into the band


def test_boxes_are_the_bounds_of_their_obstacle_pixels(scenes):
    for f in scenes:
        assert set(np.unique(f.instances)) - {0} == {o.id for o in f.obstacles}
        for o in f.obstacles:
            ys, xs = np.nonzero(f.instances == o.id)
            x, y, w, h = o.bbox
            assert (x, y, x + w - 1, y + h - 1) == (xs.min(), ys.min(), xs.max(), ys.max())
            assert o.area == len(xs) and o.type in ("ship", "person", "other")
            assert (f.semantic[ys, xs] == 0).all()


def test_water_edges_run_along_water_below_land(scenes):
    edges = 0
    for f in scenes:
        for edge in f.water_edges:
            xs, ys = edge[:, 0].astype(int), edge[:, 1].astype(int)
            assert (f.semantic[ys, xs] == 1).all() and (f.semantic[ys - 1, xs] == 0).all()
            assert (f.instances[ys - 1, xs] == 0).all()
            edges += 1
        water_cols = f.sea_edge >= 0
        assert (f.semantic[f.sea_edge[water_cols], np.nonzero(water_cols)[0]] == 1).all()
    assert edges > 0


def test_horizon_mask_is_the_geometry_of_the_frame_angles(scenes):
    checked = 0
    for f in scenes:
        size = (f.image.shape[1], f.image.shape[0])
        assert np.array_equal(f.horizon, horizon_mask(f.roll, f.pitch, f.K, size))
        # where nothing stands on the horizon, the sky/water boundary is the horizon line
        line = horizon_line(f.roll, f.pitch, f.K)
        clear = np.nonzero(((f.semantic == 0).sum(0) == 0))[0]
        for x in clear[::7]:
            top = f.sea_edge[x]
            assert abs(top - line.y_at(x)) <= 1.5, (f.name, x)
            checked += 1
    assert checked > 50


def test_imu_reads_true_angles_plus_mounting_offsets_and_noise(scenes):
    for f in scenes:
        offset_roll, offset_pitch = f.meta["imu_offsets"]
        assert abs(f.imu_roll - f.roll - offset_roll) < 0.8
        assert abs(f.imu_pitch - f.pitch - offset_pitch) < 0.8


def test_open_water_and_land_and_empty_frames_all_occur(scenes):
    facings = {f.facing for f in scenes}
    assert {"open sea", "harbour"} <= facings or {"open sea", "coast"} <= facings
    assert any(not f.obstacles for f in scenes) and any(len(f.obstacles) >= 3 for f in scenes)
    forced = next(generate_scenes(1, 1, SMALL, facing="harbour", obstacles=False))
    assert forced.facing == "harbour" and not forced.obstacles and (forced.semantic == 0).any()


def test_sequences_move_smoothly():
    frames = list(generate_sequence(11, 6, SMALL, fps=10, facing="coast", obstacles=True))
    rolls = np.array([f.roll for f in frames])
    assert np.abs(np.diff(rolls)).max() < 1.0 and np.ptp(rolls) > 0  # the boat rolls, gently
    step = np.abs(frames[1].image.astype(int) - frames[0].image.astype(int)).mean()
    other = np.abs(next(generate_scenes(11, 1, SMALL)).image.astype(int) - frames[0].image.astype(int)).mean()
    assert step < other / 2
    times = [f.time for f in frames]
    assert times == pytest.approx([0.0, 0.1, 0.2, 0.3, 0.4, 0.5])


def test_far_coasts_sit_thin_on_the_horizon_and_harbours_have_rows_of_moored_boats():
    """What the real frames of small boats show and the first generator lacked (issue 29)."""
    worlds = [make_world(np.random.default_rng([7, 2, i]), SMALL) for i in range(60)]
    assert all(w.shore_distance is None for w in worlds if w.facing == "open sea")
    assert any(w.facing == "coast" and w.shore_distance.min() >= 5000 for w in worlds)
    marinas = [w for w in worlds if w.facing == "harbour" and sum(t.velocity == (0.0, 0.0) and t.type == "ship"
                                                                 for t in w.things) >= 3]
    assert marinas
    far = next(i for i, w in enumerate(worlds) if w.facing == "coast" and w.shore_distance.min() >= 5000)
    frame = next(generate_scenes(7, 1, SMALL, start=far))
    land = (frame.semantic == 0) & (frame.instances == 0)
    assert land.any() and land.sum(0).max() <= 0.1 * SMALL[1]  # a few rows over the horizon, not a hillside


def _render(world):
    return render_frame(world, 0.0, np.random.default_rng(0))


def _level(world, **changes):
    """The world through a level camera without sensor noise or JPEG: the scene as painted."""
    return replace(world, exposure=0.8, noise=0.0, jpeg=0, roll_motion=(0.0, 0.0, 1.0, 0.0),
                   pitch_motion=(0.0, 0.0, 1.0, 0.0), **changes)


def test_clouds_reach_the_horizon_unless_the_layer_ends_and_towns_dot_the_land_only():
    """Skies, horizons and shores of the second realism round (issue 29)."""
    worlds = [make_world(np.random.default_rng([7, 2, i]), SMALL) for i in range(80)]
    assert max(abs(w.roll_motion[0]) for w in worlds) > 12  # heeling boats, cameras held by hand
    assert max(abs(w.pitch_motion[0]) for w in worlds) > 4  # mounting tilts: the horizon off the centre row
    assert any(w.town for w in worlds) and not any(w.town for w in worlds if w.facing == "open sea")

    # the far clouds unhazed: the layer as painted
    sky = _level(make_world(np.random.default_rng(3), SMALL, facing="open sea", obstacles=False), cloud_cover=0.8,
                 cloud_haze=1000.0)
    def near_horizon(world):  # change from row to row over the sky rows just above the horizon
        frame = _render(world)
        top = int(frame.sea_edge.min())
        return np.abs(np.diff(frame.image[top - 12:top - 3].astype(float), axis=0)).mean()
    clouded, clear = near_horizon(replace(sky, clear_horizon=False)), near_horizon(replace(sky, clear_horizon=True))
    assert clouded > 2 * clear and clouded > 1.5, (clouded, clear)  # bands of far cloud, or the sky's smooth gradient

    coast = replace(make_world(np.random.default_rng(5), SMALL, facing="coast", obstacles=False), jpeg=0)
    bare, town = _render(replace(coast, town=0.0)), _render(replace(coast, town=0.3))
    assert np.array_equal(bare.semantic, town.semantic)
    land = bare.semantic == 0
    changed = np.abs(town.image.astype(int) - bare.image.astype(int)).max(2) > 12
    near_land = cv2.dilate(land.view(np.uint8), np.ones((7, 7), np.uint8)) > 0
    sky = bare.semantic == 2
    assert changed.any() and not (changed & sky & ~near_land).any()  # houses on the land (and in its reflection)
    assert 0.05 < (changed & land).sum() / land.sum() < 0.6


def test_the_sky_glows_over_the_horizon_and_the_water_takes_the_haze_by_its_distance():
    """Aerial perspective (issue 29's fourth round): the haze brightens the sky just over the horizon only;
    the water below takes it by distance, so the sea's horizon is a crisp line in clear air, soft in fog."""
    world = _level(make_world(np.random.default_rng(3), SMALL, facing="open sea", obstacles=False), cloud_cover=0.0,
                   blur=0.3, haze_px=4.0)
    def frame(strength, visibility):
        return _render(replace(world, haze_strength=strength, visibility=visibility)).image.astype(float)
    def change(a, b):  # per row, the mean change in grey levels
        return np.abs(a - b).mean(2).mean(1)
    top = int(_render(world).sea_edge.min())
    plain, glowing, fog = frame(0.0, 40000.0), frame(0.75, 40000.0), frame(0.0, 300.0)
    assert (change(glowing, plain)[top - 6:top - 2] > 2).all()  # the sky glows (without it: no change at all)
    assert np.array_equal(glowing[top + 4:], plain[top + 4:])  # the water in clear air: untouched by the glow
    fading = change(fog, plain)
    assert fading[top + 4] > 5 and fading[top + 4] > fading[top + 40] + 5  # in fog the far water fades the most


def test_under_a_cloud_bank_the_sky_darkens_toward_the_horizon():
    """Bright high cloud over a grey bank on the horizon (issue 29's third round): the sky above the
    horizon darker than the sky above it, as in the washed-out frames a camera exposed for the water takes."""
    worlds = [make_world(np.random.default_rng([7, 2, i]), SMALL, facing="open sea", obstacles=False)
              for i in range(80)]
    def darkening(world):  # sky brightness at the top rows less that just over the horizon
        frame = _render(_level(world, cloud_cover=0.0))
        top = int(frame.sea_edge.min())
        return frame.image[:8].mean() - frame.image[top - 6:top - 2].mean()
    banks = [w for w in worlds if w.sky_zenith.mean() > w.sky_horizon.mean()]
    assert 4 <= len(banks) <= 24  # about one world in seven
    assert all(darkening(w) > 20 for w in banks[:3])
    assert all(darkening(w) < 0 for w in [w for w in worlds if w not in banks][:3])  # other skies brighten
