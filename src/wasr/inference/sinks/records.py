"""``detections.jsonl``: a line per frame, the fields naming it (``Frame.record``) and its scene; in a run
resumed frame by frame also ``input_stamp`` (its input files' sizes and times), which a rerun compares."""

from __future__ import annotations

import json
import os

from ...files import write_bytes_atomic
from ..loop import Sink
from .base import Target, register_sink


def _read(jsonl) -> dict[str, tuple[str, list | None]]:
    """{frame: (its line, its inputs' stamp)}; a torn last line from a killed run is dropped."""
    records = {}
    if jsonl.is_file():
        for line in jsonl.read_text().splitlines():
            try:
                record = json.loads(line)
                records[record["frame"]] = (line, record.get("input_stamp"))
            except (json.JSONDecodeError, KeyError, TypeError):
                continue
    return records


@register_sink("detections")
class Detections(Sink):
    def __init__(self, target: Target):
        self.target, self.path = target, target.out / "detections.jsonl"
        self._stamped = target.resume == "frames"
        self._earlier = _read(self.path) if self._stamped else {}
        self._log = None

    def done(self, frame) -> bool:
        if frame is None:
            return self.path.is_file()
        earlier = self._earlier.get(frame.name)
        return earlier is not None and earlier[1] == frame.stamp()

    def _writing(self):
        return self.target.temporary(self.path) if self.target.staged else self.path

    def begin(self, kept) -> None:
        if self._stamped:  # the frames to redo lose their old line
            write_bytes_atomic(self.path, "".join(f"{self._earlier[f.name][0]}\n" for f in kept).encode())
        self.path.parent.mkdir(parents=True, exist_ok=True)
        self._log = self._writing().open("a" if self._stamped else "w")

    def write(self, frame, detection) -> None:
        record = frame.record | detection.scene.to_dict(self.target.edge_tolerance)
        if self._stamped:
            record["input_stamp"] = frame.stamp()
        self._log.write(json.dumps(record) + "\n")
        self._log.flush()

    def commit(self) -> None:
        self._log.close()
        if self.target.staged:
            os.replace(self._writing(), self.path)

    def abort(self) -> None:
        if self._log is not None:
            self._log.close()
        if self.target.staged:
            self._writing().unlink(missing_ok=True)
