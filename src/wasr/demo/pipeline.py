"""``wasr demo``: synthetic data, a short training run, predictions, MODS scores and a report.

Every stage writes into one folder (default ``runs/demo``)::

    data/mastr/        synthetic training set (MaSTr1325 layout)
    data/mods/         synthetic test set of sequences (MODS layout)
    train/<variant>/   recipe.yaml, checkpoints, logs, final.safetensors
    predictions/<v>/   MODS-palette masks, as ``wasr evaluate`` reads them
    evaluation/<v>/    summary.json, frames.csv, sequences.csv
    gallery/, samples/ overlays shown in the report
    demo.json          everything the report shows
    report.html        the report (self-contained)
"""

from __future__ import annotations

import csv
import json
import logging
import os
import platform
import time
from collections.abc import Callable
from contextlib import contextmanager
from dataclasses import asdict, dataclass, field, replace
from pathlib import Path

import numpy as np

from ..errors import InputError
from ..files import write_bytes_atomic
from ..outputs import OutputFolder

MODEL = "wasr_resnet18_imu"
VARIANTS = {  # the paper's Table II: the full model and its two ablations
    "WaSR": {"imu": True, "separation_weight": 0.01},
    "WaSR_NOIMU": {"imu": False, "separation_weight": 0.01},
    "WaSR_NOSEP": {"imu": True, "separation_weight": 0.0},
}


@dataclass
class DemoSettings:
    """What the demo generates and how long it trains (``quick()`` for the test suite)."""

    minutes: float = 8.0  # training budget per variant
    ablation: bool = False
    samples: Path | None = Path("../shared/samples")
    seed: int = 0
    train_frames: int = 1200
    train_size: tuple[int, int] = (256, 192)
    test_sequences: int = 6
    test_frames: int = 10
    test_size: tuple[int, int] = (512, 384)
    batch_size: int = 4
    lr: float = 3e-4
    max_steps: int = -1  # a step bound instead of (or with) the time budget
    log_every: int = 5  # steps between logged training losses
    gallery: int = 6

    def __post_init__(self):
        if not self.minutes >= 0.05:  # what `wasr demo --minutes` allows
            raise InputError(f"minutes {self.minutes}: give a training budget of at least 0.05 minutes")

    @classmethod
    def quick(cls, **changes) -> DemoSettings:
        """A handful of frames and three training steps: the whole demo in about a minute."""
        return replace(cls(train_frames=10, train_size=(128, 96), test_sequences=2, test_frames=3,
                           test_size=(256, 192), batch_size=2, max_steps=3, log_every=1, gallery=2), **changes)


@dataclass
class DemoResult:
    out: Path
    report: Path
    rows: list[dict] = field(default_factory=list)  # one per scored model, as in the report's table


def cpu_precision() -> str:
    """``bf16-mixed`` where the CPU computes bfloat16 natively (:func:`~wasr.inference.backends.native_bf16`),
    else ``32-true``: emulated bfloat16 trains several times slower than float32."""
    from ..inference.backends import native_bf16

    return "bf16-mixed" if native_bf16() else "32-true"


def write_recipe(path: Path, settings: DemoSettings, data: Path, variant: str) -> Path:
    """The training recipe of one variant, as a ``wasr train --config`` YAML file."""
    import yaml

    v = VARIANTS[variant]
    recipe = {
        "seed": settings.seed,
        "output": str(path.parent.resolve()),
        "model": {"name": MODEL, "imu": v["imu"], "backbone_weights": None},
        "data": {"train": {"format": "mastr", "root": str(data.resolve()), "split": "train"},
                 "val": {"format": "mastr", "root": str(data.resolve()), "split": "val"},
                 "size": list(settings.train_size), "batch_size": settings.batch_size, "val_batch_size": 8,
                 "workers": 0},
        "augment": {"recipe": "pytorch"},
        "loss": {"separation_weight": v["separation_weight"]},
        "optim": {"lr": settings.lr, "decoder_lr_mult": 1.0, "bias_lr_mult": 1.0, "schedule": "epoch"},
        "trainer": {"epochs": 10_000, "max_steps": settings.max_steps, "max_minutes": settings.minutes,
                    "precision": cpu_precision(), "accelerator": "cpu", "devices": 1, "checkpoint_every_steps": 50,
                    "log_every_steps": settings.log_every, "val_every_epochs": 1},
    }
    write_bytes_atomic(path, yaml.safe_dump(recipe, sort_keys=False).encode())
    return path


