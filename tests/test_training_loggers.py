"""``trainer.logger`` (csv by default; tensorboard, mlflow, wandb each an extra, named when missing) and what
other libraries say during training, logged at debug (wasr.training.noise)."""

import logging
import sys
import warnings

import pytest
from typer.testing import CliRunner

import wasr.training.noise as noise
from wasr.cli import app
from wasr.errors import InputError
from wasr.training.config import load_config
from wasr.training.loggers import LOGGERS, check_logger, chosen_logger


def test_the_default_logger_is_the_csv_history_alone(tmp_path):
    config = load_config("cpu_smoke")
    assert config.trainer.logger == "csv" and chosen_logger("csv", tmp_path) == []
    assert sorted(LOGGERS) == ["csv", "mlflow", "tensorboard", "wandb"]


@pytest.mark.parametrize("name", ["tensorboard", "mlflow", "wandb"])
def test_a_logger_whose_package_is_missing_names_its_extra(name, monkeypatch, tmp_path):
    monkeypatch.setitem(sys.modules, name, None)  # as if not installed
    message = f"trainer.logger: {name} needs the {name} package, which is not installed; pip install 'wasr[{name}]'"
    with pytest.raises(InputError) as refused:
        load_config("cpu_smoke", [f"trainer.logger={name}"])
    assert str(refused.value) == message
    with pytest.raises(InputError, match=r"pip install 'wasr\[" + name):
        check_logger(name)
    result = CliRunner().invoke(app, ["train", "--config", "cpu_smoke", f"trainer.logger={name}",
                                      f"output={tmp_path / 'run'}"])
    assert result.exit_code == 2 and f"error: {message}" in " ".join(result.output.split())
    assert not (tmp_path / "run").exists()


def test_an_unknown_logger_is_refused_with_the_choices():
    with pytest.raises(InputError, match="trainer.logger: must be one of 'csv', 'tensorboard', 'mlflow', 'wandb', "
                                         "got 'neptune'"):
        load_config("cpu_smoke", ["trainer.logger=neptune"])


class Kept(logging.Handler):
    def __init__(self):
        super().__init__(logging.DEBUG)
        self.records = []

    def emit(self, record):
        self.records.append(record)


def test_lightning_tips_and_other_libraries_warnings_are_logged_at_debug():
    from lightning.pytorch.utilities.rank_zero import rank_zero_info
    from lightning_utilities.core import rank_zero

    ours, theirs = Kept(), Kept()
    level = noise.log.level
    noise.log.setLevel(logging.DEBUG)
    noise.log.addHandler(ours)
    rank_zero.log.addHandler(theirs)
    try:
        with pytest.warns(UserWarning, match="wasr's own"):
            with noise.quiet_libraries():
                rank_zero_info("💡 Tip: For seamless cloud uploads and versioning, try installing something")
                rank_zero_info("GPU available: False, used: False")
                warnings.warn_explicit("`isinstance(treespec, LeafSpec)` is deprecated", DeprecationWarning,
                                       "/venv/site-packages/lightning/pytorch/utilities/_pytree.py", 21)
                warnings.warn_explicit("wasr's own", UserWarning, str(noise.__file__), 1)
        rank_zero_info("💡 after the block")  # the filter is gone once the block ends
    finally:
        noise.log.setLevel(level)
        noise.log.removeHandler(ours)
        rank_zero.log.removeHandler(theirs)
    debug = [r.getMessage() for r in ours.records if r.levelno == logging.DEBUG]
    assert debug == ["lightning: 💡 Tip: For seamless cloud uploads and versioning, try installing something",
                     "DeprecationWarning from /venv/site-packages/lightning/pytorch/utilities/_pytree.py:21: "
                     "`isinstance(treespec, LeafSpec)` is deprecated"]
    assert [r.getMessage() for r in theirs.records] == ["GPU available: False, used: False", "💡 after the block"]
