"""Training configuration: a recipe (shipped in ``wasr/recipes/`` or any YAML file) over the defaults of
:class:`TrainingConfig`, typed nested pydantic models.

``wasr train --config NAME_OR_FILE key=value ...`` overrides any setting by its dotted
name; the value is read as YAML (``optim.lr=1e-5``, ``trainer.devices=[0,1]``).  Every
setting is validated by its model (its type and range, strictly: ``1`` is no ``true``, ``2.5``
no integer) and every dataset entry by the model of its ``format``, so a typo or a bad value
never trains silently: it is an :class:`~wasr.errors.InputError` naming the setting and what
it must be (:class:`Must`, beside each field).

Relative paths (data roots, list files, checkpoints) in a YAML file resolve against that
file's folder; in a shipped recipe and in dotted overrides they resolve against the
working directory, as ``output`` always does.

Every shipped recipe states every setting (these defaults included), so none inherits a value
it does not show.  A config that names no recipe (no ``--config``, or a YAML file of one's own)
gets these defaults: the published PyTorch recipe's optimizer, schedule, loss and augmentation
(``wasr_pytorch``), and must say where the encoder starts (``model.backbone_weights``):
the published recipe starts ResNet-101 from COCO, which other encoders do not have, so no
start is assumed for it.
"""

from __future__ import annotations

import copy
from importlib import resources
from pathlib import Path
from typing import Annotated, Any, Literal, Optional, Union

from pydantic import AfterValidator, BaseModel, ConfigDict, Field, ValidationError

from ..errors import InputError

BACKBONE_SOURCES = ("imagenet", "coco")


class Must:
    """What a setting must be, as its error says it (``None``: its validator's own words)."""

    def __init__(self, text: str | None):
        self.text = text


def _devices(value):
    if value == "auto" or (isinstance(value, int) and (value >= 1 or value == -1)):
        return value
    if isinstance(value, list) and value and all(isinstance(v, int) and v >= 0 for v in value):
        return value
    raise ValueError


def _steps(value):
    if value >= 1 or value == -1:
        return value
    raise ValueError


def _ops(value):
    if value is not None:
        from .augment import Augment

        try:
            Augment(value)
        except (TypeError, ValueError, AttributeError) as e:
            raise ValueError(f"a list of augmentation steps ({e})") from None
    return value


Int0 = Annotated[int, Field(ge=0), Must("an integer >= 0")]
Int1 = Annotated[int, Field(ge=1), Must("an integer >= 1")]
Int1OrNull = Annotated[Optional[Annotated[int, Field(ge=1)]], Must("an integer >= 1 or null")]
NonNegative = Annotated[float, Field(ge=0), Must("a number >= 0")]
Fraction = Annotated[float, Field(ge=0, le=1), Must("a number >= 0 and <= 1")]
Text = Annotated[str, Field(min_length=1), Must("a non-empty string")]
TextOrNull = Annotated[Optional[Annotated[str, Field(min_length=1)]], Must("a non-empty string or null")]
Flag = Annotated[bool, Must("true or false")]
Size = Annotated[Optional[Annotated[list[Annotated[int, Field(gt=0)]], Field(min_length=2, max_length=2)]],
                 Must("[width, height]: two positive integers")]


def _choice(*options) -> Any:
    """A setting that is one of ``options`` (of their own type: 32 and "32" differ)."""
    return Annotated[Literal[options], Must("one of " + ", ".join(repr(o) for o in options))]


class _Group(BaseModel):
    model_config = ConfigDict(extra="forbid", strict=True, validate_assignment=True)

    def to_dict(self) -> dict:
        """The settings as plain YAML-able values (``--print-config``, the checkpoint's record)."""
        return self.model_dump()


class Model(_Group):
    name: Text = "wasr_resnet101_imu"
    # false: the paper's WaSR_NOIMU, the no-IMU variant of the same backbone
    imu: Annotated[Optional[bool], Must("one of None, True, False")] = None
    weights: TextOrNull = None  # a checkpoint to start from (fine-tuning)
    backbone_weights: TextOrNull = None  # "imagenet", "coco" (DeepLabV3's backbone), a local file, or null; a
    # config that names no recipe must give it (see the module notes)
    decoder_init: _choice("default", "xavier") = "default"  # "xavier": the paper's init outside the encoder
    backbone_grad_steps: Int1OrNull = None  # temporal models: the encoder learns from the frame and this many - 1
                                            # most recent context frames; null: the model's own (WaSR-T: 2)


class MastrEntry(_Group):
    format: Literal["mastr"] = "mastr"
    root: TextOrNull = None
    split: TextOrNull = "train"


