"""``wasr predict``: a :class:`~.spec.PredictSpec` run through the one loop (:mod:`.loop`).

The run opens its source (:mod:`.sources`) and its ``out`` folder as a
:class:`wasr.outputs.OutputFolder` whose settings hold everything that changes an output (the
model, the weights' digest, the working size, the backend's precision, the source and what the
source's settings add: palette, overlays, horizon source, kept frames, frame times, topics).
What each guarantee rests on:

- a rerun with other settings is refused unless ``overwrite`` (the folder's manifest);
- a rerun with the same settings resumes: frame by frame for images and MODS, whole for a video
  or a bag (skipped when done whole, redone whole otherwise), never for a live source;
- every file is written under a temporary name and renamed (:mod:`.sinks`), so a killed run leaves
  no half-written file, and a killed video or bag run leaves the earlier outputs as they were;
- a second run into the same folder is refused while the first one runs (the folder's lock);
- SIGINT or SIGTERM finishes the frame in hand and closes every output (how a live source ends);
  the manifest then says the run stopped early.
"""

from __future__ import annotations

from ..errors import InputError
from ..imageio import pixel_limit
from ..outputs import OutputFolder
from ..postprocess import MIN_AREA
from . import loop
from .runs import PredictRun, run_settings
from .sinks import Target, open_sinks
from .sinks.coco import Coco
from .sources import open_source
from .spec import PredictSpec


def prepare(spec: PredictSpec, card):
    """The source of ``spec`` opened for a model with ``card``: every input checked before a model is built.
    A temporal model with a stride is refused: its memory would take every N-th frame as the next one."""
    stride = spec.selection.stride
    if card.stateful and stride > 1:
        raise InputError(f"--stride {stride}: {card.name} remembers the {card.context} frames before each one as "
                         f"consecutive frames; fed every {stride}th frame its memory would span "
                         f"{card.context * stride} frames; run it on every frame (--stride 1)")
    with pixel_limit(spec.max_pixels):
        return open_source(spec, card)


def predict(detector, spec: PredictSpec, progress=None, source=None) -> PredictRun:
    """Run ``detector`` on ``spec`` (``source``: its source, when :func:`prepare` opened it already);
    ``progress(done, total)`` after each frame."""
    source = source or prepare(spec, detector.config)
    settings = run_settings(detector, source.origin, **source.settings,
                            **({"sinks": list(spec.sinks)} if spec.sinks else {}),
                            **({"edge_tolerance": spec.edge_tolerance} if spec.edge_tolerance else {}),
                            **({"min_area": spec.min_area} if spec.min_area != MIN_AREA else {}))
    try:
        with pixel_limit(spec.max_pixels), loop.StopOnSignal() as stop, OutputFolder(
                spec.out, "predict", settings, overwrite=spec.overwrite, resumable=source.resume != "never") as folder:
            target = Target(spec.out, source.resume, detector.config, source.palette or spec.palette, source.name,
                            source.fps, spec.edge_tolerance, folder, spec.coco)
            sinks = open_sinks([*source.outputs, *spec.sinks], target) + ([Coco(target)] if spec.coco else [])
            if spec.foxglove is not None:
                from .sinks.foxglove import Foxglove, address

                sinks.append(Foxglove(*address(spec.foxglove), spec.edge_tolerance))
            if source.resume == "whole" and folder.finished and all(sink.done(None) for sink in sinks):
                return PredictRun(skipped=source.total or 0)
            run = loop.run(detector, source, sinks, stop, progress, spec.min_area)
            folder.complete = not run.interrupted or source.live
            return run
    finally:
        source.close()  # the loop closed it already, unless the run never started (a camera is let go)
