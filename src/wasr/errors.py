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


#: The optional packages by top-level module, and the extra of wasr (``pip install 'wasr[EXTRA]'``) that has them.
EXTRAS = {"onnx": "onnx", "onnxruntime": "onnx", "openvino": "openvino", "nncf": "int8", "mcap": "ros",
          "mcap_ros2": "ros", "rosbags": "ros", "cyclonedds": "ros", "foxglove": "ros", "tensorboard": "tensorboard"}


def missing_extra(error: ImportError) -> MissingPackage | None:
    """The :class:`MissingPackage` of an import that failed for want of an optional package (None for others)."""
    module = (getattr(error, "name", None) or "").partition(".")[0]
    if module not in EXTRAS:
        return None
    return MissingPackage(f"this needs the optional package {module}, which is not installed: "
                          f"pip install 'wasr[{EXTRAS[module]}]'")


def require_packages(what: str, *modules: str) -> None:
    """Refuse (:class:`MissingPackage`, naming the extra) when a module ``what`` needs is not installed."""
    import importlib.util

    absent = [m for m in modules if importlib.util.find_spec(m) is None]
    if absent:
        extras = sorted({EXTRAS[m] for m in absent})
        raise MissingPackage(f"{what} needs {', '.join(absent)}, not installed: "
                             + " ".join(f"pip install 'wasr[{e}]'" for e in extras))
