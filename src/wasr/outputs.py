"""Output folders: what a command wrote there, the settings it wrote them with, one writer at a time.

A command that writes a folder (``wasr predict``, ``synth``, ``demo``, ``evaluate``) opens
it as an :class:`OutputFolder`.  The folder then holds two hidden files: the manifest
(``.wasr-outputs.json``: the command, its settings and every file it wrote) and a lock
(``.wasr.lock``, held while the command runs, so that a second run into the same folder
is refused instead of interleaving its files).  With the manifest:

- a rerun with the same settings continues where the last one stopped (``resumable``);
- a rerun with other settings is refused, naming what changed, unless ``overwrite``;
- ``overwrite`` removes only the files the manifest lists; a folder that holds anything
  else (a file no wasr command wrote, or another command's output) is refused, listing
  those entries, and nothing is deleted;
- a link (to a file or a folder) anywhere below the folder is never written or deleted through:
  it is a foreign entry, refused (resumed runs included) unless ``overwrite``, which removes the link
  itself, never what it points to;
- a run that fails before writing any file leaves no folder it created behind.

Several runs write a tree of such folders (``wasr predict SOURCE...``, one per source), listed in
the tree's ``.wasr-sources.json`` (:func:`write_sources`); a reader takes from it only the folders
whose manifest says complete.
"""

from __future__ import annotations

import json
import os
from pathlib import Path

from .errors import InputError
from .files import remove_stale_temporaries, write_bytes_atomic

MANIFEST = ".wasr-outputs.json"
LOCK = ".wasr.lock"
SOURCES = ".wasr-sources.json"  # a tree of output folders, one per source: which they are
_LISTED = 8  # entries named in a refusal


def _listing(names: list[str]) -> str:
    more = f", ... ({len(names) - _LISTED} more)" if len(names) > _LISTED else ""
    return ", ".join(names[:_LISTED]) + more


def _links_refused(root, links: list[str]) -> str:
    return (f"{root}: holds links ({_listing(links)}); wasr never writes or deletes through a link, nothing was "
            "changed: give --overwrite to remove the links (never what they point to), or remove them, or choose "
            "another --out")


def _changes(before: dict, after: dict) -> str:
    keys = sorted(set(before) | set(after))
    return "; ".join(f"{k}: {before.get(k)!r} -> {after.get(k)!r}" for k in keys if before.get(k) != after.get(k))


def read_manifest(root) -> dict | None:
    """The manifest of the output folder ``root`` (None: none, or not one)."""
    try:
        manifest = json.loads((Path(root) / MANIFEST).read_text())
    except (OSError, ValueError):
        return None
    ok = isinstance(manifest, dict) and isinstance(manifest.get("files"), list)
    return manifest if ok else None


def write_sources(root, sources: dict[str, str], folders: dict[str, str] | None = None) -> None:
    """List the runs of a tree of output folders (``wasr predict SOURCE...``) in ``root/SOURCES``:
    {folder below ``root``: its source}, and ``folders``: {such a folder: the folder its files are in among
    the outputs of its whole source} (a MODS sequence's run: its sequence).  A folder that holds one run's
    outputs is refused."""
    root = Path(root)
    if root.exists() and not root.is_dir():
        raise InputError(f"{root}: is a file, not a folder; --out names the folder to write into")
    if (root / MANIFEST).is_file():
        raise InputError(f"{root}: holds the outputs of one run ({MANIFEST}); several sources write a tree of "
                         "folders, one per source: choose another --out")
    root.mkdir(parents=True, exist_ok=True)
    record = {"command": "predict", "sources": sources, **({"folders": folders} if folders else {})}
    write_bytes_atomic(root / SOURCES, json.dumps(record, indent=1).encode())


