"""The ``wasr`` command and its one error path: every user error is one ``error:`` line and exit status 2."""

from __future__ import annotations

import threading

import typer
from typer.core import TyperGroup

from ..errors import InputError, missing_extra

#: What a user's input can raise: printed as one line naming the file or setting, exit status 2.
USER_ERRORS = (InputError, OSError)
#: Set by a command that leaves nothing open when it returns (``wasr ros2``): the process then ends at once.
EXIT_AT_ONCE = threading.Event()


def fail(error: Exception) -> None:
    typer.secho(f"error: {error}", fg=typer.colors.RED, err=True)
    raise typer.Exit(code=2)


class _Commands(TyperGroup):
    """Every command's input errors become ``error: <message>`` and exit status 2, never a traceback."""

    def invoke(self, ctx):
        try:
            return super().invoke(ctx)
        except USER_ERRORS as error:
            fail(error)
        except ImportError as error:  # an optional package absent where no check named it first
            if (missing := missing_extra(error)) is None:
                raise
            fail(missing)


app = typer.Typer(cls=_Commands, no_args_is_help=True)  # its help: the docstring of _main


def _version(show: bool) -> None:
    if show:
        from .. import __version__

        typer.echo(f"wasr {__version__}")
        raise typer.Exit()


@app.callback()
def _main(version: bool = typer.Option(False, "--version", callback=_version, is_eager=True,
                                       help="print the version and exit")) -> None:
    """WaSR maritime obstacle detection: models, inference, training, evaluation."""
