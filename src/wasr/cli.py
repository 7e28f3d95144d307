"""The ``wasr`` command line: a thin shell over the library."""

from __future__ import annotations

from pathlib import Path
from typing import Optional

import typer

app = typer.Typer(add_completion=False, no_args_is_help=True,
                  help="WaSR maritime obstacle detection: models, inference, training, evaluation.")


def parse_size(text: str) -> tuple[int, int]:
    """'512x384' -> (512, 384), width first."""
    try:
        width, height = (int(v) for v in text.lower().split("x"))
    except ValueError:
        raise typer.BadParameter(f"{text!r}: give the size as WIDTHxHEIGHT, e.g. 512x384") from None
    return width, height


def _fail(error: Exception) -> None:
    typer.secho(f"error: {error}", fg=typer.colors.RED, err=True)
    raise typer.Exit(code=2)


@app.command()
def models(pattern: str = typer.Argument("*", help="shell-style filter, e.g. 'wasr_*_imu'")) -> None:
    """List the registered models with their encoder, IMU input and parameter count."""
    import torch

    from .models import build_model, get_config, list_models

    typer.echo(f"{'name':<22}{'encoder':<12}{'imu':<6}{'parameters':>14}  published")
    for name in list_models(pattern):
        config = get_config(name)
        with torch.device("meta"):
            count = sum(p.numel() for p in build_model(name).parameters())
        typer.echo(f"{name:<22}{config.encoder:<12}{'yes' if config.imu else 'no':<6}"
                   f"{count:>14,}  {'yes' if config.published else 'no'}")


@app.command()
def inspect(checkpoint: Path = typer.Argument(..., help="a .pth, Lightning .ckpt or .safetensors file")) -> None:
    """Tell which registered models a checkpoint fits, and show its metadata."""
    from .models import CheckpointError, fitting_models, read_state_dict

    try:
        state, metadata = read_state_dict(checkpoint)
    except (CheckpointError, FileNotFoundError) as e:
        _fail(e)
    typer.echo(f"{checkpoint}: {len(state)} tensors, "
               f"{sum(t.numel() for t in state.values()):,} values")
    for key, value in metadata.items():
        typer.echo(f"  {key}: {value}")
    fits = fitting_models(state)
    typer.echo(f"fits: {', '.join(fits)}" if fits else "fits none of the registered models")
    if not fits:
        raise typer.Exit(code=1)


@app.command()
def smoke(model: str = typer.Option("wasr_resnet18_imu", help="registered model name"),
          size: str = typer.Option("512x384", help="WIDTHxHEIGHT of the generated frame"),
          weights: Optional[Path] = typer.Option(None, help="checkpoint to load")) -> None:
    """Run a model on a generated frame: output shapes, CPU/GPU latency, predicted classes."""
    from .smoke import run_smoke

    width, height = parse_size(size)
    try:
        result = run_smoke(model, width, height, weights=str(weights) if weights else None)
    except (ValueError, FileNotFoundError) as e:
        _fail(e)
    typer.echo(f"model          {result.model} ({result.parameters:,} parameters)")
    typer.echo(f"input          {result.input_shape}")
    typer.echo(f"logits         {result.logits_shape} (obstacle, water, sky at stride 4)")
    typer.echo(f"aux            {result.aux_shape}")
    typer.echo(f"latency        {result.seconds_per_frame * 1000:.1f} ms per frame "
               f"({1 / result.seconds_per_frame:.2f} fps)")
    shares = ", ".join(f"{k} {v:.1%}" for k, v in result.class_fractions.items())
    typer.echo(f"classes        {shares}"
               + ("" if weights else " (untrained weights: the split means nothing yet)"))


def main() -> None:
    app()
