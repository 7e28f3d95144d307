"""`wasr models`, `inspect`, `export`, `quantize`, `benchmark`: the models and their backends."""

from __future__ import annotations

from pathlib import Path
from typing import Optional

import typer

from .app import app
from .options import Runtime, parse_size
from .progress import progress_bar

@app.command()
def models(pattern: str = typer.Argument("*", help="a model's name (its whole card), or a shell-style filter, "
                                                   "e.g. 'wasr_*_imu'")) -> None:
    """List the registered models' cards (a table); a model's name prints its whole card."""
    from ..models import describe_models

    typer.echo(describe_models(pattern))


@app.command()
def inspect(checkpoint: Path = typer.Argument(..., help="a .pth, Lightning .ckpt or .safetensors file, or an "
                                              ".onnx or OpenVINO .xml that wasr wrote")) -> None:
    """Tell which registered models a checkpoint fits, and show its metadata; of an exported or quantized
    model, the model card's facts it carries."""
    from ..models import inspect_checkpoint
    from ..models.described import describe_file

    if checkpoint.suffix.lower() in (".onnx", ".xml"):
        typer.echo("\n".join(describe_file(checkpoint)))
        return

    found = inspect_checkpoint(checkpoint)
    typer.echo("\n".join(found.lines()))
    if not found.fits:
        raise typer.Exit(code=1)


@app.command()
def export(
    out: Path = typer.Option(..., "--out", "-o", help="the .onnx file to write, or an existing folder to write "
                             "<model>.onnx in"),
    model: Optional[str] = typer.Option(None, help="registered model name (default: the one --weights holds)"),
    weights: Optional[str] = typer.Option(None, help="checkpoint to export, or 'published' (with --model)"),
    random_weights: bool = typer.Option(False, help="export --model with random weights (for trying it)"),
    size: Optional[str] = typer.Option(None, help="WIDTHxHEIGHT the graph is traced at (default: the model card's)"),
    dynamic_size: bool = typer.Option(False, help="let height and width vary (multiples of the card's size_multiple)"),
) -> None:
    """Export a model to ONNX (dynamic batch) and check it against PyTorch float32."""
    from ..inference.export import export_onnx
    from ..models.resolve import model_to_run

    name = model_to_run(weights, model, random_weights)
    report = export_onnx(name, out, weights, parse_size(size) if size else None, dynamic_size)
    typer.echo(f"wrote {report.path}: ONNX Runtime vs PyTorch float32 on {report.checked_on}: relative error "
               f"{report.relative_error:.2e}, argmax agreement {report.argmax_agreement:.2%}")


@app.command()
def quantize(
    out: Path = typer.Option(..., "--out", "-o", help="the .xml file to write (OpenVINO IR; its .bin and .json "
                             "beside it), or an existing folder to write <model>-int8.xml in"),
    weights: Optional[str] = typer.Option(None, help="checkpoint to quantize, or 'published' (with --model)"),
    model: Optional[str] = typer.Option(None, help="registered model name (default: the one --weights holds)"),
    random_weights: bool = typer.Option(False, help="quantize --model with random weights (for trying it)"),
    size: Optional[str] = typer.Option(None, help="working size WIDTHxHEIGHT (default: the model card's)"),
    frames: Optional[Path] = typer.Option(None, help="folder of calibration frames (default: generated scenes)"),
    imu_dir: Optional[Path] = typer.Option(None, help="with --frames, for IMU models: their horizon masks, named "
                                           "as the frames"),
    count: int = typer.Option(16, min=1, help="calibration frames (the first COUNT of --frames, sorted)"),
    min_agreement: Optional[float] = typer.Option(None, min=0.0, max=1.0, help="keep the layers that cost most "
                                                  "agreement float32 until int8 agrees this much with float32 on "
                                                  "the calibration frames, e.g. 0.995 (slow: minutes to hours)"),
    overwrite: bool = typer.Option(False, help="replace a quantized model already at --out"),
) -> None:
    """Quantize a model to int8 (OpenVINO IR) for the openvino-int8 backend, and record its calibration
    frames, agreement with float32 and latency beside it (a .json)."""
    from ..inference.quantize import quantize_model
    from ..models.resolve import model_to_run

    with progress_bar("quantizing: calibration") as progress:
        report = quantize_model(model_to_run(weights, model, random_weights), out, weights,
                                parse_size(size) if size else None, frames, imu_dir, count, min_agreement, overwrite,
                                progress)
    typer.echo(report.summary())
    for warning in report.warnings():
        typer.secho(f"warning: {warning}", fg=typer.colors.YELLOW, err=True)


@app.command()
def benchmark(
    model: str = typer.Option("wasr_resnet18_imu", help="registered model name"),
    size: Optional[str] = typer.Option(None, help="working size WIDTHxHEIGHT (default: the model card's)"),
    backend: Optional[list[Runtime]] = typer.Option(None, help="backends (default: all installed); the first is "
                                                               "the reference"),
    repeats: int = typer.Option(5, min=1, help="timed runs per backend (after one warm-up)"),
    weights: Optional[Path] = typer.Option(None, help="checkpoint (agreement is most telling on trained weights)"),
    fit_steps: int = typer.Option(0, min=0, help="without --weights: first fit the random weights to generated "
                                                 "scenes for this many steps"),
) -> None:
    """Latency, fps, GFLOP/s and agreement with float32 of each backend on this machine."""
    from ..benchmark import benchmark_lines

    lines = benchmark_lines(model, parse_size(size) if size else None, [b.value for b in backend or ()], repeats,
                            str(weights) if weights else None, fit_steps)
    for line in lines:
        typer.echo(line)
