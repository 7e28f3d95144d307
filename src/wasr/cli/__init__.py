"""The ``wasr`` command line: a thin shell over the library, one module a group of commands.

Every command parses its options, calls one library function (which checks them: the Python API
refuses what the command refuses) and prints what it returns; every user error leaves through the
group's one error path (:mod:`.app`)."""

import logging
import os
import sys

from . import (cache_command, data_commands, model_commands, predict_command, ros2_command,  # noqa: F401 -- the commands register
               run_commands)
from .app import EXIT_AT_ONCE, app
from .options import parse_size  # noqa: F401


def main() -> None:
    try:
        app()
    except SystemExit as done:
        if not EXIT_AT_ONCE.is_set():
            raise
        # Its outputs are final: leave without the interpreter's teardown (PyTorch's takes 0.5 to 2.5 s
        # here), so that a node stopped by Ctrl-C or SIGTERM is gone within 2 s.
        code = done.code if isinstance(done.code, int) else int(done.code is not None)
        sys.stdout.flush()
        sys.stderr.flush()
        logging.shutdown()
        os._exit(code)
