"""The golden prediction runs: ``wasr predict --backend torch`` on small inputs of every kind of source,
whose outputs were recorded before the one-loop redesign (issue 24, main at a60add8) by
``python tests/make_golden.py`` and are compared by tests/test_golden.py.

Inputs (``tests/data/golden/inputs``, made by ``wasr synth`` at 160x120 and kept as files, so that a
change of the generator does not move them): a MaSTr1325 folder with horizon masks, a video with
its calibration, a ROS 2 bag with Image, CameraInfo and Imu, and a MODS folder of two sequences.
Every run uses seeded random weights at a 128x96 working size, so the frames are resized both ways, and
``--edge-tolerance 0`` (the water edge a vertex per column, as recorded).

Issue 27 added to the records what the code before it did not write; those fields alone were added to the
golden files, from a run whose every other field matched them: each obstacle's ``confidence``, and a bag
frame's ``index`` (its ``frame`` became the text ``00012``, as a video's).

What is compared (:func:`outputs`): each frame's mask as class ids (a bag's ``/wasr/labels``
decoded), and each frame's detections.jsonl record without ``input_stamp`` (file times).
"""

from __future__ import annotations

import json
import os
import subprocess
import sys
from pathlib import Path

import numpy as np

GOLDEN = Path(__file__).parent / "data" / "golden"
INPUTS = GOLDEN / "inputs"
# The water edge as the golden files hold it, a vertex per column (the default simplifies it since issue 27).
RANDOM = ["--random-weights", "--backend", "torch", "--size", "128x96", "--edge-tolerance", "0"]
BAG_TOPICS = ["--image-topic", "/camera/image_raw", "--imu-topic", "/imu/data",
              "--camera-info-topic", "/camera/camera_info"]

#: name: (source below INPUTS, options of `wasr predict`)
CASES = {
    "folder_imu_dir": ("mastr/images", ["--imu-dir", "{inputs}/mastr/imus", "--model", "wasr_resnet18_imu",
                                        "--palette", "labels", *RANDOM]),
    "video_angles_metres": ("video/synthetic.mp4", ["--calib", "{inputs}/video/synthetic_calibration.yaml",
                                                    "--roll", "1.5", "--pitch", "-2", "--camera-height", "2.0",
                                                    "--masks", "--palette", "labels", "--model",
                                                    "wasr_resnet18_imu", *RANDOM]),
    "bag_imu_camera_info": ("bag/synthetic.mcap", [*BAG_TOPICS, "--camera-height", "2.0", "--model",
                                                   "wasr_resnet18_imu", *RANDOM]),
    "temporal_folder": ("mods/sequences/*/frames/*.jpg", ["--model", "wasrt_mobilenet_v3", "--palette", "labels",
                                                          *RANDOM]),
    "mods_layout": ("mods", ["--source-layout", "mods", "--model", "wasr_resnet18_imu", *RANDOM]),
}

MODS_COLOURS = {(0, 0, 0): 0, (255, 0, 0): 1, (0, 255, 0): 2}  # the MODS palette: obstacle, water, sky


def run(case: str, out: Path, inputs: Path = INPUTS) -> subprocess.CompletedProcess:
    """``wasr predict`` of one case into ``out``, on one thread."""
    source, options = CASES[case]
    args = [a.replace("{inputs}", str(inputs)) for a in options]
    env = {**os.environ, "OMP_NUM_THREADS": "1", "MKL_NUM_THREADS": "1"}
    return subprocess.run([sys.executable, "-m", "wasr", "predict", str(inputs / source), "--out", str(out), *args],
                          capture_output=True, text=True, env=env, timeout=300)


def _class_ids(path: Path) -> np.ndarray:
    import cv2

    mask = cv2.imread(str(path), cv2.IMREAD_UNCHANGED)
    if mask.ndim == 2:
        return mask
    rgb = mask[..., ::-1]
    ids = np.full(rgb.shape[:2], 255, np.uint8)
    for colour, label in MODS_COLOURS.items():
        ids[(rgb == colour).all(axis=2)] = label
    return ids


def _bag_labels(path: Path) -> dict[str, np.ndarray]:
    from mcap.reader import make_reader
    from mcap_ros2.decoder import DecoderFactory

    labels = {}
    with path.open("rb") as f:
        reader = make_reader(f, decoder_factories=[DecoderFactory()])
        for index, (_, channel, _, msg) in enumerate(reader.iter_decoded_messages(topics=["/wasr/labels"])):
            data = np.frombuffer(bytes(msg.data), np.uint8)
            labels[f"{index:05d}"] = data.reshape(msg.height, msg.step)[:, :msg.width].copy()
    return labels


def outputs(out: Path) -> tuple[dict[str, np.ndarray], list[dict]]:
    """({mask's path below ``out`` without suffix: class ids}, detections.jsonl records without stamps)."""
    masks = {p.relative_to(out).with_suffix("").as_posix(): _class_ids(p)
             for p in sorted(out.rglob("*.png")) if not p.name.startswith(".")}
    for bag in out.glob("*.wasr.mcap"):
        masks.update({f"{bag.name}/{k}": v for k, v in _bag_labels(bag).items()})
    records = []
    jsonl = out / "detections.jsonl"
    if jsonl.is_file():
        for line in jsonl.read_text().splitlines():
            record = json.loads(line)
            record.pop("input_stamp", None)
            records.append(record)
    return masks, records


def save(case: str, out: Path) -> None:
    """Keep a run's outputs as the case's golden files: masks.npz and detections.json."""
    masks, records = outputs(out)
    target = GOLDEN / case
    target.mkdir(parents=True, exist_ok=True)
    np.savez_compressed(target / "masks.npz", **{k.replace("/", "|"): v for k, v in masks.items()})
    (target / "detections.json").write_text(json.dumps(records, indent=0, sort_keys=True) + "\n")


def load(case: str) -> tuple[dict[str, np.ndarray], list[dict]]:
    """A case's golden masks and records."""
    with np.load(GOLDEN / case / "masks.npz") as kept:
        masks = {k.replace("|", "/"): kept[k] for k in kept.files}
    return masks, json.loads((GOLDEN / case / "detections.json").read_text())
