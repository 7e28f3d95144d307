"""The ``wasr`` command line: a thin shell over the library."""

from __future__ import annotations

from pathlib import Path
from typing import Optional

import typer
from typer.core import TyperGroup

from .errors import InputError, MissingPackage

#: What a user's input can raise: printed as one line naming the file or setting, exit status 2.
USER_ERRORS = (InputError, OSError)


class _Commands(TyperGroup):
    """Every command's input errors become ``error: <message>`` and exit status 2, never a traceback."""

    def invoke(self, ctx):
        try:
            return super().invoke(ctx)
        except USER_ERRORS as error:
            _fail(error)


app = typer.Typer(cls=_Commands, add_completion=False, no_args_is_help=True,
                  help="WaSR maritime obstacle detection: models, inference, training, evaluation.")


# Options of `wasr horizon` and `wasr predict` for angles from an IMU log.
IMU_UNITS = typer.Option("deg", help="units of the CSV log's angles: deg or rad")
CLOCK_OFFSET = typer.Option(0.0, help="seconds added to frame times to reach the log's clock")
FRAME_TIMES = typer.Option(None, help="CSV frame,timestamp for a folder of frames")
MAX_GAP = typer.Option(1.0, help="longest IMU dropout (s) to interpolate across")
ROLL_OFFSET = typer.Option(0.0, help="mounting roll of the camera (deg), subtracted")
PITCH_OFFSET = typer.Option(0.0, help="mounting pitch of the camera (deg), subtracted")


def parse_size(text: str) -> tuple[int, int]:
    """'640x480' -> (640, 480), width first."""
    try:
        width, height = (int(v) for v in text.lower().split("x"))
    except ValueError:
        width = height = 0
    if width <= 0 or height <= 0:
        raise InputError(f"--size {text!r}: give the size as WIDTHxHEIGHT of positive whole numbers, e.g. 512x384")
    return width, height


def _fail(error: Exception) -> None:
    typer.secho(f"error: {error}", fg=typer.colors.RED, err=True)
    raise typer.Exit(code=2)


@app.command()
def models(pattern: str = typer.Argument("*", help="a model's name (its whole card), or a shell-style filter, "
                                                   "e.g. 'wasr_*_imu'")) -> None:
    """List the registered models' cards (a table); a model's name prints its whole card."""
    import torch

    from .models import build_model, get_config, list_models

    def parameters(name: str) -> int:
        with torch.device("meta"):
            return sum(p.numel() for p in build_model(name).parameters())

    if pattern in list_models():
        typer.echo(get_config(pattern).describe())
        typer.echo(f"  parameters    {parameters(pattern):,}")
        return
    typer.echo(f"{'name':<24}{'encoder':<11}{'imu':<5}{'family':<15}{'classes':>7}{'size':>9}{'stride':>7}"
               f"{'parameters':>12}  weights")
    for name in list_models(pattern):
        card = get_config(name)
        typer.echo(f"{name:<24}{card.encoder:<11}{'yes' if card.imu else 'no':<5}{card.family:<15}"
                   f"{len(card.classes):>7}{card.size[0]:>5}x{card.size[1]:<3}{card.output_stride:>7}"
                   f"{parameters(name):>12,}  {card.weights.file_name if card.weights else '-'}")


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
def demo(
    out: Path = typer.Option(Path("runs/demo"), help="folder for the data, the runs and report.html"),
    minutes: float = typer.Option(8.0, min=0.05, help="training budget per variant, in minutes"),
    steps: int = typer.Option(-1, help="also stop each training after this many steps (-1: time only)"),
    ablation: bool = typer.Option(False, help="also train WaSR_NOIMU and WaSR_NOSEP on the same budget (Table II)"),
    samples: Path = typer.Option(Path("../shared/samples"), help="real frames to run the trained model on "
                                 "(mastr_examples/); skipped when absent"),
    quick: bool = typer.Option(False, help="a handful of frames and three training steps (about a minute)"),
    overwrite: bool = typer.Option(False, help="replace an earlier demo in --out"),
    workers: int = typer.Option(2, min=1, help="processes scoring frames in parallel"),
) -> None:
    """The whole system on synthetic data: generate, train, predict, evaluate (MODS), report."""
    from .demo.pipeline import DemoSettings, run_demo
    from .demo.report import summary_table

    options = {"minutes": minutes, "ablation": ablation, "samples": samples}
    settings = DemoSettings.quick(**options) if quick else DemoSettings(**options, max_steps=steps)
    try:
        result = run_demo(out, settings, overwrite=overwrite, workers=workers, say=typer.echo)
    except (FileExistsError, ValueError, RuntimeError) as e:
        _fail(e)
    typer.echo("\nMODS protocol on the synthetic test set:\n" + summary_table(result.rows))
    typer.echo(f"\nreport: {result.report}")


