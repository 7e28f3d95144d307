"""ROS 2 messages without ROS: their definitions, and conversions to and from arrays and angles.

Definitions are the fields, constants and defaults of the ``.msg`` files of ROS 2 Jazzy
(ros2/common_interfaces branch jazzy; ros-perception/vision_msgs 4.1.1, the Jazzy release),
comments left out; :func:`definition` concatenates a type's with its dependencies as
rosbag2 does (rosbag2_cpp ``LocalMessageDefinitionSource``, the ``ros2msg`` encoding: each
dependency once, depth first, in sorted order, after 80 ``=`` and ``MSG: <type>``), which
is what mcap-ros2-support, Foxglove and ``ros2 bag`` read.

Messages are plain dicts when written; read messages are objects with attributes (from
mcap-ros2-support or rosbags), so readers use attributes only.

IMU orientation (REP-103, REP-145): ``sensor_msgs/Imu`` gives the IMU frame's orientation in
a world frame with z up.  The camera-IMU rotation ``mount`` is the quaternion (x, y, z, w) of
the IMU frame in the camera's body frame (``camera_link``: x forward, y left, z up; as a
static transform camera_link -> imu_link gives it); the identity (the default) means the
IMU's axes are the camera's: x along the optical axis, y to the left of the image, z up.
Roll and pitch then come from gravity seen in the optical frame (x right, y down, z
forward) as :func:`wasr.geometry.camera_rotation` defines them: pitch = asin(down_z) (positive:
the camera looks down), roll = atan2(down_x, down_y) (positive: the right of the image
is down); with the identity mount these are the IMU's own roll and pitch (tf2's RPY, roll
about x forward positive starboard down, pitch about y left positive bow down), and yaw
plays no part.
"""

from __future__ import annotations

import math
import re

import numpy as np

from ..errors import InputError
from ..geometry.calibration import Calibration
from ..imageio import check_pixels, decode

_TIME = "int32 sec\nuint32 nanosec\n"
_HEADER = "builtin_interfaces/Time stamp\nstring frame_id\n"

#: Jazzy's message fields by type (``pkg/Name``), comments left out.
FIELDS = {
    "builtin_interfaces/Time": _TIME,
    "std_msgs/Header": _HEADER,
    "sensor_msgs/Image": ("std_msgs/Header header\nuint32 height\nuint32 width\nstring encoding\n"
                          "uint8 is_bigendian\nuint32 step\nuint8[] data\n"),
    "sensor_msgs/CompressedImage": "std_msgs/Header header\nstring format\nuint8[] data\n",
    "sensor_msgs/Imu": ("std_msgs/Header header\n\ngeometry_msgs/Quaternion orientation\n"
                        "float64[9] orientation_covariance\n\ngeometry_msgs/Vector3 angular_velocity\n"
                        "float64[9] angular_velocity_covariance\n\ngeometry_msgs/Vector3 linear_acceleration\n"
                        "float64[9] linear_acceleration_covariance\n"),
    "sensor_msgs/CameraInfo": ("std_msgs/Header header\n\nuint32 height\nuint32 width\n\nstring distortion_model\n\n"
                               "float64[] d\n\nfloat64[9]  k\n\nfloat64[9]  r\n\nfloat64[12] p\n\n"
                               "uint32 binning_x\nuint32 binning_y\n\nRegionOfInterest roi\n"),
    "sensor_msgs/RegionOfInterest": ("uint32 x_offset\nuint32 y_offset\nuint32 height\nuint32 width\n\n"
                                     "bool do_rectify\n"),
    "geometry_msgs/Quaternion": "float64 x 0\nfloat64 y 0\nfloat64 z 0\nfloat64 w 1\n",
    "geometry_msgs/Vector3": "float64 x\nfloat64 y\nfloat64 z\n",
    "geometry_msgs/Point": "float64 x\nfloat64 y\nfloat64 z\n",
    "geometry_msgs/Point32": "float32 x\nfloat32 y\nfloat32 z\n",
    "geometry_msgs/Pose": "Point position\nQuaternion orientation\n",
    "geometry_msgs/PoseWithCovariance": "Pose pose\n\nfloat64[36] covariance\n",
    "geometry_msgs/Polygon": "Point32[] points\n",
    "geometry_msgs/PolygonStamped": "std_msgs/Header header\nPolygon polygon\n",
    "vision_msgs/Detection2DArray": "std_msgs/Header header\n\nDetection2D[] detections\n",
    "vision_msgs/Detection2D": ("std_msgs/Header header\n\nObjectHypothesisWithPose[] results\n\n"
                                "BoundingBox2D bbox\n\nstring id\n"),
    "vision_msgs/ObjectHypothesisWithPose": "ObjectHypothesis hypothesis\n\ngeometry_msgs/PoseWithCovariance pose\n",
    "vision_msgs/ObjectHypothesis": "string class_id\n\nfloat64 score\n",
    "vision_msgs/BoundingBox2D": "vision_msgs/Pose2D center\n\nfloat64 size_x\nfloat64 size_y\n",
    "vision_msgs/Pose2D": "vision_msgs/Point2D position\nfloat64 theta\n",
    "vision_msgs/Point2D": "float64 x\nfloat64 y\n",
    "diagnostic_msgs/DiagnosticArray": "std_msgs/Header header\nDiagnosticStatus[] status\n",
    "diagnostic_msgs/DiagnosticStatus": ("byte OK=0\nbyte WARN=1\nbyte ERROR=2\nbyte STALE=3\n\nbyte level\n"
                                         "string name\nstring message\nstring hardware_id\nKeyValue[] values\n"),
    "diagnostic_msgs/KeyValue": "string key\nstring value\n",
}

