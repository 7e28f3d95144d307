"""Training progress for a caller's ``progress(done, total)`` callback (a log line where no bar is shown)."""

from __future__ import annotations

import math

import lightning as L


class StepProgress(L.Callback):
    """Calls ``progress(optimizer steps done, steps planned or None)`` after each training batch, on the
    first process only; ``None``: a budget of time alone."""

    def __init__(self, progress):
        self.progress = progress

    def on_train_batch_end(self, trainer, module, outputs, batch, batch_idx) -> None:
        if trainer.is_global_zero:
            planned = trainer.estimated_stepping_batches
            self.progress(trainer.global_step, int(planned) if math.isfinite(planned) else None)