@app.command()
def horizon(
    source: Path = typer.Argument(..., help="a folder of frames, one image, or a video"),
    calibration: Path = typer.Option(..., "--calibration", "-c",
                                     help="OpenCV/MODS YAML (M1, D1), or YAML/JSON with fx, fy, cx, cy"),
    imu_log: Optional[Path] = typer.Option(None, help="CSV timestamp,roll,pitch matched to frame times"),
    mods_json: Optional[Path] = typer.Option(None, help="MODS mods.json with roll/pitch per frame"),
    sequence: Optional[str] = typer.Option(None, help="MODS sequence folder (default: the folder above SOURCE)"),
    roll: Optional[float] = typer.Option(None, help="fixed roll in degrees for every frame"),
    pitch: Optional[float] = typer.Option(None, help="fixed pitch in degrees for every frame"),
    imu_units: str = IMU_UNITS,
    clock_offset: float = CLOCK_OFFSET,
    frame_times: Optional[Path] = FRAME_TIMES,
    max_gap: float = MAX_GAP,
    roll_offset: float = ROLL_OFFSET,
    pitch_offset: float = PITCH_OFFSET,
    mods_seq: Optional[int] = typer.Option(None, help="use the MODS toolkit's mounting offsets of seqNN"),
    out: Optional[Path] = typer.Option(None, help="output folder (default: an 'imus' folder beside SOURCE)"),
    overlay: Optional[Path] = typer.Option(None, help="also write the frames with the horizon drawn, here"),
    overwrite: bool = typer.Option(False, help="replace the masks an earlier `wasr horizon` wrote there"),
) -> None:
    """Write 0/1 horizon masks (MaSTr1325 'imus' naming) from a calibration and IMU angles."""
    from rich.progress import Progress

    from .data.frames import FrameSource, read_frame_times
    from .data.horizon_masks import fixed_angles, logged_angles, tabled_angles, write_horizon_masks
    from .geometry import ImuLog, Offsets, load_calibration, mods_offsets, read_mods_angles

    given = [imu_log is not None, mods_json is not None, roll is not None or pitch is not None]
    if sum(given) != 1:
        _fail(ValueError("give the angles one way: --imu-log, --mods-json, or --roll and --pitch"))
    if mods_seq is not None and (roll_offset or pitch_offset):
        _fail(ValueError("--mods-seq sets the mounting offsets; do not also give --roll-offset/--pitch-offset"))
    try:
        camera = load_calibration(calibration)
        frames = FrameSource(source, read_frame_times(frame_times) if frame_times else None)
        if imu_log is not None:
            angles = logged_angles(ImuLog.from_csv(imu_log, units=imu_units, max_gap_s=max_gap), clock_offset)
        elif mods_json is not None:
            name = sequence or source.resolve().parent.name
            table = read_mods_angles(mods_json)
            if name not in table:
                raise ValueError(f"{mods_json}: no sequence {name!r} (give --sequence; it has "
                                 f"{', '.join(sorted(table)[:5])}{', ...' if len(table) > 5 else ''})")
            angles = tabled_angles(table[name], f"{mods_json} ({name})")
        else:
            angles = fixed_angles(roll or 0.0, pitch or 0.0)
        offsets = mods_offsets(mods_seq) if mods_seq is not None else Offsets(roll_offset, pitch_offset)
        target = out or (source.parent / "imus" if source.is_dir() else source.parent / f"{source.stem}_imus")
        with Progress(transient=True) as bar:
            task = bar.add_task("horizon masks", total=len(frames) or None)
            run = write_horizon_masks(frames, camera, angles, target, offsets, overlay,
                                      progress=lambda done, total: bar.update(task, completed=done),
                                      overwrite=overwrite)
    except (ValueError, FileNotFoundError) as e:
        _fail(e)
    rolls = [r for _, r, _ in run.frames]
    pitches = [p for _, _, p in run.frames]
    typer.echo(f"wrote {len(run.frames)} masks to {run.out_dir}"
               + (f" and overlays to {run.overlay_dir}" if run.overlay_dir else ""))
    typer.echo(f"roll {min(rolls):.2f} to {max(rolls):.2f} deg, pitch {min(pitches):.2f} to "
               f"{max(pitches):.2f} deg (after offsets {offsets.roll:.3f}, {offsets.pitch:.3f})")


