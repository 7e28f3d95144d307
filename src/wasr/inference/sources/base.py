"""The registry of sources (see the package's notes)."""

from __future__ import annotations

SOURCES: list[type] = []


def register_source(cls):
    """Class decorator: ask ``cls`` (after the sources registered before it) whether it reads a spec."""
    SOURCES.append(cls)
    return cls


def open_source(spec, card):
    """The registered source that reads ``spec`` for a model with ``card``, opened."""
    return next(cls for cls in SOURCES if cls.claims(spec))(spec, card)