def read_curves(metrics_csv: Path) -> dict[str, list[tuple[float, float]]]:
    """{metric: [(step, value), ...]} from a Lightning CSV log."""
    curves: dict[str, list[tuple[float, float]]] = {}
    if not metrics_csv.is_file():
        return curves
    with metrics_csv.open() as f:
        for row in csv.DictReader(f):
            for key, value in row.items():
                if key not in ("epoch", "step") and value not in ("", None):
                    curves.setdefault(key, []).append((float(row["step"]), float(value)))
    return curves


def _predict_and_score(detector, mods: Path, out: Path, name: str, workers: int):
    """Predict the test set with ``detector`` and score it with the MODS protocol: its :class:`Evaluation`."""
    from ..evaluation.options import ModsOptions
    from ..evaluation.protocol import evaluate
    from ..evaluation.report import write_report
    from ..inference.predict import predict
    from ..inference.spec import PredictSpec

    predictions = out / "predictions" / name
    run = predict(detector, PredictSpec(mods, predictions, layout="mods"))
    if run.failed:
        raise RuntimeError(f"predicting {mods} failed on {len(run.failed)} frames: {run.failed[0]}")
    evaluation = evaluate("mods", mods, predictions, ModsOptions(palette="mods", workers=workers))
    write_report(evaluation, out / "evaluation" / name)
    return evaluation


def _row(name: str, evaluation, backend: str, extra: dict) -> dict:
    """One line of the report's table, from a MODS evaluation."""
    s = evaluation.summary.scores
    edge = s.water_edge
    return {"model": name, **extra, "edge_px": edge.error_px, "robustness": edge.robustness,
            "overshoot": edge.overshoot, "undershoot": edge.undershoot, "tp": s.obstacles.tp,
            "fp": s.obstacles.fp, "fn": s.obstacles.fn, "f1": s.obstacles.f1, "f1_danger": s.danger_zone.f1,
            "backend": backend}


def _per_sequence(evaluation) -> dict[str, dict]:
    """{sequence: the figures the report shows for it}: obstacle F1 and water-edge error."""
    return {name: {"f1": scores.obstacles.f1, "edge_px": scores.water_edge.error_px}
            for name, scores in evaluation.summary.sequences.items()}


def _gallery(mods: Path, predictions: Path, frames: list, count: int, folder: Path) -> list[dict]:
    """Test frames with the prediction, its water edge and the scored boxes (TP green, FP orange, FN red)."""
    from ..data.mods import ModsLayout
    from ..evaluation.predictions import read_prediction
    from ..imageio import read_image, write_image
    from ..postprocess import postprocess
    from ..viz import scored_overlay

    layout = {(f.sequence, f.name): f for f in ModsLayout(mods, coverage=False).frames}
    picked = [frames[int(i)] for i in np.linspace(0, len(frames) - 1, min(count, len(frames)))]
    items = []
    for r in picked:
        frame = layout[r.sequence, r.name]
        image = read_image(frame.image)
        labels = read_prediction(frame.prediction(predictions), "mods")
        picture = scored_overlay(image, labels, postprocess(labels),
                                 [o["bbox"] for o in r.tp_boxes], [b["bbox"] for b in r.fp_boxes],
                                 [o["bbox"] for o in r.fn_boxes])
        path = write_image(folder / f"{r.sequence}-{r.name}.png", picture)
        items.append({"file": str(path.relative_to(folder.parent)), "sequence": r.sequence, "frame": r.name,
                      "tp": r.tp, "fp": r.fp, "fn": r.fn, "edge_px": r.edge_error})
    return items