@app.command()
def synth(
    layout: str = typer.Option(..., help="mastr, mods, lars or video"),
    out: Path = typer.Option(..., help="output folder"),
    frames: int = typer.Option(20, min=1, help="frames (per sequence for mods)"),
    seed: int = typer.Option(0, help="same seed, same bytes"),
    size: str = typer.Option("512x384", help="WIDTHxHEIGHT, e.g. 1278x958"),
    sequences: int = typer.Option(2, min=1, help="MODS: how many sequences"),
    fps: float = typer.Option(10.0, help="frame rate of sequences (mods, video)"),
    overwrite: bool = typer.Option(False, help="replace an earlier `wasr synth` output in --out (only its files "
                                   "are removed)"),
) -> None:
    """Generate synthetic maritime frames with full ground truth in a real dataset's layout."""
    from rich.progress import Progress

    from .data.synthetic import generate_scenes, generate_sequence
    from .data.synthetic.writers import write_lars, write_mastr, write_mods, write_video
    from .outputs import OutputFolder

    layouts = ("mastr", "mods", "lars", "video")
    if layout not in layouts:
        _fail(ValueError(f"--layout {layout!r}: choose one of {', '.join(layouts)}"))
    size_wh = parse_size(size)
    total = frames * (sequences if layout == "mods" else 1)
    with OutputFolder(out, "synth", overwrite=overwrite), Progress(transient=True) as bar:
        task = bar.add_task(f"synthetic {layout}", total=total)
        tick = lambda done: bar.update(task, completed=done)  # noqa: E731
        if layout == "mastr":
            write_mastr(generate_scenes(seed, frames, size_wh), out, progress=tick)
        elif layout == "lars":
            write_lars(generate_scenes(seed, frames, size_wh), out, progress=tick)
        elif layout == "mods":
            write_mods((generate_sequence(seed + k, frames, size_wh, fps) for k in range(sequences)), out,
                       progress=tick)
        else:
            write_video(generate_sequence(seed, frames, size_wh, fps), out / "synthetic.mp4", fps, progress=tick)
    typer.echo(f"wrote {total} {layout} frames ({size_wh[0]}x{size_wh[1]}, seed {seed}) to {out}")


@app.command("synth-sheet")
def synth_sheet(
    out: Path = typer.Argument(Path("docs/synthetic_scenes.png"), help="PNG to write"),
    frames: int = typer.Option(8, min=1, help="how many scenes"),
    seed: int = typer.Option(1, help="generator seed"),
) -> None:
    """A contact sheet of generated frames beside their labels, boxes and water edges."""
    from .data.synthetic import generate_scenes
    from .imageio import write_image
    from .viz import colorize, contact_sheet, draw_truth

    pairs = [(f.image, draw_truth(colorize(f.labels), [o.bbox for o in f.obstacles], f.water_edges))
             for f in generate_scenes(seed, frames)]
    write_image(out, contact_sheet(pairs))
    typer.echo(f"wrote {out} ({frames} scenes, seed {seed})")


