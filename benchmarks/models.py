"""Parameters, multiply-accumulates and CPU latency of every registered model at 512x384.

    .venv/bin/python benchmarks/models.py [--models NAME ...] [--repeats 3] [--size 512x384]

One frame, float32 eager PyTorch, seeded random weights (no trained weights can be
downloaded here; latency does not depend on them), with torch's default threads: every
model is warmed up, then timed once per round, and the median over ``--repeats`` rounds
is reported. MACs are the convolutions' multiply-accumulates
(forward hooks, :func:`wasr.benchmark.count_macs`). The latency ratio is against
``wasr_resnet101_imu`` (the paper's WaSR) measured in the same run. Prints a Markdown table.
"""

from __future__ import annotations

import argparse
import statistics
import time

import torch

from wasr import build_model, get_config, list_models
from wasr.benchmark import count_macs

REFERENCE = "wasr_resnet101_imu"


def timed(net, image, imu) -> float:
    start = time.perf_counter()
    net(image, imu)
    return time.perf_counter() - start


def measure(names: list[str], size: tuple[int, int], repeats: int) -> list[dict]:
    """Every model built first, then ``repeats`` rounds that time each model once, so that a
    change in the load of a shared machine falls on all models alike."""
    w, h = size
    image = torch.randn(1, 3, h, w)
    rows, runs = [], []
    for name in names:
        torch.manual_seed(0)
        net = build_model(name).eval()
        imu = torch.zeros(1, h, w) if net.config.imu else None
        rows.append({"model": name, "encoder": get_config(name).encoder,
                     "parameters": sum(p.numel() for p in net.parameters()), "macs": count_macs(net, size), "times": []})
        runs.append((net, imu))
    with torch.inference_mode():
        for net, imu in runs:
            timed(net, image, imu)  # warm-up
        for _ in range(repeats):
            for row, (net, imu) in zip(rows, runs):
                row["times"].append(timed(net, image, imu))
    for row in rows:
        row["seconds"] = statistics.median(row.pop("times"))
    return rows


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--models", nargs="+", default=list_models())
    parser.add_argument("--repeats", type=int, default=3)
    parser.add_argument("--size", default="512x384", help="WIDTHxHEIGHT")
    args = parser.parse_args()
    size = tuple(int(v) for v in args.size.split("x"))
    rows = measure(args.models, size, args.repeats)
    reference = next((r["seconds"] for r in rows if r["model"] == REFERENCE), None)
    print(f"{args.size}, float32, {torch.get_num_threads()} threads, median of {args.repeats} rounds after a warm-up\n")
    print(f"| model | encoder | parameters | GMAC | median ms | fps | latency vs {REFERENCE} |")
    print("|---|---|---|---|---|---|---|")
    for r in rows:
        ratio = f"{r['seconds'] / reference:.2f}x" if reference else ""
        print(f"| {r['model']} | {r['encoder']} | {r['parameters']:,} | {r['macs'] / 1e9:.1f} | "
              f"{r['seconds'] * 1000:.0f} | {1 / r['seconds']:.2f} | {ratio} |")


if __name__ == "__main__":
    main()
