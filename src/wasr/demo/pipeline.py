"""``wasr demo``: the ``synthetic`` recipe trained briefly, predictions, MODS scores, real frames and a report.

The main model is the ``synthetic`` recipe's (eWaSR, no IMU, frames drawn by the generator as they are read);
``--ablation`` adds the paper's Table II variants on the same frames and budget.  Every stage writes into one
folder (default ``runs/demo``)::

    data/mods/         synthetic test set of sequences (MODS layout)
    train/<run>/       recipe.yaml (the merged config), checkpoints, logs, final.safetensors
    predictions/<run>/ MODS-palette masks, as ``wasr evaluate`` reads them
    evaluation/<run>/  summary.json, frames.csv, sequences.csv
    gallery/, samples/ overlays shown in the report
    agreement.png      the real frames of ``SAMPLES/tf_outputs``, the TF WaSR's masks and ours (when present)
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

RECIPE = "synthetic"


@dataclass(frozen=True)
class Run:
    """A model the demo trains: its folder under train/, predictions/ and evaluation/, its row in the report,
    and its settings over the ``synthetic`` recipe."""

    key: str
    label: str
    overrides: tuple[str, ...] = ()


MAIN = Run("synthetic", "eWaSR, synthetic recipe (no IMU)")
ABLATION_MODEL = "wasr_resnet18_imu"
VARIANTS = (  # the paper's Table II on the recipe's frames: the full model and its two ablations
    Run("WaSR", "WaSR (IMU, separation loss)", (f"model.name={ABLATION_MODEL}", "model.imu=true")),
    Run("WaSR_NOIMU", "WaSR_NOIMU", (f"model.name={ABLATION_MODEL}", "model.imu=false")),
    Run("WaSR_NOSEP", "WaSR_NOSEP", (f"model.name={ABLATION_MODEL}", "model.imu=true",
                                     "loss.separation_weight=0.0")),
)


@dataclass
class DemoSettings:
    """What the demo generates and how long it trains (``quick()`` for the test suite)."""

    minutes: float = 8.0  # training budget per model
    ablation: bool = False
    samples: Path | None = Path("../shared/samples")
    seed: int = 0
    train_frames: int | None = None  # frames the recipe draws per epoch and their size; None: the recipe's
    train_size: tuple[int, int] | None = None
    val_frames: int | None = None  # None: the recipe's generated validation set
    test_sequences: int = 6
    test_frames: int = 10
    test_size: tuple[int, int] = (512, 384)
    batch_size: int | None = None  # None: the recipe's
    max_steps: int = -1  # a step bound instead of (or with) the time budget
    log_every: int = 5  # steps between logged training losses
    gallery: int = 6

    def __post_init__(self):
        if not self.minutes >= 0.05:  # what `wasr demo --minutes` allows
            raise InputError(f"minutes {self.minutes}: give a training budget of at least 0.05 minutes")

    @classmethod
    def quick(cls, **changes) -> DemoSettings:
        """A handful of tiny frames and three training steps: the whole demo in about a minute."""
        return replace(cls(train_frames=10, train_size=(128, 96), val_frames=2, test_sequences=2, test_frames=3,
                           test_size=(256, 192), batch_size=2, max_steps=3, log_every=1, gallery=2), **changes)

    def overrides(self, run: Run, folder: Path) -> list[str]:
        """The settings over the ``synthetic`` recipe that train ``run`` into ``folder``."""
        given = [f"output={folder.resolve()}", f"seed={self.seed}", f"trainer.max_minutes={self.minutes}",
                 f"trainer.max_steps={self.max_steps}", f"trainer.log_every_steps={self.log_every}",
                 f"trainer.precision={cpu_precision()}", f"data.train.seed={self.seed}"]
        if self.train_frames is not None:  # one pass over them per epoch
            given += [f"data.train.frames={self.train_frames}", "data.samples_per_epoch=null"]
        if self.train_size is not None:
            given.append(f"data.size=[{self.train_size[0]}, {self.train_size[1]}]")
        if self.val_frames is not None:
            given.append(f"data.val.frames={self.val_frames}")
        if self.batch_size is not None:
            given.append(f"data.batch_size={self.batch_size}")
        return given + list(run.overrides)


@dataclass
class DemoResult:
    out: Path
    report: Path
    rows: list[dict] = field(default_factory=list)  # one per scored model, as in the report's table
    agreement: str | None = None  # the main model on the real frames against the TF WaSR (Agreement.line())


def cpu_precision() -> str:
    """``bf16-mixed`` where the CPU computes bfloat16 natively (:func:`~wasr.inference.backends.native_bf16`),
    else ``32-true``: emulated bfloat16 trains several times slower than float32."""
    from ..inference.backends import native_bf16

    return "bf16-mixed" if native_bf16() else "32-true"


def training_config(settings: DemoSettings, run: Run, folder: Path):
    """The ``synthetic`` recipe with the demo's settings for ``run`` (:meth:`DemoSettings.overrides`)."""
    from ..training.config import load_config

    return load_config(RECIPE, settings.overrides(run, folder))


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


