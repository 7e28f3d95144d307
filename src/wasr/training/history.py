"""``logs/metrics.csv``: each logged row on disk as soon as it is logged, the whole history kept across resumes."""

from __future__ import annotations

import csv
import io
from pathlib import Path

import yaml
from lightning.pytorch.loggers import Logger
from lightning.pytorch.utilities import rank_zero_only

from ..files import write_bytes_atomic


class MetricsHistory(Logger):
    """Rows ``epoch, step, <metric>, ...`` (the columns of Lightning's CSVLogger), appended one by one.

    ``resumed_at``: on a resume, the optimizer step of the checkpoint.  The rows of the
    earlier runs are kept, except those logged at that step or later: they came after the
    checkpoint, and the resumed run logs those steps again (Lightning logs a step's row just
    after that step's checkpoint: a kill in the instant between the two loses that one row).
    A fresh run starts the file anew.  A new metric name rewrites the file (atomically) with the wider header; the run's
    settings go to ``hparams.yaml`` beside it.
    """

    def __init__(self, folder, resumed_at: int | None = None):
        super().__init__()
        self.folder = Path(folder)
        self.path = self.folder / "metrics.csv"
        self.resumed_at = resumed_at
        self._columns: list[str] | None = None  # None until the first row: the file is not yet ours

    @property
    def name(self) -> str:
        return self.folder.name

    @property
    def version(self) -> str:
        return ""

    @property
    def log_dir(self) -> str:
        return str(self.folder)

    @property
    def save_dir(self) -> str:
        return str(self.folder.parent)

    def _earlier_rows(self) -> tuple[list[str], list[dict]]:
        if self.resumed_at is None or not self.path.is_file():
            return [], []
        text = self.path.read_text()
        if not text.endswith("\n"):  # a line cut by the kill
            text = text[:text.rfind("\n") + 1]
        reader = csv.DictReader(io.StringIO(text))
        rows = [r for r in reader if r.get("step", "").isdigit() and int(r["step"]) < self.resumed_at]
        return list(reader.fieldnames or []), rows

    def _rewrite(self, columns: list[str], rows: list[dict]) -> None:
        out = io.StringIO()
        writer = csv.DictWriter(out, fieldnames=columns, lineterminator="\n")
        writer.writeheader()
        writer.writerows(rows)
        write_bytes_atomic(self.path, out.getvalue().encode())
        self._columns = columns

    @rank_zero_only
    def log_metrics(self, metrics: dict, step: int | None = None) -> None:
        row = {k: v.item() if hasattr(v, "item") else v for k, v in metrics.items()}
        row["step"] = step
        if self._columns is None:
            columns, rows = self._earlier_rows()
            self._rewrite(sorted(set(columns) | set(row)), rows + [row])
        elif set(row) - set(self._columns):
            with self.path.open(newline="") as f:
                rows = list(csv.DictReader(f))
            self._rewrite(sorted(set(self._columns) | set(row)), rows + [row])
        else:
            with self.path.open("a", newline="") as f:
                csv.DictWriter(f, fieldnames=self._columns, lineterminator="\n").writerow(row)

    @rank_zero_only
    def log_hyperparams(self, params, *args, **kwargs) -> None:
        write_bytes_atomic(self.folder / "hparams.yaml", yaml.safe_dump(dict(params), sort_keys=False).encode())
