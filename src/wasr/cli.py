"""The ``wasr`` command line: a thin shell over the library."""

from __future__ import annotations

from enum import Enum
from pathlib import Path
from typing import Optional

import typer
from typer.core import TyperGroup

from .errors import InputError
from .inference.registry import SPECS
from .evaluation.options import OffsetSource, Palette, Protocol

#: What a user's input can raise: printed as one line naming the file or setting, exit status 2.
USER_ERRORS = (InputError, OSError)


class _Commands(TyperGroup):
    """Every command's input errors become ``error: <message>`` and exit status 2, never a traceback."""

    def invoke(self, ctx):
        try:
            return super().invoke(ctx)
        except USER_ERRORS as error:
            _fail(error)


app = typer.Typer(cls=_Commands, no_args_is_help=True,
                  help="WaSR maritime obstacle detection: models, inference, training, evaluation.")


def _choices(name: str, values) -> type[Enum]:
    """An Enum of string choices, so that --help and shell completion list them."""
    return Enum(name, {v.replace("-", "_"): v for v in values}, type=str)


MaskColours = _choices("MaskColours", ("lars", "mods", "modd2", "labels"))
SourceLayout = _choices("SourceLayout", ("tree", "mods"))
SynthLayout = _choices("SynthLayout", ("mastr", "mods", "lars", "video", "rosbag"))
Units = _choices("Units", ("deg", "rad"))
Backend = _choices("Backend", ("auto", *SPECS))
Device = _choices("Device", ("auto", "cpu", "cuda"))
Runtime = _choices("Runtime", SPECS)


def _version(show: bool) -> None:
    if show:
        from . import __version__

        typer.echo(f"wasr {__version__}")
        raise typer.Exit()


@app.callback()
def _main(version: bool = typer.Option(False, "--version", callback=_version, is_eager=True,
                                       help="print the version and exit")) -> None:
    """WaSR maritime obstacle detection: models, inference, training, evaluation."""


# Options of `wasr horizon` and `wasr predict`: the camera and where each frame's roll and pitch come from.
CALIB = typer.Option(None, "--calib", "-c", help="camera calibration: OpenCV/MODS YAML (M1, D1), or YAML/JSON "
                     "with fx, fy, cx, cy")
IMU_LOG = typer.Option(None, help="CSV timestamp,roll,pitch: angles at each frame's time")
MODS_JSON = typer.Option(None, help="MODS mods.json: angles per frame of a MODS sequence")
SEQUENCE = typer.Option(None, help="with --mods-json: the sequence folder (default: the folder above SOURCE)")
ROLL = typer.Option(None, help="fixed roll in degrees for every frame")
PITCH = typer.Option(None, help="fixed pitch in degrees for every frame")
IMU_UNITS = typer.Option(Units.deg, help="units of the IMU log's angles")
CLOCK_OFFSET = typer.Option(0.0, help="seconds added to frame times to reach the log's clock")
FRAME_TIMES = typer.Option(None, help="CSV frame,timestamp for a folder of frames")
MAX_GAP = typer.Option(1.0, help="longest IMU dropout (s) to interpolate across")
ROLL_OFFSET = typer.Option(0.0, help="mounting roll of the camera (deg), subtracted")
PITCH_OFFSET = typer.Option(0.0, help="mounting pitch of the camera (deg), subtracted")
OFFSETS = typer.Option(OffsetSource.NONE, help="with --mods-json: the sequence's mounting offsets from the MODS "
                       "toolkit's table (toolkit) or the dataset's imu_offsets.json (file); none: only "
                       "--roll-offset/--pitch-offset")


