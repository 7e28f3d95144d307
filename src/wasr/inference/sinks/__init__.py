"""The outputs of ``wasr predict``, each a :class:`~wasr.inference.loop.Sink`, by name.

A sink is a class taking a :class:`Target`, registered with :func:`register_sink`; a source
names the sinks its runs write (:mod:`wasr.inference.sources`), and ``predict(..., sinks=NAMES)``
adds others (the COCO file, :mod:`.coco`, comes with ``PredictSpec.coco``).  Shipped: ``masks`` and
``overlays`` (a file per frame, :mod:`.files`), ``detections`` (detections.jsonl, :mod:`.records`),
``overlay_video`` (:mod:`.video`) and ``bag`` (the output bag, :mod:`.bag`).

Every sink writes as its :attr:`Target.resume` says: ``"frames"`` each file atomically under its
own name as the frame is done; ``"whole"`` under temporary names that :meth:`commit` renames all
at once (a run killed midway leaves the earlier outputs as they were); ``"never"`` (a live source)
under its own names as the frames come, kept whatever happens.
"""

from .base import SINKS, Target, open_sinks, register_sink  # noqa: F401

from . import bag, files, records, video  # noqa: F401 -- the shipped sinks register themselves
