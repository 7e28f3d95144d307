"""Painting a world at time t: a level canvas (horizon horizontal) rotated by the roll.

Camera roll is a rotation about the optical axis, so a frame is the level picture (pitch
only) turned about the principal point; labels and instances are turned with
nearest-neighbour sampling, so they stay exact class ids.
"""

from __future__ import annotations

import math

import numpy as np

from .world import HOUSE_COLORS, MAX_ROLL_DEG, Thing, World

OBSTACLE, WATER, SKY = 0, 1, 2


class Canvas:
    """The level picture of one frame and the geometry that maps the world onto it."""

    def __init__(self, world: World, roll: float, pitch: float, yaw: float):
        w, h = world.size
        s, c = math.sin(math.radians(MAX_ROLL_DEG)), math.cos(math.radians(MAX_ROLL_DEG))
        self.width = int(math.ceil(w * c + h * s)) + 8
        self.height = int(math.ceil(w * s + h * c)) + 8
        self.ox, self.oy = (self.width - w) / 2, (self.height - h) / 2
        self.cx, self.cy = world.cx + self.ox, world.cy + self.oy
        self.f, self.hcam = world.f, world.camera_height
        self.pitch, self.yaw = math.radians(pitch), yaw
        self.horizon = self.cy - self.f * math.tan(self.pitch)
        self.image = np.empty((self.height, self.width, 3), np.float32)
        self.labels = np.full((self.height, self.width), SKY, np.uint8)
        self.instances = np.zeros((self.height, self.width), np.uint16)
        self.rows = np.arange(self.height, dtype=np.float32)
        self.cols = np.arange(self.width, dtype=np.float32)
        self.azimuth = yaw + np.degrees(np.arctan((self.cols - self.cx) / self.f))  # per column
        self.depression = np.arctan((self.rows - self.cy) / self.f) + self.pitch  # per row, radians

    def row_of(self, depression):
        """Canvas row of a direction ``depression`` radians below the horizontal."""
        return self.cy + self.f * np.tan(np.asarray(depression) - self.pitch)

    def project(self, lateral, below, ahead):
        """World point (metres right, metres below the camera, metres ahead) -> (u, v, range)."""
        lateral, below, ahead = (np.asarray(a, dtype=np.float64) for a in (lateral, below, ahead))
        bearing = np.arctan2(lateral, ahead) - math.radians(self.yaw)
        ground = np.hypot(lateral, ahead)
        forward, side = ground * np.cos(bearing), ground * np.sin(bearing)
        forward = np.maximum(forward, 1e-3)
        return self.cx + self.f * side / forward, self.row_of(np.arctan2(below, forward)), forward


def _texture(world: World, name: str, rows: np.ndarray, azimuth: np.ndarray) -> np.ndarray:
    tex = world.textures[name]
    r = np.clip(rows.astype(np.int64), 0, tex.shape[0] - 1)
    col = (np.round((azimuth + 90.0) * 4).astype(np.int64)) % tex.shape[1]
    return tex[r[:, None], col[None, :]]


def paint_sky(world: World, cv: Canvas) -> None:
    top = int(np.clip(math.ceil(cv.horizon) + 2, 0, cv.height))
    if top == 0:
        return
    elevation = np.clip(-cv.depression[:top], 0, None)
    t = np.sqrt(np.clip(elevation / math.radians(25), 0, 1))[:, None]
    colors = world.sky_horizon * (1 - t) + world.sky_zenith * t
    cv.image[:top] = colors[:, None, :]
    # a cloud layer seen in perspective: its texture foreshortened and fading into the haze toward the horizon
    depth = np.minimum(1 / np.tan(np.maximum(elevation, 1e-3)), 40.0).astype(np.float32)[:, None]  # layer heights
    azimuth = np.radians(cv.azimuth).astype(np.float32)[None, :]
    tile, smeared = world.textures["clouds"], world.textures["clouds_far"]  # 512 x 512: "& 511" wraps them
    rows = (depth * (np.cos(azimuth) * 64)).astype(np.int32) & 511
    cols = (depth * (np.sin(azimuth) * 64)).astype(np.int32) & 511
    far = np.clip((depth - 4) / 8, 0, 1)  # where a pixel row spans many texels: bands, not aliasing
    clouds = tile[rows, cols] * (1 - far) + smeared[rows, cols] * far
    thick = np.clip((clouds - (1 - world.cloud_cover)) / 0.5, 0, 1)
    amount = np.clip(thick * 2, 0, 1)
    if world.clear_horizon:
        amount *= np.clip((cv.horizon - cv.rows[:top]) / (0.08 * cv.height), 0, 1)[:, None]
    shade = world.cloud_light * (1 - thick[..., None]) + world.cloud_dark * thick[..., None]
    hazed = (1 - np.exp(-depth / world.cloud_haze))[..., None]
    shade = shade * (1 - hazed) + world.sky_horizon * hazed
    cv.image[:top] += amount[..., None] * (shade - cv.image[:top])


