"""Synthetic frames with their ground truth, and the seeded generators of scenes and sequences."""

from __future__ import annotations

import math
from collections.abc import Iterator
from dataclasses import dataclass, field

import numpy as np

from ...geometry import horizon_mask
from ...masks import largest_component, top_rows
from .render import OBSTACLE, WATER, Canvas, paint_foam, paint_haze, paint_shore, paint_sky, paint_things, paint_water
from .world import World, make_world

IGNORE = 4  # MaSTr1325's "unknown", on a thin band at class boundaries
SCENE_SIZE = (512, 384)  # the generator's default frame size (width, height), no model's


@dataclass
class Obstacle:
    """A floating obstacle's ground truth; ``bbox`` is [x, y, w, h] of its visible pixels."""

    id: int
    type: str  # ship, person or other (MODS types)
    kind: str
    bbox: list[int]
    area: int  # visible pixels
    distance: float  # metres ahead
    range_m: float  # metres along the water from below the camera to its waterline centre
    bearing_deg: float  # degrees from the camera's heading, positive to starboard


@dataclass
class SyntheticFrame:
    """One generated frame and everything true about it (arrays are (H, W))."""

    name: str
    index: int
    time: float
    image: np.ndarray  # RGB uint8 (H, W, 3)
    labels: np.ndarray  # 0 obstacle, 1 water, 2 sky, 4 ignore band (MaSTr1325 ids)
    semantic: np.ndarray  # 0/1/2 without the ignore band
    instances: np.ndarray  # uint16: 0 none, i = obstacles[i - 1]
    horizon: np.ndarray  # 0/1, 1 below the horizon
    obstacles: list[Obstacle]
    water_edges: list[np.ndarray]  # polylines (N x 2, x and y, 0-based) where water meets land
    sea_edge: np.ndarray  # per column: first row of the navigable water (-1: none)
    roll: float  # true camera angles, degrees
    pitch: float
    imu_roll: float  # what the IMU reads: true + mounting offset + noise
    imu_pitch: float
    K: np.ndarray
    camera_height: float
    facing: str
    meta: dict = field(default_factory=dict)
    context: tuple[np.ndarray, ...] = ()  # the images of the frames before this one, oldest first

    def obstacle_at(self, x: float, y: float) -> Obstacle | None:
        """The true obstacle a found water contact (x, y) lies on: the one most of the instance
        pixels within 1 row and 3 columns of it belong to (None: no obstacle there)."""
        h, w = self.instances.shape
        r, c = int(round(y)), int(round(x))
        window = self.instances[max(r - 1, 0):min(r + 2, h), max(c - 3, 0):min(c + 4, w)]
        ids = window[window > 0]
        if not ids.size:
            return None
        best = int(np.bincount(ids).argmax())
        return next(o for o in self.obstacles if o.id == best)


def _rotate(world: World, canvas: Canvas, roll: float, array: np.ndarray, nearest: bool) -> np.ndarray:
    import cv2

    w, h = world.size
    c, s = math.cos(math.radians(roll)), math.sin(math.radians(roll))
    matrix = np.array([[c, -s, canvas.cx - c * world.cx + s * world.cy],
                       [s, c, canvas.cy - s * world.cx - c * world.cy]])
    flags = (cv2.INTER_NEAREST if nearest else cv2.INTER_LINEAR) | cv2.WARP_INVERSE_MAP
    return cv2.warpAffine(array, matrix, (w, h), flags=flags, borderMode=cv2.BORDER_REPLICATE)


def _obstacles(instances: np.ndarray, things, places) -> list[Obstacle]:
    ys, xs = np.nonzero(instances)
    ids = instances[ys, xs]
    found = []
    for i in np.unique(ids):
        sel = ids == i
        x0, x1, y0, y1 = xs[sel].min(), xs[sel].max(), ys[sel].min(), ys[sel].max()
        thing = things[i - 1]
        distance, range_m, bearing = places[i - 1]
        found.append(Obstacle(int(i), thing.type, thing.kind, [int(x0), int(y0), int(x1 - x0 + 1), int(y1 - y0 + 1)],
                              int(sel.sum()), round(distance, 2), round(range_m, 3), round(bearing, 3)))
    return found


def _water_edges(semantic: np.ndarray, instances: np.ndarray) -> list[np.ndarray]:
    """Where the navigable water meets land or piers; columns where a floating obstacle
    hides the shore are left out (gaps in the polylines)."""
    top = top_rows(largest_component(semantic == WATER))
    cols = np.arange(semantic.shape[1])
    above = np.where(top > 0, top - 1, 0)
    shore = (top > 0) & (semantic[above, cols] == OBSTACLE) & (instances[above, cols] == 0)
    edges = []
    start = None
    for x in range(len(cols) + 1):
        on = x < len(cols) and shore[x]
        if on and start is None:
            start = x
        elif not on and start is not None:
            run = np.arange(start, x)
            if len(run) >= 3:
                keep = np.unique(np.concatenate([run[::4], run[-1:]]))
                edges.append(np.stack([keep, top[keep]], 1).astype(np.float64))
            start = None
    return edges


def _ignore_band(semantic: np.ndarray, instances: np.ndarray) -> np.ndarray:
    import cv2

    kernel = np.ones((3, 3), np.uint8)
    boundary = cv2.dilate(semantic, kernel) != cv2.erode(semantic, kernel)
    labels = semantic.copy()
    labels[boundary & (instances == 0) & (cv2.dilate((instances > 0).view(np.uint8), kernel) == 0)] = IGNORE
    return labels


_NOISE: dict[tuple[int, int], np.ndarray] = {}


