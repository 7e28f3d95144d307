"""`wasr models`, `inspect`, `export`, `quantize`, `benchmark`: the models and their backends."""

from __future__ import annotations

from pathlib import Path
from typing import Optional

import typer

from ..errors import InputError, MissingPackage
from .app import app, fail
from .options import Runtime, parse_size

@app.command()
def models(pattern: str = typer.Argument("*", help="a model's name (its whole card), or a shell-style filter, "
                                                   "e.g. 'wasr_*_imu'")) -> None:
    """List the registered models' cards (a table); a model's name prints its whole card."""
    from ..models import describe_models

    typer.echo(describe_models(pattern))


@app.command()
def inspect(checkpoint: Path = typer.Argument(..., help="a .pth, Lightning .ckpt or .safetensors file")) -> None:
    """Tell which registered models a checkpoint fits, and show its metadata."""
    from ..models import inspect_checkpoint

    found = inspect_checkpoint(checkpoint)
    typer.echo("\n".join(found.lines()))
    if not found.fits:
        raise typer.Exit(code=1)


@app.command()
def export(
    out: Path = typer.Option(..., "--out", "-o", help="the .onnx file to write, or an existing folder to write "
                             "<model>.onnx in"),
    model: str = typer.Option("wasr_resnet101_imu", help="registered model name"),
    weights: Optional[Path] = typer.Option(None, help="checkpoint to export"),
    size: Optional[str] = typer.Option(None, help="WIDTHxHEIGHT the graph is traced at (default: the model card's)"),
    dynamic_size: bool = typer.Option(False, help="let height and width vary (multiples of the card's size_multiple)"),
) -> None:
    """Export a model to ONNX (dynamic batch) and check it against PyTorch float32."""
    from ..inference.export import export_onnx

    report = export_onnx(model, out, str(weights) if weights else None, parse_size(size) if size else None, dynamic_size)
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
    from ..inference.detector import AGREEMENT_FRAMES, AGREEMENT_NEEDED, Detector
    from ..inference.quantize import calibration_frames, generated_calibration, quantized_paths
    from ..models import get_config

    from ..models.resolve import model_to_run

    name = model_to_run(weights, model, random_weights)
    xml = quantized_paths(out, name)[0]  # a bad name is refused before the (slow) work
    if not overwrite and (there := [p.name for p in quantized_paths(xml, name) if p.exists()]):
        raise InputError(f"{xml}: a quantized model is already there ({', '.join(there)}); give --overwrite to "
                         "replace it, or another --out")
    config = get_config(name)
    if frames is None and imu_dir is not None:
        raise InputError("--imu-dir gives the horizon masks of --frames: give --frames too")
    working = parse_size(size) if size else config.size
    calibration = (calibration_frames(frames, imu_dir, count, config.imu) if frames is not None
                   else generated_calibration(working, count, config.imu))
    detector = Detector(name, weights, backend="openvino-int8", size=working, calibration=calibration,
                        min_agreement=min_agreement)
    xml, record = detector.save_quantized(xml)
    latency = record["latency_s"]
    typer.echo(f"wrote {xml} (+ .bin, .json): {name} at {working[0]}x{working[1]}, calibrated on {len(calibration)} "
               f"frames; argmax agreement with float32 {record['agreement']:.2%} (on {AGREEMENT_FRAMES} generated "
               "scenes); " + ", ".join(f"{b} {s * 1000:.0f} ms" for b, s in latency.items()))
    if min_agreement is not None and record["agreement"] < min_agreement:
        typer.secho(f"warning: the {min_agreement:.2%} asked was reached on the calibration frames only; on the "
                    f"generated scenes int8 agrees {record['agreement']:.2%} (calibrate on more frames like yours)",
                    fg=typer.colors.YELLOW, err=True)
    if record["agreement"] < AGREEMENT_NEEDED:
        typer.secho(f"warning: agreement below {AGREEMENT_NEEDED:.1%}: backend auto would not choose it",
                    fg=typer.colors.YELLOW, err=True)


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
    import torch

    from ..inference.backends import available_backends, missing
    from ..benchmark import run_benchmark
    from ..models import get_config

    backends = tuple(b.value for b in backend) if backend else available_backends(torch.device("cpu"))
    try:
        problems = [reason for reason in map(missing, backends) if reason]
        if problems:
            raise MissingPackage("; ".join(problems))
        working = parse_size(size) if size else get_config(model).size
        macs, rates, results = run_benchmark(model, working, backends, repeats,
                                             str(weights) if weights else None, fit_steps)
    except (ValueError, ImportError) as e:
        fail(e)
    if fit_steps and not weights:
        typer.echo(f"weights: seeded random, fitted to generated scenes for {fit_steps} steps")
    typer.echo(f"{model} at {working[0]}x{working[1]}: {macs / 1e9:.2f} GMAC per frame; matmul here: fp32 {rates['fp32']:.0f} GFLOP/s, "
               f"bf16 {rates['bf16']:.0f} GFLOP/s")
    typer.echo(f"{'backend':<14}{'median ms':>10}{'fps':>8}{'GFLOP/s':>9}{'of matmul':>11}{'argmax':>9}{'rel err':>10}"
               f"{'speed-up':>10}")
    base = results[0].median_s
    for r in results:
        typer.echo(f"{r.backend:<14}{r.median_s * 1000:>10.1f}{r.fps:>8.2f}{r.gflops:>9.1f}{r.share_of_matmul:>11.0%}"
                   f"{r.agreement:>9.2%}{r.relative_error:>10.1e}{base / r.median_s:>9.2f}x")
