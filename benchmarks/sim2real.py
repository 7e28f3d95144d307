"""Synthetic training measured on real frames: train with a recipe, score the five TF WaSR frames.

    .venv/bin/python benchmarks/sim2real.py [--recipe synthetic] [--minutes 30] [--out runs/sim2real]
        [--frames ../shared/samples/tf_outputs] [--weights FILE | --random-weights] [SETTING=VALUE ...]

Trains ``wasr train --config RECIPE`` (its settings, the time budget ``--minutes``, the overrides given),
then runs the trained model at the recipe's training size on the real frames of ``--frames`` and
scores its masks against the original TensorFlow WaSR's masks of them
(:func:`wasr.evaluation.agreement.mask_agreement`: IoU per class summed over the frames, mIoU).
``--weights`` scores a model already trained (no training), ``--random-weights`` the untrained model.
Writes ``OUT/sim2real.json`` (settings, steps, seconds, scores, CPU) and ``OUT/sim2real.png``
(a column per frame: the frame, the TF WaSR mask, ours), and prints one table row for
benchmarks/README.md.  The real frames are a measure only: nothing is trained or selected on them.
"""

from __future__ import annotations

import argparse
import json
import time
from pathlib import Path

from wasr.evaluation.agreement import TF_SAMPLES, agreement_sheet, mask_agreement, reference_frames
from wasr.files import write_bytes_atomic
from wasr.imageio import write_image
from wasr.inference.backend_cache import cpu_model
from wasr.inference.backends import native_bf16
from wasr.inference.detector import Detector
from wasr.training.config import load_config
from wasr.training.trainer import train


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    parser.add_argument("--recipe", default="synthetic")
    parser.add_argument("--minutes", type=float, default=None,
                        help="training budget (default: the recipe's); the recipe's trainer.max_steps still bounds it")
    parser.add_argument("--out", type=Path, default=Path("runs/sim2real"))
    parser.add_argument("--frames", type=Path, default=TF_SAMPLES, help="images/ and masks/ of the real frames")
    chosen = parser.add_mutually_exclusive_group()
    chosen.add_argument("--weights", type=Path, help="score these weights; train nothing")
    chosen.add_argument("--random-weights", action="store_true", help="score the untrained model")
    parser.add_argument("settings", nargs="*", help="recipe overrides, e.g. optim.lr=1e-3")
    args = parser.parse_args()

    overrides = [f"output={args.out / 'train'}", *args.settings]
    if args.minutes is not None:
        overrides.append(f"trainer.max_minutes={args.minutes}")
    config = load_config(args.recipe, overrides)
    reference_frames(args.frames)  # a missing or broken folder is refused now, not after the training
    for stale in ("sim2real.json", "sim2real.png"):  # an earlier run's record never stands for this one
        (args.out / stale).unlink(missing_ok=True)
    record = {"recipe": args.recipe, "settings": args.settings, "cpu": cpu_model(), "native_bf16": native_bf16(),
              "started": time.strftime("%F %T")}
    weights = args.weights
    if weights is None and not args.random_weights:
        started = time.perf_counter()
        result = train(config)
        record |= {"steps": result.steps, "train_seconds": round(time.perf_counter() - started, 1),
                   "minutes": config.trainer.max_minutes}
        weights = result.final_weights
    size = tuple(config.data.size) if config.data.size else None
    detector = Detector(config.model.name, weights=weights, backend="torch", device="cpu", size=size)
    agreement = mask_agreement(detector, args.frames)
    record |= {"model": config.model.name, "size": list(detector.size), "weights": str(weights) if weights else None,
               "iou": agreement.iou, "miou": agreement.miou,
               "frames": {f.name: f.iou for f in agreement.frames}}
    args.out.mkdir(parents=True, exist_ok=True)
    write_bytes_atomic(args.out / "sim2real.json", json.dumps(record, indent=1).encode())
    write_image(args.out / "sim2real.png", agreement_sheet(agreement))
    iou = agreement.iou
    trained = f"{record['steps']} steps, {record['train_seconds'] / 60:.1f} min" if "steps" in record else (
        "none" if args.random_weights else str(weights))
    print(f"| {record['started'][:10]} | {config.model.name} {detector.size[0]}x{detector.size[1]} | {trained} | "
          f"{' '.join(args.settings) or '-'} | {iou['obstacle']:.3f} | {iou['water']:.3f} | {iou['sky']:.3f} | "
          f"**{agreement.miou:.3f}** |")
    print(agreement.line(), f"(figure: {args.out / 'sim2real.png'})")


if __name__ == "__main__":
    main()
