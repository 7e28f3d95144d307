"""The three classes the benchmarks score, and their colours in each benchmark's files.

MODS, MODD2 and LaRS's semantic track score obstacle, water and sky (ids 0, 1, 2).  A
model with other classes is mapped onto these by its card (``LabelClass.counts_as``).
Palettes (WASR_SPEC.md section 1), each as (obstacle, water, sky) RGB: ``lars`` (LaRS
and the PyTorch WaSR), ``mods`` (the MODS evaluator's defaults) and ``modd2`` (the
TensorFlow WaSR's output).
"""

from __future__ import annotations

PROTOCOL_CLASSES = ("obstacle", "water", "sky")

PALETTES = {
    "lars": ((247, 195, 37), (41, 167, 224), (90, 75, 164)),
    "mods": ((0, 0, 0), (255, 0, 0), (0, 255, 0)),
    "modd2": ((246, 193, 59), (51, 168, 222), (69, 78, 161)),
}