class LarsEntry(_Group):
    format: Literal["lars"]
    root: TextOrNull = None


class FolderEntry(_Group):
    format: Literal["folder"]
    image_dir: TextOrNull = None
    mask_dir: TextOrNull = None
    imu_dir: TextOrNull = None
    mask_suffix: Text = "m"


class SyntheticEntry(_Group):
    """Scenes of ``wasr synth`` drawn as they are read: frame i of (seed, i) at ``size``, MaSTr1325-style."""

    format: Literal["synthetic"]
    frames: Int1 = 1000
    seed: Int0 = 0
    size: Size = None  # [width, height] the frames are drawn at; null: the working size (data.size)


ENTRIES = {"mastr": MastrEntry, "lars": LarsEntry, "folder": FolderEntry, "synthetic": SyntheticEntry}
#: The keys a ``data.train`` / ``data.val`` entry takes, per format.
DATA_FORMATS = {name: tuple(entry.model_fields) for name, entry in ENTRIES.items()}
_ENTRY_PATHS = ("root", "image_dir", "mask_dir", "imu_dir")
Entry = Optional[Annotated[Union[MastrEntry, LarsEntry, FolderEntry, SyntheticEntry], Field(discriminator="format")]]


class Data(_Group):
    train: Entry = MastrEntry(split="train")
    val: Entry = MastrEntry(split="val")
    size: Size = None  # [width, height]; null: the model card's working size
    batch_size: Int1 = 3
    val_batch_size: Int1 = 3
    workers: Int0 = 2
    skip_bad: Flag = False
    samples_per_epoch: Int1OrNull = None  # null: one pass over the training set; else drawn afresh each epoch


class Augmentation(_Group):
    recipe: Text = "pytorch"
    ops: Annotated[Any, AfterValidator(_ops), Must(None)] = None  # steps instead of the recipe


class Loss(_Group):
    separation_weight: NonNegative = 0.01
    gamma: NonNegative = 2.0
    normalization: _choice("all_pixels", "labelled_pixels") = "all_pixels"
    l2: NonNegative = 0.0


class Optim(_Group):
    lr: Annotated[float, Field(gt=0), Must("a number > 0")] = 1.0e-6
    decoder_lr_mult: NonNegative = 10.0
    bias_lr_mult: NonNegative = 20.0
    alpha: Fraction = 0.9
    momentum: Fraction = 0.9
    weight_decay: NonNegative = 1.0e-6
    poly_power: NonNegative = 0.9
    schedule: _choice("epoch", "step") = "epoch"


class Trainer(_Group):
    epochs: Int1 = 50
    max_steps: Annotated[int, AfterValidator(_steps), Must("an integer >= 1 or -1")] = -1
    max_minutes: Annotated[Optional[Annotated[float, Field(gt=0)]], Must("a number > 0 or null")] = None
    precision: _choice("32-true", "bf16-mixed", "16-mixed", "bf16-true", "16-true", "64-true",
                       "32", "16", "bf16", "64", 32, 16, 64) = "32-true"
    accelerator: _choice("auto", "cpu", "gpu", "cuda", "mps", "tpu") = "auto"
    devices: Annotated[Union[str, int, list], AfterValidator(_devices),
                       Must("auto, a count >= 1 (-1: all), or a list of device ids")] = "auto"
    num_nodes: Int1 = 1
    strategy: Text = "auto"
    sync_batchnorm: Flag = True
    accumulate_batches: Int1 = 1
    checkpoint_every_steps: Int0 = 0
    log_every_steps: Int1 = 10
    val_every_epochs: Int1 = 1
    progress: Flag = True
    channels_last: Flag = False
    checkpointing: Flag = False
    compile: Flag = False
    logger: _choice("csv", "tensorboard", "mlflow", "wandb") = "csv"  # see wasr.training.loggers


class TrainingConfig(_Group):
    """A whole training run's settings, in groups: ``config.optim.lr``, ``config.data.train.root``."""

    seed: Int0 = 0
    output: Text = "runs/wasr"
    model: Model = Model()
    data: Data = Data()
    augment: Augmentation = Augmentation()
    loss: Loss = Loss()
    optim: Optim = Optim()
    trainer: Trainer = Trainer()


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


# ---- merging: recipes and overrides onto the defaults, by the models' fields


