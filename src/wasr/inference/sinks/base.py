"""The registry of sinks (see the package's notes)."""

from __future__ import annotations

import os
from dataclasses import dataclass
from pathlib import Path

SINKS: dict[str, type] = {}


def register_sink(name: str):
    """Class decorator: the sink ``name`` (a class taking a :class:`Target`)."""
    def register(cls):
        SINKS[name] = cls
        return cls
    return register


@dataclass(frozen=True)
class Target:
    """Where and how a run's sinks write: ``out``, the source's ``resume`` rule (see the module notes),
    the model's card, the masks' ``palette``, the source's output ``name`` (a video's stem, a bag's
    file name) and frame rate (``fps``: a video's over the stride; None for a live source), and the water
    edge's tolerance in pixels (:meth:`wasr.postprocess.Scene.to_dict`); ``folder``: the open
    :class:`~wasr.outputs.OutputFolder` of ``out``, whose :meth:`~wasr.outputs.OutputFolder.owns` says what a
    sink may delete; ``coco``: the COCO file's path (:mod:`.coco`)."""

    out: Path
    resume: str
    card: object
    palette: str = "lars"
    name: str = ""
    fps: float | None = None
    edge_tolerance: float = 0.0
    folder: object = None
    coco: Path | None = None

    @property
    def staged(self) -> bool:
        return self.resume == "whole"

    def temporary(self, path: Path) -> Path:
        """Where a staged file is written until commit (a name the output folder and a rerun's clean-up know)."""
        return path.with_name(f".{path.stem}.tmp-{os.getpid()}{path.suffix}")


def open_sinks(names, target: Target) -> list:
    """The sinks ``names`` for ``target``; an unknown name is refused with the known ones."""
    from ...errors import InputError

    unknown = [n for n in names if n not in SINKS]
    if unknown:
        raise InputError(f"unknown output {', '.join(unknown)}: the outputs are {', '.join(sorted(SINKS))}")
    return [SINKS[name](target) for name in names]
