"""Where a prediction run takes each frame's horizon mask from (models with IMU input)."""

from __future__ import annotations

from dataclasses import dataclass, field
from pathlib import Path

from ..data.frames import Frame

from ..errors import InputError
from ..files import sha256
from ..data.horizon_masks import AngleOptions, AngleSource
from ..geometry.calibration import Calibration, load_calibration
from ..imageio import read_mask


@dataclass(frozen=True)
class HorizonSource:
    """Horizon masks on disk named as the frames (``imu_dir``, MaSTr1325's ``imus``), or roll and
    pitch per frame (``angles``) with the camera (``calibration``).

    ``key`` identifies the source in a run's settings (files by their digest), so that a
    rerun with another source redoes its frames instead of keeping the old ones.
    """

    imu_dir: Path | None = None
    angles: AngleSource | None = None
    calibration: Calibration | None = None
    key: dict = field(default_factory=dict)

    @classmethod
    def from_options(cls, imu_dir=None, calibration=None, angles: AngleOptions = AngleOptions(),
                     frame_times=None, source=None) -> HorizonSource | None:
        """The source the options name (None when they name none), checked before any frame is read;
        ``source``: the frames' folder (for MODS angles by sequence)."""
        if imu_dir is not None and angles.ways:
            raise InputError("give the horizon one way: --imu-dir, or angles (--imu-log, --mods-json, "
                             "--roll and --pitch) with --calib")
        if imu_dir is not None:
            imu_dir = Path(imu_dir)
            if not imu_dir.is_dir():
                raise InputError(f"{imu_dir}: no such folder of horizon masks (--imu-dir)")
            return cls(imu_dir=imu_dir, key={"imu_dir": str(imu_dir.resolve())})
        if not angles.ways:
            return None
        if calibration is None:
            raise InputError("horizons from angles need the camera: give --calib")
        camera = load_calibration(calibration)
        raw, offsets = angles.resolve(source)
        key = {"calibration": sha256(calibration), **angles.key(),
               "frame_times": sha256(frame_times) if frame_times else None}
        return cls(angles=lambda frame: offsets.apply(*raw(frame)), calibration=camera, key=key)

    def inputs(self, frame: Frame) -> dict:
        """The horizon keyword arguments of :meth:`Detector.detect` for ``frame`` (named as its mask)."""
        if self.imu_dir is not None:
            path = self.imu_dir / f"{frame.name}.png"
            mask = read_mask(path)
            h, w = frame.image.shape[:2]
            if mask.shape != (h, w):
                raise InputError(f"{path}: the horizon mask is {mask.shape[1]}x{mask.shape[0]} but its frame is "
                                 f"{w}x{h}; a mask must have its frame's size")
            return {"imu_mask": mask}
        roll, pitch = self.angles(frame)
        return {"roll": roll, "pitch": pitch, "calibration": self.calibration}


def require_horizons(config, horizons: HorizonSource | None, video: bool = False) -> dict:
    """Refuse, before the first frame, a run of an IMU model (its ``ModelCard``) without horizons;
    returns the source's key."""
    if horizons is None:
        if config.imu:
            where = "" if video else "--imu-dir (masks named as the frames), "
            raise InputError(f"{config.name} needs a horizon for every frame: give {where}--imu-log "
                             f"with --calib, or --roll/--pitch with --calib; or use the model without IMU input "
                             f"({config.pair!r})")
        return {}
    if video and horizons.imu_dir is not None:
        raise InputError("--imu-dir is for folders of frames; for a video give --imu-log or --roll/--pitch "
                         "with --calib")
    return horizons.key if config.imu else {}
