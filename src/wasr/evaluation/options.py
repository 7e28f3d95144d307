"""What each protocol's evaluation can be told: one options dataclass per protocol, checked when made.

Choices are enums whose values are the words the CLI takes (``Rule("corrected")``); a
dataclass accepts those words too and turns them into the enum, so a misspelt choice is an
:class:`EvaluationError` naming the field and the choices when the options are made, not a
silent default later.  The toolkits' quirks are reproduced by default; ``corrected()``
returns the same options with every quirk of that protocol fixed.
"""

from __future__ import annotations

from dataclasses import dataclass, fields, replace
from enum import Enum
from pathlib import Path
from typing import get_type_hints

from .common import EvaluationError
from ..palettes import PALETTES


class Protocol(str, Enum):
    MODS = "mods"
    MODD2 = "modd2"
    LARS = "lars"


#: The colours of colour PNGs: ``auto`` (detected once per set, from its first colour file) or a palette.
Palette = Enum("Palette", [("AUTO", "auto"), *((name.upper(), name) for name in PALETTES)], type=str)


class Missing(str, Enum):
    """Frames without a prediction file: stop with their count (``error``) or score the others (``skip``)."""

    ERROR = "error"
    SKIP = "skip"


class OffsetSource(str, Enum):
    """Where MODS's IMU mounting offsets come from: the toolkit's table by each folder's seqNN,
    the dataset's ``imu_offsets.json``, or none (the angles as mods.json has them)."""

    TOOLKIT = "toolkit"
    FILE = "file"
    NONE = "none"


class Rule(str, Enum):
    """A toolkit quirk that changes numbers: reproduced (``toolkit``) or fixed (``corrected``)."""

    TOOLKIT = "toolkit"
    CORRECTED = "corrected"


class SkyHoles(str, Enum):
    """Which sky the MODD2 post-processing turns into water: regions avoiding two adjacent borders
    (``toolkit``, its four padded hole fills) or only sky that touches no border (``enclosed``)."""

    TOOLKIT = "toolkit"
    ENCLOSED = "enclosed"


def choice(kind: type[Enum], value, name: str):
    """``kind(value)``, or an EvaluationError naming ``name``, the value and the choices."""
    try:
        return kind(value)
    except ValueError:
        raise EvaluationError(f"{name} {value!r}: choose {', '.join(m.value for m in kind)}") from None


class _Options:
    """Turns each field's value into the enum its annotation names (or a Path), and checks ``workers``."""

    def __post_init__(self):
        hints = get_type_hints(type(self))
        for f in fields(self):
            value, kind = getattr(self, f.name), hints[f.name]
            if isinstance(kind, type) and issubclass(kind, Enum):
                object.__setattr__(self, f.name, choice(kind, value, f.name))
            elif kind == Path | None and value is not None:
                object.__setattr__(self, f.name, Path(value))
        if not (isinstance(self.workers, int) and self.workers >= 1):
            raise EvaluationError(f"workers {self.workers!r}: give a whole number of processes, at least 1")


@dataclass(frozen=True)
class ModsOptions(_Options):
    """The MODS protocol (``evaluation/mods.py``).

    ``offsets``: the IMU mounting offsets subtracted from mods.json's angles (toolkit: by the
    seqNN of each sequence folder in ``mapping``, else the dataset's sequence_mapping.txt,
    else the toolkit's own table of the 94 MODS sequences); ``calibration``: the folder of
    the calibration files (default DATASET/calibration); ``sequences``: score only these
    sequence folders; ``horizon_test``, ``overshoot``, ``edge_reference``: the toolkit's
    three quirks (see ``evaluation/mods.py``)."""

    palette: Palette = Palette.AUTO
    offsets: OffsetSource = OffsetSource.TOOLKIT
    mapping: Path | None = None
    calibration: Path | None = None
    sequences: tuple[str, ...] | None = None
    missing: Missing = Missing.ERROR
    horizon_test: Rule = Rule.TOOLKIT
    overshoot: Rule = Rule.TOOLKIT
    edge_reference: Rule = Rule.TOOLKIT
    workers: int = 1

    def __post_init__(self):
        super().__post_init__()
        if self.sequences is not None:
            object.__setattr__(self, "sequences", tuple(self.sequences))
        if self.mapping is not None and self.offsets is not OffsetSource.TOOLKIT:
            raise EvaluationError(f"a sequence mapping picks the toolkit's offsets; offsets={self.offsets.value!r} "
                                  "uses none (give one or the other)")

    def corrected(self) -> ModsOptions:
        return replace(self, horizon_test=Rule.CORRECTED, overshoot=Rule.CORRECTED, edge_reference=Rule.CORRECTED)


@dataclass(frozen=True)
class Modd2Options(_Options):
    """The MODD2 protocol (``evaluation/modd2.py``): predictions in ``seqNN/[method/]``, scored against
    ``annotationsV2`` (or ``annotationsV2_rectified``)."""

    palette: Palette = Palette.AUTO
    method: str | None = None
    rectified: bool = False
    missing: Missing = Missing.ERROR
    sky_holes: SkyHoles = SkyHoles.TOOLKIT
    workers: int = 1

    def corrected(self) -> Modd2Options:
        return replace(self, sky_holes=SkyHoles.ENCLOSED)


@dataclass(frozen=True)
class LarsOptions(_Options):
    """The LaRS semantic protocol (``evaluation/lars.py``).  ``palette`` auto reads the LaRS colours,
    the evaluator's: LaRS counts other colours as wrong, so detecting them could score a foreign set."""

    palette: Palette = Palette.LARS
    missing: Missing = Missing.ERROR
    workers: int = 1

    def __post_init__(self):
        super().__post_init__()
        if self.palette is Palette.AUTO:
            object.__setattr__(self, "palette", Palette.LARS)

    def corrected(self) -> LarsOptions:
        raise EvaluationError("the LaRS evaluator has no quirk to correct (corrected applies to mods and modd2)")


OPTIONS = {Protocol.MODS: ModsOptions, Protocol.MODD2: Modd2Options, Protocol.LARS: LarsOptions}


def options_for(protocol, corrected: bool = False, **settings) -> ModsOptions | Modd2Options | LarsOptions:
    """The options of ``protocol`` from settings given by name (what ``wasr evaluate`` was given).

    A setting of None (or False) is not given: the option keeps its default.  One given that
    the protocol does not take is an error naming it, never ignored."""
    kind = OPTIONS[choice(Protocol, protocol, "protocol")]
    names = [f.name for f in fields(kind)]
    given = {key: value for key, value in settings.items() if value is not None and value is not False}
    foreign = sorted(set(given) - set(names))
    if foreign:
        raise EvaluationError(f"{', '.join(foreign)}: not an option of the {Protocol(protocol).value} protocol "
                              f"(it takes {', '.join(names)})")
    options = kind(**given)
    return options.corrected() if corrected else options
