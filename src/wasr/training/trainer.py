"""``wasr train``: a config in, checkpoints, logs and exported safetensors weights out."""

from __future__ import annotations

import logging
from dataclasses import dataclass
from datetime import timedelta
from pathlib import Path

import lightning as L
from lightning.fabric.utilities.exceptions import MisconfigurationException
from lightning.pytorch.accelerators import CPUAccelerator
from lightning.pytorch.callbacks import ModelCheckpoint

from ..data.datasets import DatasetError
from ..errors import InputError
from ..files import remove_stale_temporaries
from ..models import Preprocess, build_model, get_config, save_weights
from .augment import Augment
from .checkpointing import AtomicCheckpointIO, BestCheckpoint, StepCheckpoint, resume_point
from .config import TrainingConfig
from .data import TrainingSet, WaSRData, checked, open_dataset
from .history import MetricsHistory
from .loggers import chosen_logger
from .module import WaSRTraining, best_metric, model_name
from .noise import quiet_libraries
from .plan import Plan, plan
from .progress import StepProgress
from .sync_bn import synchronise_batch_norm

log = logging.getLogger(__name__)



@dataclass
class TrainResult:
    output: Path
    final_weights: Path | None
    best_weights: Path | None
    last_checkpoint: Path | None
    metrics: dict
    steps: int = 0  # optimizer steps taken, over all runs of a resumed training

    def lines(self) -> list[str]:
        """The weights written and the validation figures (``wasr train`` prints them)."""
        lines = [f"final weights   {self.final_weights}"] if self.final_weights else []
        if self.best_weights:
            lines.append(f"best weights    {self.best_weights} (by validation obstacle IoU)")
        shown = sorted((key, value) for key, value in self.metrics.items() if key.startswith("val/"))
        return lines + [f"{key:<18}{value:.4f}" for key, value in shown]


def _datasets(config: TrainingConfig, card):
    d = config.data
    preprocess = Preprocess(card, d.size)  # data.size null: the card's working size

    def opened(entry, what):
        dataset = open_dataset(entry.to_dict(), card.imu, card.class_names, card.context, preprocess.size)
        return checked(dataset, d.skip_bad, what)

    train = opened(d.train, "training")
    given = d.val and (d.val.format == "synthetic" or getattr(d.val, "root", None) or getattr(d.val, "image_dir", None))
    val = opened(d.val, "validation") if given else None
    augment = Augment.from_config(config.augment.to_dict())
    return (TrainingSet(train, preprocess, augment, config.seed),
            TrainingSet(val, preprocess, None, config.seed) if val is not None else None)


def _trainer(config: TrainingConfig, **extra) -> L.Trainer:
    """The Lightning trainer of ``config`` (``extra``: callbacks, loggers, ...); settings this
    machine cannot run (no GPU, an unknown strategy) are an :class:`InputError`."""
    t = config.trainer
    try:
        return L.Trainer(
            max_epochs=t.epochs, max_steps=t.max_steps,
            max_time=timedelta(minutes=t.max_minutes) if t.max_minutes else None, precision=t.precision,
            accelerator=t.accelerator, devices=t.devices, num_nodes=t.num_nodes, strategy=t.strategy,
            accumulate_grad_batches=t.accumulate_batches, use_distributed_sampler=False,
            log_every_n_steps=t.log_every_steps, check_val_every_n_epoch=t.val_every_epochs,
            num_sanity_val_steps=0, enable_model_summary=False, **extra)
    except (ValueError, TypeError, MisconfigurationException) as e:
        raise InputError(f"trainer (accelerator {t.accelerator}, devices {t.devices}, strategy "
                         f"{t.strategy}): {e}") from None


def training_plan(config: TrainingConfig) -> Plan:
    """What ``config`` would train on this machine (the training set is listed, not checked)."""
    card = get_config(model_name(config))
    with quiet_libraries():
        trainer = _trainer(config, logger=False, enable_checkpointing=False, enable_progress_bar=False)
    entry = config.data.train.to_dict()
    images = len(open_dataset(entry, card.imu, card.class_names, card.context, card.working_size(config.data.size)))
    if not images:
        raise DatasetError(f"data.train: the training set at {entry} holds no images")
    return plan(config, images, trainer.world_size)


def planned_config(config: TrainingConfig) -> str:
    """``wasr train --print-config``: ``config`` as YAML, then its :func:`training_plan` as ``#`` comments."""
    import yaml

    budget = training_plan(config)
    return "\n".join([yaml.safe_dump(config.to_dict(), sort_keys=False).rstrip(), "# plan",
                      *(f"# {line}" for line in budget.lines())])


def train(config: TrainingConfig, resume: bool = False, progress=None) -> TrainResult:
    """Train as ``config`` says; with ``resume`` continue from ``<output>/checkpoints/last.ckpt``.
    ``progress(steps done, steps planned or None)`` after each batch, in place of Lightning's bar."""
    output = Path(config.output).expanduser()  # relative to where the run starts
    checkpoints = output / "checkpoints"
    last = checkpoints / "last.ckpt"
    if resume and not last.is_file():
        raise FileNotFoundError(f"{last}: no checkpoint to resume from (train without --resume first)")
    if not resume and last.is_file():
        raise FileExistsError(f"{output}: holds an earlier run; give --resume to continue it, or another output")
    if output.is_dir():
        remove_stale_temporaries(output)  # left by a run killed while writing
    card = get_config(model_name(config))
    start = resume_point(checkpoints, config.to_dict(), best_metric(card)) if resume else None
    L.seed_everything(config.seed, workers=True, verbose=False)
    train_set, val_set = _datasets(config, card)
    t = config.trainer
    module = WaSRTraining(config)
    data = WaSRData(config, train_set, val_set, module.progress)

    # best.ckpt first, so that the epoch's last.ckpt knows it; one file per name: a redone epoch or
    # step rewrites its checkpoint, never adds NAME-v1.ckpt
    callbacks = [] if val_set is None else [BestCheckpoint(checkpoints, module.best_by, start.best_score if start else None)]
    callbacks.append(ModelCheckpoint(dirpath=checkpoints, filename="epoch{epoch:03d}", auto_insert_metric_name=False,
                                     save_top_k=-1, every_n_epochs=1, save_last=True, enable_version_counter=False))
    if t.checkpoint_every_steps:
        callbacks.append(StepCheckpoint(checkpoints, t.checkpoint_every_steps))
    loggers = [MetricsHistory(output / "logs", start.step if start else None), *chosen_logger(t.logger, output)]
    shown = [StepProgress(progress)] if progress is not None else []
    with quiet_libraries():
        trainer = _trainer(config, callbacks=list(callbacks) + shown, logger=loggers, plugins=[AtomicCheckpointIO()],
                           enable_progress_bar=t.progress and progress is None, default_root_dir=output)
        if t.sync_batchnorm and trainer.world_size > 1:
            module.model = synchronise_batch_norm(module.model, isinstance(trainer.accelerator, CPUAccelerator))
        trainer.fit(module, datamodule=data, ckpt_path=str(last) if resume else None)

    final = best = None
    if trainer.is_global_zero:
        trained_at = Preprocess(card, config.data.size).size
        final = save_weights(module.model, output / "final.safetensors", trained_at)
        best_path = next((c.best_model_path for c in callbacks if c.monitor and c.best_model_path), None)
        if best_path:
            best = save_weights(build_model(module.name, weights=best_path), output / "best.safetensors", trained_at)
    metrics = {k: float(v) for k, v in trainer.callback_metrics.items()}
    return TrainResult(output, final, best, last if last.is_file() else None, metrics, trainer.global_step)
