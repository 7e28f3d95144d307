"""A MODS folder (``layout="mods"``, :class:`~wasr.data.mods.ModsLayout`): every kept frame of mods.json
with its horizon mask from ``imus/``, written where ``wasr evaluate --protocol mods`` reads it
(``<sequence>/<frame>.png`` in the MODS palette); resumed frame by frame."""

from __future__ import annotations

from ...data.frames import Frame
from ...data.mods import ModsLayout
from ...errors import InputError
from ...imageio import read_image, read_mask
from ..runs import selection
from .base import register_source


@register_source
class Mods:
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
        self.frames = list(spec.selection.apply(ModsLayout(spec.source, coverage=False).frames))  # all checked first
        self.imu, self.origin, self.total = card.imu, spec.source, len(self.frames)
        self.settings = {"layout": "mods", "palette": "mods", **selection(spec.selection)}

    def __iter__(self):
        for index, entry in enumerate(self.frames):
            frame = Frame(entry.name, index, None, sequence=entry.sequence, path=f"{entry.sequence}/{entry.name}",
                          read=lambda entry=entry: read_image(entry.image), files=(entry.image,))
            if self.imu:
                frame.with_inputs(lambda _, entry=entry: {"imu_mask": read_mask(entry.imu)}, [entry.imu])
            yield frame

    def finish(self, run) -> None:
        pass

    def close(self) -> None:
        pass
