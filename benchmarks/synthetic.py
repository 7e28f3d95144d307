"""Frames per second of the synthetic scene generator, on one core.

    .venv/bin/python benchmarks/synthetic.py

Measures independent scenes (a new world per frame, MaSTr1325-style) and a sequence
(one world, rendered at successive times), at 512x384 and 1278x958, and the cost of
writing the MaSTr1325 layout (JPEG + two PNGs per frame) on top.  Median of 5 runs.
"""

from __future__ import annotations

import os
import statistics
import tempfile
import time

os.environ.setdefault("OMP_NUM_THREADS", "1")

import cv2  # noqa: E402

from wasr.data.synthetic import generate_scenes, generate_sequence  # noqa: E402
from wasr.data.synthetic.writers import write_mastr  # noqa: E402


def fps(run, frames: int, repeats: int = 5) -> float:
    run(2)
    times = []
    for _ in range(repeats):
        start = time.perf_counter()
        run(frames)
        times.append(time.perf_counter() - start)
    return frames / statistics.median(times)


def main() -> None:
    cv2.setNumThreads(1)
    print("| size | what | frames/s (one core) |")
    print("|---|---|---|")
    for size, frames in (((512, 384), 40), ((1278, 958), 8)):
        label = f"{size[0]}x{size[1]}"
        scenes = fps(lambda n: list(generate_scenes(0, n, size)), frames)
        sequence = fps(lambda n: list(generate_sequence(0, n, size)), frames)
        with tempfile.TemporaryDirectory() as out:
            written = fps(lambda n: write_mastr(generate_scenes(0, n, size), out), frames, repeats=3)
        print(f"| {label} | independent scenes | {scenes:.1f} |")
        print(f"| {label} | sequence frames | {sequence:.1f} |")
        print(f"| {label} | scenes written as MaSTr1325 (JPEG + 2 PNG) | {written:.1f} |")


if __name__ == "__main__":
    main()
