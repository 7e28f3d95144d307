"""``trainer.logger``: where a training run logs besides ``logs/metrics.csv`` (always written, the run's history).

- ``csv`` (the default): only ``logs/metrics.csv``;
- ``tensorboard``: also TensorBoard event files in ``<output>/tensorboard`` (``pip install 'wasr[tensorboard]'``);
- ``mlflow``: also an MLflow run of experiment ``wasr``, on the server of ``MLFLOW_TRACKING_URI`` or in the
  file store ``<output>/mlruns`` (``pip install 'wasr[mlflow]'``);
- ``wandb``: also a Weights & Biases run of project ``wasr``, its files in ``<output>/wandb``
  (``WANDB_MODE=offline`` keeps it on disk; ``pip install 'wasr[wandb]'``).

Each is Lightning's own logger; the package each needs is an optional extra of wasr, of the same name.
"""

from __future__ import annotations

import importlib.util
import os
from pathlib import Path

from ..errors import InputError

#: The choices of ``trainer.logger``, each with the package it needs (None: none beyond wasr's).
LOGGERS = {"csv": None, "tensorboard": "tensorboard", "mlflow": "mlflow", "wandb": "wandb"}


def check_logger(name: str) -> None:
    """Refuse a logger whose package is not installed, naming the extra that brings it."""
    package = LOGGERS[name]
    if package is not None and importlib.util.find_spec(package) is None:
        raise InputError(f"trainer.logger: {name} needs the {package} package, which is not installed; "
                         f"pip install 'wasr[{name}]'")


def chosen_logger(name: str, output: Path) -> list:
    """The Lightning logger of ``trainer.logger`` ``name`` for a run into ``output`` ([] for ``csv``)."""
    from lightning.pytorch import loggers

    check_logger(name)
    if name == "tensorboard":
        return [loggers.TensorBoardLogger(output, name="tensorboard", version="")]
    if name == "mlflow":
        uri = os.environ.get("MLFLOW_TRACKING_URI")
        return [loggers.MLFlowLogger(experiment_name="wasr", tracking_uri=uri,
                                     save_dir=None if uri else str(Path(output).resolve() / "mlruns"))]
    if name == "wandb":
        return [loggers.WandbLogger(project="wasr", save_dir=str(output))]
    return []
