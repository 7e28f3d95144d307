"""The registry of sources (see the package's notes)."""

from __future__ import annotations

SOURCES: list[type] = []


def register_source(cls):
    """Class decorator: ask ``cls`` whether it reads a spec before the sources registered before it (so that
    a source added later may claim what a shipped one would otherwise take)."""
    SOURCES.insert(0, cls)
    return cls


def open_source(spec, card):
    """The registered source that reads ``spec`` for a model with ``card``, opened."""
    return next(cls for cls in SOURCES if cls.claims(spec))(spec, card)