@app.command(context_settings={"allow_extra_args": True, "ignore_unknown_options": True})
def train(
    ctx: typer.Context,
    config: Optional[str] = typer.Option(None, help="a recipe shipped with wasr (wasr_pytorch, wasr_paper, "
                                         "cpu_smoke, deeplabv3, ...) or a YAML file; unset settings keep defaults"),
    resume: bool = typer.Option(False, help="continue the run in the config's output folder from its last checkpoint"),
    print_config: bool = typer.Option(False, "--print-config", help="print the merged config and the planned "
                                      "budget (samples, optimizer steps, rates) and stop"),
) -> None:
    """Train WaSR or a baseline; extra arguments override settings: optim.lr=1e-5 trainer.devices=2."""
    from .training.config import load_config
    from .training.trainer import train as run_training, training_plan

    settings = load_config(config, ctx.args)
    if print_config:
        import yaml

        budget = training_plan(settings)
        typer.echo(yaml.safe_dump(settings, sort_keys=False).rstrip())
        typer.echo("# plan")
        for line in budget.lines():
            typer.echo(f"# {line}")
        return
    result = run_training(settings, resume=resume)
    if result.final_weights:
        typer.echo(f"final weights   {result.final_weights}")
    if result.best_weights:
        typer.echo(f"best weights    {result.best_weights} (by validation obstacle IoU)")
    shown = {k: v for k, v in result.metrics.items() if k.startswith("val/")}
    for key, value in sorted(shown.items()):
        typer.echo(f"{key:<18}{value:.4f}")


@app.command()
def evaluate(
    protocol: str = typer.Option("mods", help="mods, modd2 or lars"),
    dataset: Path = typer.Option(..., help="MODS: the folder with mods.json; MODD2: with annotationsV2/; "
                                 "LaRS: a split folder (image_list.txt)"),
    predictions: Path = typer.Option(..., help="MODS: <sequence>/<frame>.png; MODD2: seqNN/[METHOD/]<frame>_pred.png; "
                                     "LaRS: <frame>.png (colour or labels)"),
    out: Path = typer.Option(..., help="where summary.json, frames.csv and sequences.csv go (an earlier "
                             "evaluation's files there are replaced)"),
    palette: str = typer.Option("auto", help="auto, lars, mods or modd2 (colour PNGs); label PNGs need none"),
    offsets: str = typer.Option("toolkit", help="IMU mounting offsets: toolkit (by seqNN), file (imu_offsets.json), none"),
    mapping: Optional[Path] = typer.Option(None, help="sequence mapping file, '<folder> seqNN' lines (default: "
                                           "DATASET/sequence_mapping.txt if there is one, else the MODS toolkit's "
                                           "table of its 94 sequences)"),
    calibration: Optional[Path] = typer.Option(None, help="calibration folder (default: DATASET/calibration)"),
    skip_missing: bool = typer.Option(False, help="score the frames that have predictions instead of stopping"),
    corrected: bool = typer.Option(False, help="fix the toolkits' quirks (MODS: horizon test, overshoot, edge "
                                   "reference; MODD2: sky holes)"),
    workers: int = typer.Option(2, min=1, help="processes scoring frames in parallel"),
    method: Optional[str] = typer.Option(None, help="MODD2: the method folder inside each seqNN/ folder"),
    rectified: bool = typer.Option(False, help="MODD2: score against annotationsV2_rectified"),
) -> None:
    """Score predictions on a benchmark with the numbers its official toolkit gives."""
    from rich.progress import Progress

    from .evaluation.common import EvaluationError
    from .evaluation.lars import evaluate_lars
    from .evaluation.modd2 import evaluate_modd2
    from .evaluation.mods_dataset import evaluate_mods, frame_rows
    from .evaluation.predictions import PALETTES
    from .evaluation.report import table, write_report
    from .imageio import ImageError
    from .outputs import OutputFolder

    if protocol not in ("mods", "modd2", "lars"):
        _fail(ValueError(f"--protocol {protocol!r}: choose mods, modd2 or lars"))
    if palette not in ("auto", *PALETTES):
        _fail(ValueError(f"--palette {palette!r}: choose auto, {', '.join(PALETTES)}"))
    existing = next(p for p in (out, *out.parents) if p.exists() or p == p.parent)
    if not existing.is_dir():  # found before the evaluation, not after it
        _fail(ValueError(f"--out {out}: {existing} is a file; give a folder for summary.json, frames.csv and "
                         "sequences.csv"))
    fix = "corrected" if corrected else "toolkit"
    missing = "skip" if skip_missing else "error"
    try:
        with OutputFolder(out, "evaluate", overwrite=True), Progress(transient=True) as bar:
            task = bar.add_task(f"evaluating ({protocol})", total=None)
            tick = lambda done, total: bar.update(task, completed=done, total=total)  # noqa: E731
            if protocol == "mods":
                summary, results = evaluate_mods(dataset, predictions, palette, offsets, mapping, calibration,
                                                 missing=missing, workers=workers, horizon_test=fix, overshoot=fix,
                                                 edge_reference=fix, progress=tick)
            elif protocol == "modd2":
                summary, results = evaluate_modd2(dataset, predictions, method, palette, rectified, missing,
                                                  "enclosed" if corrected else "toolkit", workers, progress=tick)
            else:
                summary, results = evaluate_lars(dataset, predictions, "lars" if palette == "auto" else palette,
                                                 missing=missing, workers=workers, progress=tick)
            paths = write_report(summary, frame_rows(results), out)
    except (EvaluationError, ImageError, FileNotFoundError, ValueError) as e:
        _fail(e)
    typer.echo(table(summary))
    if summary.get("missing_predictions"):
        typer.echo(f"{summary['missing_predictions']} frames had no prediction and were not scored")
    typer.echo(f"wrote {paths['summary']}, " + ", ".join(p.name for key, p in paths.items() if key != "summary"))


