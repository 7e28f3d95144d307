"""Training configuration: a recipe (shipped in ``wasr/recipes/`` or any YAML file) over these defaults.

``wasr train --config NAME_OR_FILE key=value ...`` overrides any setting by its dotted
name; the value is read as YAML (``optim.lr=1e-5``, ``trainer.devices=[0,1]``).  Every
setting is checked against :data:`CHECKS` (its type and range) and every dataset entry
against the keys of its format, so a typo or a bad value never trains silently: it is an
:class:`~wasr.errors.InputError` naming the setting.

Relative paths (data roots, list files, checkpoints) in a YAML file resolve against that
file's folder; in a shipped recipe and in dotted overrides they resolve against the
working directory, as ``output`` always does.
"""

from __future__ import annotations

import copy
import numbers
from importlib import resources
from pathlib import Path

from ..errors import InputError

DEFAULTS: dict = {
    "seed": 0,
    "output": "runs/wasr",
    "model": {
        "name": "wasr_resnet101_imu",
        "imu": None,  # false: the paper's WaSR_NOIMU, the no-IMU variant of the same backbone
        "weights": None,  # a checkpoint to start from (fine-tuning)
        "backbone_weights": "imagenet",  # "imagenet", "coco" (DeepLabV3's backbone), a local file, or null
        "decoder_init": "default",  # "xavier": the paper's Xavier init of every layer outside the encoder
        "backbone_grad_steps": None,  # temporal models: the encoder learns from the frame and this many - 1
                                      # most recent context frames; null: the model's own (WaSR-T: 2)
    },
    "data": {
        "train": {"format": "mastr", "root": None, "split": "train"},
        "val": {"format": "mastr", "root": None, "split": "val"},
        "size": None,  # [width, height]; null: the model card's working size
        "batch_size": 3,
        "val_batch_size": 3,
        "workers": 2,
        "skip_bad": False,
        "samples_per_epoch": None,  # null: one pass over the training set; else drawn afresh each epoch
    },
    "augment": {"recipe": "pytorch", "ops": None},
    "loss": {"separation_weight": 0.01, "gamma": 2.0, "normalization": "all_pixels", "l2": 0.0},
    "optim": {"lr": 1.0e-6, "decoder_lr_mult": 10.0, "bias_lr_mult": 20.0, "alpha": 0.9, "momentum": 0.9,
              "weight_decay": 1.0e-6, "poly_power": 0.9, "schedule": "epoch"},
    "trainer": {"epochs": 50, "max_steps": -1, "max_minutes": None, "precision": "32-true", "accelerator": "auto",
                "devices": "auto", "num_nodes": 1, "strategy": "auto", "sync_batchnorm": True,
                "accumulate_batches": 1, "checkpoint_every_steps": 0, "log_every_steps": 10,
                "val_every_epochs": 1, "progress": True, "channels_last": False, "checkpointing": False,
                "compile": False, "logger": "csv"},
}

#: The keys a ``data.train`` / ``data.val`` entry takes, per format.
DATA_FORMATS = {
    "mastr": ("format", "root", "split"),
    "lars": ("format", "root"),
    "folder": ("format", "image_dir", "mask_dir", "imu_dir", "mask_suffix"),
}
_ENTRY_PATHS = ("root", "image_dir", "mask_dir", "imu_dir")
BACKBONE_SOURCES = ("imagenet", "coco")


# ---- checks: each returns None when the value is good, else what the setting must be


def _is_int(value) -> bool:
    return isinstance(value, numbers.Integral) and not isinstance(value, bool)


def _is_number(value) -> bool:
    return isinstance(value, numbers.Real) and not isinstance(value, bool)


def _integer(low: int | None = None, also: tuple = ()):
    def check(value):
        if value in also and (value is None or _is_int(value)):
            return None
        if not _is_int(value) or (low is not None and value < low):
            extra = "".join(f" or {'null' if a is None else a}" for a in also)
            return f"an integer{f' >= {low}' if low is not None else ''}{extra}"
    return check


