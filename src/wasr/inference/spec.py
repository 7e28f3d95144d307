""":class:`PredictSpec`: what a ``wasr predict`` run is, checked once at its entry.

The command line builds one from its options (:meth:`PredictSpec.from_options`), a Python user
directly; :func:`wasr.inference.predict.predict` runs it.  Whatever either refuses, the other
refuses too: the rules live here and in the sources that open it.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from pathlib import Path

from ..data.frames import Selection, source_kind
from ..data.rosbag import is_bag
from ..errors import InputError
from ..postprocess import EDGE_TOLERANCE, MIN_AREA
from .horizons import HorizonSource

PALETTES = ("lars", "mods", "modd2", "labels")
LAYOUTS = ("tree", "mods")


def check_edge_tolerance(tolerance: float) -> None:
    """Refuse a water-edge tolerance that is no distance in pixels."""
    if not (math.isfinite(tolerance) and tolerance >= 0):
        raise InputError(f"--edge-tolerance {tolerance:g}: give the water edge's tolerance in pixels, 0 or more")


def check_min_area(area: float) -> None:
    """Refuse a smallest obstacle box that is no area in pixels."""
    if not (math.isfinite(area) and area >= 0):
        raise InputError(f"--min-area {area:g}: give the smallest obstacle box's area in pixels, 0 or more")


def check_outputs(edge_tolerance: float, min_area: float, foxglove: str | None) -> None:
    """Refuse the options of a run's results (``wasr predict``'s and the live node's alike) that are none."""
    check_edge_tolerance(edge_tolerance)
    check_min_area(min_area)
    if foxglove is not None:
        from .sinks.foxglove import address

        address(foxglove)


@dataclass(frozen=True)
class PredictSpec:
    """A run: the ``source`` (see :mod:`wasr.inference.sources`) into ``out``.

    ``palette``: the masks' colours (or ``labels``, class ids); ``overlay``: overlays (images) or the
    overlay video (videos, cameras, streams); ``masks``: a video's per-frame masks; ``horizons``:
    where each frame's horizon and camera geometry come from (not for bags and MODS, which carry
    their own); ``frame_times``: {frame: seconds}, or ``"names"`` (file names are times); ``layout``:
    ``tree`` or ``mods`` (SOURCE is a MODS folder); ``bag``: a bag's topics (:class:`~wasr.inference.sources.bag.BagOptions`);
    ``selection``: stride and max frames; ``sinks``: outputs besides the source's own (by name,
    :mod:`wasr.inference.sinks`); ``overwrite``: replace an earlier run's outputs made with other
    settings; ``max_pixels``: refuse larger frames (None: :data:`wasr.imageio.MAX_PIXELS`);
    ``edge_tolerance``: the water edge in every output simplified to this many pixels (0: a vertex per column);
    ``min_area``: obstacle boxes smaller than this many pixels are dropped; ``coco``: also write the obstacles
    to this COCO file (:mod:`~wasr.inference.sinks.coco`); ``foxglove``: ``[HOST:]PORT`` of a Foxglove live view
    of the run (:mod:`wasr.inference.sinks.foxglove`).
    """

    source: str
    out: Path
    palette: str = "lars"
    overlay: bool = False
    masks: bool = False
    horizons: HorizonSource | None = None
    frame_times: dict[str, float] | str | None = None
    layout: str = "tree"
    bag: object = None
    selection: Selection = field(default_factory=Selection)
    sinks: tuple[str, ...] = ()
    overwrite: bool = False
    max_pixels: int | None = None
    edge_tolerance: float = EDGE_TOLERANCE
    min_area: float = MIN_AREA
    coco: Path | None = None
    foxglove: str | None = None
    mods_sequence: str | None = None

    def __post_init__(self):
        object.__setattr__(self, "source", str(self.source))
        object.__setattr__(self, "out", Path(self.out))
        if self.layout not in LAYOUTS:
            raise InputError(f"layout {self.layout!r}: choose tree or mods")
        if self.palette not in PALETTES:
            raise InputError(f"palette {self.palette!r}: choose one of {', '.join(PALETTES)}")
        if self.mods_sequence is not None and self.layout != "mods":
            raise InputError(f"sequence {self.mods_sequence!r}: a run of one sequence is for a MODS folder "
                             "(--source-layout mods)")
        if self.max_pixels is not None and self.max_pixels < 1:
            raise InputError(f"max pixels {self.max_pixels}: give a positive number")
        check_outputs(self.edge_tolerance, self.min_area, self.foxglove)
        if self.coco is not None:
            object.__setattr__(self, "coco", Path(self.coco))
            if self.layout == "mods":
                raise InputError(f"--coco {self.coco}: --source-layout mods writes only the masks `wasr evaluate` "
                                 "reads, no obstacles")
        if self.selection.first and (self.layout != "tree" or is_bag(self.source)
                                     or source_kind(self.source) != "images"):
            raise InputError(f"{self.source}: a run from a later frame on (first {self.selection.first}) is for "
                             "image folders (a shard of one); give a video, bag or MODS folder whole")
        if self.bag is not None and not is_bag(self.source):
            raise InputError(f"bag options are for ROS 2 bags (.mcap, .db3); {self.source} is not one")

    @property
    def own_folders(self) -> tuple:
        """The folders of the run that hold no source frames: ``out``, and the horizon masks'."""
        return (self.out, self.horizons.imu_dir if self.horizons else None)

    @classmethod
    def from_options(cls, source, out, *, imu_dir=None, calib=None, angles=None, camera_height=None,
                     frame_times=None, image_topic=None, imu_topic=None, camera_info_topic=None,
                     imu_rotation: str = "0,0,0,1", stride: int = 1, max_frames: int | None = None,
                     **options) -> PredictSpec:
        """A spec from the command line's options: paths of the horizon masks, calibration and frame-times
        CSV, the angles (:class:`~wasr.data.horizon_masks.AngleOptions`), a bag's topics and IMU rotation;
        ``options``: the spec's other fields.  Options that do not apply to the source are refused."""
        from ..data.frames import read_frame_times
        from ..data.horizon_masks import AngleOptions

        angles = angles or AngleOptions()
        mods = options.get("layout") == "mods"
        if mods and camera_height is not None:
            raise InputError("--camera-height puts metres in detections.jsonl; --source-layout mods writes only the "
                             "masks `wasr evaluate` reads")
        if mods and (imu_dir or angles.ways or frame_times):
            raise InputError("--source-layout mods takes each frame's horizon mask from the MODS folder's imus/; "
                             "--imu-dir, --imu-log, --mods-json, --roll/--pitch and --frame-times are for other "
                             "sources")
        common = {"selection": Selection(stride, max_frames), **options}
        if is_bag(source):
            bag = _bag_options(source, image_topic, imu_topic, camera_info_topic, calib, imu_rotation, imu_dir,
                               angles, camera_height, frame_times)
            return cls(source, out, bag=bag, **common)
        given = [f"--{n}" for n, v in (("image-topic", image_topic), ("imu-topic", imu_topic),
                                        ("camera-info-topic", camera_info_topic)) if v is not None]
        if given:
            raise InputError(f"{', '.join(given)}: for ROS 2 bags (.mcap, .db3); {source} is not one")
        horizons = HorizonSource.from_options(imu_dir, calib, angles, frame_times, source, camera_height)
        return cls(source, out, horizons=horizons, frame_times=read_frame_times(frame_times) if frame_times else None,
                   **common)