def _sensor_noise(size: tuple[int, int]) -> np.ndarray:
    """A fixed field of sensor noise per size, cropped at a random offset per frame."""
    if size not in _NOISE:
        w, h = size
        _NOISE[size] = np.random.default_rng(0).normal(0, 2.5, (h + 64, w + 64, 3)).astype(np.float32)
    return _NOISE[size]


def _camera(world: World, image: np.ndarray, rng: np.random.Generator) -> np.ndarray:
    """What the camera makes of the scene's light: vignette, exposure (clipped), white balance,
    saturation, lens blur, sensor noise and JPEG compression, as the world drew them."""
    import cv2

    w, h = world.size
    ys = (np.arange(h, dtype=np.float32) - h / 2) / h
    xs = (np.arange(w, dtype=np.float32) - w / 2) / w
    vignette = (1 - 0.35 * (xs[None, :] ** 2 + ys[:, None] ** 2))[..., None] * world.exposure
    image = image * vignette * world.white_balance
    grey = image.mean(2, keepdims=True)
    image = grey + world.saturation * (image - grey)
    oy, ox = rng.integers(0, 64, 2)
    image = image + world.noise * _sensor_noise(world.size)[oy:oy + h, ox:ox + w]
    image = cv2.GaussianBlur(image, (0, 0), max(0.3, world.blur * w / 512))
    image = np.clip(image, 0, 255).astype(np.uint8)
    if world.jpeg:
        ok, data = cv2.imencode(".jpg", image[..., ::-1], [cv2.IMWRITE_JPEG_QUALITY, world.jpeg])
        image = cv2.imdecode(data, cv2.IMREAD_COLOR)[..., ::-1]
    return np.ascontiguousarray(image)


def render_frame(world: World, t: float, rng: np.random.Generator, name: str = "", index: int = 0) -> SyntheticFrame:
    """Paint ``world`` at time ``t`` seconds; ``rng`` draws only the frame's IMU and sensor noise."""
    roll, pitch = world.angles(t)
    yaw = world.yaw_rate * t
    canvas = Canvas(world, roll, pitch, yaw)
    paint_sky(world, canvas)
    first, distance, field = paint_water(world, canvas, t)
    paint_foam(world, canvas, t)
    paint_shore(world, canvas, first, field)
    drawn = paint_things(world, canvas, t, first, field)
    paint_haze(world, canvas, first, distance)

    w, h = world.size
    image = _rotate(world, canvas, roll, canvas.image, nearest=False)
    semantic = _rotate(world, canvas, roll, canvas.labels, nearest=True)
    instances = _rotate(world, canvas, roll, canvas.instances, nearest=True)
    image = _camera(world, image, rng)

    places = []  # (metres ahead, range, bearing from the heading) of each thing drawn
    for thing in drawn:
        ahead = thing.distance + thing.velocity[1] * t - world.speed * t
        lateral = thing.lateral + thing.velocity[0] * t
        places.append((ahead, math.hypot(lateral, ahead), math.degrees(math.atan2(lateral, ahead)) - yaw))
    imu_roll = roll + world.imu_offsets[0] + rng.normal(0, world.imu_noise)
    imu_pitch = pitch + world.imu_offsets[1] + rng.normal(0, world.imu_noise)
    return SyntheticFrame(
        name=name, index=index, time=t, image=image, labels=_ignore_band(semantic, instances), semantic=semantic,
        instances=instances, horizon=horizon_mask(roll, pitch, world.K, world.size),
        obstacles=_obstacles(instances, drawn, places), water_edges=_water_edges(semantic, instances),
        sea_edge=top_rows(largest_component(semantic == WATER)), roll=roll, pitch=pitch,
        imu_roll=float(imu_roll), imu_pitch=float(imu_pitch), K=world.K, camera_height=world.camera_height,
        facing=world.facing, meta={"imu_offsets": world.imu_offsets},
    )


def generate_sequence(seed: int, frames: int, size: tuple[int, int] = SCENE_SIZE, fps: float = 10.0,
                      facing: str | None = None, obstacles: bool | None = None) -> Iterator[SyntheticFrame]:
    """Temporally coherent frames of one world: the boat moves, rolls and turns, things drift."""
    world = make_world(np.random.default_rng([seed, 0]), size, facing, obstacles)
    for i in range(frames):
        yield render_frame(world, i / fps, np.random.default_rng([seed, 1, i]), f"{i:05d}", i)


def generate_scenes(seed: int, frames: int, size: tuple[int, int] = SCENE_SIZE, facing: str | None = None,
                    obstacles: bool | None = None, start: int = 0, context: int = 0,
                    fps: float = 10.0) -> Iterator[SyntheticFrame]:
    """Independent frames, each of its own world (MaSTr1325-style); frame i depends on (seed, i) only.

    ``size`` (width, height) defaults to the generator's own 512x384, the size of MODS-like test
    frames; it is no model's working size (those are on the model cards, downstream of data).
    ``context``: each frame also carries the images of the ``context`` frames before it in
    its world (``fps`` apart, oldest first), as MaSTr1325's context frames are the video
    frames before each image; the frames themselves are the same with or without them.
    """
    for i in range(start, start + frames):
        world = make_world(np.random.default_rng([seed, 2, i]), size, facing, obstacles)
        frame = render_frame(world, 0.0, np.random.default_rng([seed, 3, i]), f"{i + 1:04d}", i)
        frame.context = tuple(render_frame(world, -k / fps, np.random.default_rng([seed, 3, i, k])).image
                              for k in range(context, 0, -1))
        yield frame