def _angles(imu_log, mods_json, sequence, roll, pitch, imu_units, clock_offset, max_gap, roll_offset, pitch_offset,
            offsets):
    from .data.horizon_masks import AngleOptions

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
    out: Path = typer.Option(Path("runs/demo"), "--out", "-o", help="folder for the data, the runs and report.html"),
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
    source: str = typer.Argument(..., help="a folder of frames (recursive), one image, a glob, or a video"),
    calib: Path = typer.Option(..., "--calib", "-c", help="camera calibration: OpenCV/MODS YAML (M1, D1), or "
                               "YAML/JSON with fx, fy, cx, cy"),
    imu_log: Optional[Path] = IMU_LOG,
    mods_json: Optional[Path] = MODS_JSON,
    sequence: Optional[str] = SEQUENCE,
    roll: Optional[float] = ROLL,
    pitch: Optional[float] = PITCH,
    imu_units: Units = IMU_UNITS,
    clock_offset: float = CLOCK_OFFSET,
    frame_times: Optional[Path] = FRAME_TIMES,
    max_gap: float = MAX_GAP,
    roll_offset: float = ROLL_OFFSET,
    pitch_offset: float = PITCH_OFFSET,
    offsets: OffsetSource = OFFSETS,
    out: Optional[Path] = typer.Option(None, "--out", "-o", help="output folder (default: an 'imus' folder beside "
                                       "SOURCE)"),
    overlay_dir: Optional[Path] = typer.Option(None, help="also write the frames with the horizon drawn, here"),
    overwrite: bool = typer.Option(False, help="replace the masks an earlier `wasr horizon` wrote there"),
) -> None:
    """Write 0/1 horizon masks (MaSTr1325 'imus' naming) from a calibration and IMU angles."""
    from rich.progress import Progress

    from .data.frames import ImageFiles, open_frames, read_frame_times, source_kind
    from .data.horizon_masks import default_mask_folder, write_horizon_masks
    from .geometry import load_calibration

    if source_kind(source) in ("camera", "stream"):
        raise InputError(f"{source}: a live source has no end to write masks for; record it (or give a video, "
                         "a folder or a glob)")
    angles = _angles(imu_log, mods_json, sequence, roll, pitch, imu_units, clock_offset, max_gap, roll_offset,
                     pitch_offset, offsets)
    raw, mounting = angles.resolve(source)
    camera = load_calibration(calib)
    frames = open_frames(source, read_frame_times(frame_times) if frame_times else None, exclude=(out, overlay_dir))
    if out is None:  # beside the folder of frames (a glob's: the folder its matches share)
        out = default_mask_folder(frames.root if isinstance(frames, ImageFiles) and not Path(source).is_file()
                                  else source)
    with Progress(transient=True) as bar:
        task = bar.add_task("horizon masks", total=len(frames) or None)
        run = write_horizon_masks(frames, camera, raw, out, mounting, overlay_dir,
                                  progress=lambda done, total: bar.update(task, completed=done), overwrite=overwrite)
    rolls = [r for _, r, _ in run.frames]
    pitches = [p for _, _, p in run.frames]
    typer.echo(f"wrote {len(run.frames)} masks to {run.out_dir}"
               + (f" and overlays to {run.overlay_dir}" if run.overlay_dir else ""))
    typer.echo(f"roll {min(rolls):.2f} to {max(rolls):.2f} deg, pitch {min(pitches):.2f} to "
               f"{max(pitches):.2f} deg (after offsets {mounting.roll:.3f}, {mounting.pitch:.3f})")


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
    from rich.progress import Progress

    from .data.synthetic import generate_scenes, generate_sequence
    from .data.synthetic.writers import write_lars, write_mastr, write_mods, write_rosbag, write_video
    from .outputs import OutputFolder

    layout = layout.value
    size_wh = parse_size(size)
    if context and layout not in ("mastr", "lars"):
        raise InputError(f"--context {context}: the {layout} layout is a sequence already; context frames are "
                         "for the mastr and lars layouts")
    total = frames * (num_sequences if layout == "mods" else 1)
    with OutputFolder(out, "synth", overwrite=overwrite), Progress(transient=True) as bar:
        task = bar.add_task(f"synthetic {layout}", total=total)
        tick = lambda done: bar.update(task, completed=done)  # noqa: E731
        if layout == "mastr":
            write_mastr(generate_scenes(seed, frames, size_wh, context=context, fps=fps), out, progress=tick)
        elif layout == "lars":
            write_lars(generate_scenes(seed, frames, size_wh, context=context, fps=fps), out, progress=tick)
        elif layout == "mods":
            write_mods((generate_sequence(seed + k, frames, size_wh, fps) for k in range(num_sequences)), out,
                       progress=tick)
        elif layout == "video":
            write_video(generate_sequence(seed, frames, size_wh, fps), out / "synthetic.mp4", fps, progress=tick)
        else:
            write_rosbag(generate_sequence(seed, frames, size_wh, fps), out / "synthetic.mcap", fps, progress=tick)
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
    """Train WaSR, WaSR-T or a baseline; extra arguments override settings: optim.lr=1e-5 trainer.devices=2."""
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
    workers: int = typer.Option(2, min=1, help="processes scoring frames in parallel"),
    method: Optional[str] = typer.Option(None, help="MODD2: the method folder inside each seqNN/ folder"),
    rectified: bool = typer.Option(False, help="MODD2: score against annotationsV2_rectified"),
) -> None:
    """Score predictions on a benchmark with the numbers its official toolkit gives."""
    from rich.progress import Progress

    from .evaluation.options import options_for
    from .evaluation.protocol import evaluate as run
    from .evaluation.report import table, write_report
    from .outputs import OutputFolder

    existing = next(p for p in (out, *out.parents) if p.exists() or p == p.parent)
    if not existing.is_dir():  # found before the evaluation, not after it
        _fail(ValueError(f"--out {out}: {existing} is a file; give a folder for summary.json, frames.csv and "
                         "sequences.csv"))
    options = options_for(protocol, corrected, palette=palette, offsets=offsets, mapping=mapping,
                          calibration=calib_dir, missing="skip" if skip_missing else None, workers=workers,
                          method=method, rectified=rectified)
    with OutputFolder(out, "evaluate", overwrite=True, rewrites=True), Progress(transient=True) as bar:
        task = bar.add_task(f"evaluating ({protocol.value})", total=None)
        result = run(protocol, dataset, predictions, options,
                     progress=lambda done, total: bar.update(task, completed=done, total=total))
        paths = write_report(result, out)
    typer.echo(table(result.summary))
    if result.summary.missing:
        typer.echo(f"{result.summary.missing} frames had no prediction and were not scored")
    typer.echo(f"wrote {paths['summary']}, " + ", ".join(p.name for key, p in paths.items() if key != "summary"))


