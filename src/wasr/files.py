"""Writing files so that an interrupted run never leaves a half-written one."""

from __future__ import annotations

import os
from pathlib import Path, PurePosixPath, PureWindowsPath

from .errors import InputError


def inside(root, name, what: str) -> Path:
    """``root / name`` for a ``name`` read from a dataset file or listing, never outside ``root``.

    An absolute name, or one that climbs with ``..``, is refused with an :class:`InputError`
    that quotes ``what`` (the file and entry the name came from).  The check is on the
    name's text, so links inside a dataset keep working.
    """
    text = str(name).replace("\\", "/")
    parts = PurePosixPath(text).parts
    if not text.strip() or PurePosixPath(text).is_absolute() or PureWindowsPath(text).drive or ".." in parts:
        raise InputError(f"{what}: {str(name)!r} is not a name inside {root} (absolute, empty or climbing "
                         "with '..'); refused")
    return Path(root, *parts)


def sha256(path, chunk: int = 1 << 20) -> str:
    """The hex SHA-256 digest of a file's bytes."""
    import hashlib

    digest = hashlib.sha256()
    with open(path, "rb") as f:
        while block := f.read(chunk):
            digest.update(block)
    return digest.hexdigest()


def write_bytes_atomic(path, data: bytes) -> Path:
    """Write ``data`` under a temporary name beside ``path``, then rename it into place."""
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    temporary = path.with_name(f".{path.name}.tmp-{os.getpid()}")
    try:
        with open(temporary, "wb") as f:
            f.write(data)
        os.replace(temporary, path)
    finally:
        temporary.unlink(missing_ok=True)
    return path


def _alive(pid: int) -> bool:
    try:
        os.kill(pid, 0)
    except ProcessLookupError:
        return False
    except PermissionError:  # someone else's process
        return True
    return True


def remove_stale_temporaries(folder) -> list[Path]:
    """Delete the temporaries (``.NAME.tmp-PID``, ``.NAME.tmp-PID.SUFFIX``) under ``folder`` whose writer is gone.

    A run killed while writing leaves its temporary behind; a rerun calls this first, so
    that no half-written file stays among the outputs.  Returns the files deleted.
    """
    removed = []
    for path in Path(folder).rglob(".*.tmp-*"):
        pid = path.name.rpartition(".tmp-")[2].partition(".")[0]
        if path.is_file() and pid.isdigit() and not _alive(int(pid)):
            path.unlink(missing_ok=True)
            removed.append(path)
    return removed
