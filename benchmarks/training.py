"""Training throughput and peak memory of one step on the CPU, against the published code.

    .venv/bin/python benchmarks/training.py [--model wasr_resnet101_imu] [--steps 3] [--size 512x384]
        [--published PATH] [--variants published plain channels_last,foreach ...] [--memory]
        [--precision fp32|bf16]
    .venv/bin/python benchmarks/training.py --published PATH --curve 50 --variants published channels_last,foreach

One optimizer step = forward, the WaSR loss (focal + 0.01 separation), backward and
RMSprop with the published parameter groups, at 512x384, batch 2, on synthetic batches,
in ``--precision`` (every variant alike): ``fp32``, or ``bf16`` autocast; the default is
bf16 where the CPU computes it natively (AMX or AVX-512 BF16), fp32 elsewhere, since
emulated bf16 is several times slower.  A variant is ``published`` (GitHub
lojzezust/WaSR's own model, losses and optimizer, read from ``--published``, a clone or a
bare git folder of it, and imported under another package name so that this project's
``wasr`` does not shadow it) or ours with comma-separated options: ``plain`` (none), ``channels_last``, ``foreach`` (the
multi-tensor RMSprop), ``checkpointing`` (what ``trainer.checkpointing`` does:
:func:`wasr.training.lean.checkpoint_model`, the encoder in segments and the decoder's
stride-8 half and stride-4 FFM, and :func:`wasr.training.lean.map_large_allocations`, which holds for the
whole process, so that every variant of an interleaved timing runs with it),
``compile`` (torch.compile).  Every variant starts from the same seeded weights.  All variants are built in one process and step in turn (one warm-up round,
then ``--steps`` rounds), so that a load from other processes falls on all alike; the
table gives each one's median step time and its ratio to the first variant's.
``--memory``: each variant also runs two steps in a process of its own, whose peak
resident memory (ru_maxrss) is its own (``--steps 0``: that alone, no timing).

``--curve N``: N steps of each variant over the same sequence of batches, printing the
losses side by side (a learning rate of 1e-4, so that the weights move in 50 steps).
"""

from __future__ import annotations

import argparse
import atexit
import json
import resource
import shutil
import statistics
import subprocess
import sys
import tempfile
import time
from pathlib import Path

PUBLISHED_FILES = ("models", "decoders", "layers", "utils", "loss")


def native_bf16() -> bool:
    """Whether the CPU computes bfloat16 natively (AMX or AVX-512 BF16)."""
    from wasr.demo.pipeline import cpu_precision

    return cpu_precision() == "bf16-mixed"


def published_package(source: Path) -> str:
    """Copy the published ``wasr`` modules from ``source`` (a clone or a bare git folder)
    into ``published_wasr`` in a temporary folder (removed when the process exits) and return
    that folder; the ImageNet/COCO downloads are switched off (the weights are copied in from
    ours) and PyTorch Lightning, which only its callbacks use, is stubbed when absent."""
    folder = Path(tempfile.mkdtemp(prefix="published-wasr-"))
    atexit.register(shutil.rmtree, folder, True)
    package = folder / "published_wasr"
    package.mkdir()
    (package / "__init__.py").write_text("")
    for name in PUBLISHED_FILES:
        path = source / "wasr" / f"{name}.py"
        text = path.read_text() if path.is_file() else subprocess.run(
            ["git", "--git-dir", str(source / ".git" if (source / ".git").exists() else source), "show",
             f"HEAD:wasr/{name}.py"], check=True, capture_output=True, text=True).stdout
        text = text.replace("pretrained=True,", "weights=None,")
        (package / f"{name}.py").write_text(text)
    try:
        import pytorch_lightning  # noqa: F401
    except ImportError:
        (folder / "pytorch_lightning.py").write_text("class Callback:\n    pass\n")
    return str(folder)


def batches(preprocess, count: int):
    import torch

    from wasr.data.synthetic import generate_scenes

    frames = list(generate_scenes(0, 2 * count, preprocess.size))
    for i in range(0, len(frames), 2):
        pair = frames[i:i + 2]
        image, imu = preprocess([f.image for f in pair], [f.horizon for f in pair])
        yield image, imu, torch.stack([torch.from_numpy(f.semantic).long() for f in pair])


