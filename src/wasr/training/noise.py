"""What other libraries say while wasr trains that its user need not read: logged at debug instead.

Within :func:`quiet_libraries`, Lightning's advertising tips ("💡 Tip: ...", from its rank-zero
logger) and every Python warning raised outside wasr (deprecations in Lightning, PyTorch,
torchvision, ...) go to the ``wasr.training`` logger at DEBUG; wasr's own warnings and Lightning's
other messages are shown as before.
"""

from __future__ import annotations

import logging
import warnings
from contextlib import contextmanager
from pathlib import Path

log = logging.getLogger("wasr.training")

_WASR = str(Path(__file__).resolve().parents[1])  # the package's folder: its own warnings stay visible


def _tips(record: logging.LogRecord) -> bool:
    """A logger filter: Lightning's tips to debug, the rest through."""
    message = record.getMessage()
    if message.startswith("💡"):
        log.debug("lightning: %s", message)
        return False
    return True


@contextmanager
def quiet_libraries():
    """Lightning's tips and other libraries' warnings logged at debug while the block runs (see the module)."""
    shown = warnings.showwarning

    def show(message, category, filename, lineno, file=None, line=None):
        if str(Path(filename).resolve()).startswith(_WASR):
            shown(message, category, filename, lineno, file, line)
        else:
            log.debug("%s from %s:%s: %s", category.__name__, filename, lineno, message)

    from lightning_utilities.core import rank_zero as lightning_rank_zero

    rank_zero = lightning_rank_zero.log  # the logger Lightning's rank_zero_info writes to (set when it is imported)
    with warnings.catch_warnings():
        warnings.showwarning = show
        rank_zero.addFilter(_tips)
        try:
            yield
        finally:
            rank_zero.removeFilter(_tips)