def _entry(base: dict, update: dict, name: str) -> dict:
    """A dataset entry updated; a new ``format`` starts a fresh entry (its keys differ)."""
    if "format" in update and update["format"] != base.get("format"):
        base = {}
    entry = {**base, **update}
    kind = entry.get("format", "mastr")
    if kind not in DATA_FORMATS:
        raise InputError(f"{name}.format: {kind!r} is not a dataset format; choose {', '.join(DATA_FORMATS)}")
    for key in entry:
        if key not in DATA_FORMATS[kind]:
            raise InputError(f"unknown setting '{name}.{key}' for format {kind} "
                             f"(known: {', '.join(DATA_FORMATS[kind])})")
    return {"format": kind, **entry}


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


# ---- validation: the models' errors in the words of each setting's Must


def _setting(loc: tuple) -> tuple[list[str], Any]:
    """The names of the setting a pydantic error's ``loc`` points into (a list, outermost first), and its field."""
    group, names, field = TrainingConfig, [], None
    parts = list(loc)
    while parts and isinstance(parts[0], str) and group is not None:
        key = parts.pop(0)
        if key not in group.model_fields:
            break
        names.append(key)
        field = group.model_fields[key]
        if ".".join(names) in ("data.train", "data.val"):  # an entry: its loc goes on through its format
            if parts and parts[0] in ENTRIES:
                group = ENTRIES[parts.pop(0)]
                continue
            break
        annotation = field.annotation
        group = annotation if isinstance(annotation, type) and issubclass(annotation, _Group) else None
    return names, field


def _value(settings: dict, names: list[str]):
    for name in names:
        settings = settings[name]
    return settings


def _problem(error: ValidationError, settings: dict) -> InputError:
    """The first error as ``name: must be WHAT, got VALUE``."""
    first = error.errors()[0]
    names, field = _setting(first["loc"])
    must = next((m for m in field.metadata if isinstance(m, Must)), None) if field is not None else None
    text = must.text if must is not None and must.text is not None else str(first.get("ctx", {}).get(
        "error", first["msg"]))
    return InputError(f"{'.'.join(names)}: must be {text}, got {_value(settings, names)!r}")


def _check(config: TrainingConfig) -> None:
    """What no field's type says: the recipe exists, a training set is given, the model takes these settings."""
    from .augment import RECIPES
    from .loggers import check_logger

    if config.augment.recipe not in RECIPES:
        raise InputError(f"augment.recipe: {config.augment.recipe!r} is not a recipe; choose {', '.join(RECIPES)}")
    check_logger(config.trainer.logger)
    if config.data.train is None:
        raise InputError("data.train: give the training set (format and root)")
    from ..models import get_config
    from ..models.encoders import pretrained_weights

    model = config.model
    try:
        card = get_config(model.name)
    except ValueError as e:
        raise InputError(f"model.name: {e}") from None
    steps = model.backbone_grad_steps
    if steps is not None and not card.stateful:
        raise InputError(f"model.backbone_grad_steps: {model.name} takes no context frames (only a temporal "
                         "model such as WaSR-T has it); set it to null")
    if steps is not None and steps > card.context + 1:
        raise InputError(f"model.backbone_grad_steps: {steps} is more than {model.name}'s frame and its "
                         f"{card.context} context frames ({card.context + 1})")
    if model.backbone_weights in BACKBONE_SOURCES:
        pretrained_weights(card.encoder, model.backbone_weights, model.name)


def validated(settings: dict) -> TrainingConfig:
    """``settings`` (nested plain values, e.g. :meth:`TrainingConfig.to_dict`) as a checked config."""
    try:
        config = TrainingConfig.model_validate(settings)
    except ValidationError as e:
        raise _problem(e, settings) from None
    _check(config)
    return config


def load_config(source=None, overrides: list[str] = ()) -> TrainingConfig:
    """Defaults, then a recipe (a shipped recipe's name or a YAML file), then dotted overrides.

    Relative paths in a YAML file resolve against its folder; those of shipped recipes and
    overrides against the working directory.  Raises :class:`InputError` naming the setting.
    """
    import yaml

    settings = TrainingConfig().to_dict()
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
            _merge(settings, loaded)
        except InputError as e:
            raise InputError(f"{where}: {e}") from None
    stated = source is not None and (shipped is not None or "backbone_weights" in (loaded.get("model") or {}))
    for text in overrides:
        update = parse_override(text)
        stated = stated or "backbone_weights" in (update.get("model") or {})
        _merge(settings, update)
    if not stated:
        raise InputError("model.backbone_weights: a config that names no recipe must say where the encoder starts "
                         "(imagenet, coco, a weights file, or null for random weights); or train from a recipe "
                         "(--config wasr_pytorch is the published one)")
    return validated(settings)
