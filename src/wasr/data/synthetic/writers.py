"""Writing synthetic frames in the layouts of MaSTr1325, MODS, LaRS, and as a video.

The layouts follow PROTOCOLS.md and the published tools: MaSTr1325 as the PyTorch WaSR
reads it (``images/``, ``masks/NAMEm.png``, ``imus/``, image lists and dataset YAMLs; frames
with context add WaSR-T's ``images_hist/NAME_<k-1>.jpg`` and ``image_hist_dir``/``image_hist_len``),
MODS as the MODS toolkit reads it (``mods.json``, ``dextr_coverage.json``,
``sequences/<seq>/frames|imus``, ``calibration/calibration-<prefix>.yaml``; beside them two
files a real MODS download lacks: ``sequence_mapping.txt``, the toolkit's table for the
``synthNN`` folders, which are not in its table of the real sequences, and
``imu_offsets.json``, the true mounting offsets), and a LaRS split (``image_list.txt``, ``images/``, ``semantic_masks/``,
``panoptic_masks/``, ``panoptic_annotations.json``; frames with context add ``images_seq/``
with each image's sequence up to it, and are named ``<scene>_<frame>`` as LaRS's are), and a
ROS 2 bag (MCAP: images, IMU, camera info).  :func:`write_layout` is ``wasr synth``,
:func:`write_sheet` ``wasr synth-sheet``.
"""

from __future__ import annotations

import json
import shutil
from collections.abc import Callable, Iterable
from pathlib import Path

import numpy as np

from ...errors import InputError
from ...files import write_bytes_atomic
from ...imageio import write_image
from ...outputs import OutputFolder
from .. import SYNTH_LAYOUTS, mods
from ..datasets import LARS_CONTEXT_DIR, MASTR_CONTEXT_DIR, lars_context_name, mastr_context_name
from .scene import IGNORE, SCENE_SIZE, SyntheticFrame, generate_scenes, generate_sequence

Progress = Callable[[int], None] | None

#: LaRS panoptic categories for the generator's kinds (PROTOCOLS.md, LaRS).
LARS_CATEGORIES = {1: "static obstacle", 3: "water", 5: "sky", 11: "boat/ship", 12: "row boat",
                   13: "paddle board", 14: "buoy", 15: "swimmer", 19: "other"}
_LARS_KIND = {"motorboat": 11, "ship": 11, "ferry": 11, "sailboat": 11, "kayak": 12, "paddler": 13,
              "buoy": 14, "swimmer": 15, "log": 19, "rock": 19}


def _write_json(path: Path, data) -> None:
    write_bytes_atomic(path, json.dumps(data, indent=1).encode())


def _write_text(path: Path, lines: Iterable[str]) -> None:
    write_bytes_atomic(path, "".join(f"{line}\n" for line in lines).encode())


def write_calibration(path, K: np.ndarray, size: tuple[int, int], dist=None) -> Path:
    """An OpenCV FileStorage YAML with M1 (K), D1 and imageSize, as MODS ships them."""
    import cv2

    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    temporary = path.with_name(f".{path.stem}.tmp{path.suffix}")
    storage = cv2.FileStorage(str(temporary), cv2.FILE_STORAGE_WRITE)
    storage.write("M1", np.asarray(K, np.float64))
    storage.write("D1", np.zeros((1, 5)) if dist is None else np.asarray(dist, np.float64).reshape(1, -1))
    storage.write("imageSize", np.array([[size[0], size[1]]], np.int32))
    storage.release()
    temporary.replace(path)
    return path


def _truth(frame: SyntheticFrame) -> dict:
    return {"name": frame.name, "time": frame.time, "facing": frame.facing,
            "roll": frame.roll, "pitch": frame.pitch, "imu_roll": frame.imu_roll, "imu_pitch": frame.imu_pitch,
            "obstacles": [{"id": o.id, "type": o.type, "kind": o.kind, "bbox": o.bbox, "area": o.area,
                           "distance": o.distance, "range_m": o.range_m, "bearing_deg": o.bearing_deg}
                          for o in frame.obstacles],
            "water_edges": [edge.tolist() for edge in frame.water_edges]}


