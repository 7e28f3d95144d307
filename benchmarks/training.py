"""Training throughput and peak memory of one step, on the CPU.

    .venv/bin/python benchmarks/training.py [--models wasr_resnet18_imu wasr_resnet101_imu] [--steps 3]

One optimizer step = forward, the WaSR loss (focal + 0.01 separation), backward and
RMSprop, at 512x384, batch 2, on a synthetic batch.  Each model and precision runs in its
own process so that the peak resident memory (ru_maxrss) is its own; "step memory" is
that peak minus the resident memory just before the first step.  fp32 is the baseline;
bf16 autocast (AMX on this CPU) is reported as a ratio against it from the same run.
"""

from __future__ import annotations

import argparse
import json
import resource
import statistics
import subprocess
import sys
import time


def measure(name: str, precision: str, steps: int) -> dict:
    import torch

    from wasr import Preprocess, build_model
    from wasr.data.synthetic import generate_scenes
    from wasr.training.losses import wasr_loss

    torch.manual_seed(0)
    model = build_model(name).train()
    optimizer = torch.optim.RMSprop(model.parameters(), lr=1e-6, alpha=0.9, momentum=0.9, weight_decay=1e-6)
    preprocess = Preprocess(model.config)  # the card's working size
    frames = list(generate_scenes(0, 2, preprocess.size))
    image, imu = preprocess([f.image for f in frames], [f.horizon for f in frames])
    labels = torch.stack([torch.from_numpy(f.semantic).long() for f in frames])

    def step():
        optimizer.zero_grad(set_to_none=True)
        with torch.autocast("cpu", dtype=torch.bfloat16, enabled=precision == "bf16"):
            out = model(image, imu)
        loss = wasr_loss(out, labels, model.config)["loss"]
        loss.backward()
        optimizer.step()
        return float(loss)

    before = resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024
    step()  # warm-up
    times = []
    for _ in range(steps):
        start = time.perf_counter()
        step()
        times.append(time.perf_counter() - start)
    peak = resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024
    seconds = statistics.median(times)
    return {"model": name, "precision": precision, "seconds_per_step": seconds, "images_per_second": 2 / seconds,
            "peak_rss_mb": peak, "step_memory_mb": peak - before, "threads": torch.get_num_threads()}


def main() -> None:
    parser = argparse.ArgumentParser()
    parser.add_argument("--models", nargs="+", default=["wasr_resnet18_imu", "wasr_resnet101_imu"])
    parser.add_argument("--steps", type=int, default=3)
    parser.add_argument("--one", nargs=2, metavar=("MODEL", "PRECISION"), help=argparse.SUPPRESS)
    args = parser.parse_args()
    if args.one:
        print(json.dumps(measure(args.one[0], args.one[1], args.steps)))
        return
    print("| model | precision | s/step | images/s | speed-up vs fp32 | peak RSS MB | step memory MB |")
    print("|---|---|---|---|---|---|---|")
    for name in args.models:
        base = None
        for precision in ("fp32", "bf16"):
            out = subprocess.run([sys.executable, __file__, "--one", name, precision, "--steps", str(args.steps)],
                                 capture_output=True, text=True, check=True)
            r = json.loads(out.stdout.strip().splitlines()[-1])
            base = base or r["seconds_per_step"]
            print(f"| {name} | {precision} | {r['seconds_per_step']:.2f} | {r['images_per_second']:.2f} | "
                  f"{base / r['seconds_per_step']:.2f}x | {r['peak_rss_mb']:.0f} | {r['step_memory_mb']:.0f} |",
                  flush=True)


if __name__ == "__main__":
    main()
