"""`wasr horizon`, `synth`, `synth-sheet`: horizon masks and synthetic data."""

from __future__ import annotations

from pathlib import Path
from typing import Optional

import typer

from ..evaluation.options import OffsetSource
from .app import app
from .options import (CALIB_HELP, CLOCK_OFFSET, FRAME_TIMES, IMU_LOG, IMU_UNITS, MAX_GAP, MODS_JSON, OFFSETS, PITCH,
                      PITCH_OFFSET, ROLL, ROLL_OFFSET, SEQUENCE, SynthLayout, Units, angle_options, parse_size)
from .progress import progress_bar

@app.command()
def horizon(
    source: str = typer.Argument(..., help="a folder of frames (recursive), one image, a glob, or a video"),
    calib: Path = typer.Option(..., "--calib", "-c", help=CALIB_HELP),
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
    out: Path = typer.Option(..., "--out", "-o", help="output folder of the masks (never inside a dataset by "
                             "default: give it, e.g. an imus/ folder of your own)"),
    overlay_dir: Optional[Path] = typer.Option(None, help="also write the frames with the horizon drawn, here"),
    overwrite: bool = typer.Option(False, help="replace the masks an earlier `wasr horizon` wrote there"),
) -> None:
    """Write 0/1 horizon masks (MaSTr1325 'imus' naming) from a calibration and IMU angles."""
    from ..data.horizon_masks import write_source_masks

    angles = angle_options(imu_log, mods_json, sequence, roll, pitch, imu_units, clock_offset, max_gap, roll_offset,
                     pitch_offset, offsets)
    with progress_bar("horizon masks") as progress:
        run = write_source_masks(source, calib, angles, out, overlay_dir, frame_times, overwrite, progress)
    typer.echo("\n".join(run.lines()))


@app.command()
def synth(
    layout: SynthLayout = typer.Option(..., help="the dataset layout to write"),
    out: Path = typer.Option(..., "--out", "-o", help="output folder"),
    frames: int = typer.Option(20, min=1, help="frames (per sequence for mods)"),
    seed: int = typer.Option(0, help="same seed, same bytes"),
    size: str = typer.Option("512x384", help="WIDTHxHEIGHT, e.g. 1278x958"),
    num_sequences: int = typer.Option(2, min=1, help="MODS: how many sequences"),
    fps: float = typer.Option(10.0, help="frame rate of sequences (mods, video, rosbag) and of context frames"),
    context: int = typer.Option(0, min=0, help="mastr, lars: also the frames before each one, for temporal "
                                "models such as WaSR-T (mastr: images_hist/NAME_<k-1>.jpg; lars: images_seq/)"),
    overwrite: bool = typer.Option(False, help="replace an earlier `wasr synth` output in --out (only its files "
                                   "are removed)"),
) -> None:
    """Generate synthetic maritime frames with full ground truth in a real dataset's layout."""
    from ..data.synthetic.writers import write_layout

    width, height = parse_size(size)
    with progress_bar(f"synthetic {layout.value}") as progress:
        total = write_layout(layout.value, out, frames, seed, (width, height), num_sequences, fps, context, overwrite,
                             progress)
    typer.echo(f"wrote {total} {layout.value} frames ({width}x{height}, seed {seed}) to {out}")


@app.command("synth-sheet")
def synth_sheet(
    out: Path = typer.Argument(Path("docs/synthetic_scenes.png"), help="PNG to write"),
    frames: int = typer.Option(8, min=1, help="how many scenes"),
    seed: int = typer.Option(1, help="generator seed"),
) -> None:
    """A contact sheet of generated frames beside their labels, boxes and water edges."""
    from ..data.synthetic.writers import write_sheet

    typer.echo(f"wrote {write_sheet(out, frames, seed)} ({frames} scenes, seed {seed})")