@app.command()
def predict(
    source: str = typer.Argument(..., help="an image, a folder (recursive), a glob, a video, or a MODS folder"),
    out: Path = typer.Option(..., help="output folder; its tree mirrors SOURCE"),
    weights: Optional[Path] = typer.Option(None, help="checkpoint (.pth, Lightning .ckpt or .safetensors)"),
    model: Optional[str] = typer.Option(None, help="registered model name (default: the one --weights holds)"),
    random_weights: bool = typer.Option(False, help="run --model with random weights (for trying the pipeline)"),
    palette: str = typer.Option("lars", help="mask colours: lars, mods, modd2, or labels (class ids)"),
    overlay: bool = typer.Option(False, help="also write overlays (water tinted, edge pink, boxes yellow)"),
    imu_dir: Optional[Path] = typer.Option(None, help="horizon masks with the frames' names (MaSTr1325 style)"),
    roll: Optional[float] = typer.Option(None, help="fixed roll (deg) for the horizon, with --calib"),
    pitch: Optional[float] = typer.Option(None, help="fixed pitch (deg) for the horizon, with --calib"),
    calib: Optional[Path] = typer.Option(None, help="camera calibration for horizons from angles"),
    imu_log: Optional[Path] = typer.Option(None, help="CSV timestamp,roll,pitch: horizons at each frame's time "
                                           "(with --calib)"),
    imu_units: str = IMU_UNITS,
    clock_offset: float = CLOCK_OFFSET,
    frame_times: Optional[Path] = FRAME_TIMES,
    max_gap: float = MAX_GAP,
    roll_offset: float = ROLL_OFFSET,
    pitch_offset: float = PITCH_OFFSET,
    layout: str = typer.Option("tree", help="tree, or mods: SOURCE is a MODS folder, write what evaluate reads"),
    masks: bool = typer.Option(False, help="video: also write each frame's mask"),
    backend: str = typer.Option("auto", help="auto (the fastest that agrees with float32), torch (float32), "
                                             "torch-bf16, onnxruntime, openvino or openvino-bf16"),
    size: str = typer.Option("512x384", help="working size WIDTHxHEIGHT"),
    overwrite: bool = typer.Option(False, help="replace outputs that an earlier run with other settings left in "
                                   "--out (only files wasr wrote are removed)"),
) -> None:
    """Segment frames and write masks, overlays and detections (detections.jsonl).

    A rerun into the same --out with the same settings continues where the last one stopped.
    """
    import time

    from rich.progress import Progress

    from .data.frames import read_frame_times
    from .inference.detector import Detector
    from .inference.horizons import HorizonSource, require_horizons
    from .inference.predict import is_video, predict_images, predict_mods, predict_video
    from .models import get_config, model_of

    if palette not in ("lars", "mods", "modd2", "labels"):
        _fail(ValueError(f"--palette {palette!r}: choose lars, mods, modd2 or labels"))
    if layout not in ("tree", "mods"):
        _fail(ValueError(f"--layout {layout!r}: choose tree or mods"))
    if weights is None and not random_weights:
        _fail(ValueError("give --weights (a checkpoint); random weights are never what a prediction needs "
                         "(--random-weights --model NAME runs them anyway, to try the pipeline)"))
    if weights is not None and random_weights:
        _fail(ValueError("give --weights or --random-weights, not both"))
    if random_weights and model is None:
        _fail(ValueError("--random-weights needs --model NAME"))
    working_size = parse_size(size)
    horizons = HorizonSource.from_options(imu_dir, calib, imu_log, roll, pitch, imu_units, clock_offset, max_gap,
                                          roll_offset, pitch_offset, frame_times)
    times = read_frame_times(frame_times) if frame_times else None
    name = model or model_of(weights)
    if layout != "mods":  # a MODS folder brings its horizon masks
        require_horizons(get_config(name), horizons, video=is_video(source))
    detector = Detector(name, str(weights) if weights else None, backend=backend, size=working_size)
    if detector.trials:
        typer.echo(f"backend auto chose {detector.backend}: " + "; ".join(map(str, detector.trials)))
    start = time.perf_counter()
    with Progress(transient=True) as bar:
        task = bar.add_task(f"predicting ({detector.backend})", total=None)
        tick = lambda done, total: bar.update(task, completed=done, total=total)  # noqa: E731
        if layout == "mods":
            run = predict_mods(detector, source, out, overwrite, progress=tick)
        elif is_video(source):
            run = predict_video(detector, source, out, palette if palette != "labels" else "lars", masks,
                                horizons, overwrite, progress=tick)
        else:
            run = predict_images(detector, source, out, palette, overlay, horizons, times, overwrite, progress=tick)
    seconds = time.perf_counter() - start
    typer.echo(f"wrote {run.written} frames to {out} ({run.written / seconds:.2f} frames/s, backend {detector.backend})"
               + (f", skipped {run.skipped} already done" if run.skipped else ""))
    for problem in run.failed:
        typer.secho(f"failed: {problem}", fg=typer.colors.YELLOW, err=True)
    if run.failed:
        raise typer.Exit(code=1)