def make_step(name: str, variant: str, published: Path | None, lr: float, bf16: bool):
    """(step(image, imu, labels) -> loss, description) of ``variant``."""
    import torch

    from wasr import build_model
    from wasr.models.memory_format import channels_last
    from wasr.training import lean
    from wasr.training.losses import one_hot, wasr_loss
    from wasr.training.module import parameter_groups

    torch.manual_seed(0)
    model = build_model(name).train()
    options = set() if variant in ("plain", "published") else set(variant.split(","))
    if variant == "published":
        sys.path.insert(0, published_package(published))
        from published_wasr.loss import focal_loss, water_obstacle_separation_loss
        from published_wasr.models import get_model

        theirs = get_model(name, num_classes=3, pretrained=False).train()
        theirs.load_state_dict(model.state_dict())
        del model
        encoder = [p for n, p in theirs.named_parameters() if n.startswith("backbone")]
        weights = [p for n, p in theirs.named_parameters() if not n.startswith("backbone") and "weight" in n]
        biases = [p for n, p in theirs.named_parameters() if not n.startswith("backbone") and "weight" not in n]
        optimizer = torch.optim.RMSprop([{"params": encoder, "lr": lr}, {"params": weights, "lr": lr * 10},
                                         {"params": biases, "lr": lr * 20}], momentum=0.9, alpha=0.9,
                                        weight_decay=1e-6)

        def forward_loss(image, imu, labels):
            out = theirs({"image": image, "imu_mask": imu})
            soft = one_hot(labels, 3)
            return focal_loss(out["out"], soft) + 0.01 * water_obstacle_separation_loss(out["aux"], soft)
    else:
        unknown = options - {"channels_last", "foreach", "checkpointing", "compile"}
        if unknown:
            raise SystemExit(f"unknown options {sorted(unknown)}")
        if "channels_last" in options:
            channels_last(model)
        if "checkpointing" in options:
            lean.checkpoint_model(model)
            lean.map_large_allocations()
        optimizer = torch.optim.RMSprop(parameter_groups(model, lr, 10.0, 20.0), lr=lr, alpha=0.9, momentum=0.9,
                                        weight_decay=1e-6, foreach="foreach" in options)
        net = torch.compile(model) if "compile" in options else model

        def forward_loss(image, imu, labels):
            if "channels_last" in options:
                image = lean.channels_last_input(image)
            return wasr_loss(net(image, imu), labels, model.config)["loss"]

    def step(image, imu, labels):
        optimizer.zero_grad(set_to_none=True)
        with torch.autocast("cpu", dtype=torch.bfloat16, enabled=bf16):
            loss = forward_loss(image, imu, labels)
        loss.backward()
        optimizer.step()
        return loss.item()

    return step


def interleaved(name: str, variants: list[str], steps: int, published: Path, size, bf16: bool) -> dict[str, list[float]]:
    """Seconds per step of each variant, built in this process and stepped in turn, so that
    a load from other processes falls on all of them alike."""
    from wasr import Preprocess, get_config

    image, imu, labels = next(batches(Preprocess(get_config(name), size), 1))
    stepping = {v: make_step(name, v, published, 1e-6, bf16) for v in variants}
    times: dict[str, list[float]] = {v: [] for v in variants}
    for i in range(steps + 1):  # the first round warms up (and compiles)
        for v, step in stepping.items():
            start = time.perf_counter()
            step(image, imu, labels)
            if i:
                times[v].append(time.perf_counter() - start)
            print(f"round {i} {v}: {time.perf_counter() - start:.2f} s", file=sys.stderr, flush=True)
    return times


def memory(name: str, variant: str, published: Path, size, bf16: bool) -> dict:
    """Peak resident memory of a process that builds ``variant`` and takes two steps."""
    from wasr import Preprocess, get_config

    step = make_step(name, variant, published, 1e-6, bf16)
    image, imu, labels = next(batches(Preprocess(get_config(name), size), 1))
    before = resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024
    for _ in range(2):
        step(image, imu, labels)
    peak = resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024
    return {"peak_rss_mb": peak, "step_memory_mb": peak - before}


