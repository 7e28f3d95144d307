"""The random world of a synthetic sequence: camera, motion, shore, buildings and obstacles.

Everything random is drawn here, once per sequence, from one NumPy generator; rendering a
frame at time t is then a pure function of the world, so the same seed gives the same
bytes.  Distances are metres, angles degrees unless named ``_rad``.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np

FACINGS = ("open sea", "coast", "harbour")
MAX_ROLL_DEG = 20.0


@dataclass
class Thing:
    """A floating obstacle: type (ship/person/other), shape kind, position and motion."""

    type: str
    kind: str
    lateral: float  # metres to the right of the heading at t = 0
    distance: float  # metres ahead at t = 0
    velocity: tuple[float, float]  # (lateral, distance) metres per second
    length: float  # apparent width in metres
    height: float  # above the water, metres
    colors: np.ndarray  # a few RGB colours (uint8)
    draft: float = 0.0  # share of the shape hidden below the waterline
    wake: bool = False


@dataclass
class Building:
    azimuth: float  # degrees, left edge
    width: float  # degrees
    height: float  # metres
    color: np.ndarray


@dataclass
class Pier:
    lateral: float  # metres, left edge
    width: float
    length: float  # how far it reaches out from the shore toward the camera
    deck: float  # deck height, metres
    color: np.ndarray


@dataclass
class World:
    size: tuple[int, int]
    facing: str
    f: float
    cx: float
    cy: float
    camera_height: float
    # motion: roll/pitch = base + amplitude * sin(2 pi t / period + phase); yaw drifts
    roll_motion: tuple[float, float, float, float]
    pitch_motion: tuple[float, float, float, float]
    yaw_rate: float
    speed: float
    imu_offsets: tuple[float, float]  # mounting (roll, pitch) the IMU adds to the true angles
    imu_noise: float
    # appearance
    sky_zenith: np.ndarray
    sky_horizon: np.ndarray
    haze_color: np.ndarray
    haze_px: float  # rows over which the haze's glow on the sky fades upward from the horizon
    cloud_cover: float
    cloud_light: np.ndarray  # the lit tops and the shaded bases of the clouds
    cloud_dark: np.ndarray
    cloud_haze: float  # layer heights over which far clouds fade into the horizon's colour
    clear_horizon: bool  # the cloud layer ends before the horizon
    haze_strength: float  # the glow's weight at the horizon (the water takes the haze by visibility)
    water_far: np.ndarray
    water_near: np.ndarray
    waves: np.ndarray  # rows of (amplitude, wavenumber, direction_rad, omega, phase)
    glitter_azimuth: float | None
    land_color: np.ndarray
    land_color2: np.ndarray  # patches of another cover (woods against fields, rock against scrub)
    town: float  # share of the land covered by houses (0: none)
    textures: dict = field(repr=False, default_factory=dict)
    # the shore, sampled over azimuth -90..90 degrees (index = azimuth + 90, 0.25 degree steps)
    shore_present: np.ndarray | None = None
    shore_distance: np.ndarray | None = None
    shore_height: np.ndarray | None = None
    buildings: list[Building] = field(default_factory=list)
    piers: list[Pier] = field(default_factory=list)
    things: list[Thing] = field(default_factory=list)
    foam: np.ndarray | None = None  # rows of (lateral, distance, radius)
    exposure: float = 1.0
    white_balance: np.ndarray = field(default_factory=lambda: np.ones(3, np.float32))  # per-channel gains
    saturation: float = 1.0  # 0 grey .. 1 as painted
    blur: float = 0.6  # Gaussian sigma of the lens, pixels at 512 px width
    noise: float = 1.0  # sensor noise, multiples of the base field's 2.5 grey levels
    jpeg: int = 0  # JPEG quality the camera compresses with (0: none)
    visibility: float = 20000.0  # metres at which the haze hides two thirds of a colour (shores, water)
    noise_seed: int = 0

    @property
    def K(self) -> np.ndarray:
        return np.array([[self.f, 0.0, self.cx], [0.0, self.f, self.cy], [0.0, 0.0, 1.0]])

    def angles(self, t: float) -> tuple[float, float]:
        """True (roll, pitch) in degrees at time t."""
        def wave(m):
            base, amplitude, period, phase = m
            return base + amplitude * math.sin(2 * math.pi * t / period + phase)
        roll = float(np.clip(wave(self.roll_motion), -MAX_ROLL_DEG, MAX_ROLL_DEG))
        return roll, wave(self.pitch_motion)


def _smooth_profile(rng, n, cells, low, high):
    """A smooth 1-D random profile of n samples between low and high."""
    import cv2

    coarse = rng.random((1, cells)).astype(np.float32)
    profile = cv2.resize(coarse, (n, 1), interpolation=cv2.INTER_CUBIC)[0]
    return low + (high - low) * np.clip(profile, 0, 1)


def _color(rng, base, spread):
    return np.clip(np.asarray(base) + rng.normal(0, spread, 3), 0, 255).astype(np.uint8)


SHIP_COLORS = ([235, 235, 232], [40, 45, 60], [170, 30, 30], [30, 60, 140], [200, 200, 190], [60, 60, 60],
               [230, 200, 60])
BUOY_COLORS = ([220, 30, 25], [240, 200, 20], [20, 140, 60], [250, 120, 20])


LAND_COLORS = ([70, 90, 55], [110, 100, 85], [120, 120, 115], [55, 65, 50], [150, 140, 120], [85, 80, 90])
#: Skies as seen by small boat cameras: clear, hazy, overcast, washed out (the camera exposed for the water), and
#: a cloud bank (bright high cloud, the grey bank on the horizon darker than the sky above it).
SKIES = {"clear": ([70, 120, 200], [185, 205, 225]), "hazy": ([150, 175, 205], [215, 220, 225]),
         "overcast": ([150, 160, 170], [200, 205, 210]), "washed out": ([225, 235, 240], [250, 252, 252]),
         "cloud bank": ([240, 244, 248], [150, 158, 160])}
#: The grey of the clouds' lit side under each sky (their bases are darker).
CLOUDS = {"clear": 242, "hazy": 225, "overcast": 180, "washed out": 246, "cloud bank": 200}
HOUSE_COLORS = ([235, 230, 220], [225, 200, 160], [190, 90, 60], [200, 195, 190])
#: Water hues, near the camera (the far water mirrors the sky).
WATERS = ([25, 60, 85], [35, 75, 70], [50, 70, 65], [45, 55, 60], [60, 70, 50], [30, 50, 75], [70, 90, 95])


def _look(rng) -> dict:
    """Sky, water and camera colours: realistic ranges, randomised where a model must not rely on them."""
    sky = list(SKIES)[rng.choice(len(SKIES), p=[0.3, 0.2, 0.2, 0.15, 0.15])]
    zenith, horizon = (_color(rng, c, 12) for c in SKIES[sky])
    near = _color(rng, WATERS[rng.integers(len(WATERS))], 12)
    mirror = rng.uniform(0.35, 0.85)  # how much of the sky the far water reflects
    far = np.clip(mirror * horizon.astype(np.float32) + (1 - mirror) * near * 1.6 + rng.normal(0, 8, 3), 0, 255)
    gains = np.exp(rng.normal(0, 0.06, 3))
    if rng.random() < 0.2:  # a tinted camera (the green cast of cheap sensors)
        gains *= np.exp(np.array([-1.0, 1.0, -0.5]) * abs(rng.normal(0, 0.1)))
    light = _color(rng, [CLOUDS[sky]] * 3, 10)
    return {"zenith": zenith, "horizon": horizon, "haze": _color(rng, horizon * 0.5 + 105, 8),
            "clouds": rng.uniform(0.1, 0.9) if sky == "clear" else rng.uniform(0.4, 1.0),
            "cloud_light": light, "cloud_dark": (light * rng.uniform(0.55, 0.9)).astype(np.uint8),
            "water_near": near, "water_far": far.astype(np.uint8), "sun": sky in ("clear", "hazy"),
            "chop": rng.uniform(4, 16), "white_balance": (gains / gains.mean()).astype(np.float32)}


def _ship(rng, distance, lateral, kind=None):
    kind = kind or rng.choice(["motorboat", "sailboat", "ship", "ferry"], p=[0.4, 0.25, 0.2, 0.15])
    length = {"motorboat": rng.uniform(4, 12), "sailboat": rng.uniform(6, 14),
              "ship": rng.uniform(25, 90), "ferry": rng.uniform(30, 70)}[kind]
    height = {"motorboat": rng.uniform(1.5, 3), "sailboat": rng.uniform(8, 16),
              "ship": rng.uniform(8, 20), "ferry": rng.uniform(8, 14)}[kind]
    colors = np.array([SHIP_COLORS[i] for i in rng.choice(len(SHIP_COLORS), 3)], dtype=np.uint8)
    speed = rng.uniform(0, 4) * rng.choice([-1, 1])
    far = max(distance, 2.5 * length)  # a long hull is seen from afar
    return Thing("ship", kind, lateral * far / distance, far, (speed, rng.normal(0, 0.5)), length, height, colors,
                 wake=abs(speed) > 1.5 and kind != "ship")


def _small(rng, distance, lateral):
    kind = rng.choice(["swimmer", "paddler", "buoy", "log", "rock", "kayak"],
                      p=[0.15, 0.1, 0.35, 0.15, 0.1, 0.15])
    drift = (rng.normal(0, 0.3), rng.normal(0, 0.2))
    if kind == "swimmer":
        return Thing("person", kind, lateral, distance, drift, 0.25, 0.25, np.array([[205, 160, 130], [30, 30, 30]],
                     np.uint8), draft=0.35)
    if kind == "paddler":
        return Thing("person", kind, lateral, distance, drift, 0.5, 1.8, np.array([[220, 90, 40], [240, 240, 240]],
                     np.uint8))
    if kind == "buoy":
        color = np.array(BUOY_COLORS[rng.integers(len(BUOY_COLORS))], np.uint8)
        return Thing("other", kind, lateral, distance, (0.0, 0.0), rng.uniform(0.5, 1.5), rng.uniform(0.6, 2.0),
                     np.array([color, [40, 40, 40]], np.uint8))
    if kind == "log":
        return Thing("other", kind, lateral, distance, drift, rng.uniform(1.5, 5), 0.25,
                     np.array([[90, 65, 40], [60, 45, 30]], np.uint8), draft=0.4)
    if kind == "rock":
        return Thing("other", kind, lateral, distance, (0.0, 0.0), rng.uniform(1, 4), rng.uniform(0.3, 1.2),
                     np.array([[95, 95, 90], [60, 60, 58]], np.uint8), draft=0.2)
    return Thing("other", kind, lateral, distance, drift, rng.uniform(2.5, 4.5), 0.5,
                 np.array([[230, 200, 40], [200, 40, 30]], np.uint8)[rng.permutation(2)], draft=0.2)


def _periodic(rng, cells: tuple[int, int], size: int):
    """A smooth random tile of size x size that repeats seamlessly: the cubic resize of random cells
    wrapped by two cells on every side (what the cubic kernel reads), the margin cut off.  ``size`` is a
    multiple of both cell counts."""
    import cv2

    (ch, cw), margin = cells, 2
    wrapped = np.pad(rng.random(cells).astype(np.float32), margin, mode="wrap")
    big = cv2.resize(wrapped, (size * (cw + 2 * margin) // cw, size * (ch + 2 * margin) // ch),
                     interpolation=cv2.INTER_CUBIC)
    top, left = size * margin // ch, size * margin // cw
    return big[top:top + size, left:left + size]


def make_world(rng: np.random.Generator, size: tuple[int, int], facing: str | None = None,
               obstacles: bool | None = None) -> World:
    """Draw a world.  ``facing`` and ``obstacles`` force those choices (for tests and demos)."""
    import cv2

    w, h = size
    facing = facing or FACINGS[rng.choice(3, p=[0.2, 0.45, 0.35])]
    hfov = math.radians(rng.uniform(50, 66))
    f = (w / 2) / math.tan(hfov / 2)
    look = _look(rng)
    n_waves = 8
    wavelength = np.exp(rng.uniform(math.log(0.5), math.log(12.0), n_waves))  # metres
    waves = np.stack([look["chop"] * np.sqrt(wavelength / 12.0) * rng.uniform(0.5, 1.0, n_waves),  # grey levels
                      2 * math.pi / wavelength,  # wavenumber (1/m)
                      rng.uniform(-0.9, 0.9, n_waves) + math.pi / 2,  # direction, mostly toward the camera
                      np.sqrt(9.81 * 2 * math.pi / wavelength),  # deep-water dispersion
                      rng.uniform(0, 2 * math.pi, n_waves)], axis=1)
    world = World(
        size=size, facing=facing, f=f, cx=(w - 1) / 2 + rng.normal(0, 0.01 * w),
        cy=(h - 1) / 2 + rng.normal(0, 0.01 * h), camera_height=rng.uniform(0.7, 2.0),
        # a quarter of the boats heel, or their camera is held by hand: a horizon rolled well over 10 degrees
        roll_motion=(rng.normal(0, 3.0 if rng.random() < 0.75 else 10.0), rng.uniform(0.5, 4), rng.uniform(3, 8),
                     rng.uniform(0, 2 * math.pi)),
        # the camera's mounting tilt: the horizon up to a sixth of the height off the centre row
        pitch_motion=(rng.normal(0, 3.0), rng.uniform(0.2, 1.5), rng.uniform(2, 6), rng.uniform(0, 2 * math.pi)),
        yaw_rate=rng.normal(0, 1.0), speed=rng.uniform(0, 4),
        imu_offsets=(rng.normal(0, 2.0), rng.normal(0, 3.0)), imu_noise=0.15,
        sky_zenith=look["zenith"], sky_horizon=look["horizon"], haze_color=look["haze"],
        haze_px=rng.uniform(0.005, 0.04) * h, cloud_cover=look["clouds"], cloud_light=look["cloud_light"],
        cloud_dark=look["cloud_dark"], cloud_haze=rng.uniform(10, 80), clear_horizon=bool(rng.random() < 0.3),
        haze_strength=rng.uniform(0.1, 0.75),
        water_far=look["water_far"], water_near=look["water_near"], waves=waves,
        glitter_azimuth=rng.uniform(-20, 20) if (look["sun"] and rng.random() < 0.6) else None,
        land_color=_color(rng, LAND_COLORS[rng.integers(len(LAND_COLORS))], 14),
        land_color2=_color(rng, LAND_COLORS[rng.integers(len(LAND_COLORS))], 14),
        town=rng.uniform(0.03, 0.25) if facing != "open sea" and rng.random() < 0.45 else 0.0,
        exposure=float(np.exp(rng.normal(0.1, 0.25))), white_balance=look["white_balance"],
        saturation=float(rng.uniform(0.45, 1.15)), blur=float(rng.uniform(0.3, 1.4)),
        noise=float(rng.uniform(0.5, 3.0)), jpeg=int(rng.integers(35, 96)),
        visibility=float(np.exp(rng.uniform(math.log(3000), math.log(40000)))), noise_seed=int(rng.integers(2**31)),
    )
    # textures: noise fields indexed by azimuth so that they move with the boat's yaw
    tex_w, tex_h = 1440, max(h, 256)
    for name, cells in (("land", (48, 360)), ("land_fine", (tex_h // 3, tex_w // 3))):
        coarse = rng.random(cells).astype(np.float32)
        world.textures[name] = cv2.resize(coarse, (tex_w, tex_h), interpolation=cv2.INTER_CUBIC)
    world.textures["houses"] = cv2.resize(rng.random((tex_h // 2, tex_w // 2)).astype(np.float32), (tex_w, tex_h),
                                          interpolation=cv2.INTER_NEAREST)
    # the cloud layer: a tile of 8 x 8 layer heights at 64 texels per layer height
    clouds = 0.65 * _periodic(rng, (8, 8), 512) + 0.35 * _periodic(rng, (32, 32), 512)
    smeared = np.tile(clouds, (3, 1))
    for _ in range(2):  # two box passes along the rows: close to a Gaussian of 24 texels, at a box filter's cost
        smeared = cv2.blur(smeared, (1, 61))
    smeared = smeared[512:1024]
    world.textures["clouds"], world.textures["clouds_far"] = clouds, smeared  # the far one smeared along the depth
    # wind chop on the water: a tile of 128 x 128 metres at 0.25 m per texel, crests across the view
    chop = _periodic(rng, (128, 32), 512)
    world.textures["chop"] = (chop - chop.mean()) * look["chop"] * 2.5
    n = 721  # azimuth samples, 0.25 degrees apart
    distant = facing == "coast" and rng.random() < 1 / 3  # a far coast, a few pixels over the horizon
    if facing != "open sea":
        near = facing == "harbour"
        distance = _smooth_profile(rng, n, 12, *((40, 160) if near else (5000, 20000) if distant else (300, 2500)))
        height = _smooth_profile(rng, n, 30, *((4, 25) if near else (20, 300) if distant else (8, 120)))
        present = np.ones(n, bool)
        if rng.random() < 0.6:  # land over part of the view only: open water beside it
            cut = rng.uniform(-25, 25)
            side = rng.choice([-1, 1])
            present = side * (np.arange(n) / 4 - 90 - cut) > 0
        world.shore_present, world.shore_distance, world.shore_height = present, distance, height
        if near:
            for _ in range(rng.integers(3, 12)):
                world.buildings.append(Building(rng.uniform(-45, 40), rng.uniform(1.5, 8), rng.uniform(6, 25),
                                                _color(rng, [[190, 180, 165], [150, 60, 45], [210, 210, 205],
                                                             [90, 95, 100]][rng.integers(4)], 15)))
            for _ in range(rng.integers(0, 3)):
                world.piers.append(Pier(rng.uniform(-40, 30), rng.uniform(2, 5), rng.uniform(10, 30),
                                        rng.uniform(0.6, 1.5), _color(rng, [120, 100, 80], 15)))
    n_things = 0 if obstacles is False else int(rng.choice([0, 1, 2, 3, 4, 6, 8], p=[.12, .2, .2, .18, .12, .1, .08]))
    if obstacles and n_things == 0:
        n_things = 3
    shore = float(np.median(world.shore_distance)) if world.shore_distance is not None else 1500.0
    for _ in range(n_things):
        big = rng.random() < (0.45 if facing != "open sea" else 0.35)
        nearest = 40.0 if big else 8.0  # boats keep their distance; a camera sees few hulls fill its view
        distance = math.exp(rng.uniform(math.log(nearest), math.log(max(min(shore * 0.9, 800), nearest * 1.5))))
        lateral = math.tan(math.radians(rng.uniform(-35, 35))) * distance
        world.things.append(_ship(rng, distance, lateral) if big else _small(rng, distance, lateral))
    if facing == "harbour" and obstacles is not False and rng.random() < 0.6:  # a marina: a row of moored boats
        centre = rng.uniform(-30, 30)
        for _ in range(int(rng.integers(3, 12))):
            distance = shore * rng.uniform(0.8, 0.95)
            lateral = math.tan(math.radians(centre + rng.normal(0, 6))) * distance
            boat = _ship(rng, distance, lateral, "sailboat" if rng.random() < 0.7 else "motorboat")
            boat.velocity, boat.wake = (0.0, 0.0), False
            world.things.append(boat)
    n_foam = int(rng.integers(0, 25))
    world.foam = np.stack([rng.uniform(-60, 60, n_foam), rng.uniform(5, 120, n_foam),
                           rng.uniform(0.3, 1.5, n_foam)], axis=1)
    return world
