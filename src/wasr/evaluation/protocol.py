"""The one way to run an evaluation: ``evaluate(protocol, dataset, predictions, options)``."""

from __future__ import annotations

from collections.abc import Callable
from pathlib import Path

from .common import EvaluationError
from .lars import evaluate_lars
from .modd2 import evaluate_modd2
from .mods_dataset import evaluate_mods
from .options import OPTIONS, LarsOptions, Modd2Options, ModsOptions, Protocol, choice
from .summary import Evaluation

_RUNNERS = {Protocol.MODS: evaluate_mods, Protocol.MODD2: evaluate_modd2, Protocol.LARS: evaluate_lars}


def evaluate(protocol: Protocol | str, dataset: str | Path, predictions: str | Path,
             options: ModsOptions | Modd2Options | LarsOptions | None = None,
             progress: Callable[[int, int], None] | None = None) -> Evaluation:
    """Score a folder of predictions against a benchmark's dataset folder with ``protocol``'s rules.

    ``options``: that protocol's options (:class:`ModsOptions`, :class:`Modd2Options` or
    :class:`LarsOptions`; None for its defaults, the toolkit's behaviour); ``progress(done,
    total)`` is called as frames are scored.  Returns the typed summary and every frame's
    result; a problem with an input is an :class:`EvaluationError` (or another InputError)
    naming the file and the field."""
    protocol = choice(Protocol, protocol, "protocol")
    kind = OPTIONS[protocol]
    if options is None:
        options = kind()
    elif not isinstance(options, kind):
        raise EvaluationError(f"{type(options).__name__} are not options of the {protocol.value} protocol; "
                              f"give {kind.__name__}")
    return _RUNNERS[protocol](dataset, predictions, options, progress)
