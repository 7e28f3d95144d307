"""Per-frame latency and agreement on every installed backend, for eWaSR against WaSR, in one run.

    .venv/bin/python benchmarks/family.py [--models NAME ...] [--backends NAME ...] [--repeats 3] [--fit-steps 0]
                                          [--size 512x384]

For each model: :func:`wasr.benchmark.run_benchmark` (one set of seeded weights, fitted to
generated scenes for ``--fit-steps`` steps; every backend (``--backends``, default: every one
installed; the first is the reference) warmed up, then timed round-robin,
the median over ``--repeats`` rounds; agreement: argmax against the first backend on two
generated scenes).  The ratio is each model's latency on the first backend against the first
model's, measured in the same process.  Prints a Markdown table.
"""

from __future__ import annotations

import argparse

import torch

from wasr.benchmark import run_benchmark
from wasr.cli import parse_size
from wasr.inference.registry import available_backends

MODELS = ("wasr_resnet101_imu", "wasr_resnet18_imu", "ewasr_resnet18_imu")


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--models", nargs="+", default=list(MODELS))
    parser.add_argument("--repeats", type=int, default=3)
    parser.add_argument("--fit-steps", type=int, default=0)
    parser.add_argument("--size", default="512x384")
    parser.add_argument("--backends", nargs="+", default=list(available_backends(torch.device("cpu"))))
    args = parser.parse_args()
    backends = tuple(args.backends)
    size = parse_size(args.size)
    print(f"backends {', '.join(backends)}; size {args.size}; {torch.get_num_threads()} threads; "
          f"fit steps {args.fit_steps}\n")
    print("| model | GMACs | backend | ms per frame | fps | first backend vs the first model's | argmax vs the first backend |")
    print("|---|---|---|---|---|---|---|")
    first = None
    for model in args.models:
        macs, _, results = run_benchmark(model, size, backends, args.repeats, fit_steps=args.fit_steps)
        eager = results[0].median_s
        first = first or eager
        for r in results:
            ratio = f"{eager / first:.3f}x" if r.backend == backends[0] else ""
            print(f"| `{model}` | {macs / 1e9:.1f} | `{r.backend}` | {r.median_s * 1e3:.0f} | {r.fps:.1f} | {ratio} | "
                  f"{r.agreement:.2%} |", flush=True)


if __name__ == "__main__":
    main()
