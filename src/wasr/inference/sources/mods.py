"""A MODS folder (``layout="mods"``, :class:`~wasr.data.mods.ModsLayout`): every kept frame of mods.json
with its horizon mask from ``imus/``, written where ``wasr evaluate --protocol mods`` reads it
(``<sequence>/<frame>.png`` in the MODS palette); resumed frame by frame.  A run of one sequence
(``spec.mods_sequence``) keeps the frames of it that the run of the whole folder keeps, and writes them
into its ``out`` itself (``<frame>.png``)."""

from __future__ import annotations

from ...data.frames import Frame
from ...data.mods import ModsLayout
from ...errors import InputError
from ...imageio import read_image, read_mask
from ..runs import selection
from ..loop import FrameSource
from .base import register_source


@register_source
class Mods(FrameSource):
    resume, live, name, fps, palette = "frames", False, "", None, "mods"
    outputs = ["masks"]

    @staticmethod
    def claims(spec) -> bool:
        return spec.layout == "mods"

    def __init__(self, spec, card):
        if spec.horizons is not None or spec.frame_times:
            raise InputError("--source-layout mods takes each frame's horizon mask from the MODS folder's imus/; "
                             "--imu-dir, --imu-log, --mods-json, --roll/--pitch and --frame-times are for other "
                             "sources")
        layout = ModsLayout(spec.source, coverage=False)  # all checked first
        one = None if spec.mods_sequence is None else layout.select([spec.mods_sequence])[0].folder
        kept = spec.selection.apply(layout.frames)  # the whole folder's stride and max frames
        self.frames = [entry for entry in kept if one in (None, entry.sequence)]
        self.imu, self.origin, self.total, self.one = card.imu, spec.source, len(self.frames), one
        self.settings = {"layout": "mods", "palette": "mods", **selection(spec.selection),
                         **({"sequence": one} if one is not None else {})}

    def __iter__(self):
        for index, entry in enumerate(self.frames):
            path = entry.name if self.one is not None else f"{entry.sequence}/{entry.name}"
            frame = Frame(entry.name, index, None, sequence=entry.sequence, path=path,
                          read=lambda entry=entry: read_image(entry.image), files=(entry.image,))
            if self.imu:
                frame.with_inputs(lambda _, entry=entry: {"imu_mask": read_mask(entry.imu)}, [entry.imu])
            yield frame
