"""The one base of every error that a user's input causes (a file, a setting, an option).

Each subclass names what it is about (``ImageError``, ``DatasetError``, ...), and every
message names the file or field and the problem.  ``wasr`` commands print the message of
any of them and exit with status 2, never a traceback.
"""

from __future__ import annotations


class InputError(ValueError):
    """Input that cannot be used as given; the message names the file or setting and what is wrong."""


class MissingPackage(InputError, ImportError):
    """An optional package a chosen feature needs is not installed; the message names the extra to install."""
