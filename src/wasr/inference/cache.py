"""What wasr keeps on disk for later runs: listed (``wasr cache list``), cleared (``wasr cache clear``)
and held under a size cap.

Three kinds of entry, in two places:

- ``weights``: the published weights of a model card, in torch hub's checkpoint folder
  (:func:`wasr.models.hub.cache_path`; only the files the cards name: torchvision's ImageNet
  weights there are not wasr's);
- ``converted``: a network converted for ONNX Runtime or OpenVINO, in ``<cache folder>/converted``
  (``<model>-<W>x<H>-<digest>.onnx``, or ``.xml`` with its ``.bin``);
- ``choice``: what ``backend="auto"`` measured, in ``<cache folder>/backends`` (the model is in its key).

The cache folder is ``$WASR_CACHE_DIR``, else ``$XDG_CACHE_HOME/wasr``, else ``~/.cache/wasr``.
Every read of an entry marks it used (its files' modification time; published weights when a
Detector opens them); when an entry is added (or published weights are opened), the least
recently used others are removed until all of them together fit in ``$WASR_CACHE_MAX``
(:data:`DEFAULT_MAX`; a size such as ``500MB`` or ``2GB``, ``0`` for no cap).  The entry just added is
never removed, even when it alone is larger than the cap.
"""

from __future__ import annotations

import json
import logging
import os
import re
import time
from dataclasses import dataclass, field
from pathlib import Path

from ..errors import InputError

log = logging.getLogger(__name__)
MAX_VARIABLE = "WASR_CACHE_MAX"
DEFAULT_MAX = "4GB"
UNITS = {"": 1, "B": 1, "KB": 1000, "MB": 1000**2, "GB": 1000**3, "TB": 1000**4}
_CONVERTED = re.compile(r"(?P<model>.+)-(?P<size>\d+x\d+)-[0-9a-f]{16,}$")


def cache_folder() -> Path:
    """Where wasr keeps what it measured and converted (see the module notes)."""
    if os.environ.get("WASR_CACHE_DIR"):
        return Path(os.environ["WASR_CACHE_DIR"])
    return Path(os.environ.get("XDG_CACHE_HOME") or Path.home() / ".cache") / "wasr"


def parse_bytes(text: str, what: str = MAX_VARIABLE) -> int:
    """``text`` (``2GB``, ``500 MB``, ``1.5gb``, ``1000``) as bytes (decimal units: 1 GB = 10^9 B)."""
    found = re.fullmatch(r"\s*(\d+(?:\.\d+)?)\s*([KMGT]?B?)\s*", text, re.I)
    if not found:
        raise InputError(f"{what}={text!r}: give a size such as 500MB or 2GB (0: no cap)")
    return int(float(found[1]) * UNITS[found[2].upper()])


def cap() -> int | None:
    """The size cap in bytes (``$WASR_CACHE_MAX``, else :data:`DEFAULT_MAX`); None: no cap."""
    limit = parse_bytes(os.environ.get(MAX_VARIABLE) or DEFAULT_MAX)
    return limit or None


def human(size: float) -> str:
    """Bytes as ``12.3 MB``."""
    for unit in ("B", "KB", "MB", "GB"):
        if size < 1000 or unit == "GB":
            return f"{size:.0f} {unit}" if unit == "B" else f"{size:.1f} {unit}"
        size /= 1000


@dataclass
class Entry:
    """One kept thing: its kind (``weights``, ``converted``, ``choice``), the model, what it is, its files."""

    kind: str
    model: str | None
    what: str
    files: list[Path] = field(default_factory=list)
    size: int = 0  # bytes, when listed
    used: float = 0.0  # when it was last used (read or written), when listed

    def __post_init__(self):
        found = []
        for path in self.files:
            try:
                found.append(path.stat())
            except OSError:  # absent, or removed by another run meanwhile
                pass
        self.size = sum(s.st_size for s in found)
        self.used = max((s.st_mtime for s in found), default=0.0)

    @property
    def key(self) -> Path:
        """The file that names it (a converted network's ``.onnx`` or ``.xml``)."""
        return self.files[0]

    def remove(self) -> None:
        for path in self.files:
            path.unlink(missing_ok=True)


def _weights() -> list[Entry]:
    from ..models.hub import cache_path
    from ..models.registry import get_config, list_models

    found: dict[Path, Entry] = {}
    for name in list_models():
        card = get_config(name)
        if card.weights is not None and (path := cache_path(card)).is_file():
            entry = found.setdefault(path, Entry("weights", name, f"published weights {path.name}", [path]))
            if entry.model != name:
                entry.model = f"{entry.model},{name}"  # one file named by two cards
    return list(found.values())


def _converted() -> list[Entry]:
    entries = []
    for path in sorted((cache_folder() / "converted").glob("*")):
        if path.suffix not in (".onnx", ".xml") or path.name.startswith("."):
            continue
        named = _CONVERTED.match(path.stem)
        toolkit = "ONNX Runtime" if path.suffix == ".onnx" else "OpenVINO"
        files = [path] + ([path.with_suffix(".bin")] if path.suffix == ".xml" else [])
        what = f"{named['size']} for {toolkit}" if named else f"a network for {toolkit} (of an older wasr)"
        entries.append(Entry("converted", named["model"] if named else None, what, files))
    return entries


def _choices() -> list[Entry]:
    entries = []
    for path in sorted((cache_folder() / "backends").glob("*.json")):
        try:
            key = json.loads(path.read_text())["key"]
            model, what = key["model"], f"backend auto chose at {'x'.join(map(str, key['size']))}"
        except (OSError, ValueError, KeyError, TypeError):
            model, what = None, "an unreadable backend choice"
        entries.append(Entry("choice", model, what, [path]))
    return entries


def entries() -> list[Entry]:
    """Everything kept, most recently used first."""
    return sorted(_weights() + _converted() + _choices(), key=lambda e: e.used, reverse=True)


def clear(model: str | None = None) -> list[Entry]:
    """Remove every entry (``model``: of that model only, a registered name); returns what was removed."""
    if model is not None:
        from ..models.registry import get_config

        get_config(model)  # an unknown name is refused, with the nearest names
    removed = [e for e in entries() if model is None or model in (e.model or "").split(",")]
    for entry in removed:
        entry.remove()
    return removed


def used(*paths: Path) -> None:
    """Mark the entry of ``paths`` as used now (least recently used goes first)."""
    now = time.time()
    for path in paths:
        try:
            os.utime(path, (now, now))
        except OSError:
            pass


def added(path: Path) -> list[Entry]:
    """After the entry of ``path`` was written: mark it used, then remove the least recently used others until
    everything fits in :func:`cap`; returns what was removed (logged)."""
    limit = cap()
    found = entries()
    mine = [e for e in found if path in e.files]
    used(*(mine[0].files if mine else [path]))
    if limit is None:
        return []
    total, removed = sum(e.size for e in found), []
    for entry in sorted((e for e in found if path not in e.files), key=lambda e: e.used):
        if total <= limit:
            break
        total -= entry.size
        entry.remove()
        removed.append(entry)
        log.info("cache over %s (%s): removed the least recently used %s of %s (%s)", human(limit), MAX_VARIABLE,
                 entry.kind, entry.model, entry.key)
    return removed