def write_mastr(frames: Iterable[SyntheticFrame], root, val_every: int = 5, progress: Progress = None) -> Path:
    """MaSTr1325 layout; every ``val_every``-th frame goes to the validation list."""
    root = Path(root)
    names, truth, context = [], [], 0
    for count, frame in enumerate(frames, start=1):
        write_image(root / "images" / f"{frame.name}.jpg", frame.image)
        write_image(root / "masks" / f"{frame.name}m.png", frame.labels)
        write_image(root / "imus" / f"{frame.name}.png", frame.horizon)
        context = len(frame.context)
        for offset, image in zip(range(context, 0, -1), frame.context):
            write_image(root / MASTR_CONTEXT_DIR / mastr_context_name(frame.name, offset), image)
        names.append(frame.name)
        truth.append(_truth(frame) | {"K": frame.K.tolist(), "camera_height": frame.camera_height})
        if progress:
            progress(count)
    val = names[val_every - 1::val_every] if val_every else []
    train = [n for n in names if n not in set(val)]
    _write_text(root / "train_images.txt", train)
    _write_text(root / "val_images.txt", val)
    history = [f"image_hist_dir: {MASTR_CONTEXT_DIR}", f"image_hist_len: {context}"] if context else []
    for split in ("train", "val"):
        _write_text(root / f"mastr1325_{split}.yaml", ["image_dir: images", "mask_dir: masks", "imu_dir: imus",
                                                         f"image_list: {split}_images.txt", *history])
    _write_json(root / "synthetic_truth.json", {"frames": truth})
    return root


def write_mods(sequences: Iterable[Iterable[SyntheticFrame]], root, progress: Progress = None) -> Path:
    """MODS layout: one entry of ``sequences`` per sequence (an iterable of its frames)."""
    root = Path(root)
    seq_entries, coverage_entries, mapping, offsets = [], [], [], {}
    done = 0
    for number, frames in enumerate(sequences, start=1):
        prefix = f"synth{number:02d}"
        staging = root / mods.SEQUENCES / f".{prefix}-writing"  # renamed once the frame range is known
        entries, coverage, first, last = [], [], None, None
        for frame in frames:
            file = f"{frame.index:08d}L"
            write_image(staging / mods.FRAMES / f"{file}.jpg", frame.image)
            write_image(staging / mods.IMUS / f"{file}.png", frame.horizon)
            above = _share_above_edge(frame)
            entries.append({
                "id": len(entries), "image_file_name": f"{file}.jpg", "roll": frame.imu_roll,
                "pitch": frame.imu_pitch, "exhaustive": 1,
                "obstacles": [{"id": o.id, "bbox": o.bbox, "area": o.bbox[2] * o.bbox[3], "type": o.type}
                              for o in frame.obstacles],
                # MODS vertices are 1-based and mark the last land row (the toolkit fills the land
                # polygon down to and including them): 0-based first water row = 1-based last land row
                "water_edges": [{"x_axis": (edge[:, 0] + 1).tolist(), "y_axis": edge[:, 1].tolist()}
                                for edge in frame.water_edges],
            })
            coverage.append({"obstacles": [{"id": o.id, "p_above_water_edge": above[o.id],
                                            "expected_coverage": round(o.area / (o.bbox[2] * o.bbox[3]), 4)}
                                           for o in frame.obstacles]})
            first, last = first or frame, frame
            done += 1
            if progress:
                progress(done)
        if last is None:
            raise ValueError(f"write_mods: sequence {number} has no frames")
        name = f"{prefix}-{first.index:08d}-{last.index:08d}"
        target = root / mods.SEQUENCES / name
        if target.exists():
            shutil.rmtree(target)
        staging.rename(target)
        seq_entries.append({"id": number, "path": f"/{name}/{mods.FRAMES}/", "num_frames": len(entries),
                            "exhaustive": 1, "frames": entries})
        coverage_entries.append({"id": number, "frames": coverage})
        mapping.append(f"{name} seq{number:02d}")
        offsets[name] = {"roll": last.meta["imu_offsets"][0], "pitch": last.meta["imu_offsets"][1]}
        write_calibration(root / mods.CALIBRATION / mods.calibration_name(name), last.K,
                          (last.image.shape[1], last.image.shape[0]))
    _write_json(root / mods.ANNOTATIONS, {"dataset": {"name": "MODS (synthetic)", "num_seq": len(seq_entries),
                                                      "sequences": seq_entries}})
    _write_json(root / mods.COVERAGE, {"sequences": coverage_entries})
    _write_text(root / mods.MAPPING, mapping)
    _write_json(root / mods.OFFSETS, {"units": "degrees", "note": "IMU reading = true angle + offset",
                                      "sequences": offsets})
    return root


def _share_above_edge(frame: SyntheticFrame) -> dict[int, float]:
    """For each obstacle, the share of its box above the navigable water's edge."""
    shares = {}
    for o in frame.obstacles:
        x, y, w, h = o.bbox
        edge = frame.sea_edge[x:x + w]
        edge = np.where(edge < 0, frame.image.shape[0], edge)
        above = np.clip(edge - y, 0, h).sum()
        shares[o.id] = round(float(above) / (w * h), 4)
    return shares


