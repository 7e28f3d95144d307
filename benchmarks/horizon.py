"""Speed of the horizon mask and the danger zone (CPU), against a per-pixel baseline.

    .venv/bin/python benchmarks/horizon.py

The baseline evaluates the line equation at every pixel centre (a dense grid, vectorised);
the library computes one boundary per column and compares integers.  Both give the same
mask (asserted here).  Timings: median of many calls after warm-up, one thread.
"""

from __future__ import annotations

import platform
import statistics
import time

import numpy as np

from wasr.geometry import danger_zone_mask, horizon_line, horizon_mask, line_mask, scale_intrinsics

K_FULL = np.array([[1012.5, 0.0, 641.3], [0.0, 1012.5, 472.8], [0.0, 0.0, 1.0]])
FULL = (1278, 958)
BARREL = np.array([-0.21, 0.06, 0.0008, -0.0004, -0.008])


def median_ms(fn, repeats: int = 300, warmup: int = 20) -> float:
    for _ in range(warmup):
        fn()
    times = []
    for _ in range(repeats):
        start = time.perf_counter()
        fn()
        times.append(time.perf_counter() - start)
    return statistics.median(times) * 1e3


def dense_mask(line, size):
    ys, xs = np.mgrid[0:size[1], 0:size[0]]
    return (line.a * xs + line.b * ys + line.c > 0).astype(np.uint8)


def main() -> None:
    print(f"# {platform.processor() or platform.machine()}, numpy {np.__version__}")
    print("| size | step | median ms | baseline ms | speed-up |")
    print("|---|---|---|---|---|")
    for size in (FULL, (512, 384)):
        K = scale_intrinsics(K_FULL, FULL, size)
        line = horizon_line(3.0, -1.0, K)
        assert np.array_equal(line_mask(line, size), dense_mask(line, size))
        label = f"{size[0]}x{size[1]}"
        mask = median_ms(lambda: horizon_mask(3.0, -1.0, K, size))
        dense = median_ms(lambda: dense_mask(horizon_line(3.0, -1.0, K), size))
        print(f"| {label} | horizon_mask (line + mask) | {mask:.3f} | {dense:.3f} | {dense / mask:.1f}x |")
        print(f"| {label} | horizon_line only | {median_ms(lambda: horizon_line(3.0, -1.0, K)):.3f} | | |")
        distorted = median_ms(lambda: horizon_line(3.0, -1.0, K, BARREL))
        print(f"| {label} | horizon_line with distortion (cv2.projectPoints) | {distorted:.3f} | | |")
        zone = median_ms(lambda: danger_zone_mask(3.0, -1.0, K, size), repeats=100)
        print(f"| {label} | danger_zone_mask | {zone:.3f} | | |")


if __name__ == "__main__":
    main()
