"""Lightning checkpoints that survive kills and resumes, and are never unpickled as code.

- :class:`AtomicCheckpointIO` writes each checkpoint under a temporary name and renames it,
  and loads with ``weights_only=True`` whatever its caller asks: Lightning 2.5 passes
  ``weights_only=False``, PyTorch before 2.6 defaults to it, and either would run the code
  a planted ``last.ckpt`` names.
- :class:`StepCheckpoint` writes ``last.ckpt`` every N steps, where a resume from it is exact.
- :class:`BestCheckpoint` keeps one ``best.ckpt``, the best score of the whole run.
- :func:`resume_point` checks ``last.ckpt`` before a resume: readable, written by
  ``wasr train``, with the settings of the run being resumed.
"""

from __future__ import annotations

import os
from dataclasses import dataclass
from pathlib import Path

import torch
from lightning.pytorch.callbacks import ModelCheckpoint
from lightning.pytorch.plugins.io import TorchCheckpointIO

from ..errors import InputError
from ..models.checkpoints import CheckpointError, load_untrusted

#: Settings a resume may change: how long, where and on what it runs, and how it logs and
#: checkpoints; and the starting weights, which the checkpoint's replace.  Any other change
#: would not continue the same run (an optimizer restored with the old learning rate, the
#: sampler's position counted in batches of another size, ...).
RESUMABLE = ("trainer.", "data.workers", "data.val_batch_size", "model.weights", "model.backbone_weights",
             "output")


class AtomicCheckpointIO(TorchCheckpointIO):
    """Lightning checkpoints written under a temporary name and renamed: a kill never leaves half a file."""

    def save_checkpoint(self, checkpoint, path, storage_options=None):
        path = Path(path)
        path.parent.mkdir(parents=True, exist_ok=True)
        temporary = path.with_name(f".{path.name}.tmp-{os.getpid()}")
        try:
            torch.save(checkpoint, temporary)
            os.replace(temporary, path)
        finally:
            temporary.unlink(missing_ok=True)

    def load_checkpoint(self, path, map_location=None, weights_only=None):
        """Tensors and plain containers only, whatever ``weights_only`` Lightning passes."""
        return load_untrusted(path)


class StepCheckpoint(ModelCheckpoint):
    """``last.ckpt`` every ``every`` optimizer steps, except after an epoch's last batch.

    That checkpoint would come before the epoch's validation, and Lightning resumes from it
    past the validation: never run, the epoch's checkpoint and its best score missing.  The
    epoch's own checkpoint, after validation, writes ``last.ckpt`` there instead.
    """

    def __init__(self, dirpath, every: int):
        super().__init__(dirpath=dirpath, filename="step", save_top_k=0, save_last=True, every_n_train_steps=every,
                         enable_version_counter=False)

    def on_train_batch_end(self, trainer, pl_module, outputs, batch, batch_idx):
        if batch_idx + 1 < trainer.num_training_batches:
            super().on_train_batch_end(trainer, pl_module, outputs, batch, batch_idx)


class BestCheckpoint(ModelCheckpoint):
    """``best.ckpt``: the checkpoint of the highest ``monitor`` value over the whole run, resumes included.

    ``recorded`` is, on a resume, the score stored inside the ``best.ckpt`` already there.  A
    run killed after writing ``best.ckpt`` but before its next ``last.ckpt`` resumes with a
    state that does not know that file; taking its score back, the resumed run replaces it
    only with a better one, and always under the one name (never ``best-v1.ckpt``).
    """

    def __init__(self, dirpath, monitor: str, recorded: float | None = None):
        super().__init__(dirpath=dirpath, filename="best", monitor=monitor, mode="max", save_top_k=1,
                         auto_insert_metric_name=False, enable_version_counter=False)
        self.recorded = recorded

    def on_train_start(self, trainer, pl_module):  # after Lightning has restored the callback's state
        super().on_train_start(trainer, pl_module)
        known = self.best_model_score
        if self.recorded is None or (known is not None and float(known) > self.recorded):
            return
        path, score = self.format_checkpoint_name({}), torch.tensor(self.recorded)
        self.best_k_models = {path: score}
        self.best_model_path = self.kth_best_model_path = path
        self.best_model_score = self.kth_value = score


def recorded_score(path: Path, monitor: str) -> float | None:
    """The ``monitor`` score a :class:`BestCheckpoint` stored in the checkpoint it wrote at ``path``."""
    if not path.is_file():
        return None
    state = load_untrusted(path, mmap=True)
    callbacks = state.get("callbacks", {}) if isinstance(state, dict) else {}
    scores = [s["best_model_score"] for s in callbacks.values()
              if isinstance(s, dict) and s.get("monitor") == monitor and s.get("best_model_score") is not None]
    return float(scores[0]) if scores else None


def changed_settings(saved: dict, current: dict, prefix: str = "") -> list[str]:
    """``name: X then, Y now`` for each setting of both configs that differs and may not (see RESUMABLE).

    A setting ``saved`` lacks (one a newer ``wasr`` added) is not compared.
    """
    changed = []
    for key, value in current.items():
        name = f"{prefix}{key}"
        if key not in saved or name.startswith(RESUMABLE):
            continue
        if isinstance(value, dict) and isinstance(saved[key], dict):
            changed += changed_settings(saved[key], value, f"{name}.")
        elif saved[key] != value:
            changed.append(f"{name}: {saved[key]!r} then, {value!r} now")
    return changed


@dataclass
class ResumePoint:
    step: int  # optimizer steps the checkpoint holds; the resumed run logs from this step on
    best_score: float | None  # the score recorded in best.ckpt, when there is one


def resume_point(checkpoints: Path, config: dict, monitor: str) -> ResumePoint:
    """Check ``checkpoints/last.ckpt`` against ``config`` before resuming from it."""
    last = checkpoints / "last.ckpt"
    state = load_untrusted(last, mmap=True)
    saved = state.get("hyper_parameters", {}).get("config") if isinstance(state, dict) else None
    if not isinstance(saved, dict) or not isinstance(state.get("global_step"), int):
        raise CheckpointError(f"{last}: not a checkpoint of `wasr train` (it holds no training config and step)")
    changed = changed_settings(saved, config)
    if changed:
        raise InputError(
            f"{last}: the run was started with other settings, and a resume continues it exactly "
            "(trainer.* settings may change):\n" + "\n".join(f"  {c}" for c in changed)
            + f"\nResume with the run's settings, or start a new run from these weights: "
              f"model.weights={last} output=<another folder>")
    return ResumePoint(state["global_step"], recorded_score(checkpoints / "best.ckpt", monitor))