@app.command()
def export(
    out: Path = typer.Option(..., help="the .onnx file to write"),
    model: str = typer.Option("wasr_resnet101_imu", help="registered model name"),
    weights: Optional[Path] = typer.Option(None, help="checkpoint to export"),
    size: str = typer.Option("512x384", help="WIDTHxHEIGHT the graph is traced at"),
    dynamic_size: bool = typer.Option(False, help="let height and width vary (multiples of 8)"),
) -> None:
    """Export a model to ONNX (dynamic batch) and check it against PyTorch float32."""
    from .inference.export import export_onnx

    try:
        report = export_onnx(model, out, str(weights) if weights else None, parse_size(size), dynamic_size)
    except (ValueError, FileNotFoundError) as e:
        _fail(e)
    typer.echo(f"wrote {report.path}: ONNX Runtime vs PyTorch float32 on a generated scene: relative error "
               f"{report.relative_error:.2e}, argmax agreement {report.argmax_agreement:.2%}")


@app.command()
def benchmark(
    model: str = typer.Option("wasr_resnet18_imu", help="registered model name"),
    size: Optional[str] = typer.Option(None, help="working size WIDTHxHEIGHT (default: the model card's)"),
    backend: Optional[list[str]] = typer.Option(None, help="backends (default: all installed); the first is the "
                                                           "reference"),
    repeats: int = typer.Option(5, min=1, help="timed runs per backend (after one warm-up)"),
    weights: Optional[Path] = typer.Option(None, help="checkpoint (agreement is most telling on trained weights)"),
    fit_steps: int = typer.Option(0, min=0, help="without --weights: first fit the random weights to generated "
                                                 "scenes for this many steps"),
) -> None:
    """Latency, fps, GFLOP/s and agreement with float32 of each backend on this machine."""
    import torch

    from .inference.backends import available_backends, missing
    from .benchmark import run_benchmark
    from .models import get_config

    backends = tuple(backend) if backend else available_backends(torch.device("cpu"))
    try:
        problems = [reason for reason in map(missing, backends) if reason]
        if problems:
            raise MissingPackage("; ".join(problems))
        working = parse_size(size) if size else get_config(model).size
        macs, rates, results = run_benchmark(model, working, backends, repeats,
                                             str(weights) if weights else None, fit_steps)
    except (ValueError, ImportError) as e:
        _fail(e)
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


def main() -> None:
    app()