def water_field(world: World, cv: Canvas, t: float, first: int):
    """Distance per water row and the wave shading field over the water rows."""
    depression = np.maximum(cv.depression[first:], 1e-4)
    distance = cv.hcam / np.tan(depression)
    lateral = ((cv.cols - cv.cx) / cv.f)[None, :] * distance[:, None]
    ahead = distance[:, None] + world.speed * t
    field = np.zeros((len(distance), cv.width), np.float32)
    for amplitude, k, direction, omega, phase in world.waves:
        # wave shading fades where its wavelength, foreshortened, falls under a few pixels
        px = cv.f * cv.hcam * (2 * math.pi / k) / distance**2
        fade = np.clip(px / 4, 0, 1).astype(np.float32)[:, None]
        arg = k * (lateral * math.cos(direction) + ahead * math.sin(direction)) - omega * t + phase
        field += (amplitude * fade) * np.sin(arg.astype(np.float32))
    chop = world.textures["chop"]  # 0.25 m texels, fading where a texel falls under a pixel
    rows = np.floor(ahead / 0.25).astype(np.int64) % chop.shape[0]
    cols = np.floor(lateral / 0.25).astype(np.int64) % chop.shape[1]
    fade = np.clip(cv.f * cv.hcam * 0.25 / distance**2, 0, 1).astype(np.float32)[:, None]
    field += fade * chop[rows, cols]
    return distance, field


def paint_water(world: World, cv: Canvas, t: float) -> tuple[int, np.ndarray, np.ndarray]:
    first = int(np.clip(math.floor(cv.horizon) + 1, 0, cv.height))
    if first >= cv.height:
        return first, np.zeros(0), np.zeros((0, cv.width), np.float32)
    cv.labels[first:] = WATER
    distance, field = water_field(world, cv, t, first)
    mix = np.clip(np.log(distance) / math.log(3000), 0, 1)[:, None]
    base = world.water_near * (1 - mix) + world.water_far * mix
    water = cv.image[first:]
    water[:] = base[:, None, :]
    water += field[..., None] * np.array([0.8, 0.9, 1.0], np.float32)
    if world.glitter_azimuth is not None:
        u_sun = cv.cx + cv.f * math.tan(math.radians(world.glitter_azimuth - cv.yaw))
        half = 0.04 * cv.f + 0.25 * (cv.rows[first:] - cv.horizon)[:, None]
        band = np.exp(-(((cv.cols[None, :] - u_sun) / half) ** 2))
        sparkle = np.clip((field - 0.55 * np.abs(world.waves[:, 0]).sum()) * 0.5, 0, 1) * band
        water += sparkle[..., None] * 160
    return first, distance, field


