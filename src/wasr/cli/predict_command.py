"""`wasr predict`: the options, grouped in panels, become a PredictSpec; the library runs it."""

from __future__ import annotations

from pathlib import Path
from typing import List, Optional

import typer
from typer.core import TyperCommand

from ..evaluation.options import OffsetSource
from .app import app
from .options import (BACKEND, BAG, CALIB, CLOCK_OFFSET, DEVICE, EDGE_TOLERANCE, FOXGLOVE, FRAME_TIMES, HOR, IMU_LOG,
                      IMU_ROTATION, IMU_UNITS, MAX_GAP, MIN_AREA, MODEL, MODS_JSON, OFFSETS, OUT, PITCH, PITCH_OFFSET,
                      QUANTIZED, RANDOM_WEIGHTS, ROLL,
                      ROLL_OFFSET, RUN, SEQUENCE, SIZE, SRC, WEIGHTS, Backend, Device, MaskColours, SourceLayout,
                      Units, angle_options, live_view, open_detector, parse_size)
from .progress import progress_bar


class _BareRay(TyperCommand):
    """``--ray`` alone is ``--ray local``: the word after it is its address only when it is one
    (:func:`~wasr.inference.cluster.takes_address`), so that a source after a bare ``--ray`` stays a source."""

    def parse_args(self, ctx, args):
        from ..inference.cluster import takes_address

        args = list(args)
        for i, arg in enumerate(args):
            if arg == "--":
                break
            if arg == "--ray" and (i + 1 == len(args) or not takes_address(args[i + 1])):
                args[i] = "--ray=local"
        return super().parse_args(ctx, args)