def _bag_options(source, image_topic, imu_topic, camera_info_topic, calib, imu_rotation, imu_dir, angles,
                 camera_height, frame_times):
    """A bag's topics and camera-IMU rotation; the options for other sources refused."""
    from ..geometry.imu import Offsets
    from .sources.bag import BagOptions

    if imu_dir or angles.imu_log or angles.mods_json or angles.roll is not None or angles.pitch is not None:
        raise InputError(f"{source}: a bag's horizons come from --imu-topic; --imu-dir, --imu-log, --mods-json, "
                         "--roll and --pitch are for images and videos")
    why = {"--frame-times": "its images carry their stamps", "--imu-units": "its IMU topic gives orientations "
           "(quaternions), not angles in a unit", "--offsets": "that is for --mods-json; give the camera's mounting "
           "angles with --roll-offset/--pitch-offset"}
    given = [n for n, v in (("--frame-times", frame_times is not None), ("--imu-units", angles.units != "deg"),
                            ("--offsets", angles.offsets != "none")) if v]
    if given:
        raise InputError(f"{source}: " + "; ".join(f"{n} does not apply to a bag: {why[n]}" for n in given))
    if angles.clock_offset and imu_topic is None:
        raise InputError(f"--clock-offset {angles.clock_offset:g}: shifts the image stamps to the IMU's clock; "
                         "give --imu-topic")
    return BagOptions(image_topic, imu_topic, camera_info_topic, calib, parse_rotation(imu_rotation),
                      Offsets(angles.roll_offset, angles.pitch_offset), angles.max_gap, camera_height,
                      angles.clock_offset)


def parse_rotation(text: str) -> tuple[float, float, float, float]:
    """``--imu-rotation`` 'x,y,z,w' -> the quaternion; refused when it is not one."""
    from ..data.ros_messages import rotation_matrix

    try:
        mount = tuple(float(v) for v in text.split(","))
    except ValueError:
        mount = ()
    if len(mount) != 4:
        raise InputError(f"--imu-rotation {text!r}: give a quaternion x,y,z,w, e.g. 0,0,0,1")
    try:
        rotation_matrix(mount)
    except InputError as e:
        raise InputError(f"--imu-rotation {text!r}: {e}") from None
    return mount
