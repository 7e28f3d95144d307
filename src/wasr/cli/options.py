"""What the commands share: choices, the model, camera and angle options, sizes, help panels."""

from __future__ import annotations

from enum import Enum

import typer

from .. import postprocess
from ..data import SYNTH_LAYOUTS
from ..errors import InputError
from ..evaluation.options import OffsetSource
from ..inference.registry import SPECS


def _choices(name: str, values) -> type[Enum]:
    """An Enum of string choices, so that --help and shell completion list them."""
    return Enum(name, {v.replace("-", "_"): v for v in values}, type=str)


MaskColours = _choices("MaskColours", ("lars", "mods", "modd2", "labels"))
SourceLayout = _choices("SourceLayout", ("tree", "mods"))
SynthLayout = _choices("SynthLayout", SYNTH_LAYOUTS)
Units = _choices("Units", ("deg", "rad"))
Backend = _choices("Backend", ("auto", *SPECS))
Device = _choices("Device", ("auto", "cpu", "cuda"))
Runtime = _choices("Runtime", SPECS)


SRC, MOD, HOR, OUT, BAG, RUN = "Source", "Model", "Horizon and geometry", "Outputs", "ROS 2 bags", "Run"  # panels

# Options of `wasr horizon` and `wasr predict`: the camera and where each frame's roll and pitch come from.
CALIB_HELP = "camera calibration: OpenCV/MODS YAML (M1, D1), or YAML/JSON with fx, fy, cx, cy"
CALIB = typer.Option(None, "--calib", "-c", help=CALIB_HELP, rich_help_panel=HOR)
IMU_LOG = typer.Option(None, help="CSV timestamp,roll,pitch: angles at each frame's time", rich_help_panel=HOR)
MODS_JSON = typer.Option(None, help="MODS mods.json: angles per frame of a MODS sequence", rich_help_panel=HOR)
SEQUENCE = typer.Option(None, help="with --mods-json: the sequence folder (default: the folder above SOURCE)",
                        rich_help_panel=HOR)
ROLL = typer.Option(None, help="fixed roll in degrees for every frame", rich_help_panel=HOR)
PITCH = typer.Option(None, help="fixed pitch in degrees for every frame", rich_help_panel=HOR)
IMU_UNITS = typer.Option(Units.deg, help="units of the IMU log's angles", rich_help_panel=HOR)
CLOCK_OFFSET = typer.Option(0.0, help="seconds added to frame times to reach the log's clock", rich_help_panel=HOR)
FRAME_TIMES = typer.Option(None, help="frame times of a folder of images: a CSV frame,timestamp, or 'names' (each "
                           "file name is its time in seconds); without it images have no time (a video's frames "
                           "take their presentation times)", rich_help_panel=HOR)
MAX_GAP = typer.Option(1.0, help="longest IMU dropout (s) to interpolate across", rich_help_panel=HOR)
ROLL_OFFSET = typer.Option(0.0, help="mounting roll of the camera (deg), subtracted", rich_help_panel=HOR)
PITCH_OFFSET = typer.Option(0.0, help="mounting pitch of the camera (deg), subtracted", rich_help_panel=HOR)
OFFSETS = typer.Option(OffsetSource.NONE, help="with --mods-json: the sequence's mounting offsets from the MODS "
                       "toolkit's table (toolkit) or the dataset's imu_offsets.json (file); none: only "
                       "--roll-offset/--pitch-offset", rich_help_panel=HOR)

# Options of `wasr predict` and `wasr ros2`: the model and how it runs.
WEIGHTS = typer.Option(None, help="checkpoint (.pth, Lightning .ckpt or .safetensors), or 'published' (the card's "
                       "released weights, with --model)", rich_help_panel=MOD)
MODEL = typer.Option(None, help="registered model name (default: the one --weights holds)", rich_help_panel=MOD)
RANDOM_WEIGHTS = typer.Option(False, help="run --model with random weights (for trying the pipeline)",
                              rich_help_panel=MOD)