IMAGE, COMPRESSED = "sensor_msgs/msg/Image", "sensor_msgs/msg/CompressedImage"
IMU, CAMERA_INFO = "sensor_msgs/msg/Imu", "sensor_msgs/msg/CameraInfo"
DETECTIONS, POLYGON = "vision_msgs/msg/Detection2DArray", "geometry_msgs/msg/PolygonStamped"
DIAGNOSTICS = "diagnostic_msgs/msg/DiagnosticArray"
IMAGE_ENCODINGS = {"rgb8": 3, "bgr8": 3, "mono8": 1}
_PRIMITIVES = {"bool", "byte", "char", "float32", "float64", "int8", "uint8", "int16", "uint16", "int32", "uint32",
               "int64", "uint64", "string"}
_FIELD_TYPE = re.compile(r"(?:^|\n)\s*([a-zA-Z0-9_/]+)(?:\[[^\]]*\])?\s+")  # rosbag2's MSG_FIELD_TYPE_REGEX


def _short(msgtype: str) -> str:
    """'sensor_msgs/msg/Image' -> 'sensor_msgs/Image'."""
    package, _, name = msgtype.partition("/")
    return f"{package}/{name.rpartition('/')[2]}"


def _dependencies(short: str) -> list[str]:
    package = short.partition("/")[0]
    found = {t if "/" in t else f"{package}/{t}" for t in _FIELD_TYPE.findall(FIELDS[short]) if t not in _PRIMITIVES}
    return sorted(found)


def definition(msgtype: str) -> str:
    """The ``ros2msg`` concatenated definition of ``msgtype`` (``pkg/msg/Name``) with its dependencies."""
    seen: set[str] = set()

    def text(short: str) -> str:
        result = FIELDS[short]
        for dependency in _dependencies(short):
            if dependency not in seen:
                seen.add(dependency)
                result += f"\n{'=' * 80}\nMSG: {dependency}\n{text(dependency)}"
        return result

    return text(_short(msgtype))


# -- headers ------------------------------------------------------------------------------
def stamp_ns(header) -> int:
    """A header's stamp in nanoseconds; a negative one (before 1970, or a clock never set) is refused."""
    stamp = int(header.stamp.sec) * 1_000_000_000 + int(header.stamp.nanosec)
    if stamp < 0:
        raise InputError(f"the header stamp is negative (sec {int(header.stamp.sec)}, nanosec "
                         f"{int(header.stamp.nanosec)}): a ROS time counts from 1970")
    return stamp


def missing_fields(msg, msgtype: str) -> list[str]:
    """The fields of ``msgtype`` (``pkg/msg/Name``, one of :data:`FIELDS`) that a decoded ``msg`` lacks:
    a message whose schema's definition is not its name's.  Types not in :data:`FIELDS` are not checked."""
    text = FIELDS.get(_short(msgtype), "")
    names = [line.split()[1] for line in text.splitlines() if line.split() and "=" not in line]
    return [name for name in names if not hasattr(msg, name)]


