"""The LightningModule: any registered model, the WaSR losses, the published optimizer groups and poly decay."""

from __future__ import annotations

import lightning as L
import torch

from torch import nn

from ..errors import InputError
from ..models import build_model, get_config
from ..models.memory_format import channels_last
from . import lean
from .config import Trainer, TrainingConfig
from .losses import CONVOLUTIONS, conv_weights, l2_penalty, wasr_loss
from .plan import PolyDecay, group_rates


def model_name(config: TrainingConfig) -> str:
    """The registered model to train: ``model.imu`` picks the variant with or without IMU input
    that the card pairs with ``model.name`` (``false``: WaSR_NOIMU)."""
    name = config.model.name
    imu = config.model.imu
    card = get_config(name)
    if imu is None or imu == card.imu:
        return name
    if card.pair is None:
        raise InputError(f"model.imu: {name} has no variant {'with' if imu else 'without'} IMU input")
    return card.pair


def best_metric(card) -> str:
    """What best.ckpt is chosen by: the validation IoU of the card's first class counted as obstacle."""
    return f"val/iou_{card.class_names[card.ids_counted_as('obstacle')[0]]}"


def parameter_groups(model: torch.nn.Module, lr: float, decoder_mult: float, bias_mult: float) -> list[dict]:
    """The encoder (``model.backbone``, every registered model has one) at ``lr``; the other
    weights (BN gamma too) at ``decoder_mult`` x; the rest, their biases and BN beta (and
    eWaSR's layer scales), at ``bias_mult`` x (the published PyTorch recipes: WaSR's and
    eWaSR's ``configure_optimizers`` put what is not a weight with the biases)."""
    encoder = {id(p) for p in model.backbone.parameters()}
    members: dict[str, list] = {"backbone": [], "decoder_weights": [], "decoder_biases": []}
    for name, p in model.named_parameters():
        if not p.requires_grad:
            continue
        if id(p) in encoder:
            members["backbone"].append(p)
        elif name.endswith(".weight"):
            members["decoder_weights"].append(p)
        else:
            members["decoder_biases"].append(p)
    rates = group_rates(lr, decoder_mult, bias_mult)
    return [{"params": members[name], "lr": rate, "name": name} for name, rate in rates.items()]


def xavier_init(model: torch.nn.Module) -> None:
    """The paper's start of the new layers: every convolution and linear layer outside
    ``model.backbone`` gets Xavier-uniform weights (TF's ``xavier_initializer``) and zero biases."""
    encoder = set(model.backbone.modules())
    for module in model.modules():
        if module not in encoder and isinstance(module, (*CONVOLUTIONS, nn.Linear)):
            nn.init.xavier_uniform_(module.weight)
            if module.bias is not None:
                nn.init.zeros_(module.bias)


