"""Where a prediction run takes each frame's horizon mask (models with IMU input) and camera
geometry (obstacles in metres, any model) from."""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from pathlib import Path

from ..data.frames import NAME_TIMES, Frame

from ..errors import InputError
from ..files import sha256
from ..data.horizon_masks import AngleOptions, AngleSource
from ..geometry.calibration import Calibration, load_calibration
from ..imageio import read_mask
from ..masks import require_size


@dataclass(frozen=True)
class HorizonSource:
    """Horizon masks on disk named as the frames (``imu_dir``, MaSTr1325's ``imus``), or roll and
    pitch per frame (``angles``) with the camera (``calibration``).

    With ``camera_height`` (metres above the water; angles and calibration needed) every
    frame's obstacles get metres, whatever the model.  ``key`` identifies the source in a
    run's settings (files by their digest), so that a rerun with another source redoes its
    frames instead of keeping the old ones.
    """

    imu_dir: Path | None = None
    angles: AngleSource | None = None
    calibration: Calibration | None = None
    camera_height: float | None = None
    key: dict = field(default_factory=dict)

    @classmethod
    def from_options(cls, imu_dir=None, calibration=None, angles: AngleOptions = AngleOptions(),
                     frame_times=None, source=None, camera_height: float | None = None) -> HorizonSource | None:
        """The source the options name (None when they name none), checked before any frame is read;
        ``source``: the frames' folder (for MODS angles by sequence)."""
        if imu_dir is not None and angles.ways:
            raise InputError("give the horizon one way: --imu-dir, or angles (--imu-log, --mods-json, "
                             "--roll and --pitch) with --calib")
        if camera_height is not None:
            if not (math.isfinite(camera_height) and camera_height > 0):
                raise InputError(f"--camera-height {camera_height:g}: give the camera's height above the water "
                                 "in metres, a positive number")
            if not angles.ways:
                raise InputError("--camera-height needs the camera's roll and pitch (--imu-log, --mods-json or "
                                 "--roll/--pitch) and --calib; horizon masks (--imu-dir) carry no angles")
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
               "frame_times": None if frame_times is None else
               frame_times if str(frame_times) == NAME_TIMES else sha256(frame_times)}
        if camera_height is not None:
            key["camera_height"] = camera_height
        return cls(angles=lambda frame: offsets.apply(*raw(frame)), calibration=camera, camera_height=camera_height,
                   key=key)

    def wanted(self, config) -> bool:
        """Does a model (its ``ModelCard``) use this source: for its IMU input, or for metres?"""
        return bool(config.imu) or self.camera_height is not None

    def inputs(self, frame: Frame) -> dict:
        """The horizon (and camera height) keyword arguments of :meth:`Detector.detect` for ``frame``."""
        if self.imu_dir is not None:
            path = self.imu_dir / f"{frame.name}.png"
            mask = read_mask(path)
            require_size(mask, frame.image.shape, "horizon mask", where=path,
                         hint="; a mask must have its frame's size")
            return {"imu_mask": mask}
        roll, pitch = self.angles(frame)
        return {"roll": roll, "pitch": pitch, "calibration": self.calibration, "camera_height": self.camera_height}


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
    return horizons.key if horizons.wanted(config) else {}