def header(stamp: int, frame_id: str = "") -> dict:
    """A ``std_msgs/Header`` for a stamp in nanoseconds."""
    return {"stamp": {"sec": stamp // 1_000_000_000, "nanosec": stamp % 1_000_000_000}, "frame_id": frame_id}


def _bytes(data) -> np.ndarray:
    return np.frombuffer(data, np.uint8) if isinstance(data, (bytes, bytearray, memoryview)) else np.asarray(
        data, np.uint8)


# -- images -------------------------------------------------------------------------------
def image_array(msg, where: str) -> np.ndarray:
    """RGB uint8 (H, W, 3) of a ``sensor_msgs/Image`` (rgb8, bgr8, mono8); ``where`` names it in errors."""
    encoding = str(msg.encoding)
    if encoding not in IMAGE_ENCODINGS:
        raise InputError(f"{where}: image encoding {encoding!r} is not supported; use one of "
                         f"{', '.join(IMAGE_ENCODINGS)} (or sensor_msgs/CompressedImage jpeg or png)")
    channels, height, width, step = IMAGE_ENCODINGS[encoding], int(msg.height), int(msg.width), int(msg.step)
    check_pixels(width, height, where)
    data = _bytes(msg.data)
    if not height or not width or step < width * channels or data.size < step * height:
        raise InputError(f"{where}: a {width}x{height} {encoding} image needs a step of at least "
                         f"{width * channels} and {step * height} bytes; got step {step} and {data.size} bytes")
    pixels = data[:step * height].reshape(height, step)[:, :width * channels].reshape(height, width, channels)
    if encoding == "mono8":
        return np.repeat(pixels, 3, axis=2)
    return np.ascontiguousarray(pixels[..., ::-1] if encoding == "bgr8" else pixels)


def compressed_array(msg, where: str) -> np.ndarray:
    """RGB uint8 (H, W, 3) of a ``sensor_msgs/CompressedImage`` holding JPEG or PNG."""
    import cv2

    form = str(msg.format).lower()
    if not any(kind in form for kind in ("jpeg", "jpg", "png")):
        raise InputError(f"{where}: compressed image format {msg.format!r} is not supported; use jpeg or png")
    return cv2.cvtColor(decode(_bytes(msg.data), cv2.IMREAD_COLOR, f"{where} ({msg.format})"), cv2.COLOR_BGR2RGB)


def image_message(pixels: np.ndarray, stamp_header: dict, encoding: str) -> dict:
    """A ``sensor_msgs/Image``: (H, W) uint8 as mono8, or (H, W, 3) RGB as rgb8."""
    pixels = np.ascontiguousarray(pixels, np.uint8)
    channels = IMAGE_ENCODINGS[encoding]
    if pixels.ndim != (2 if channels == 1 else 3):
        raise ValueError(f"a {encoding} image is {'H x W' if channels == 1 else 'H x W x 3'}, got {pixels.shape}")
    h, w = pixels.shape[:2]
    data = (pixels[..., ::-1] if encoding == "bgr8" else pixels).tobytes()
    return {"header": stamp_header, "height": h, "width": w, "encoding": encoding, "is_bigendian": 0,
            "step": w * channels, "data": data}


def compressed_message(rgb: np.ndarray, stamp_header: dict, form: str = "jpeg", quality: int = 90) -> dict:
    """A ``sensor_msgs/CompressedImage`` of an RGB image, JPEG or PNG."""
    import cv2

    params = [cv2.IMWRITE_JPEG_QUALITY, quality] if form == "jpeg" else []
    ok, data = cv2.imencode(".jpg" if form == "jpeg" else ".png", cv2.cvtColor(rgb, cv2.COLOR_RGB2BGR), params)
    if not ok:
        raise ValueError(f"OpenCV could not encode a {rgb.shape} image as {form}")
    return {"header": stamp_header, "format": form, "data": data.tobytes()}


# -- IMU ----------------------------------------------------------------------------------
#: The camera's optical frame (x right, y down, z forward) from its body frame (x forward, y left, z up).
OPTICAL_FROM_BODY = np.array([[0.0, -1.0, 0.0], [0.0, 0.0, -1.0], [1.0, 0.0, 0.0]])


def rotation_matrix(q) -> np.ndarray:
    """The rotation of a quaternion (x, y, z, w); an InputError when it has no length."""
    x, y, z, w = (float(v) for v in q)
    norm = math.sqrt(x * x + y * y + z * z + w * w)
    if not math.isfinite(norm) or norm < 1e-9:
        raise InputError(f"quaternion ({x:g}, {y:g}, {z:g}, {w:g}) has no length: it is not a rotation")
    x, y, z, w = x / norm, y / norm, z / norm, w / norm
    return np.array([[1 - 2 * (y * y + z * z), 2 * (x * y - z * w), 2 * (x * z + y * w)],
                     [2 * (x * y + z * w), 1 - 2 * (x * x + z * z), 2 * (y * z - x * w)],
                     [2 * (x * z - y * w), 2 * (y * z + x * w), 1 - 2 * (x * x + y * y)]])


def quaternion_from_rpy(roll_deg: float, pitch_deg: float, yaw_deg: float = 0.0) -> tuple[float, float, float, float]:
    """(x, y, z, w) of Rz(yaw) Ry(pitch) Rx(roll), as tf2's ``setRPY``."""
    r, p, y = (math.radians(v) / 2 for v in (roll_deg, pitch_deg, yaw_deg))
    cr, sr, cp, sp, cy, sy = math.cos(r), math.sin(r), math.cos(p), math.sin(p), math.cos(y), math.sin(y)
    return (sr * cp * cy - cr * sp * sy, cr * sp * cy + sr * cp * sy, cr * cp * sy - sr * sp * cy,
            cr * cp * cy + sr * sp * sy)


def camera_angles(orientation, mount=(0.0, 0.0, 0.0, 1.0)) -> tuple[float, float]:
    """(roll, pitch) in degrees of the camera, from an IMU orientation (x, y, z, w) and the
    camera-IMU ``mount`` (see the module notes)."""
    down_imu = rotation_matrix(orientation).T @ np.array([0.0, 0.0, -1.0])
    down = OPTICAL_FROM_BODY @ rotation_matrix(mount) @ down_imu
    return math.degrees(math.atan2(down[0], down[1])), math.degrees(math.asin(float(np.clip(down[2], -1, 1))))


def imu_message(stamp_header: dict, orientation) -> dict:
    """A ``sensor_msgs/Imu`` with an orientation only (rates and accelerations marked unknown, covariance[0] -1)."""
    x, y, z, w = orientation
    unknown = [-1.0] + [0.0] * 8
    return {"header": stamp_header, "orientation": {"x": x, "y": y, "z": z, "w": w},
            "orientation_covariance": [0.0] * 9, "angular_velocity": {"x": 0.0, "y": 0.0, "z": 0.0},
            "angular_velocity_covariance": unknown, "linear_acceleration": {"x": 0.0, "y": 0.0, "z": 0.0},
            "linear_acceleration_covariance": unknown}


# -- camera info --------------------------------------------------------------------------
#: Distortion models whose coefficients are OpenCV's (k1, k2, p1, p2[, k3[, k4, k5, k6]]).
OPENCV_DISTORTION = ("plumb_bob", "rational_polynomial", "")


def _binning(msg, axis: str, where: str) -> int:
    value = int(getattr(msg, f"binning_{axis}", 0) or 0)
    if value < 0:
        raise InputError(f"{where}: binning_{axis} is {value}; ROS's is 0 or 1 (none) or a positive factor")
    return max(value, 1)


def camera_calibration(msg, where: str) -> Calibration:
    """The camera of a ``sensor_msgs/CameraInfo`` for the images it comes with: K, D (plumb_bob or
    rational_polynomial) and their size.  As ROS defines them, ``width``/``height`` and K are the
    full calibrated resolution, ``roi`` the region (in those pixels; width or height 0: all of it)
    the images hold and ``binning_x``/``binning_y`` the factor they are then reduced by: the
    images' size is the ROI's over the binning, and K is shifted by the ROI's offset and divided
    by the binning (as ROS's image_geometry does)."""
    model = str(msg.distortion_model)
    if model not in OPENCV_DISTORTION:
        raise InputError(f"{where}: distortion model {model!r} is not supported; use plumb_bob or "
                         "rational_polynomial (OpenCV's coefficients)")
    K = np.asarray(msg.k, np.float64).reshape(-1)
    if K.size != 9 or not K.any():
        raise InputError(f"{where}: the camera matrix k is empty (an uncalibrated camera); give --calib")
    width, height = int(msg.width), int(msg.height)
    if not (width > 0 and height > 0):
        raise InputError(f"{where}: the CameraInfo gives no image size ({width}x{height}); give --calib")
    K = K.reshape(3, 3).copy()
    roi = getattr(msg, "roi", None)
    x, y = (int(getattr(roi, k, 0) or 0) for k in ("x_offset", "y_offset")) if roi is not None else (0, 0)
    w, h = (int(getattr(roi, k, 0) or 0) for k in ("width", "height")) if roi is not None else (0, 0)
    w, h = w or width - x, h or height - y
    if x < 0 or y < 0 or w <= 0 or h <= 0 or x + w > width or y + h > height:
        raise InputError(f"{where}: roi {w}x{h} at ({x}, {y}) is not inside the {width}x{height} image")
    bx, by = _binning(msg, "x", where), _binning(msg, "y", where)
    K[0, 2], K[1, 2] = K[0, 2] - x, K[1, 2] - y
    K[0] /= bx
    K[1] /= by
    size = (w // bx, h // by)
    d = np.asarray(msg.d, np.float64).reshape(-1)
    try:
        return Calibration(K, d if d.size else None, size, source=where, exact=True)
    except InputError as e:
        raise InputError(f"{where}: {e}") from None


def camera_info_message(stamp_header: dict, K, size: tuple[int, int], dist=None) -> dict:
    """A ``sensor_msgs/CameraInfo`` for an unrectified camera: K, plumb_bob D, P = [K | 0]."""
    K = np.asarray(K, np.float64)
    d = [0.0] * 5 if dist is None else [float(v) for v in np.asarray(dist).reshape(-1)]
    return {"header": stamp_header, "height": size[1], "width": size[0], "distortion_model": "plumb_bob", "d": d,
            "k": K.reshape(-1).tolist(), "r": np.eye(3).reshape(-1).tolist(),
            "p": np.hstack([K, np.zeros((3, 1))]).reshape(-1).tolist(), "binning_x": 0, "binning_y": 0,
            "roi": {"x_offset": 0, "y_offset": 0, "height": 0, "width": 0, "do_rectify": False}}


# -- WaSR's results -----------------------------------------------------------------------
def _pose(obstacle: dict) -> dict:
    """The water contact of an obstacle in metres (see :func:`detections_message`)."""
    distance, bearing, error = (obstacle.get(k) for k in ("range_m", "bearing_deg", "range_error_m"))
    covariance = [0.0] * 36
    position = {"x": 0.0, "y": 0.0, "z": 0.0}
    if distance is None or bearing is None:
        covariance[0] = -1.0
    else:
        b = math.radians(bearing)
        position = {"x": distance * math.cos(b), "y": -distance * math.sin(b), "z": 0.0}
        covariance[0] = covariance[7] = float(error) ** 2 if error is not None else -1.0
    return {"pose": {"position": position, "orientation": {"x": 0.0, "y": 0.0, "z": 0.0, "w": 1.0}},
            "covariance": covariance}


def detections_message(scene: dict, stamp_header: dict) -> dict:
    """A ``vision_msgs/Detection2DArray`` of a scene's obstacles (:meth:`wasr.postprocess.Scene.to_dict`).

    Each obstacle: ``bbox`` centre and size in pixels (theta 0), ``id`` its index in the
    frame, one result with class_id ``obstacle`` and score its ``confidence`` (the mean
    obstacle probability over the box; 1.0 when a scene has none).  The result's pose is the obstacle's water contact on the water plane,
    in metres, in a level frame under the camera (x forward along its heading, y to port,
    REP-103): x = range_m cos(bearing_deg), y = -range_m sin(bearing_deg) (bearing positive
    to starboard); covariance xx and yy = range_error_m squared.  Without a range
    (no camera geometry, or a contact at or above the horizon) the position is 0 and
    covariance[0] is -1 (unknown), as sensor_msgs marks a missing estimate.
    """
    detections = []
    for index, obstacle in enumerate(scene.get("obstacles", [])):
        x, y, w, h = (float(v) for v in obstacle["bbox"])
        detections.append({"header": stamp_header, "id": str(index),
                           "results": [{"hypothesis": {"class_id": "obstacle",
                                                              "score": float(obstacle.get("confidence", 1.0))},
                                        "pose": _pose(obstacle)}],
                           "bbox": {"center": {"position": {"x": x + w / 2, "y": y + h / 2}, "theta": 0.0},
                                    "size_x": w, "size_y": h}})
    return {"header": stamp_header, "detections": detections}


def water_edge_message(scene: dict, stamp_header: dict) -> dict:
    """A ``geometry_msgs/PolygonStamped`` of the water edge: its vertices, x and y in pixels; z the
    vertex's range in metres (the scene's ``edge_distance_m``), 0 where unknown."""
    edge = scene.get("water_edge", [])
    distances = scene.get("edge_distance_m") or [None] * len(edge)
    return {"header": stamp_header,
            "polygon": {"points": [{"x": float(x), "y": float(y), "z": float(d) if d is not None else 0.0}
                                   for (x, y), d in zip(edge, distances)]}}


def diagnostics_message(stamp_header: dict, name: str, level: int, text: str, values: dict,
                        hardware_id: str = "") -> dict:
    """A ``diagnostic_msgs/DiagnosticArray`` of one status: ``level`` 0 OK, 1 WARN, 2 ERROR, 3 STALE;
    ``values`` as key-value strings."""
    return {"header": stamp_header, "status": [{"level": level, "name": name, "message": text,
                                                "hardware_id": hardware_id,
                                                "values": [{"key": k, "value": str(v)} for k, v in values.items()]}]}
