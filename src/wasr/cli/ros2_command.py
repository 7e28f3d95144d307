"""`wasr ros2`: the options become a NodeSpec; the library runs the node until Ctrl-C or SIGTERM."""

from __future__ import annotations

from pathlib import Path
from typing import Optional

import typer

from ..inference.sources.topics import PACINGS
from .app import EXIT_AT_ONCE, app
from .options import (BACKEND, CALIB, CLOCK_OFFSET, DEVICE, EDGE_TOLERANCE, FOXGLOVE, HOR, MAX_GAP, MIN_AREA, MODEL,
                      PITCH_OFFSET, QUANTIZED, RANDOM_WEIGHTS, ROLL_OFFSET, RUN, SIZE, TOPIC_IMU_ROTATION, WEIGHTS,
                      Backend, Device, _choices, live_view, open_detector)
from .progress import progress_bar

TOPICS, OUTPUTS = "Topics", "Outputs"  # panels
Pacing = _choices("Pacing", PACINGS)


@app.command()
def ros2(
    weights: Optional[str] = WEIGHTS,
    model: Optional[str] = MODEL,
    random_weights: bool = RANDOM_WEIGHTS,
    backend: Backend = BACKEND,
    device: Device = DEVICE,
    size: Optional[str] = SIZE,
    quantized: Optional[Path] = QUANTIZED,
    image_topic: str = typer.Option("/camera/image_raw", help="sensor_msgs/Image (rgb8, bgr8, mono8), or "
                                    "CompressedImage when it ends in /compressed", rich_help_panel=TOPICS),
    camera_info_topic: Optional[str] = typer.Option(None, help="sensor_msgs/CameraInfo (or --calib)",
                                                    rich_help_panel=TOPICS),
    imu_topic: Optional[str] = typer.Option(None, help="sensor_msgs/Imu: horizons from its orientation at each "
                                            "image's stamp", rich_help_panel=TOPICS),
    calib: Optional[Path] = CALIB,
    imu_rotation: str = TOPIC_IMU_ROTATION,
    roll_offset: float = ROLL_OFFSET,
    pitch_offset: float = PITCH_OFFSET,
    max_gap: float = MAX_GAP,
    clock_offset: float = CLOCK_OFFSET,
    camera_height: Optional[float] = typer.Option(None, help="the camera's height above the water (m): obstacles "
                                                  "get positions in metres (needs --imu-topic)", rich_help_panel=HOR),
    namespace: str = typer.Option("wasr", help="the outputs' namespace: /NAMESPACE/labels, ...",
                                  rich_help_panel=OUTPUTS),
    frame_id: Optional[str] = typer.Option(None, help="the outputs' header frame_id (default: the image's)",
                                           rich_help_panel=OUTPUTS),
    record: Optional[Path] = typer.Option(None, help="also write inputs and outputs to this MCAP bag, finished on "
                                          "stop", rich_help_panel=OUTPUTS),
    foxglove: Optional[str] = FOXGLOVE,
    edge_tolerance: float = EDGE_TOLERANCE,
    min_area: float = MIN_AREA,
    max_frames: Optional[int] = typer.Option(None, min=1, help="stop after this many frames (default: run until "
                                             "Ctrl-C or SIGTERM)", rich_help_panel=RUN),
    pacing: Pacing = typer.Option("fresh", help="fresh: when the newest image is older than a third of the camera's "
                                  "period, wait for the next (lower latency); newest: take it at once (more "
                                  "frames/s)", rich_help_panel=RUN),
) -> None:
    """Run as a ROS 2 node on DDS (Cyclone DDS; ROS_DOMAIN_ID and CYCLONEDDS_URI as every ROS 2 node).

    Segments the newest image of --image-topic (older ones are dropped, never queued) and publishes
    /wasr/labels, /wasr/overlay/compressed, /wasr/obstacles, /wasr/water_edge and /diagnostics.
    """
    from ..data import dds
    from ..inference.ros2 import Node, NodeSpec
    from ..models import get_config
    from ..models.resolve import model_to_run

    name = model_to_run(weights, model, random_weights)
    spec = NodeSpec.from_options(image_topic, camera_info_topic, imu_topic, calib, imu_rotation, roll_offset,
                                 pitch_offset, max_gap, camera_height, clock_offset, namespace=namespace,
                                 frame_id=frame_id, record=record, foxglove=foxglove, max_frames=max_frames,
                                 edge_tolerance=edge_tolerance, min_area=min_area, pacing=pacing.value)
    spec.check(get_config(name))  # topics the model cannot use: before it is built
    dds.require()  # so is a missing binding
    node = Node(open_detector(name, weights, backend, device, size, quantized), spec)
    typer.echo(f"wasr ros2: {name} ({node.detector.backend}) on {image_topic}, publishing under /{namespace} "
               f"(domain {node.participant.domain_id}){live_view(foxglove)}; Ctrl-C stops")
    with progress_bar(f"wasr ros2 ({node.detector.backend})") as progress:
        run = node.run(progress=progress)
    EXIT_AT_ONCE.set()  # the node closed its outputs and left the domain
    counts = node.counts
    typer.echo(f"{counts.received} frames in, {counts.published} out, {counts.dropped} dropped, "
               f"{sum(counts.malformed.values())} malformed messages" + (f"; recorded {record}" if record else ""))
    for problem in run.failed[:5]:
        typer.secho(f"failed: {problem}", fg=typer.colors.YELLOW, err=True)
    if run.failures > 5:
        typer.secho(f"failed: {run.failures - 5} more frames", fg=typer.colors.YELLOW, err=True)
