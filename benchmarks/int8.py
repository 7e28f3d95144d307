"""int8 against float32 and the published implementation, end to end on one frame.

    .venv/bin/python benchmarks/int8.py --model wasr_resnet101_imu --weights W [--published PATH] \\
        [--quantized X.xml ...] [--size 512x384] [--repeats 3]

Every variant runs the same weights ``W`` (this project's safetensors; the published model
gets them as its state dict) on generated 512x384 scenes with their horizon masks, from
the RGB frame to the class of every pixel at the frame's size:

- ``published``: GitHub lojzezust/WaSR's own model (``--published``: a clone or a bare git
  folder, imported under another package name as in ``training.py``), its normalisation,
  float32 PyTorch under ``no_grad``, the logits upsampled bilinearly and argmax'ed, as its
  ``predict.py`` does;
- ``wasr <backend>``: ``wasr.Detector.detect`` (pre-processing, the network, upsampling,
  argmax and this project's post-processing) with ``torch``, ``openvino`` (float32) and
  ``openvino-int8`` quantized here on generated scenes, and from each ``--quantized`` file.

After a warm-up the variants run in turn, ``--repeats`` rounds on one scene, so that a load
from other processes falls on all alike; the table has each one's median seconds per frame,
its speed-up over the reference, and the share of pixels whose class agrees with the
reference's on 4 scenes (seed 0; the first two are what ``auto`` scores).  The reference is
the published implementation, or without ``--published`` (the published code has no
ResNet-18 models) this project's float32 PyTorch.
"""

from __future__ import annotations

import argparse
import statistics
import sys
import time
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).parent))
from training import published_package  # noqa: E402


def published_runner(name: str, weights: Path, source: Path, size):
    import torch
    import torch.nn.functional as F

    from wasr.models import get_config, read_state_dict

    sys.path.insert(0, published_package(source))
    from published_wasr.models import get_model

    net = get_model(name, num_classes=3, pretrained=False).eval()
    net.load_state_dict(read_state_dict(weights)[0])
    card = get_config(name)
    mean, std = (torch.tensor(v).view(1, 3, 1, 1) for v in (card.mean, card.std))

    def run(image: np.ndarray, horizon: np.ndarray) -> np.ndarray:
        with torch.no_grad():
            x = (torch.from_numpy(image).permute(2, 0, 1)[None].float() / 255 - mean) / std
            x = F.interpolate(x, size=size[::-1], mode="bilinear", align_corners=False)
            mask = F.interpolate(torch.from_numpy(horizon)[None, None].float(), size=size[::-1], mode="nearest")[:, 0]
            out = net({"image": x, "imu_mask": mask})["out"]
            out = F.interpolate(out, size=image.shape[:2], mode="bilinear", align_corners=False)
            return out.argmax(1)[0].numpy().astype(np.uint8)
    return run


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--model", default="wasr_resnet101_imu")
    parser.add_argument("--weights", type=Path, required=True)
    parser.add_argument("--published", type=Path)
    parser.add_argument("--quantized", type=Path, nargs="*", default=[])
    parser.add_argument("--size", default="512x384")
    parser.add_argument("--repeats", type=int, default=3)
    args = parser.parse_args()
    size = tuple(int(v) for v in args.size.split("x"))

    from wasr import Detector
    from wasr.data.synthetic import generate_scenes

    runs = {"published": published_runner(args.model, args.weights, args.published, size)} if args.published else {}
    for backend in ("torch", "openvino"):
        detector = Detector(args.model, args.weights, backend=backend, size=size)
        runs[f"wasr {backend}"] = lambda image, horizon, d=detector: d.detect(image, imu_mask=horizon).labels
    for xml in [None, *args.quantized]:
        detector = Detector(args.model, args.weights, backend="openvino-int8", size=size, quantized=xml)
        runs[f"wasr openvino-int8 {xml.name if xml else '(generated calibration)'}"] = \
            lambda image, horizon, d=detector: d.detect(image, imu_mask=horizon).labels

    scenes = list(generate_scenes(0, 4, size))
    first = next(iter(runs))
    reference = [runs[first](s.image, s.horizon) for s in scenes]
    agreement = {v: np.mean([(run(s.image, s.horizon) == r).mean() for s, r in zip(scenes, reference)])
                 for v, run in runs.items()}  # also the warm-up
    times = {v: [] for v in runs}
    for _ in range(args.repeats):
        for v, run in runs.items():
            start = time.perf_counter()
            run(scenes[0].image, scenes[0].horizon)
            times[v].append(time.perf_counter() - start)
    base = statistics.median(times[first])
    print(f"{args.model} at {size[0]}x{size[1]}, median of {args.repeats}, interleaved\n")
    print(f"| variant | s/frame | frames/s | speed-up vs {first} | argmax vs {first} |\n|---|---|---|---|---|")
    for v, t in times.items():
        m = statistics.median(t)
        print(f"| {v} | {m:.3f} | {1 / m:.2f} | {base / m:.2f}x | {agreement[v]:.2%} |")


if __name__ == "__main__":
    main()
