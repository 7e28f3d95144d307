"""Milliseconds per frame of wasr.postprocess at 512x384, one thread.

    .venv/bin/python benchmarks/postprocess.py

Input: the true label maps of 20 generated scenes (coast, harbour, open sea; 0-8
obstacles each).  Median over 5 passes.
"""

import os
import statistics
import time

os.environ.setdefault("OMP_NUM_THREADS", "1")

import cv2  # noqa: E402

from wasr.data.synthetic import generate_scenes  # noqa: E402
from wasr.postprocess import postprocess  # noqa: E402


def main() -> None:
    cv2.setNumThreads(1)
    labels = [f.semantic for f in generate_scenes(7, 20, (512, 384))]
    runs = []
    for _ in range(5):
        start = time.perf_counter()
        for frame in labels:
            postprocess(frame)
        runs.append((time.perf_counter() - start) / len(labels))
    print(f"postprocess at 512x384: {statistics.median(runs) * 1e3:.2f} ms per frame (median of 5 passes)")


if __name__ == "__main__":
    main()
