"""Frames per second of the MODS protocol at 1278x958, on the 2 cores here.

    .venv/bin/python benchmarks/evaluation.py [--frames 20] [--sequences 3]

Scores a synthetic MODS-layout set (tests/mods_cases.py: shifted shores, dropped
obstacles, false blobs, with and without single-pixel speckle in the predictions) with 1
and 2 worker processes.
"""

from __future__ import annotations

import argparse
import sys
import tempfile
import time
from pathlib import Path

sys.path.insert(0, str(Path(__file__).parents[1] / "tests"))

from mods_cases import make_mods_case  # noqa: E402

from wasr import ModsOptions, evaluate  # noqa: E402


def main() -> None:
    parser = argparse.ArgumentParser()
    parser.add_argument("--frames", type=int, default=20)
    parser.add_argument("--sequences", type=int, default=3)
    args = parser.parse_args()
    print("| predictions | workers | frames | seconds | frames/s | 8,000 MODS frames |")
    print("|---|---|---|---|---|---|")
    for speckle, small, label in ((0.002, None, "1278x958, 0.2% speckle"), (0.0, None, "1278x958, no speckle"),
                                  (0.0, (512, 384), "512x384 (as WaSR writes)")):
        with tempfile.TemporaryDirectory() as root:
            dataset, predictions = make_mods_case(root, args.sequences, args.frames, (1278, 958), speckle=speckle,
                                                  prediction_size=small)
            n = args.sequences * args.frames
            for workers in (1, 2):
                start = time.perf_counter()
                evaluate("mods", dataset, predictions, ModsOptions(palette="mods", workers=workers))
                seconds = time.perf_counter() - start
                print(f"| {label} | {workers} | {n} | {seconds:.1f} | {n / seconds:.1f} | "
                      f"{8000 / (n / seconds) / 60:.1f} min |", flush=True)


if __name__ == "__main__":
    main()