def read_sources(root) -> tuple[dict[str, str], dict[str, str]] | None:
    """The runs a tree of output folders lists and their folders (:func:`write_sources`); None when ``root``
    is no such tree."""
    try:
        record = json.loads((Path(root) / SOURCES).read_text())
    except (OSError, ValueError):
        return None
    sources = record.get("sources") if isinstance(record, dict) else None
    folders = record.get("folders", {}) if isinstance(record, dict) else None
    if not (isinstance(sources, dict) and isinstance(folders, dict)):
        raise InputError(f"{Path(root) / SOURCES}: not a list of sources that wasr predict wrote")
    return sources, folders


class OutputFolder:
    """``root`` opened for ``command`` with ``settings`` (JSON-able: everything that changes an output).

    Use it as a context manager: entering locks and checks the folder (see the module
    notes), leaving records every file now in it in the manifest, also when the command
    fails or is interrupted.  :meth:`record` may be called in between, after each stage.
    ``resumed`` tells whether an earlier run with the same settings is being continued, ``finished``
    whether that run did all its work (its manifest says complete).  A command stopped early on
    purpose (a signal) sets ``complete = False`` before leaving, so that its manifest says so.
    ``rewrites``: the command replaces each of its files in place (atomically) and removes the
    ones it no longer writes, so with ``overwrite`` an earlier run's files are kept until then,
    and a run that fails keeps them.
    """

    def __init__(self, root, command: str, settings: dict | None = None, overwrite: bool = False,
                 resumable: bool = False, rewrites: bool = False):
        self.root, self.command, self.settings = Path(root), command, settings or {}
        self.overwrite, self.resumable, self.rewrites = overwrite, resumable, rewrites
        self.resumed = self.finished = False
        self.complete = True
        self._lock = None
        self._listed: set[str] = set()

    # -- the folder's state ------------------------------------------------------------------
    def _entries(self) -> tuple[list[str], list[str]]:
        """(files, links) under the folder, relative and sorted: every regular file but its own manifest, lock
        and temporaries, and every link (to a file or a folder, or dangling), walked without following one."""
        files, links = [], []
        for folder, subfolders, names in os.walk(self.root):
            at = Path(folder)
            for name in [*subfolders, *names]:
                path = at / name
                if path.is_symlink():
                    links.append(path.relative_to(self.root).as_posix())
                elif name in names and (at != self.root or name not in (MANIFEST, LOCK)) and ".tmp-" not in name:
                    files.append(path.relative_to(self.root).as_posix())
        return sorted(files), sorted(links)

    def _files(self) -> list[str]:
        return self._entries()[0]

    def owns(self, path) -> bool:
        """Did the run this one replaces or resumes list ``path`` (a regular file, no link on its way, inside the
        folder) in the manifest?  Only such a file may be deleted."""
        path = Path(path)
        try:
            name = path.relative_to(self.root).as_posix()
        except ValueError:
            return False
        real = Path(os.path.realpath(path))
        return (name in self._listed and not path.is_symlink() and path.is_file()
                and real == Path(os.path.realpath(self.root), name))

    def _manifest(self) -> dict | None:
        return read_manifest(self.root)

    def _write_manifest(self, files: list[str], complete: bool) -> None:
        record = {"command": self.command, "settings": self.settings, "complete": complete, "files": files}
        write_bytes_atomic(self.root / MANIFEST, json.dumps(record, indent=1).encode())

    # -- entering and leaving ----------------------------------------------------------------
    def _take_lock(self) -> None:
        import fcntl

        lock = self.root / LOCK
        if lock.is_symlink():  # never locked (and truncated) through a link
            if not self.overwrite:
                raise InputError(_links_refused(self.root, [LOCK]))
            lock.unlink()
        handle = os.fdopen(os.open(lock, os.O_RDWR | os.O_CREAT | os.O_APPEND | os.O_NOFOLLOW, 0o644), "a+")
        try:
            fcntl.flock(handle, fcntl.LOCK_EX | fcntl.LOCK_NB)
        except BlockingIOError:
            handle.seek(0)
            holder = handle.read().strip() or "?"
            handle.close()
            raise InputError(f"{self.root}: another wasr command (pid {holder}) is writing into this folder; "
                             "wait for it to finish, or choose another --out") from None
        handle.seek(0)
        handle.truncate()
        handle.write(str(os.getpid()))
        handle.flush()
        self._lock = handle

    def _plan(self, previous: dict | None, files: list[str], links: list[str]) -> list[str]:
        """The files to remove before writing; an :class:`InputError` when the folder cannot be written as asked."""
        def refuse(reason: str):
            raise InputError(f"{self.root}: {reason}")

        if links and not self.overwrite:
            raise InputError(_links_refused(self.root, links))
        if not files:
            return []
        if previous is None:
            refuse(f"holds files that no wasr command wrote ({_listing(files)}); nothing was changed: "
                   "choose an empty or new --out, or move them")
        if previous.get("command") != self.command:
            refuse(f"holds the output of 'wasr {previous.get('command')}', not of 'wasr {self.command}'; "
                   "nothing was changed: choose another --out")
        if self.resumable and previous.get("settings") == self.settings:
            self.resumed, self.finished = True, previous.get("complete") is True
            return []
        if not self.overwrite:
            if self.resumable:
                refuse(f"holds 'wasr {self.command}' outputs made with other settings "
                       f"({_changes(previous.get('settings') or {}, self.settings)}); give --overwrite to replace "
                       "them (only the files wasr wrote there are removed), or choose another --out")
            refuse(f"is not empty (an earlier 'wasr {self.command}'); give --overwrite to replace it "
                   "(only the files wasr wrote there are removed), or choose another --out")
        own = set(previous["files"])
        foreign = [f for f in files if f not in own]
        if foreign:
            interrupted = "" if previous.get("complete") else (
                " (the earlier run was interrupted before it could list all it wrote: if these are its files, "
                "delete them by hand)")
            refuse(f"holds files wasr did not write ({_listing(foreign)}){interrupted}; nothing was removed: "
                   "move them, or choose another --out")
        return [] if self.rewrites else files

    def __enter__(self) -> OutputFolder:
        if self.root.exists() and not self.root.is_dir():
            raise InputError(f"{self.root}: is a file, not a folder; --out names the folder to write into")
        self._created = not self.root.exists()
        self.root.mkdir(parents=True, exist_ok=True)
        self._take_lock()
        try:
            files, links = self._entries()
            previous = self._manifest()
            self._listed = set(previous["files"]) if previous else set()
            removed = self._plan(previous, files, links)
            for name in links:
                (self.root / name).unlink()  # the link, never what it points to
            remove_stale_temporaries(self.root)
            for name in removed:
                if self.owns(self.root / name):
                    (self.root / name).unlink()
            self._prune()
            self._write_manifest(self._files() if self.resumed else [], complete=False)
        except BaseException:
            self._release()
            raise
        return self

    def _prune(self) -> None:
        """Remove folders left empty by the removal, deepest first (never the root)."""
        for folder in sorted((p for p in self.root.rglob("*") if p.is_dir()), key=lambda p: -len(p.parts)):
            if not any(folder.iterdir()):
                folder.rmdir()

    def record(self, complete: bool = False) -> None:
        """List every file now in the folder in its manifest."""
        self._write_manifest(self._files(), complete)

    def _release(self) -> None:
        if self._lock is not None:
            self._lock.close()  # closing the file releases the lock
            self._lock = None

    def __exit__(self, kind, error, traceback) -> None:
        try:
            if kind is not None and self._created and not self._files():
                self._discard()  # a run that failed before writing anything leaves no folder behind
            else:
                self.record(complete=kind is None and self.complete)
        finally:
            self._release()

    def _discard(self) -> None:
        (self.root / MANIFEST).unlink(missing_ok=True)
        (self.root / LOCK).unlink(missing_ok=True)
        self._prune()
        if not any(self.root.iterdir()):
            self.root.rmdir()