def _number(low: float | None = None, high: float | None = None, above: float | None = None,
            optional: bool = False):
    def check(value):
        if value is None and optional:
            return None
        bad = (not _is_number(value) or (low is not None and value < low) or (high is not None and value > high)
               or (above is not None and value <= above))
        if bad:
            bounds = [f">= {low}" if low is not None else "", f"> {above}" if above is not None else "",
                      f"<= {high}" if high is not None else ""]
            return "a number " + " and ".join(b for b in bounds if b) + (" or null" if optional else "")
    return check


def _choice(*options):
    def check(value):
        if not any(value == o and type(value) is type(o) for o in options):
            return "one of " + ", ".join(repr(o) for o in options)
    return check


def _boolean(value):
    return None if isinstance(value, bool) else "true or false"


def _text(optional: bool = False):
    def check(value):
        if not (isinstance(value, str) and value) and not (optional and value is None):
            return "a non-empty string" + (" or null" if optional else "")
    return check


def _size(value):
    if value is None:
        return None
    if not (isinstance(value, (list, tuple)) and len(value) == 2 and all(_is_int(v) and v > 0 for v in value)):
        return "[width, height]: two positive integers"


def _devices(value):
    if value == "auto" or (_is_int(value) and (value >= 1 or value == -1)):
        return None
    if isinstance(value, (list, tuple)) and value and all(_is_int(v) and v >= 0 for v in value):
        return None
    return "auto, a count >= 1 (-1: all), or a list of device ids"


def _ops(value):
    if value is None:
        return None
    from .augment import Augment

    try:
        Augment(value)
    except (TypeError, ValueError, AttributeError) as e:
        return f"a list of augmentation steps ({e})"


CHECKS = {
    "seed": _integer(0),
    "output": _text(),
    "model.name": _text(),
    "model.imu": _choice(None, True, False),
    "model.weights": _text(optional=True),
    "model.backbone_weights": _text(optional=True),
    "model.decoder_init": _choice("default", "xavier"),
    "model.backbone_grad_steps": _integer(1, also=(None,)),
    "data.size": _size,
    "data.batch_size": _integer(1),
    "data.val_batch_size": _integer(1),
    "data.workers": _integer(0),
    "data.skip_bad": _boolean,
    "data.samples_per_epoch": _integer(1, also=(None,)),
    "augment.recipe": _text(),
    "augment.ops": _ops,
    "loss.separation_weight": _number(low=0),
    "loss.gamma": _number(low=0),
    "loss.normalization": _choice("all_pixels", "labelled_pixels"),
    "loss.l2": _number(low=0),
    "optim.lr": _number(above=0),
    "optim.decoder_lr_mult": _number(low=0),
    "optim.bias_lr_mult": _number(low=0),
    "optim.alpha": _number(low=0, high=1),
    "optim.momentum": _number(low=0, high=1),
    "optim.weight_decay": _number(low=0),
    "optim.poly_power": _number(low=0),
    "optim.schedule": _choice("epoch", "step"),
    "trainer.epochs": _integer(1),
    "trainer.max_steps": _integer(1, also=(-1,)),
    "trainer.max_minutes": _number(above=0, optional=True),
    "trainer.precision": _choice("32-true", "bf16-mixed", "16-mixed", "bf16-true", "16-true", "64-true",
                                 "32", "16", "bf16", "64", 32, 16, 64),
    "trainer.accelerator": _choice("auto", "cpu", "gpu", "cuda", "mps", "tpu"),
    "trainer.devices": _devices,
    "trainer.num_nodes": _integer(1),
    "trainer.strategy": _text(),
    "trainer.sync_batchnorm": _boolean,
    "trainer.accumulate_batches": _integer(1),
    "trainer.checkpoint_every_steps": _integer(0),
    "trainer.log_every_steps": _integer(1),
    "trainer.val_every_epochs": _integer(1),
    "trainer.progress": _boolean,
    "trainer.channels_last": _boolean,
    "trainer.checkpointing": _boolean,
    "trainer.compile": _boolean,
    "trainer.logger": _choice("csv", "tensorboard", "mlflow", "wandb"),
}