def paint_shore(world: World, cv: Canvas, first: int, field: np.ndarray) -> None:
    if world.shore_present is None:
        return
    import cv2

    index = np.clip(np.round((cv.azimuth + 90) * 4).astype(np.int64), 0, 720)
    present = world.shore_present[index]
    distance = world.shore_distance[index]
    height = world.shore_height[index]
    edge = cv.row_of(np.arctan(cv.hcam / distance))
    top = cv.row_of(-np.arctan((height - cv.hcam) / distance))
    rows = cv.rows[:, None]
    if present.any():  # paint only the band of rows the land spans
        r0 = int(np.clip(np.floor(top[present].min()), 0, cv.height))
        r1 = int(np.clip(np.ceil(edge[present].max()) + 1, r0, cv.height))
        band = rows[r0:r1]
        land = present[None, :] & (band >= top[None, :]) & (band < edge[None, :])
        tex_rows = band[:, 0] - cv.horizon + 128
        coarse = _texture(world, "land", tex_rows, cv.azimuth)
        texture = 0.65 * coarse + 0.35 * _texture(world, "land_fine", tex_rows, cv.azimuth)
        cover = np.clip((coarse - 0.3) * 2.5, 0, 1)[..., None]  # patches of the second cover
        color = (world.land_color * (1 - cover) + world.land_color2 * cover) * (0.55 + 0.7 * texture)[..., None]
        if world.town:  # houses: light walls and red roofs dotted over the land
            houses = _texture(world, "houses", tex_rows, cv.azimuth)
            built = (houses > 1 - world.town)[..., None]
            kind = np.minimum((houses * 97 % 1 * len(HOUSE_COLORS)).astype(np.int64), len(HOUSE_COLORS) - 1)
            color = np.where(built, np.asarray(HOUSE_COLORS, np.float32)[kind] * (0.8 + 0.3 * texture[..., None]),
                             color)
        hazed = (1 - np.exp(-distance / world.visibility))[None, :, None]  # far shores fade into the haze
        color = color * (1 - hazed) + world.haze_color.astype(np.float32) * hazed
        cv.image[r0:r1][land] = color[land]
        cv.labels[r0:r1][land] = OBSTACLE
    for b in world.buildings:
        u0, _, _ = cv.project(math.tan(math.radians(b.azimuth)), 0.0, 1.0)
        u1, _, _ = cv.project(math.tan(math.radians(b.azimuth + b.width)), 0.0, 1.0)
        mid = int(np.clip((u0 + u1) / 2, 0, cv.width - 1))
        if not present[mid] or u1 < 0 or u0 > cv.width:
            continue
        base = edge[mid]
        roof = cv.row_of(-math.atan((b.height - cv.hcam) / distance[mid]))
        box = np.array([[u0, base], [u1, base], [u1, roof], [u0, roof]])
        _fill(cv, box, b.color, OBSTACLE)
        if u1 - u0 > 12 and base - roof > 10:  # windows
            for wy in np.arange(roof + 3, base - 3, 6):
                for wx in np.arange(u0 + 3, u1 - 3, 6):
                    cv.image[int(wy):int(wy) + 2, int(wx):int(wx) + 3] = b.color * 0.35
    for p in world.piers:
        mid = int(np.clip(cv.project(p.lateral + p.width / 2, 0.0, 100.0)[0], 0, cv.width - 1))
        if not present[mid]:
            continue
        far = distance[mid] * math.cos(math.radians(cv.azimuth[mid] - cv.yaw)) + 2
        near = max(far - p.length, 6.0)
        x = [p.lateral, p.lateral + p.width, p.lateral + p.width, p.lateral]
        z = [near, near, far, far]
        u, v_deck, _ = cv.project(x, cv.hcam - p.deck, z)
        _, v_water, _ = cv.project(x[:2], cv.hcam, z[:2])
        _fill(cv, np.stack([u, v_deck], 1), p.color, OBSTACLE)
        front = np.array([[u[0], v_deck[0]], [u[1], v_deck[1]], [u[1], v_water[1]], [u[0], v_water[0]]])
        _fill(cv, front, p.color * 0.6, OBSTACLE)
    # mirrored land on the water below its edge, broken up by the waves
    if first < cv.height:
        reach = np.clip((edge - top) * 0.7, 0, None)
        v = rows[first:] + np.zeros((1, cv.width), np.float32)
        mirror_rows = (2 * edge[None, :] - v).astype(np.float32)
        mirror_cols = (cv.cols[None, :] + 0.4 * field).astype(np.float32)
        mirrored = cv2.remap(cv.image, mirror_cols, mirror_rows, cv2.INTER_LINEAR, borderMode=cv2.BORDER_REPLICATE)
        below = v - edge[None, :]
        weight = np.where(present[None, :] & (below >= 0) & (below < reach[None, :]) &
                          (cv.labels[first:] == WATER), 0.55 * (1 - below / np.maximum(reach, 1)[None, :]), 0)
        cv.image[first:] += weight[..., None] * (mirrored * 0.8 - cv.image[first:])


