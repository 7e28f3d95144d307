"""Where a prediction run takes each frame's horizon mask from (models with IMU input)."""

from __future__ import annotations

from dataclasses import dataclass, field
from pathlib import Path

from ..data.frames import Frame
from ..data.horizon_masks import AngleSource, fixed_angles, logged_angles
from ..errors import InputError
from ..files import sha256
from ..geometry.calibration import Calibration, load_calibration
from ..geometry.imu import ImuLog, Offsets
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
    def from_options(cls, imu_dir=None, calibration=None, imu_log=None, roll: float | None = None,
                     pitch: float | None = None, units: str = "deg", clock_offset: float = 0.0,
                     max_gap: float = 1.0, roll_offset: float = 0.0, pitch_offset: float = 0.0,
                     frame_times=None) -> HorizonSource | None:
        """The source the options name (None when they name none), checked before any frame is read."""
        fixed = roll is not None or pitch is not None
        ways = [imu_dir is not None, imu_log is not None, fixed]
        if sum(ways) > 1:
            raise InputError("give the horizon one way: --imu-dir, --imu-log, or --roll and --pitch")
        if imu_dir is not None:
            imu_dir = Path(imu_dir)
            if not imu_dir.is_dir():
                raise InputError(f"{imu_dir}: no such folder of horizon masks (--imu-dir)")
            return cls(imu_dir=imu_dir, key={"imu_dir": str(imu_dir.resolve())})
        if not (imu_log is not None or fixed):
            return None
        if calibration is None:
            raise InputError("horizons from angles need the camera: give --calib")
        camera = load_calibration(calibration)
        key = {"calibration": sha256(calibration), "roll_offset": roll_offset, "pitch_offset": pitch_offset}
        if imu_log is not None:
            logged = logged_angles(ImuLog.from_csv(imu_log, units=units, max_gap_s=max_gap), clock_offset)
            key.update(imu_log=sha256(imu_log), units=units, clock_offset=clock_offset, max_gap=max_gap,
                       frame_times=sha256(frame_times) if frame_times else None)
        else:
            logged = fixed_angles(roll or 0.0, pitch or 0.0)
            key.update(roll=roll or 0.0, pitch=pitch or 0.0)
        offsets = Offsets(roll_offset, pitch_offset)
        return cls(angles=lambda frame: offsets.apply(*logged(frame)), calibration=camera, key=key)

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