_ENTRY_CHECKS = {"root": _text(optional=True), "split": _text(optional=True), "image_dir": _text(optional=True),
                 "mask_dir": _text(optional=True), "imu_dir": _text(optional=True), "mask_suffix": _text()}


# ---- recipes shipped in the package


def recipe_names() -> list[str]:
    """The recipes shipped in ``wasr/recipes/``: ``wasr train --config NAME``."""
    folder = resources.files("wasr") / "recipes"
    return sorted(p.name.removesuffix(".yaml") for p in folder.iterdir() if p.name.endswith(".yaml"))


def _recipe(name: str):
    """The shipped recipe called ``name`` (``wasr_paper`` or ``wasr_paper.yaml``), or None."""
    if "/" in name or "\\" in name:
        return None
    path = resources.files("wasr") / "recipes" / (name if name.endswith(".yaml") else f"{name}.yaml")
    return path if path.is_file() else None


# ---- merging


def _entry(base: dict, update: dict, name: str) -> dict:
    """A dataset entry updated; a new ``format`` starts a fresh entry (its keys differ)."""
    if "format" in update and update["format"] != base.get("format"):
        base = {}
    entry = {**base, **update}
    kind = entry.get("format", "mastr")
    if kind not in DATA_FORMATS:
        raise InputError(f"{name}.format: {kind!r} is not a dataset format; choose {', '.join(DATA_FORMATS)}")
    for key, value in entry.items():
        if key not in DATA_FORMATS[kind]:
            raise InputError(f"unknown setting '{name}.{key}' for format {kind} "
                             f"(known: {', '.join(DATA_FORMATS[kind])})")
        problem = _ENTRY_CHECKS[key](value) if key != "format" else None
        if problem:
            raise InputError(f"{name}.{key}: must be {problem}, got {value!r}")
    return entry


def _merge(base: dict, update: dict, path: str = "") -> dict:
    for key, value in update.items():
        name = f"{path}{key}"
        if key not in base:
            known = ", ".join(f"{path}{k}" for k in base)
            raise InputError(f"unknown setting {name!r} (known here: {known})")
        if name in ("data.train", "data.val"):
            if value is not None and not isinstance(value, dict):
                raise InputError(f"{name}: must be a dataset entry {{format: ..., root: ...}} or null, got {value!r}")
            base[key] = None if value is None else _entry(base[key] or {}, value, name)
        elif isinstance(base[key], dict):
            if not isinstance(value, dict):
                raise InputError(f"{name}: is a group of settings ({', '.join(base[key])}), got {value!r}")
            _merge(base[key], value, f"{name}.")
        else:
            base[key] = value
    return base


def _absolute(update: dict, folder: Path) -> dict:
    """The relative paths of a YAML file's settings joined onto the file's folder."""
    def join(value):
        if not isinstance(value, str) or not value:
            return value
        path = Path(value).expanduser()
        return value if path.is_absolute() else str(folder / path)

    update = copy.deepcopy(update)
    model = update.get("model")
    if isinstance(model, dict):
        if "weights" in model:
            model["weights"] = join(model["weights"])
        if model.get("backbone_weights") not in BACKBONE_SOURCES and "backbone_weights" in model:
            model["backbone_weights"] = join(model["backbone_weights"])
    data = update.get("data")
    for split in ("train", "val"):
        entry = data.get(split) if isinstance(data, dict) else None
        if isinstance(entry, dict):
            for key in _ENTRY_PATHS:
                if key in entry:
                    entry[key] = join(entry[key])
            if str(entry.get("split", "")).endswith(".txt"):
                entry["split"] = join(entry["split"])
    return update


