"""What a training config plans: samples per epoch, optimizer steps, each group's rate at the first and last step.

:func:`plan` predicts the count Lightning's ``estimated_stepping_batches`` gives the
schedule once training starts (tested to agree): per process ceil(samples / world) draws,
in batches (the last partial one dropped when there is more than one), over gradient
accumulation, times the epochs, bounded by ``trainer.max_steps``.
"""

from __future__ import annotations

import math
from dataclasses import dataclass


def poly(progress: int, total: int, power: float) -> float:
    """The poly decay factor (1 - progress / total) ** power at step or epoch ``progress``."""
    return max(0.0, 1 - progress / max(total, 1)) ** power


class PolyDecay:
    """The LR factor of a LambdaLR: :func:`poly` over ``total`` steps or epochs.

    A per-step ``total`` is the trainer's count, known once it has set up this process's
    data; :class:`~wasr.training.module.WaSRTraining` sets it when training starts (asking
    earlier would load the data before a resume restores its position).  The factor of
    step 0 is 1 whatever the total.
    """

    def __init__(self, power: float, total: int | None = None):
        self.power, self.total = power, total

    def __call__(self, progress: int) -> float:
        if progress == 0:
            return 1.0
        if self.total is None:
            raise RuntimeError("PolyDecay: the total is set when training starts")
        return poly(progress, self.total, self.power)


@dataclass
class Plan:
    training_images: int
    samples_per_epoch: int
    world_size: int
    batch_size: int  # per process
    accumulate: int
    batches_per_epoch: int  # per process
    steps_per_epoch: int  # optimizer steps
    epochs: int
    steps: int  # optimizer steps in all
    schedule: str  # "step" or "epoch"
    rates: dict[str, tuple[float, float]]  # group -> (rate at the first step, rate at the last step)

    def lines(self) -> list[str]:
        """The plan as text, one fact a line."""
        per_process = -(-self.samples_per_epoch // self.world_size)
        out = [
            f"training images     {self.training_images:,}",
            f"samples per epoch   {self.samples_per_epoch:,}"
            + (" (one pass)" if self.samples_per_epoch == self.training_images else " (drawn afresh each epoch)"),
            f"processes           {self.world_size} ({per_process:,} samples each per epoch)",
            f"batch               {self.batch_size} per process"
            + (f", gradients accumulated over {self.accumulate}" if self.accumulate > 1 else ""),
            f"optimizer steps     {self.steps_per_epoch:,} per epoch x {self.epochs} epochs"
            + (f", bounded by trainer.max_steps to {self.steps:,}" if self.steps < self.steps_per_epoch * self.epochs
               else f" = {self.steps:,}"),
            f"schedule            poly decay per {self.schedule}",
            "learning rate       first step     last step",
        ]
        out += [f"  {name:<18}{first:<15.4g}{last:.4g}" for name, (first, last) in self.rates.items()]
        return out


def group_rates(lr: float, decoder_mult: float, bias_mult: float) -> dict[str, float]:
    """The base rate of each optimizer group, by name."""
    return {"backbone": lr, "decoder_weights": lr * decoder_mult, "decoder_biases": lr * bias_mult}


def plan(config: dict, training_images: int, world_size: int) -> Plan:
    """The budget ``config`` trains on ``training_images`` items with ``world_size`` processes."""
    d, t, o = config.data, config.trainer, config.optim
    samples = d.samples_per_epoch or training_images
    per_process = -(-samples // world_size)
    batch = d.batch_size
    batches = per_process // batch if per_process > batch else 1  # the loader drops a last partial batch
    steps_per_epoch = math.ceil(batches / t.accumulate_batches)
    steps = steps_per_epoch * t.epochs
    if t.max_steps > 0:
        steps = min(steps, t.max_steps)
    power = o.poly_power
    if o.schedule == "step":
        first, last = poly(0, steps, power), poly(steps - 1, steps, power)
    else:
        last_epoch = -(-steps // steps_per_epoch) - 1
        first, last = poly(0, t.epochs, power), poly(last_epoch, t.epochs, power)
    rates = {name: (rate * first, rate * last)
             for name, rate in group_rates(o.lr, o.decoder_lr_mult, o.bias_lr_mult).items()}
    return Plan(training_images, samples, world_size, batch, t.accumulate_batches, batches, steps_per_epoch,
                t.epochs, steps, o.schedule, rates)