def write_lars(frames: Iterable[SyntheticFrame], root, progress: Progress = None) -> Path:
    """One LaRS split: semantic masks (0/1/2, 255 ignore) and panoptic masks (R class, G + 256 B instance;
    segment ids R + 256 G + 65536 B as panopticapi's rgb2id reads them)."""
    root = Path(root)
    names, images, annotations = [], [], []
    for count, frame in enumerate(frames, start=1):
        h, w = frame.semantic.shape
        name = f"{frame.name}_{len(frame.context):05d}" if frame.context else frame.name
        write_image(root / "images" / f"{name}.jpg", frame.image)
        if frame.context:
            write_image(root / LARS_CONTEXT_DIR / lars_context_name(name, 0), frame.image)
            for offset, image in zip(range(len(frame.context), 0, -1), frame.context):
                write_image(root / LARS_CONTEXT_DIR / lars_context_name(name, offset), image)
        semantic = frame.labels.copy()
        semantic[semantic == IGNORE] = 255
        write_image(root / "semantic_masks" / f"{name}.png", semantic)
        panoptic = np.zeros((h, w, 3), np.uint8)
        panoptic[..., 0] = np.array([1, 3, 5, 0, 0], np.uint8)[frame.labels]
        segments = [{"id": int(cls), "category_id": int(cls), "iscrowd": 0} for cls in (1, 3, 5)]
        for o in frame.obstacles:
            pixels = frame.instances == o.id
            category = _LARS_KIND[o.kind]
            panoptic[pixels, 0] = category
            panoptic[pixels, 1] = o.id % 256
            panoptic[pixels, 2] = o.id // 256
            # segment id = R + 256 G + 65536 B (panopticapi's rgb2id, what the LaRS evaluator matches)
            segments.append({"id": category + 256 * o.id, "category_id": category, "bbox": o.bbox,
                             "area": o.area, "iscrowd": 0})
        write_image(root / "panoptic_masks" / f"{name}.png", panoptic)
        names.append(name)
        images.append({"id": len(images), "file_name": f"{name}.jpg", "width": w, "height": h})
        annotations.append({"image_id": len(annotations), "file_name": f"{name}.png",
                            "segments_info": segments})
        if progress:
            progress(count)
    _write_text(root / "image_list.txt", names)
    _write_json(root / "panoptic_annotations.json", {
        "images": images, "annotations": annotations,
        "categories": [{"id": k, "name": v, "isthing": int(k >= 11)} for k, v in LARS_CATEGORIES.items()]})
    return root


def write_video(frames: Iterable[SyntheticFrame], path, fps: float = 10.0, progress: Progress = None) -> Path:
    """An MP4 of a sequence, with ``<stem>_imu.csv`` (raw IMU), ``<stem>_calibration.yaml`` and
    ``<stem>_truth.json`` (true angles, mounting offsets, obstacles) beside it."""
    import cv2

    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    temporary = path.with_name(f".{path.stem}.tmp{path.suffix}")
    writer, log, truth, last = None, ["timestamp,roll,pitch"], [], None
    try:
        for count, frame in enumerate(frames, start=1):
            h, w = frame.image.shape[:2]
            if writer is None:
                writer = cv2.VideoWriter(str(temporary), cv2.VideoWriter_fourcc(*"mp4v"), fps, (w, h))
                if not writer.isOpened():
                    raise OSError(f"{path}: OpenCV cannot write MP4 video here")
            writer.write(cv2.cvtColor(frame.image, cv2.COLOR_RGB2BGR))
            log.append(f"{frame.time:.4f},{frame.imu_roll:.5f},{frame.imu_pitch:.5f}")
            truth.append(_truth(frame))
            last = frame
            if progress:
                progress(count)
    finally:
        if writer is not None:
            writer.release()
    if last is None:
        raise ValueError("write_video got no frames")
    temporary.replace(path)
    _write_text(path.with_name(f"{path.stem}_imu.csv"), log)
    write_calibration(path.with_name(f"{path.stem}_calibration.yaml"), last.K,
                      (last.image.shape[1], last.image.shape[0]))
    _write_json(path.with_name(f"{path.stem}_truth.json"), {
        "fps": fps, "imu_offsets": {"roll": last.meta["imu_offsets"][0], "pitch": last.meta["imu_offsets"][1]},
        "frames": truth})
    return path


#: The topics of a synthetic bag, and the clock its stamps start at (ns; the sequence's t = 0).
ROSBAG_TOPICS = {"image": "/camera/image_raw", "camera_info": "/camera/camera_info", "imu": "/imu/data"}
ROSBAG_START_NS = 1_700_000_000 * 1_000_000_000