BACKEND = typer.Option(Backend.auto, help="auto: the fastest that agrees with float32 (torch is float32 PyTorch), "
                       "measured once per machine and model and cached", rich_help_panel=MOD)
DEVICE = typer.Option(Device.auto, help="where the network runs (auto: cuda when there is one)", rich_help_panel=MOD)
SIZE = typer.Option(None, help="working size WIDTHxHEIGHT (default: the model card's)", rich_help_panel=MOD)
QUANTIZED = typer.Option(None, help="an int8 model `wasr quantize` wrote (its .xml), run by openvino-int8 "
                         "(--backend auto or openvino-int8)", rich_help_panel=MOD)
_ROTATION = ("quaternion x,y,z,w of the IMU frame in the camera's body frame (x forward, y left, z up); identity: "
             "the IMU's axes are the camera's")
IMU_ROTATION = typer.Option("0,0,0,1", help=f"bag: {_ROTATION}", rich_help_panel=BAG)
TOPIC_IMU_ROTATION = typer.Option("0,0,0,1", help=_ROTATION, rich_help_panel=HOR)

EDGE_TOLERANCE = typer.Option(postprocess.EDGE_TOLERANCE, help="simplify the water edge in detections.jsonl, bags "
                              "and topics to this many pixels (Douglas-Peucker; 0: a vertex per column)",
                              rich_help_panel=OUT)
MIN_AREA = typer.Option(postprocess.MIN_AREA, help="drop obstacle boxes smaller than this many pixels (their area "
                        "in frame pixels)", rich_help_panel=OUT)
FOXGLOVE = typer.Option(None, help="[HOST:]PORT: also serve a Foxglove live view there (host 127.0.0.1 unless "
                        "given)", rich_help_panel=OUT)
WORKERS = typer.Option(2, min=1, help="processes scoring frames in parallel")  # of `wasr demo` and `wasr evaluate`


def angle_options(imu_log, mods_json, sequence, roll, pitch, imu_units, clock_offset, max_gap, roll_offset,
                  pitch_offset, offsets):
    """The angle options as the library takes them."""
    from ..data.horizon_masks import AngleOptions

    return AngleOptions(imu_log, mods_json, sequence, roll, pitch, imu_units.value, clock_offset, max_gap,
                        roll_offset, pitch_offset, offsets.value)


def parse_size(text: str) -> tuple[int, int]:
    """'640x480' -> (640, 480), width first."""
    try:
        width, height = (int(v) for v in text.lower().split("x"))
    except ValueError:
        width = height = 0
    if width <= 0 or height <= 0:
        raise InputError(f"--size {text!r}: give the size as WIDTHxHEIGHT of positive whole numbers, e.g. 512x384")
    return width, height


def open_detector(name: str, weights, backend, device, size, quantized):
    """The Detector of the model options; says what ``--backend auto`` chose."""
    from ..inference.detector import Detector

    detector = Detector(name, weights, backend=backend.value, device=device.value,
                        size=parse_size(size) if size else None, quantized=quantized,
                        notify=lambda text: typer.echo(text, err=True))
    if detector.network.trained_size:
        w, h = detector.size
        typer.echo(f"working size {w}x{h}: the size the weights were trained at (--size to change it)")
    if detector.trials:
        cached = " (cached: measured earlier on this machine)" if detector.cached_choice else ""
        typer.echo(f"backend auto chose {detector.backend}{cached}: " + "; ".join(map(str, detector.trials)))
    return detector


def live_view(foxglove: str | None) -> str:
    """What a run's first line says of its ``--foxglove`` view ("" without one)."""
    if foxglove is None:
        return ""
    from ..inference.sinks.foxglove import address

    host, port = address(foxglove)
    return f"; Foxglove live view on ws://{host}:{port}" if port else f"; Foxglove live view on {host}, a free port"