SRC, MOD, HOR, OUT, BAG, RUN = "Source", "Model", "Horizon and geometry", "Outputs", "ROS 2 bags", "Run"


@app.command()
def predict(
    source: str = typer.Argument(..., help="an image, a folder (recursive), a glob, a video, a camera (0, "
                                 "/dev/video0), a stream URL (rtsp://, http://), a ROS 2 bag (.mcap, .db3), or a "
                                 "MODS folder"),
    out: Path = typer.Option(..., "--out", "-o", help="output folder; its tree mirrors SOURCE", rich_help_panel=OUT),
    weights: Optional[str] = typer.Option(None, help="checkpoint (.pth, Lightning .ckpt or .safetensors), or "
                                          "'published' (the card's released weights, with --model)",
                                          rich_help_panel=MOD),
    model: Optional[str] = typer.Option(None, help="registered model name (default: the one --weights holds)",
                                        rich_help_panel=MOD),
    random_weights: bool = typer.Option(False, help="run --model with random weights (for trying the pipeline)",
                                        rich_help_panel=MOD),
    palette: MaskColours = typer.Option(MaskColours.lars, help="mask colours, or labels (class ids)",
                                        rich_help_panel=OUT),
    overlay: bool = typer.Option(False, help="also write overlays (water tinted, edge pink, boxes yellow)",
                                 rich_help_panel=OUT),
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
    frame_times: Optional[Path] = FRAME_TIMES,
    max_gap: float = MAX_GAP,
    roll_offset: float = ROLL_OFFSET,
    pitch_offset: float = PITCH_OFFSET,
    offsets: OffsetSource = OFFSETS,
    camera_height: Optional[float] = typer.Option(None, help="the camera's height above the water (m): with the "
                                                  "angles and --calib, obstacles in detections.jsonl get range_m, "
                                                  "bearing_deg, range_error_m, the water edge edge_distance_m",
                                                  rich_help_panel=HOR),
    source_layout: SourceLayout = typer.Option(SourceLayout.tree, help="tree (outputs mirror SOURCE), or mods: "
                                               "SOURCE is a MODS folder; write what `wasr evaluate` reads",
                                               rich_help_panel=SRC),
    masks: bool = typer.Option(False, help="video, camera, stream: also write each frame's mask (in --palette)",
                               rich_help_panel=OUT),
    stride: int = typer.Option(1, min=1, help="keep every N-th frame of the source", rich_help_panel=SRC),
    max_frames: Optional[int] = typer.Option(None, min=1, help="stop after this many frames (a live source runs "
                                             "until Ctrl-C otherwise)", rich_help_panel=SRC),
    device: Device = typer.Option(Device.auto, help="where the network runs (auto: cuda when there is one)",
                                  rich_help_panel=MOD),
    image_topic: Optional[str] = typer.Option(None, help="bag: the sensor_msgs/Image or CompressedImage topic",
                                              rich_help_panel=BAG),
    imu_topic: Optional[str] = typer.Option(None, help="bag: the sensor_msgs/Imu topic (horizons from its "
                                            "orientation at each image's stamp)", rich_help_panel=BAG),
    camera_info_topic: Optional[str] = typer.Option(None, help="bag: the sensor_msgs/CameraInfo topic (or --calib)",
                                                    rich_help_panel=BAG),
    imu_rotation: str = typer.Option("0,0,0,1", help="bag: quaternion x,y,z,w of the IMU frame in the camera's "
                                     "body frame (x forward, y left, z up); identity: the IMU's axes are the "
                                     "camera's", rich_help_panel=BAG),
    backend: Backend = typer.Option(Backend.auto, help="auto: the fastest that agrees with float32 (torch is "
                                    "float32 PyTorch), measured once per machine and model and cached",
                                    rich_help_panel=MOD),
    size: Optional[str] = typer.Option(None, help="working size WIDTHxHEIGHT (default: the model card's)",
                                       rich_help_panel=MOD),
    quantized: Optional[Path] = typer.Option(None, help="an int8 model `wasr quantize` wrote (its .xml), run by "
                                             "openvino-int8 (--backend auto or openvino-int8)", rich_help_panel=MOD),
    overwrite: bool = typer.Option(False, help="replace outputs that an earlier run with other settings left in "
                                   "--out (only files wasr wrote are removed)", rich_help_panel=RUN),
    max_pixels: Optional[int] = typer.Option(None, min=1, help="refuse larger frames, before decoding them "
                                             "(default 64,000,000)", rich_help_panel=RUN),
) -> None:
    """Segment frames and write masks, overlays and detections (detections.jsonl).

    A rerun into the same --out with the same settings continues where the last one stopped.
    Ctrl-C finishes the frame in hand and closes every output (how a camera or stream run ends).
    """
    from rich.progress import Progress

    from .inference.detector import Detector
    from .inference.predict import predict as run_predict, prepare
    from .inference.runs import process_age
    from .inference.spec import PredictSpec
    from .models import get_config
    from .models.resolve import model_to_run

    name = model_to_run(weights, model, random_weights)
    spec = PredictSpec.from_options(
        source, out, imu_dir=imu_dir, calib=calib, camera_height=camera_height, frame_times=frame_times,
        angles=_angles(imu_log, mods_json, sequence, roll, pitch, imu_units, clock_offset, max_gap, roll_offset,
                       pitch_offset, offsets), image_topic=image_topic, imu_topic=imu_topic,
        camera_info_topic=camera_info_topic, imu_rotation=imu_rotation, stride=stride, max_frames=max_frames,
        palette=palette.value, overlay=overlay, masks=masks, layout=source_layout.value, overwrite=overwrite,
        max_pixels=max_pixels)
    opened = prepare(spec, get_config(name))  # a bag's topics, a camera that fails: before the model is built
    detector = Detector(name, weights, backend=backend.value, device=device.value,
                        size=parse_size(size) if size else None, quantized=quantized)
    if detector.trials:
        cached = " (cached: measured earlier on this machine)" if detector.cached_choice else ""
        typer.echo(f"backend auto chose {detector.backend}{cached}: " + "; ".join(map(str, detector.trials)))
    with Progress(transient=True) as bar:
        task = bar.add_task(f"predicting ({detector.backend})" + (", Ctrl-C stops" if opened.live else ""), total=None)
        run = run_predict(detector, spec, lambda done, total: bar.update(task, completed=done, total=total), opened)
    lines, problems, code = run.summary(out, detector.backend, process_age(), opened.resume)
    typer.echo("\n".join(lines))
    for problem in problems:
        typer.secho(problem, fg=typer.colors.YELLOW, err=True)
    if code:
        raise typer.Exit(code=code)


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
    from .inference.export import export_onnx

    try:
        report = export_onnx(model, out, str(weights) if weights else None, parse_size(size) if size else None, dynamic_size)
    except (ValueError, FileNotFoundError) as e:
        _fail(e)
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
    from .inference.quantize import quantize_model

    from .models.resolve import model_to_run

    report = quantize_model(model_to_run(weights, model, random_weights), out, weights,
                            parse_size(size) if size else None, frames, imu_dir, count, min_agreement, overwrite)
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
    from .benchmark import benchmark_lines

    try:
        lines = benchmark_lines(model, parse_size(size) if size else None, [b.value for b in backend or ()], repeats,
                                str(weights) if weights else None, fit_steps)
    except (ValueError, ImportError) as e:
        _fail(e)
    for line in lines:
        typer.echo(line)


def main() -> None:
    app()