def write_rosbag(frames: Iterable[SyntheticFrame], path, fps: float = 10.0, progress: Progress = None) -> Path:
    """A rosbag2 MCAP of a sequence: per frame an rgb8 ``sensor_msgs/Image``, its ``CameraInfo``
    and an ``Imu`` whose orientation reads the frame's IMU roll and pitch (true angle + mounting
    offset + noise; the IMU's axes the camera's, yaw 0), all with the frame's stamp; with
    ``<stem>_truth.json`` (true angles, mounting offsets, obstacles, stamps) beside it."""
    from .. import ros_messages as ros
    from ..ros_qos import SENSOR_DATA
    from ..rosbag import BagWriter

    path = Path(path)
    truth, last = [], None
    with BagWriter(path) as bag:
        for count, frame in enumerate(frames, start=1):
            stamp = ROSBAG_START_NS + round(frame.time * 1e9)
            h, w = frame.image.shape[:2]
            bag.write(ROSBAG_TOPICS["image"], ros.IMAGE,
                      ros.image_message(frame.image, ros.header(stamp, "camera_optical_frame"), "rgb8"), stamp,
                      (SENSOR_DATA,))
            bag.write(ROSBAG_TOPICS["camera_info"], ros.CAMERA_INFO,
                      ros.camera_info_message(ros.header(stamp, "camera_optical_frame"), frame.K, (w, h)), stamp,
                      (SENSOR_DATA,))
            bag.write(ROSBAG_TOPICS["imu"], ros.IMU, ros.imu_message(
                ros.header(stamp, "imu_link"), ros.quaternion_from_rpy(frame.imu_roll, frame.imu_pitch)), stamp, (SENSOR_DATA,))
            truth.append(_truth(frame) | {"stamp": stamp})
            last = frame
            if progress:
                progress(count)
        if last is None:
            raise ValueError("write_rosbag got no frames")
    _write_json(path.with_name(f"{path.stem}_truth.json"), {
        "fps": fps, "topics": ROSBAG_TOPICS,
        "imu_offsets": {"roll": last.meta["imu_offsets"][0], "pitch": last.meta["imu_offsets"][1]},
        "frames": truth})
    return path


def write_layout(layout: str, out, frames: int = 20, seed: int = 0, size: tuple[int, int] = SCENE_SIZE,
                 sequences: int = 2, fps: float = 10.0, context: int = 0, overwrite: bool = False,
                 progress: Callable[[int, int], None] | None = None) -> int:
    """``wasr synth``: ``frames`` generated scenes (mods: per sequence, of ``sequences``) of ``size``
    (width, height) written in ``layout`` (:data:`~wasr.data.SYNTH_LAYOUTS`) into the folder ``out``
    (an :class:`~wasr.outputs.OutputFolder`: an earlier ``wasr synth`` output is replaced only with
    ``overwrite``); ``context``: mastr, lars: also the frames before each one.  Returns the number of
    frames written; ``progress(done, total)`` is called as they are."""
    if layout not in SYNTH_LAYOUTS:
        raise InputError(f"layout {layout!r}: choose {', '.join(SYNTH_LAYOUTS)}")
    if min(frames, sequences, *size) < 1 or context < 0:
        raise InputError(f"frames {frames}, sequences {sequences}, size {size[0]}x{size[1]}, context {context}: "
                         "the counts and the size must be positive, the context 0 or more")
    if context and layout not in ("mastr", "lars"):
        raise InputError(f"--context {context}: the {layout} layout is a sequence already; context frames are "
                         "for the mastr and lars layouts")
    out, total = Path(out), frames * (sequences if layout == "mods" else 1)
    tick = (lambda done: progress(done, total)) if progress else None  # noqa: E731
    with OutputFolder(out, "synth", overwrite=overwrite):
        if layout in ("mastr", "lars"):
            write = write_mastr if layout == "mastr" else write_lars
            write(generate_scenes(seed, frames, size, context=context, fps=fps), out, progress=tick)
        elif layout == "mods":
            write_mods((generate_sequence(seed + k, frames, size, fps) for k in range(sequences)), out, progress=tick)
        elif layout == "video":
            write_video(generate_sequence(seed, frames, size, fps), out / "synthetic.mp4", fps, progress=tick)
        else:
            write_rosbag(generate_sequence(seed, frames, size, fps), out / "synthetic.mcap", fps, progress=tick)
    return total


def write_sheet(path, frames: int = 8, seed: int = 1) -> Path:
    """``wasr synth-sheet``: a contact sheet of ``frames`` generated scenes beside their labels, boxes and
    water edges, as an image at ``path``."""
    from ...viz import colorize, contact_sheet, draw_truth

    if frames < 1:
        raise InputError(f"frames {frames}: a contact sheet needs at least one scene")
    pairs = [(f.image, draw_truth(colorize(f.labels), [o.bbox for o in f.obstacles], f.water_edges))
             for f in generate_scenes(seed, frames)]
    return write_image(path, contact_sheet(pairs))