def curve(name: str, variants: list[str], steps: int, published: Path, size, bf16: bool) -> dict[str, list[float]]:
    """The losses of ``steps`` steps of each variant over the same batches (in turn)."""
    from wasr import Preprocess, get_config

    data = list(batches(Preprocess(get_config(name), size), 5))
    stepping = {v: make_step(name, v, published, 1e-4, bf16) for v in variants}
    losses: dict[str, list[float]] = {v: [] for v in variants}
    for i in range(steps):
        for v, step in stepping.items():
            losses[v].append(step(*data[i % len(data)]))
        print(f"step {i + 1}: " + " ".join(f"{v} {losses[v][-1]:.4f}" for v in variants), file=sys.stderr, flush=True)
    return losses


def main() -> None:
    parser = argparse.ArgumentParser()
    parser.add_argument("--model", default="wasr_resnet101_imu")
    parser.add_argument("--variants", nargs="+", help="default: published (with --published), plain, "
                        "channels_last,foreach")
    parser.add_argument("--steps", type=int, default=3, help="timed steps of each variant; 0: none (--memory alone)")
    parser.add_argument("--size", type=lambda t: tuple(int(v) for v in t.split("x")), default=None,
                        help="WxH; default: the model card's working size")
    parser.add_argument("--memory", action="store_true", help="also each variant's peak memory, each in its own process")
    parser.add_argument("--curve", type=int, default=0, metavar="N")
    parser.add_argument("--precision", choices=("fp32", "bf16"), default="bf16" if native_bf16() else "fp32",
                        help="of every variant; default: bf16 where the CPU computes it natively, else fp32")
    parser.add_argument("--published", type=Path, help="a clone (or bare git folder) of github.com/lojzezust/WaSR")
    parser.add_argument("--one", metavar="VARIANT", help=argparse.SUPPRESS)
    args = parser.parse_args()
    name, size, bf16 = args.model, args.size, args.precision == "bf16"
    args.variants = args.variants or ["published"] * bool(args.published) + ["plain", "channels_last,foreach"]
    if "published" in args.variants and not args.published:
        parser.error("the published variant needs --published PATH (a clone of github.com/lojzezust/WaSR)")
    if args.one:
        print(json.dumps(memory(name, args.one, args.published, size, bf16)))
        return
    if args.curve:
        losses = curve(name, args.variants, args.curve, args.published, size, bf16)
        print("| step | " + " | ".join(args.variants) + " |")
        print("|---" * (len(args.variants) + 1) + "|")
        for i in range(args.curve):
            print(f"| {i + 1} | " + " | ".join(f"{losses[v][i]:.4f}" for v in args.variants) + " |")
        print(json.dumps(losses))
        return
    peaks = {}
    if args.memory:
        for v in args.variants:
            command = [sys.executable, __file__, "--model", name, "--one", v, "--precision", args.precision]
            if args.published:
                command += ["--published", str(args.published)]
            if size:
                command += ["--size", f"{size[0]}x{size[1]}"]
            out = subprocess.run(command, capture_output=True, text=True)
            if out.returncode:
                raise SystemExit(out.stderr)
            peaks[v] = json.loads(out.stdout.strip().splitlines()[-1])
            print(f"memory {v}: {json.dumps(peaks[v])}", file=sys.stderr, flush=True)
    times = interleaved(name, args.variants, args.steps, args.published, size, bf16) if args.steps else {}
    print(json.dumps({"times": times, "memory": peaks}), file=sys.stderr)
    print("| model | precision | variant | s/step | vs first | peak RSS MB | step memory MB |")
    print("|---|---|---|---|---|---|---|")
    base = None
    for v in args.variants:
        seconds = statistics.median(times[v]) if times else float("nan")
        base = base or seconds
        m = peaks.get(v, {})
        print(f"| {name} | {args.precision} | {v} | {seconds:.2f} | {base / seconds:.2f}x | {m.get('peak_rss_mb', float('nan')):.0f} | "
              f"{m.get('step_memory_mb', float('nan')):.0f} |", flush=True)


if __name__ == "__main__":
    main()