def _samples(detector, samples: Path | None, folder: Path) -> dict:
    """The trained model on the real frames of ``samples/mastr_examples`` (images with IMU masks)."""
    from ..imageio import read_image, read_mask, write_image
    from ..viz import detection_overlay

    images = samples / "mastr_examples" / "images" if samples else None
    if images is None or not images.is_dir():
        return {"skipped": f"{samples}/mastr_examples not found: no real frames shown"}
    items = []
    for file in sorted(images.glob("*.jpg")):
        image = read_image(file)
        imu = read_mask(file.parent.parent / "imus" / f"{file.stem}.png") if detector.config.imu else None
        d = detector.detect(image, imu_mask=imu)
        path = write_image(folder / f"{file.stem}.png", detection_overlay(image, d.labels, d.scene))
        items.append({"file": str(path.relative_to(folder.parent)), "frame": file.name,
                      "obstacles": len(d.scene.obstacles)})
    return {"source": str(images), "items": items}


def run_demo(out, settings: DemoSettings = DemoSettings(), overwrite: bool = False, workers: int = 2,
             say: Callable[[str], None] = print) -> DemoResult:
    """Run the whole demo into ``out`` and write ``report.html``; ``say`` gets a line per stage.

    ``out`` is an :class:`~wasr.outputs.OutputFolder`: ``overwrite`` replaces an earlier
    demo there, removing only the files that demo wrote.
    """
    import torch

    from .report import write_demo_report

    if workers < 1:  # refused before the data is made and the models trained
        raise InputError(f"workers {workers}: give at least 1 process to score frames")
    out = Path(out)
    with OutputFolder(out, "demo", overwrite=overwrite) as outputs, _quiet_lightning():
        clock = _Stages(outputs)
        mastr, mods = _make_data(out, settings, say)
        clock.done("data")
        say("[2/6] scoring an untrained model on the test set (the floor the trained one must clear)")
        torch.manual_seed(settings.seed)
        untrained = _score(_detector(MODEL, None, settings), mods, out, "untrained", workers)
        rows = [_row("untrained", untrained.scored, untrained.backend, {"imu": True, "separation": True,
                                                                         "steps": 0})]
        clock.done("untrained")
        variants = list(VARIANTS) if settings.ablation else ["WaSR"]
        trained = {}
        for k, variant in enumerate(variants, start=1):
            trained[variant] = _train_and_score(out, mastr, mods, settings, variant, f"{k}/{len(variants)}",
                                                workers, say)
            rows.append(_row(variant, trained[variant].scored, trained[variant].backend,
                             {"imu": VARIANTS[variant]["imu"],
                              "separation": VARIANTS[variant]["separation_weight"] > 0,
                              "steps": trained[variant].steps}))
        clock.done("training and scoring")
        say("[5/6] drawing the gallery and running the model on real frames")
        main = trained["WaSR"]
        gallery = _gallery(mods, out / "predictions" / "WaSR", main.scored.frames, settings.gallery, out / "gallery")
        samples = _samples(main.detector, settings.samples, out / "samples")
        if "skipped" in samples:
            say(f"      {samples['skipped']}")
        clock.done("gallery")
        record = _record(settings, rows, untrained, trained, gallery, samples, clock.timings)
        write_bytes_atomic(out / "demo.json", json.dumps(record, indent=1).encode())
        say("[6/6] writing the report")
        return DemoResult(out, write_demo_report(record, out), rows)


@contextmanager
def _quiet_lightning():
    """Lightning's notes (devices found, logging intervals) hushed while the demo trains, and other libraries'
    warnings logged at debug (:func:`~wasr.training.noise.quiet_libraries`); restored after."""
    from ..training.noise import quiet_libraries

    logger = logging.getLogger("lightning.pytorch")
    level = logger.level
    with quiet_libraries():
        logger.setLevel(logging.WARNING)
        try:
            yield
        finally:
            logger.setLevel(level)


