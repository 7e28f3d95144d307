"""The ``wasr`` command line: a thin shell over the library, one module a group of commands.

Every command parses its options, calls one library function (which checks them: the Python API
refuses what the command refuses) and prints what it returns; every user error leaves through the
group's one error path (:mod:`.app`)."""

from . import (cache_command, data_commands, model_commands, predict_command, ros2_command,  # noqa: F401 -- the commands register
               run_commands)
from .app import app
from .options import parse_size  # noqa: F401


def main() -> None:
    app()
