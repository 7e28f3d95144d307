"""IMU readings: CSV logs with interpolation, MODS mods.json, mounting offsets."""

import json
import math

import numpy as np
import pytest

from wasr.data.mods import read_mods_angles
from wasr.geometry import ImuError, ImuLog, Offsets, mods_offsets


def write_log(tmp_path, text, name="imu.csv"):
    path = tmp_path / name
    path.write_text(text)
    return path


def test_interpolates_between_samples(tmp_path):
    log = ImuLog.from_csv(write_log(tmp_path, "timestamp,roll,pitch\n0.0,1.0,-2.0\n0.5,3.0,-1.0\n1.0,2.0,0.0\n"))
    roll, pitch = log.at([0.0, 0.25, 0.75, 1.0])
    assert np.allclose(roll, [1.0, 2.0, 2.5, 2.0]) and np.allclose(pitch, [-2.0, -1.5, -0.5, 0.0])


def test_columns_are_found_by_name_and_rows_sorted_by_time(tmp_path):
    log = ImuLog.from_csv(write_log(tmp_path, "pitch,yaw,Timestamp,roll\n1,9,2.0,4\n0,9,1.0,2\n"))
    roll, pitch = log.at(1.5)
    assert roll[0] == pytest.approx(3.0) and pitch[0] == pytest.approx(0.5)


def test_radians_are_converted(tmp_path):
    log = ImuLog.from_csv(write_log(tmp_path, f"timestamp,roll,pitch\n0,{math.pi / 60},0\n1,{math.pi / 60},0\n"),
                          units="rad")
    assert log.at(0.5)[0][0] == pytest.approx(3.0)
    with pytest.raises(ValueError, match="units must be 'deg' or 'rad'"):
        ImuLog.from_csv(tmp_path / "imu.csv", units="grad")


def test_nan_and_empty_samples_are_skipped_and_bridged(tmp_path):
    log = ImuLog.from_csv(write_log(tmp_path, "timestamp,roll,pitch\n0.0,0,0\n0.1,nan,5\n0.2,,7\n0.4,4,4\n"))
    assert len(log.times) == 2
    assert log.at(0.2)[0][0] == pytest.approx(2.0)


def test_a_dropout_longer_than_max_gap_is_an_error(tmp_path):
    log = ImuLog.from_csv(write_log(tmp_path, "timestamp,roll,pitch\n0,0,0\n1,1,1\n5,5,5\n"), max_gap_s=1.5)
    assert log.at(0.5)[0][0] == pytest.approx(0.5)
    assert log.at(5.0)[0][0] == pytest.approx(5.0)  # exactly on a sample after the gap
    with pytest.raises(ImuError, match=r"around frame time 3.000 s are 4 s apart, more than the 1.5 s allowed"):
        log.at(3.0)


def test_times_outside_the_log_are_errors(tmp_path):
    log = ImuLog.from_csv(write_log(tmp_path, "timestamp,roll,pitch\n10,0,0\n11,1,1\n"))
    with pytest.raises(ImuError, match=r"imu.csv: frame time 9.500 s is outside the IMU log \(10.000 to 11.000 s\)"):
        log.at([10.5, 9.5])
    with pytest.raises(ImuError, match="outside the IMU log"):
        log.at(math.nan)


@pytest.mark.parametrize("text, message", [
    ("", "the IMU log is empty"),
    ("time,r,p\n0,0,0\n", "must name the columns timestamp, roll, pitch"),
    ("timestamp,roll,pitch\n0,0,0\n1,abc,0\n", "line 3: expected numbers"),
    ("timestamp,roll,pitch\n0,0,0\n,1,1\n", "line 3: the timestamp is missing"),
    ("timestamp,roll,pitch\n0,nan,0\n1,,2\n", "no complete IMU samples"),
    ("timestamp,roll,pitch\n0,0,0\n0,1,1\n", "two samples share the timestamp 0"),
])
def test_broken_logs_name_the_file_and_line(tmp_path, text, message):
    with pytest.raises(ImuError, match=message) as error:
        ImuLog.from_csv(write_log(tmp_path, text))
    assert "imu.csv" in str(error.value)


def test_missing_log(tmp_path):
    with pytest.raises(FileNotFoundError, match="IMU log not found"):
        ImuLog.from_csv(tmp_path / "none.csv")


def mods_json(tmp_path, frames):
    data = {"dataset": {"sequences": [{"path": "/kope100-00006790-00007090/frames/", "num_frames": len(frames),
                                       "exhaustive": 1, "frames": frames}]}}
    path = tmp_path / "mods.json"
    path.write_text(json.dumps(data))
    return path


def test_reads_roll_and_pitch_from_mods_json(tmp_path):
    path = mods_json(tmp_path, [{"image_file_name": "00006790L.jpg", "roll": 1.5, "pitch": -3.25},
                                {"image_file_name": "00006800L.jpg", "roll": 0.5, "pitch": 2}])
    angles = read_mods_angles(path)
    assert angles == {"kope100-00006790-00007090": {"00006790L": (1.5, -3.25), "00006800L": (0.5, 2.0)}}


def test_mods_json_with_a_missing_angle_is_refused(tmp_path):
    path = mods_json(tmp_path, [{"image_file_name": "00006790L.jpg", "roll": None, "pitch": 1}])
    with pytest.raises(ImuError, match="frame 00006790L: roll/pitch missing"):
        read_mods_angles(path)
    path.write_text('{"sequences": []}')
    with pytest.raises(ImuError, match="not a MODS annotation file"):
        read_mods_angles(path)


def test_mounting_offsets_are_subtracted():
    assert Offsets(roll=1.0, pitch=-2.0).apply(3.0, 3.0) == (2.0, 5.0)
    first = mods_offsets(1)  # the MODS toolkit's table, radians turned into degrees
    assert first.pitch == pytest.approx(math.degrees(-0.073)) and first.roll == pytest.approx(math.degrees(0.039))
    assert mods_offsets(70).roll == pytest.approx(math.degrees(0.059))
    with pytest.raises(ValueError, match="start at 1"):
        mods_offsets(0)