class _Stages:
    """Seconds per stage of the demo; the output folder's manifest is brought up to date after each."""

    def __init__(self, outputs: OutputFolder):
        self.outputs, self.started, self.timings = outputs, time.perf_counter(), {}

    def done(self, name: str) -> None:
        self.timings[name] = time.perf_counter() - self.started - sum(self.timings.values())
        self.outputs.record()


@dataclass
class _Scored:
    """A model the demo scored: its detector, the MODS evaluation, and (trained ones) its training run."""

    detector: object
    scored: object
    curves: dict = field(default_factory=dict)
    seconds: float = 0.0
    steps: int = 0

    @property
    def backend(self) -> str:
        return self.detector.backend


def _make_data(out: Path, settings: DemoSettings, say) -> tuple[Path, Path]:
    """The synthetic training set (MaSTr1325 layout) and test set (MODS layout)."""
    from ..data.synthetic import generate_scenes, generate_sequence
    from ..data.synthetic.writers import write_mastr, write_mods

    mastr, mods = out / "data" / "mastr", out / "data" / "mods"
    say(f"[1/6] generating {settings.train_frames} training frames ({settings.train_size[0]}x{settings.train_size[1]}, "
        f"MaSTr1325 layout) and {settings.test_sequences} test sequences of {settings.test_frames} frames (MODS layout)")
    write_mastr(generate_scenes(settings.seed, settings.train_frames, settings.train_size), mastr)
    write_mods((generate_sequence(settings.seed + 1000 + k, settings.test_frames, settings.test_size)
                for k in range(settings.test_sequences)), mods)
    return mastr, mods


def _detector(name: str, weights, settings: DemoSettings):
    from ..inference.detector import Detector

    return Detector(name, weights=weights, backend="auto", size=settings.train_size)


def _score(detector, mods: Path, out: Path, name: str, workers: int, **training) -> _Scored:
    return _Scored(detector, _predict_and_score(detector, mods, out, name, workers), **training)


def _train_and_score(out: Path, mastr: Path, mods: Path, settings: DemoSettings, variant: str, count: str,
                     workers: int, say) -> _Scored:
    """Train one variant on the time budget, then predict and score the test set with it."""
    from ..training.config import load_config
    from ..training.trainer import train

    budget = f"{settings.minutes:g} min" + (f" or {settings.max_steps} steps" if settings.max_steps > 0 else "")
    say(f"[3/6] training {variant} ({MODEL}, {budget}, {count})")
    folder = out / "train" / variant
    recipe = write_recipe(folder / "recipe.yaml", settings, mastr, variant)
    started = time.perf_counter()
    result = train(load_config(recipe))
    seconds = time.perf_counter() - started
    from ..models import get_config

    name = MODEL if VARIANTS[variant]["imu"] else get_config(MODEL).pair
    detector = _detector(name, result.final_weights, settings)
    say(f"[4/6] predicting and scoring {variant} on the test set ({detector.backend})")
    return _score(detector, mods, out, variant, workers, curves=read_curves(folder / "logs" / "metrics.csv"),
                  seconds=seconds, steps=result.steps)


def _record(settings: DemoSettings, rows: list, untrained: _Scored, trained: dict, gallery, samples,
            timings: dict) -> dict:
    """Everything the report shows (demo.json)."""
    import torch

    return {
        "settings": {**asdict(settings), "samples": str(settings.samples), "model": MODEL,
                     "precision": cpu_precision()},
        "machine": {"platform": platform.platform(), "processor": platform.processor() or platform.machine(),
                    "cores": os.cpu_count(), "torch": torch.__version__},
        "rows": rows,
        "curves": {v: t.curves for v, t in trained.items()},
        "train_seconds": {v: t.seconds for v, t in trained.items()},
        "sequences": {"untrained": _per_sequence(untrained.scored),
                      **{v: _per_sequence(t.scored) for v, t in trained.items()}},
        "gallery": gallery,
        "samples": samples,
        "timings": timings,
    }