@app.command(cls=_BareRay)
def predict(
    sources: List[str] = typer.Argument(..., metavar="SOURCE...", help="an image, a folder (recursive), a glob, a "
                                        "video, a camera (0, /dev/video0), a stream URL (rtsp://, http://), a ROS 2 "
                                        "bag (.mcap, .db3), or a MODS folder; several (or --ray, --shard-frames): "
                                        "each into --out/<its name>, a glob naming each match"),
    source_layout: SourceLayout = typer.Option(SourceLayout.tree, help="tree (outputs mirror SOURCE), or mods: "
                                               "SOURCE is a MODS folder; write what `wasr evaluate` reads",
                                               rich_help_panel=SRC),
    stride: int = typer.Option(1, min=1, help="keep every N-th frame of the source", rich_help_panel=SRC),
    max_frames: Optional[int] = typer.Option(None, min=1, help="stop after this many frames (a live source runs "
                                             "until Ctrl-C otherwise)", rich_help_panel=SRC),
    weights: Optional[str] = WEIGHTS,
    model: Optional[str] = MODEL,
    random_weights: bool = RANDOM_WEIGHTS,
    backend: Backend = BACKEND,
    device: Device = DEVICE,
    size: Optional[str] = SIZE,
    quantized: Optional[Path] = QUANTIZED,
    imu_dir: Optional[Path] = typer.Option(None, help="horizon masks with the frames' names (MaSTr1325 style)",
                                           rich_help_panel=HOR),
    calib: Optional[Path] = CALIB,
    imu_log: Optional[Path] = IMU_LOG,
    mods_json: Optional[Path] = MODS_JSON,
    sequence: Optional[str] = SEQUENCE,
    roll: Optional[float] = ROLL,
    pitch: Optional[float] = PITCH,
    imu_units: Units = IMU_UNITS,
    clock_offset: float = CLOCK_OFFSET,
    frame_times: Optional[str] = FRAME_TIMES,
    max_gap: float = MAX_GAP,
    roll_offset: float = ROLL_OFFSET,
    pitch_offset: float = PITCH_OFFSET,
    offsets: OffsetSource = OFFSETS,
    camera_height: Optional[float] = typer.Option(None, help="the camera's height above the water (m): with the "
                                                  "angles and --calib, obstacles in detections.jsonl get range_m, "
                                                  "bearing_deg, range_error_m, the water edge edge_distance_m",
                                                  rich_help_panel=HOR),
    out: Path = typer.Option(..., "--out", "-o", help="output folder; its tree mirrors SOURCE", rich_help_panel=OUT),
    palette: MaskColours = typer.Option(MaskColours.lars, help="mask colours, or labels (class ids)",
                                        rich_help_panel=OUT),
    overlay: bool = typer.Option(False, help="also write overlays (water tinted, edge pink, boxes yellow)",
                                 rich_help_panel=OUT),
    masks: bool = typer.Option(False, help="video, camera, stream: also write each frame's mask (in --palette)",
                               rich_help_panel=OUT),
    edge_tolerance: float = EDGE_TOLERANCE,
    min_area: float = MIN_AREA,
    coco: Optional[Path] = typer.Option(None, help="also write the obstacles to this COCO file (images, categories "
                                        "and annotations with a score), whole at the end of the run",
                                        rich_help_panel=OUT),
    foxglove: Optional[str] = FOXGLOVE,
    image_topic: Optional[str] = typer.Option(None, help="bag: the sensor_msgs/Image or CompressedImage topic",
                                              rich_help_panel=BAG),
    imu_topic: Optional[str] = typer.Option(None, help="bag: the sensor_msgs/Imu topic (horizons from its "
                                            "orientation at each image's stamp)", rich_help_panel=BAG),
    camera_info_topic: Optional[str] = typer.Option(None, help="bag: the sensor_msgs/CameraInfo topic (or --calib)",
                                                    rich_help_panel=BAG),
    imu_rotation: str = IMU_ROTATION,
    overwrite: bool = typer.Option(False, help="replace outputs that an earlier run with other settings left in "
                                   "--out (only files wasr wrote are removed)", rich_help_panel=RUN),
    max_pixels: Optional[int] = typer.Option(None, min=1, help="refuse larger frames, before decoding them "
                                             "(default 64,000,000)", rich_help_panel=RUN),
    ray: Optional[str] = typer.Option(None, "--ray", metavar="[ADDRESS]", help="run the sources on Ray: alone or "
                                      "local, a Ray started for the run (on 127.0.0.1); auto, ray://HOST:PORT or "
                                      "HOST:PORT, a running cluster", rich_help_panel=RUN),
    workers: int = typer.Option(2, min=1, help="--ray: workers, each holding one model", rich_help_panel=RUN),
    worker_threads: int = typer.Option(1, min=1, help="--ray: CPU threads of each worker", rich_help_panel=RUN),
    shard_frames: Optional[int] = typer.Option(None, min=1, help="split each image folder into tasks of this many "
                                               "frames", rich_help_panel=RUN),
) -> None:
    """Segment frames and write masks, overlays and detections (detections.jsonl).

    A rerun into the same --out with the same settings continues where the last one stopped.
    Ctrl-C finishes the frame in hand and closes every output (how a camera or stream run ends).
    """
    from ..inference.predict import predict as run_predict, prepare
    from ..inference.runs import process_age
    from ..inference.spec import PredictSpec
    from ..models import get_config
    from ..models.resolve import model_to_run

    name = model_to_run(weights, model, random_weights)
    options = dict(imu_dir=imu_dir, calib=calib, camera_height=camera_height, frame_times=frame_times,
                   angles=angle_options(imu_log, mods_json, sequence, roll, pitch, imu_units, clock_offset, max_gap,
                                        roll_offset, pitch_offset, offsets), image_topic=image_topic,
                   imu_topic=imu_topic, camera_info_topic=camera_info_topic, imu_rotation=imu_rotation,
                   stride=stride, max_frames=max_frames, palette=palette.value, overlay=overlay, masks=masks,
                   layout=source_layout.value, overwrite=overwrite, max_pixels=max_pixels,
                   edge_tolerance=edge_tolerance, min_area=min_area, foxglove=foxglove, coco=coco)
    if len(sources) > 1 or ray or shard_frames:
        from ..inference.many import DetectorOptions, predict_many

        detector = DetectorOptions(name, weights, backend.value, device.value, parse_size(size) if size else None,
                                   str(quantized) if quantized else None)
        with progress_bar("predicting" + (f" on Ray ({workers} workers)" if ray else ""), "sources") as progress:
            many = predict_many(sources, out, detector, ray=ray, workers=workers, threads=worker_threads,
                                shard_frames=shard_frames, progress=progress, **options)
        _finish(*many.summary())
        return
    spec = PredictSpec.from_options(sources[0], out, **options)
    opened = prepare(spec, get_config(name))  # a bag's topics, a camera that fails: before the model is built
    detector = open_detector(name, weights, backend, device, size, quantized)
    if foxglove:
        typer.echo(f"wasr predict: {name} ({detector.backend}){live_view(foxglove)}")
    with progress_bar(f"predicting ({detector.backend})" + (", Ctrl-C stops" if opened.live else "")) as progress:
        run = run_predict(detector, spec, progress, opened)
    _finish(*run.summary(out, detector.backend, process_age(), opened.resume))


def _finish(lines: list[str], problems: list[str], code: int) -> None:
    """Say what a run did and what went wrong; exit with ``code``."""
    typer.echo("\n".join(lines))
    for problem in problems:
        typer.secho(problem, fg=typer.colors.YELLOW, err=True)
    if code:
        raise typer.Exit(code=code)