class WaSRTraining(L.LightningModule):
    def __init__(self, config: TrainingConfig):
        super().__init__()
        self.config = config
        self.save_hyperparameters({"config": config.to_dict()})  # plain values: a checkpoint loads without pickle
        self.name = model_name(config)
        m = config.model
        backbone = m.backbone_weights if not m.weights else None
        self.model = build_model(self.name, weights=m.weights, backbone_weights=backbone,
                                 backbone_grad_steps=m.backbone_grad_steps)  # a temporal model's (config checked)
        if m.decoder_init == "xavier" and not m.weights:
            xavier_init(self.model)
        self._lean(config.trainer)
        if config.loss.separation_weight and not self.model.config.aux:
            raise InputError(f"{self.name} hands on no encoder features for the separation loss: "
                             "set loss.separation_weight: 0")
        self.progress = {"batches": 0}  # shared with the ResumableLoader
        self.classes = self.model.config.class_names
        self.best_by = best_metric(self.model.config)
        self._confusion = torch.zeros(len(self.classes), len(self.classes), dtype=torch.long)

    def _lean(self, t: Trainer) -> None:
        """The ``trainer.channels_last``, ``trainer.checkpointing`` and ``trainer.compile`` options."""
        if t.channels_last:
            channels_last(self.model)
        if t.checkpointing:
            if not lean.checkpoint_model(self.model):
                raise InputError(f"trainer.checkpointing: {self.name}'s encoder is no ResNet (with residual stages "
                                 "layer1 ... layer4) to checkpoint; set it to false")
            lean.map_large_allocations()
        if t.compile:
            self.model.compile()

    def forward(self, image, imu=None, state=None):
        return self.model(image, imu, state)

    def _loss(self, batch):
        image = batch["image"]
        if self.config.trainer.channels_last:
            image = lean.channels_last_input(image)
        out = self(image, batch.get("imu"), batch.get("context"))  # what the card names: training.data
        loss = self.config.loss
        parts = wasr_loss(out, batch["labels"], self.model.config, loss.separation_weight, loss.gamma,
                          loss.normalization)
        if loss.l2:
            parts["loss"] = parts["loss"] + l2_penalty(conv_weights(self.model), loss.l2)
        return out, parts

    def on_train_batch_start(self, batch, batch_idx):
        self.progress["batches"] = batch_idx + 1

    def training_step(self, batch, batch_idx):
        _, parts = self._loss(batch)
        size = batch["image"].shape[0]
        self.log("train/loss", parts["loss"], prog_bar=True, batch_size=size)
        self.log("train/focal", parts["focal"], batch_size=size)
        self.log("train/separation", parts["separation"], batch_size=size)
        for group in self.trainer.optimizers[0].param_groups:  # the rates this step applies
            self.log(f"lr/{group['name']}", group["lr"], batch_size=size)
        return parts["loss"]

    def on_validation_epoch_start(self):
        self._confusion = torch.zeros(len(self.classes), len(self.classes), dtype=torch.long, device=self.device)

    def validation_step(self, batch, batch_idx):
        out, parts = self._loss(batch)
        self.log("val/loss", parts["loss"], batch_size=batch["image"].shape[0], sync_dist=True)
        logits = torch.nn.functional.interpolate(out["logits"].float(), size=batch["labels"].shape[-2:],
                                                 mode="bilinear", align_corners=False)
        predicted = logits.argmax(1)
        labels, k = batch["labels"], len(self.classes)
        valid = labels < k
        pairs = labels[valid] * k + predicted[valid]
        self._confusion += torch.bincount(pairs, minlength=k * k).reshape(k, k)

    def on_validation_epoch_end(self):
        confusion = self.trainer.strategy.reduce(self._confusion.float(), reduce_op="sum")
        true_positive = confusion.diag()
        union = confusion.sum(0) + confusion.sum(1) - true_positive
        iou = true_positive / union.clamp(min=1)
        for name, value in zip(self.classes, iou):
            self.log(f"val/iou_{name}", value, sync_dist=False)
        self.log("val/miou", iou.mean(), prog_bar=True)

    def configure_optimizers(self):
        """RMSprop over :func:`parameter_groups`, poly decay per epoch or per optimizer step.

        The per-step total is Lightning's ``estimated_stepping_batches``: the batches of
        this process (the world size and ``data.samples_per_epoch`` included) over gradient
        accumulation, times the epochs, bounded by ``trainer.max_steps``; it is read in
        :meth:`on_train_start`.
        """
        o = self.config.optim
        groups = parameter_groups(self.model, o.lr, o.decoder_lr_mult, o.bias_lr_mult)
        optimizer = torch.optim.RMSprop(groups, lr=o.lr, alpha=o.alpha, momentum=o.momentum,
                                        weight_decay=o.weight_decay)
        per_step = o.schedule == "step"
        self._decay = PolyDecay(o.poly_power, None if per_step else self.config.trainer.epochs)
        schedule = torch.optim.lr_scheduler.LambdaLR(optimizer, self._decay)
        return {"optimizer": optimizer,
                "lr_scheduler": {"scheduler": schedule, "interval": "step" if per_step else "epoch"}}

    def on_train_start(self):
        if self.config.optim.schedule == "step":
            self._decay.total = int(self.trainer.estimated_stepping_batches)
