"""Per-frame latency and agreement of WaSR-T's sequential mode on each backend, beside WaSR, in one run.

    .venv/bin/python benchmarks/temporal.py [--size 256x192] [--frames 8] [--backends torch onnxruntime]

For each model (``wasrt_resnet101``, ``wasrt_mobilenet_v3`` and ``wasr_resnet101`` for
comparison) one set of seeded random weights (saved once, loaded by every backend) and a
Detector per backend; the frames of one generated sequence go through
``Detector.detect(frame, sequence=...)`` in order (preprocessing, the network with its
context memory, upsampling, post-processing).  Per backend: the median latency of the frames
after the first (warm-up), frames per second, and argmax agreement of the label maps with
float32 PyTorch over the sequence (random weights: a pessimistic agreement, many pixels near
a tie).  The backends' frames are interleaved, so that load from other processes falls on
all of them alike.  Prints a Markdown table.
"""

from __future__ import annotations

import argparse
import statistics
import sys
import tempfile
import time
from pathlib import Path

import numpy as np
import torch

from wasr import build_model, save_weights
from wasr.data.synthetic import generate_sequence
from wasr.inference import registry
from wasr.inference.detector import Detector

MODELS = ("wasr_resnet101", "wasrt_resnet101", "wasrt_mobilenet_v3")


def measure(name: str, size: tuple[int, int], frames: list[np.ndarray], names: list[str], folder: Path) -> list[dict]:
    torch.manual_seed(0)
    weights = save_weights(build_model(name).eval(), folder / f"{name}.safetensors")
    detectors = {b: Detector(name, weights=weights, backend=b, size=size) for b in names}
    times = {b: [] for b in names}
    labels = {b: [] for b in names}
    for frame in frames:
        for backend, detector in detectors.items():
            start = time.perf_counter()
            labels[backend].append(detector.detect(frame, sequence="benchmark").labels)
            times[backend].append(time.perf_counter() - start)
    rows = []
    for backend in names:
        median = statistics.median(times[backend][1:])
        agreement = np.mean([np.mean(a == b) for a, b in zip(labels[backend], labels["torch"])])
        rows.append({"model": name, "backend": backend, "median_s": median, "agreement": agreement})
    return rows


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--size", default="256x192", help="working size WIDTHxHEIGHT (multiples of 16)")
    parser.add_argument("--frames", type=int, default=8)
    parser.add_argument("--models", nargs="+", default=list(MODELS))
    parser.add_argument("--backends", nargs="+", default=None, help="default: those here that run WaSR-T")
    args = parser.parse_args()
    size = tuple(int(v) for v in args.size.split("x"))
    names = args.backends or list(registry.available_backends(torch.device("cpu"), stateful=True))
    names = ["torch"] + [b for b in names if b != "torch"]
    frames = [f.image for f in generate_sequence(3, args.frames, size)]
    rows = []
    with tempfile.TemporaryDirectory() as folder:
        for name in args.models:
            rows += measure(name, size, frames, names, Path(folder))
            print(f"measured {name}", file=sys.stderr, flush=True)
    reference = {r["backend"]: r["median_s"] for r in rows if r["model"] == "wasr_resnet101"}
    print(f"| model | backend | ms / frame | frames/s | x WaSR (same backend) | agreement with torch |")
    print("|---|---|---:|---:|---:|---:|")
    for r in rows:
        ratio = f"{r['median_s'] / reference[r['backend']]:.2f}" if r["backend"] in reference else "-"
        print(f"| {r['model']} | {r['backend']} | {r['median_s'] * 1000:.0f} | {1 / r['median_s']:.2f} | {ratio} | "
              f"{r['agreement']:.2%} |")


if __name__ == "__main__":
    main()