def _row(key: str, label: str, scored: _Scored, config) -> dict:
    """One line of the report's table, from a MODS evaluation: ``key`` its folders, ``label`` its name."""
    s = scored.scored.summary.scores
    edge = s.water_edge
    return {"model": label, "run": key, "network": scored.detector.config.name, "imu": scored.detector.config.imu,
            "separation": config.loss.separation_weight > 0, "steps": scored.steps, "edge_px": edge.error_px, "robustness": edge.robustness,
            "overshoot": edge.overshoot, "undershoot": edge.undershoot, "tp": s.obstacles.tp,
            "fp": s.obstacles.fp, "fn": s.obstacles.fn, "f1": s.obstacles.f1, "f1_danger": s.danger_zone.f1,
            "backend": scored.backend}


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
    """The trained model on the real frames of ``samples/mastr_examples`` (their IMU masks where it takes them)."""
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

    from ..evaluation.agreement import reference_frames

    if workers < 1:  # refused before the data is made and the models trained
        raise InputError(f"workers {workers}: give at least 1 process to score frames")
    tf_outputs = settings.samples / "tf_outputs" if settings.samples else None
    if tf_outputs is not None and tf_outputs.is_dir():
        reference_frames(tf_outputs)  # a frame without its mask is refused now, not after the training
    out = Path(out)
    with OutputFolder(out, "demo", overwrite=overwrite) as outputs, _quiet_lightning():
        clock = _Stages(outputs)
        mods = _make_data(out, settings, say)
        clock.done("data")
        runs = [MAIN, *VARIANTS] if settings.ablation else [MAIN]
        configs = {run.key: training_config(settings, run, out / "train" / run.key) for run in runs}
        main_config = configs[MAIN.key]
        say("[2/6] scoring the untrained model on the test set (the floor the trained one must clear)")
        torch.manual_seed(settings.seed)
        untrained = _score(_detector(main_config, None), mods, out, "untrained", workers)
        rows = [_row("untrained", f"untrained ({untrained.detector.config.name}, random weights)", untrained,
                     main_config)]
        clock.done("untrained")
        trained = {}
        for k, run in enumerate(runs, start=1):
            trained[run.key] = _train_and_score(out, mods, configs[run.key], run, f"{k}/{len(runs)}", workers, say)
            rows.append(_row(run.key, run.label, trained[run.key], configs[run.key]))
        clock.done("training and scoring")
        say("[5/6] drawing the gallery and running the model on real frames")
        main = trained[MAIN.key]
        gallery = _gallery(mods, out / "predictions" / MAIN.key, main.scored.frames, settings.gallery,
                           out / "gallery")
        samples = _samples(main.detector, settings.samples, out / "samples")
        agreement = _agreement(main_config, main.detector.weights, tf_outputs, out)
        for skipped in (samples, agreement):
            if "skipped" in skipped:
                say(f"      {skipped['skipped']}")
        clock.done("gallery")
        record = _record(settings, main_config, rows, untrained, trained, gallery, samples, agreement,
                         clock.timings)
        write_bytes_atomic(out / "demo.json", json.dumps(record, indent=1).encode())
        say("[6/6] writing the report")
        return DemoResult(out, write_demo_report(record, out), rows, agreement.get("line"))