def _fill(cv: Canvas, polygon: np.ndarray, color, label: int | None = None, instance: int = 0) -> None:
    import cv2

    if not np.isfinite(polygon).all():
        return
    pts = [np.round(polygon * 16).astype(np.int32)]  # 4 fractional bits
    cv2.fillPoly(cv.image, pts, tuple(float(c) for c in np.broadcast_to(color, 3)), shift=4)
    if label is not None:
        cv2.fillPoly(cv.labels, pts, int(label), shift=4)
    if instance:
        cv2.fillPoly(cv.instances, pts, int(instance), shift=4)


def _shape(thing: Thing, u: float, v: float, scale: float) -> list[tuple[np.ndarray, np.ndarray]]:
    """Polygons (in pixels, waterline at v) and their colours for a floating thing."""
    w, hgt = thing.length * scale, thing.height * scale
    c0, c1 = thing.colors[0].astype(np.float32), thing.colors[-1].astype(np.float32)
    parts = []
    if thing.kind in ("motorboat", "ship", "ferry", "sailboat", "kayak"):
        hull = hgt * (0.35 if thing.kind in ("ship", "ferry") else 0.5)
        if thing.kind == "sailboat":
            hull = max(1.0, scale * 1.2)
        bow = 1 if thing.velocity[0] >= 0 else -1
        x0, x1 = u - w / 2, u + w / 2
        stern, point = (x0, x1) if bow > 0 else (x1, x0)
        parts.append((np.array([[stern, v], [point - bow * 0.12 * w, v], [point, v - hull],
                                [stern, v - hull]]), c0))
        if thing.kind == "sailboat":
            mast = u - bow * 0.05 * w
            parts.append((np.array([[mast, v - hull], [mast - bow * 0.45 * w, v - hull], [mast, v - hgt]]),
                          np.array([245, 245, 240], np.float32)))
            parts.append((np.array([[mast - 0.5, v - hull], [mast + 0.5, v - hull], [mast + 0.5, v - hgt * 1.05],
                                    [mast - 0.5, v - hgt * 1.05]]), c1))
        elif thing.kind != "kayak":
            cab0, cab1 = u - w * (0.3 if thing.kind != "ferry" else 0.42), u + w * (0.1 if thing.kind != "ferry" else 0.42)
            parts.append((np.array([[cab0, v - hull], [cab1, v - hull], [cab1, v - hgt], [cab0, v - hgt]]),
                          thing.colors[1].astype(np.float32)))
            if thing.kind == "ship":
                funnel = u + 0.2 * w
                parts.append((np.array([[funnel, v - hgt * 0.8], [funnel + 0.06 * w, v - hgt * 0.8],
                                        [funnel + 0.06 * w, v - hgt * 1.15], [funnel, v - hgt * 1.15]]), c1))
        return parts
    if thing.kind in ("swimmer", "buoy", "rock", "log"):
        angles = np.linspace(0, 2 * np.pi, 24, endpoint=False)
        rx, ry = w / 2, hgt / (1.0 if thing.kind == "buoy" else 2.0) * (1 + 2 * thing.draft)
        centre = v - ry * (1 - 2 * thing.draft) if thing.kind != "buoy" else v - ry / 2
        pts = np.stack([u + rx * np.cos(angles), np.minimum(centre + ry * np.sin(angles), v)], 1)
        parts.append((pts, c0))
        if thing.kind == "buoy":
            parts.append((np.array([[u - rx * 0.15, v - ry], [u + rx * 0.15, v - ry], [u, v - ry * 1.6]]), c1))
        return parts
    if thing.kind == "paddler":
        board = max(1.0, 0.15 * scale)
        parts.append((np.array([[u - 1.6 * scale, v], [u + 1.6 * scale, v], [u + 1.5 * scale, v - board],
                                [u - 1.5 * scale, v - board]]), c1))
        parts.append((np.array([[u - w / 2, v - board], [u + w / 2, v - board], [u + w / 2, v - hgt],
                                [u - w / 2, v - hgt]]), c0))
        return parts
    raise ValueError(f"unknown thing kind {thing.kind!r}")


