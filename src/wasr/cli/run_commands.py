"""`wasr demo`, `train`, `evaluate`: the runs that train and score."""

from __future__ import annotations

from pathlib import Path
from typing import Optional

import typer

from ..evaluation.options import OffsetSource, Palette, Protocol
from .app import app
from .options import WORKERS
from .progress import on_terminal, progress_bar

@app.command()
def demo(
    out: Path = typer.Option(Path("runs/demo"), "--out", "-o", help="folder for the data, the runs and report.html"),
    minutes: float = typer.Option(8.0, min=0.05, help="training budget per model, in minutes"),
    steps: int = typer.Option(-1, help="also stop each training after this many steps (-1: time only)"),
    ablation: bool = typer.Option(False, help="also train WaSR, WaSR_NOIMU and WaSR_NOSEP on the same frames and budget (Table II)"),
    samples: Path = typer.Option(Path("../shared/samples"), help="real frames to run the trained model on "
                                 "(mastr_examples/) and to score against the TF WaSR (tf_outputs/); skipped when "
                                 "absent"),
    quick: bool = typer.Option(False, help="a handful of frames and three training steps (about a minute)"),
    overwrite: bool = typer.Option(False, help="replace an earlier demo in --out"),
    workers: int = WORKERS,
) -> None:
    """The whole system on synthetic data: the synthetic recipe trained, predict, evaluate (MODS), report."""
    from ..demo.pipeline import DemoSettings, run_demo
    from ..demo.report import summary_table

    options = {"minutes": minutes, "ablation": ablation, "samples": samples}
    settings = DemoSettings.quick(**options) if quick else DemoSettings(**options, max_steps=steps)
    result = run_demo(out, settings, overwrite=overwrite, workers=workers, say=typer.echo)
    typer.echo(f"\nMODS protocol on the synthetic test set:\n{summary_table(result.rows)}\n")
    if result.agreement:
        typer.echo(f"real frames against the TF WaSR's masks: {result.agreement}\n")
    typer.echo(f"report: {result.report}")


@app.command(context_settings={"allow_extra_args": True, "ignore_unknown_options": True})
def train(
    ctx: typer.Context,
    config: Optional[str] = typer.Option(None, help="a recipe shipped with wasr (wasr_pytorch, wasr_paper, "
                                         "cpu_smoke, deeplabv3, ...) or a YAML file; unset settings keep defaults"),
    resume: bool = typer.Option(False, help="continue the run in the config's output folder from its last checkpoint"),
    print_config: bool = typer.Option(False, "--print-config", help="print the merged config and the planned "
                                      "budget (samples, optimizer steps, rates) and stop"),
) -> None:
    """Train WaSR, WaSR-T or a baseline; extra arguments override settings: optim.lr=1e-5 trainer.devices=2."""
    from ..training.config import load_config
    from ..training.trainer import planned_config, train as run_training

    settings = load_config(config, ctx.args)
    if print_config:
        lines = [planned_config(settings)]
    elif on_terminal() or not settings.trainer.progress:  # Lightning's bar, or none
        lines = run_training(settings, resume=resume).lines()
    else:
        with progress_bar("training", "steps") as progress:
            lines = run_training(settings, resume=resume, progress=progress).lines()
    for line in lines:
        typer.echo(line)


@app.command()
def evaluate(
    protocol: Protocol = typer.Option(Protocol.MODS, help="the benchmark's protocol"),
    dataset: Path = typer.Option(..., help="MODS: the folder with mods.json; MODD2: with annotationsV2/; "
                                 "LaRS: a split folder (image_list.txt)"),
    predictions: Path = typer.Option(..., help="MODS: <sequence>/<frame>.png; MODD2: seqNN/[METHOD/]<frame>_pred.png; "
                                     "LaRS: <frame>.png (colour or labels)"),
    out: Path = typer.Option(..., "--out", "-o", help="where summary.json, frames.csv and sequences.csv go (an earlier "
                             "evaluation's files there are replaced)"),
    palette: Palette = typer.Option(Palette.AUTO, help="colours of colour PNGs (auto: detected; LaRS: its own); "
                                    "label PNGs need none"),
    offsets: Optional[OffsetSource] = typer.Option(None, show_default=False, help="MODS: IMU mounting offsets from "
                                                   "the toolkit's table by seqNN (default), imu_offsets.json, or none"),
    mapping: Optional[Path] = typer.Option(None, help="MODS: sequence mapping file, '<folder> seqNN' lines (default: "
                                           "DATASET/sequence_mapping.txt if there is one, else the MODS toolkit's "
                                           "table of its 94 sequences)"),
    calib_dir: Optional[Path] = typer.Option(None, help="MODS: the folder of calibration-<name>.yaml files "
                                             "(default: DATASET/calibration)"),
    skip_missing: bool = typer.Option(False, help="score the frames that have predictions instead of stopping"),
    corrected: bool = typer.Option(False, help="fix the toolkits' quirks (MODS: horizon test, overshoot, edge "
                                   "reference; MODD2: sky holes)"),
    workers: int = WORKERS,
    method: Optional[str] = typer.Option(None, help="MODD2: the method folder inside each seqNN/ folder"),
    rectified: bool = typer.Option(False, help="MODD2: score against annotationsV2_rectified"),
) -> None:
    """Score predictions on a benchmark with the numbers its official toolkit gives."""
    from ..evaluation.options import options_for
    from ..evaluation.report import evaluate_into, report_text

    options = options_for(protocol, corrected, palette=palette, offsets=offsets, mapping=mapping,
                          calibration=calib_dir, missing="skip" if skip_missing else None, workers=workers,
                          method=method, rectified=rectified)
    with progress_bar(f"evaluating ({protocol.value})") as progress:
        evaluation, paths = evaluate_into(out, protocol, dataset, predictions, options, progress)
    typer.echo(report_text(evaluation, paths))