def parse_override(text: str) -> dict:
    """'optim.lr=1e-5' -> {'optim': {'lr': 1e-05}}."""
    import yaml

    if "=" not in text:
        raise InputError(f"override {text!r}: write it as dotted.name=value, e.g. trainer.epochs=5")
    key, value = text.split("=", 1)
    try:
        parsed = yaml.safe_load(value) if value.strip() else None
    except yaml.YAMLError as e:
        raise InputError(f"override {text!r}: the value is not valid YAML ({e})") from None
    if isinstance(parsed, str):
        try:
            parsed = float(parsed)  # YAML 1.1 reads 1e-4 as text
        except ValueError:
            pass
    out: dict = {}
    node = out
    parts = key.strip().split(".")
    for part in parts[:-1]:
        node = node.setdefault(part, {})
    node[parts[-1]] = parsed
    return out


def _check(config: dict) -> None:
    for name, check in CHECKS.items():
        group, _, key = name.rpartition(".")
        value = config[group][key] if group else config[key]
        problem = check(value)
        if problem:
            raise InputError(f"{name}: must be {problem}, got {value!r}")
    from .augment import RECIPES

    if config["augment"]["recipe"] not in RECIPES:
        raise InputError(f"augment.recipe: {config['augment']['recipe']!r} is not a recipe; "
                         f"choose {', '.join(RECIPES)}")
    from .loggers import check_logger

    check_logger(config["trainer"]["logger"])
    if config["data"]["train"] is None:
        raise InputError("data.train: give the training set (format and root)")
    from ..models import get_config
    from ..models.encoders import pretrained_weights

    model = config["model"]
    try:
        card = get_config(model["name"])
    except ValueError as e:
        raise InputError(f"model.name: {e}") from None
    encoder, steps = card.encoder, model["backbone_grad_steps"]
    if steps is not None and not card.stateful:
        raise InputError(f"model.backbone_grad_steps: {model['name']} takes no context frames (only a temporal "
                         "model such as WaSR-T has it); set it to null")
    if steps is not None and steps > card.context + 1:
        raise InputError(f"model.backbone_grad_steps: {steps} is more than {model['name']}'s frame and its "
                         f"{card.context} context frames ({card.context + 1})")
    if model["backbone_weights"] in BACKBONE_SOURCES:
        pretrained_weights(encoder, model["backbone_weights"], model["name"])


def load_config(source=None, overrides: list[str] = ()) -> dict:
    """Defaults, then a recipe (a shipped recipe's name or a YAML file), then dotted overrides.

    Relative paths in a YAML file resolve against its folder; those of shipped recipes and
    overrides against the working directory.  Raises :class:`InputError` naming the setting.
    """
    import yaml

    config = copy.deepcopy(DEFAULTS)
    if source is not None:
        path = Path(source).expanduser()
        shipped = None if path.is_file() else _recipe(str(source))
        if shipped is None and not path.is_file():
            raise FileNotFoundError(f"{source}: no such training config file, nor a recipe of wasr "
                                    f"(recipes: {', '.join(recipe_names())})")
        text = shipped.read_text() if shipped is not None else path.read_text()
        where = f"recipe {shipped.name}" if shipped is not None else str(path)
        try:
            loaded = yaml.safe_load(text) or {}
        except yaml.YAMLError as e:
            raise InputError(f"{where}: not valid YAML ({e})") from None
        if not isinstance(loaded, dict):
            raise InputError(f"{where}: a training config is a mapping of settings, got {type(loaded).__name__}")
        if shipped is None:
            loaded = _absolute(loaded, path.resolve().parent)
        try:
            _merge(config, loaded)
        except InputError as e:
            raise InputError(f"{where}: {e}") from None
    for text in overrides:
        _merge(config, parse_override(text))
    _check(config)
    return config