def paint_things(world: World, cv: Canvas, t: float, first: int, field: np.ndarray) -> list[Thing]:
    """Far to near; returns the things drawn, instance id = position in the list + 1."""
    import cv2

    placed = []
    for thing in world.things:
        ahead = thing.distance + thing.velocity[1] * t - world.speed * t
        lateral = thing.lateral + thing.velocity[0] * t
        if ahead < 5.0:
            continue
        u, v, forward = cv.project(lateral, cv.hcam, ahead)
        placed.append((float(forward), float(u), float(v), thing))
    placed.sort(key=lambda p: -p[0])
    drawn = []
    for forward, u, v, thing in placed:
        scale = cv.f / forward
        if thing.length * scale < 0.7 or not (-thing.length * scale < u < cv.width + thing.length * scale):
            continue
        parts = _shape(thing, u, v, scale)
        row = int(np.clip(v, first, cv.height - 1))
        water_color = cv.image[row, int(np.clip(u, 0, cv.width - 1))].copy()
        if thing.wake and abs(thing.velocity[0]) > 0:
            back = -1 if thing.velocity[0] > 0 else 1
            tail = u + back * thing.length * scale * 0.5
            spread = thing.length * scale * 2.5
            wedge = np.array([[tail, v], [tail + back * spread, v - spread * 0.04], [tail + back * spread, v + spread * 0.12]])
            _fill(cv, wedge, water_color * 0.4 + 140)
        for polygon, color in parts:  # the reflection, below the waterline, squashed by the waves
            mirrored = polygon.copy()
            mirrored[:, 1] = v + 0.6 * (v - mirrored[:, 1])
            mirrored[:, 0] += 0.5 * field[min(max(row - first, 0), len(field) - 1), int(np.clip(u, 0, cv.width - 1))] if len(field) else 0
            _fill(cv, mirrored, 0.3 * color + 0.7 * water_color * 0.9)
        drawn.append(thing)
        for polygon, color in parts:
            _fill(cv, polygon, color, OBSTACLE, len(drawn))
        if thing.kind == "swimmer":  # a splash ring around the head, water
            cv2.ellipse(cv.image, (int(u), int(v)), (max(1, int(thing.length * scale)), max(1, int(0.3 * thing.length * scale))),
                        0, 0, 180, (225.0, 230.0, 235.0), 1)
    return drawn


def paint_foam(world: World, cv: Canvas, t: float) -> None:
    import cv2

    for lateral, ahead, radius in world.foam:
        ahead = ahead - world.speed * t
        if ahead < 3:
            continue
        u, v, forward = cv.project(lateral, cv.hcam, ahead)
        rx = radius * cv.f / forward
        ry = rx * cv.hcam / forward * 2
        if rx < 0.6 or not (0 <= u < cv.width and 0 <= v < cv.height):
            continue
        row = int(v)
        if cv.labels[row, int(u)] != WATER:
            continue
        color = tuple(float(c) for c in 0.35 * cv.image[row, int(u)] + 0.65 * 235)
        cv2.ellipse(cv.image, (int(u), int(v)), (max(1, int(rx)), max(1, int(ry))), 0, 0, 360, color, -1)


def paint_haze(world: World, cv: Canvas, first: int, distance: np.ndarray) -> None:
    """Aerial perspective at the horizon: the sky glows toward the haze's colour over the horizon, the
    water takes the haze by its distance, so the sea's horizon stays a crisp line unless the air is thick.
    ``first`` and ``distance``: the first water row and the distance of each water row (``paint_water``'s)."""
    haze = world.haze_color.astype(np.float32)
    r0 = int(np.clip(cv.horizon - 6 * world.haze_px, 0, cv.height))
    r1 = int(np.clip(math.ceil(cv.horizon) + 1, r0, cv.height))
    glow = world.haze_strength * np.exp(-np.abs(cv.horizon - cv.rows[r0:r1]) / world.haze_px)[:, None]
    glow = glow * (cv.labels[r0:r1] == SKY)
    cv.image[r0:r1] += glow[..., None] * (haze - cv.image[r0:r1])
    hazed = 1 - np.exp(-distance / world.visibility)
    last = first + int(np.count_nonzero(hazed > 0.01))  # distance falls row by row below the horizon
    weight = hazed[:last - first, None] * (cv.labels[first:last] == WATER)
    cv.image[first:last] += weight[..., None] * (haze - cv.image[first:last])