def _agreement(config, weights: Path, folder: Path | None, out: Path) -> dict:
    """The trained model, at its training size, on the real frames of ``folder`` (``SAMPLES/tf_outputs``)
    against the TF WaSR's masks of them (:func:`~wasr.evaluation.agreement.mask_agreement`); the sheet
    ``agreement.png``."""
    from ..evaluation.agreement import agreement_sheet, mask_agreement
    from ..imageio import write_image
    from ..inference.detector import Detector
    from ..training.module import model_name

    if folder is None or not folder.is_dir():
        return {"skipped": f"{folder} not found: no agreement with the TF WaSR measured"}
    detector = Detector(model_name(config), weights=weights, backend="torch", device="cpu",
                        size=tuple(config.data.size))
    agreement = mask_agreement(detector, folder)
    sheet = write_image(out / "agreement.png", agreement_sheet(agreement))
    return {"source": str(folder), "file": sheet.name, "size": list(detector.size), "iou": agreement.iou,
            "miou": agreement.miou, "frames": {f.name: f.iou for f in agreement.frames}, "line": agreement.line()}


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


def _make_data(out: Path, settings: DemoSettings, say) -> Path:
    """The synthetic test set (MODS layout); the training frames are drawn by the recipe as they are read."""
    from ..data.synthetic import generate_sequence
    from ..data.synthetic.writers import write_mods

    mods = out / "data" / "mods"
    say(f"[1/6] generating {settings.test_sequences} test sequences of {settings.test_frames} frames "
        f"({settings.test_size[0]}x{settings.test_size[1]}, MODS layout)")
    write_mods((generate_sequence(settings.seed + 1000 + k, settings.test_frames, settings.test_size)
                for k in range(settings.test_sequences)), mods)
    return mods


def _detector(config, weights):
    """The model ``config`` trains, with ``weights`` (None: random), at its training size."""
    from ..inference.detector import Detector
    from ..training.module import model_name

    return Detector(model_name(config), weights=weights, backend="auto", size=tuple(config.data.size))


def _score(detector, mods: Path, out: Path, name: str, workers: int, **training) -> _Scored:
    return _Scored(detector, _predict_and_score(detector, mods, out, name, workers), **training)


def _train_and_score(out: Path, mods: Path, config, run: Run, count: str, workers: int, say) -> _Scored:
    """Train one run on the time budget, then predict and score the test set with it."""
    import yaml

    from ..training.module import model_name
    from ..training.trainer import train

    t = config.trainer
    budget = f"{t.max_minutes:g} min" + (f" or {t.max_steps} steps" if t.max_steps > 0 else "")
    size = "x".join(map(str, config.data.size))
    say(f"[3/6] training {run.label} ({model_name(config)}, {RECIPE} recipe at {size}, {budget}, {count})")
    folder = out / "train" / run.key
    write_bytes_atomic(folder / "recipe.yaml", yaml.safe_dump(config.to_dict(), sort_keys=False).encode())
    started = time.perf_counter()
    result = train(config)
    seconds = time.perf_counter() - started
    detector = _detector(config, result.final_weights)
    say(f"[4/6] predicting and scoring {run.label} on the test set ({detector.backend})")
    return _score(detector, mods, out, run.key, workers, curves=read_curves(folder / "logs" / "metrics.csv"),
                  seconds=seconds, steps=result.steps)


def _record(settings: DemoSettings, config, rows: list, untrained: _Scored, trained: dict, gallery, samples,
            agreement: dict, timings: dict) -> dict:
    """Everything the report shows (demo.json); ``config``: the main run's training config."""
    import torch

    from ..training.module import model_name

    d = config.data
    return {
        "settings": {**asdict(settings), "samples": str(settings.samples), "recipe": RECIPE,
                     "model": model_name(config), "precision": config.trainer.precision,
                     "train_frames": d.train.frames, "train_size": list(d.size), "val_frames": d.val.frames,
                     "samples_per_epoch": d.samples_per_epoch, "batch_size": d.batch_size},
        "machine": {"platform": platform.platform(), "processor": platform.processor() or platform.machine(),
                    "cores": os.cpu_count(), "torch": torch.__version__},
        "main": MAIN.key,  # the run the gallery, the real frames and the agreement are of
        "rows": rows,
        "curves": {v: t.curves for v, t in trained.items()},
        "train_seconds": {v: t.seconds for v, t in trained.items()},
        "sequences": {"untrained": _per_sequence(untrained.scored),
                      **{v: _per_sequence(t.scored) for v, t in trained.items()}},
        "gallery": gallery,
        "samples": samples,
        "agreement": agreement,
        "timings": timings,
    }
