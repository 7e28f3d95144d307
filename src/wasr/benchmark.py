"""``wasr benchmark``: latency of each backend, the work per frame, and the machine's rates.

For a model at a working size: multiply-accumulates per frame (convolutions, counted
with forward hooks), the host's measured matmul rate (fp32 and bf16, 2048^3 products),
and per backend the median latency over repeated runs after warm-up (the backends' runs
interleaved, so that load from other processes falls on all of them), frames per second,
achieved GFLOP/s (2 x MACs / latency), its share of the matching matmul rate, and its
agreement with the float32 reference (argmax agreement and relative error of logits on
generated scenes).

Without a checkpoint every backend gets one set of seeded random weights.  Random weights
are a pessimistic test of agreement: their logits are large and many pixels sit near a
tie, so low-precision backends flip them.  ``fit_steps`` first fits those weights
briefly to generated scenes (:func:`fit_to_scenes`, seeds apart from the scenes that are
scored), which gives the network the confident, trained-like logits a real checkpoint has.
"""

from __future__ import annotations

import statistics
import time
from dataclasses import dataclass

import numpy as np
import torch

from .data.synthetic import generate_scenes
from .errors import MissingPackage
from .inference import registry
from .inference.auto import generated_probes, latencies, outputs
from .inference.detector import Detector
from .models import Preprocess, build_model, get_config, save_weights
from .training.losses import focal_loss


@dataclass
class BackendResult:
    backend: str
    median_s: float
    fps: float
    gflops: float
    share_of_matmul: float
    agreement: float
    relative_error: float


def count_macs(net: torch.nn.Module, size: tuple[int, int]) -> int:
    """Multiply-accumulates of the convolutions for one frame of ``size`` (W, H)."""
    total = 0

    def hook(module, inputs, output):
        nonlocal total
        total += output.numel() * (module.in_channels // module.groups) * int(np.prod(module.kernel_size))

    convolutions = (torch.nn.Conv2d, torch.nn.Conv3d)  # 3D: WaSR-T's temporal context
    handles = [m.register_forward_hook(hook) for m in net.modules() if isinstance(m, convolutions)]
    w, h = size
    try:
        with torch.inference_mode():
            net(torch.zeros(1, 3, h, w), torch.zeros(1, h, w) if "imu_mask" in net.config.inputs else None)
    finally:
        for handle in handles:
            handle.remove()
    return total


def matmul_rate(dtype: torch.dtype, largest: int = 2048, repeats: int = 5, enough_s: float = 0.05) -> float:
    """GFLOP/s of an n x n x n matrix product in ``dtype`` on this CPU: n doubles from 256 to ``largest``
    while one product takes under ``enough_s`` (a CPU that emulates bfloat16 is timed on a small one
    instead of for many minutes on a large one)."""
    n = 256
    while True:
        a, b = torch.randn(n, n).to(dtype), torch.randn(n, n).to(dtype)
        start = time.perf_counter()
        torch.mm(a, b)
        if n >= largest or time.perf_counter() - start >= enough_s:
            break
        n *= 2
    times = []
    for _ in range(repeats):
        start = time.perf_counter()
        torch.mm(a, b)
        times.append(time.perf_counter() - start)
    return 2 * n ** 3 / statistics.median(times) / 1e9


def fit_to_scenes(net: torch.nn.Module, steps: int, size: tuple[int, int] = (256, 192), batch: int = 2,
                  seed: int = 1000) -> torch.nn.Module:
    """``steps`` Adam steps of the focal loss on generated scenes of ``size`` (seeds from ``seed``); eval mode after."""
    preprocess = Preprocess(net.config, size)
    optimizer = torch.optim.Adam(net.parameters(), lr=1e-3)
    net.train()
    for step in range(steps):
        frames = list(generate_scenes(seed, batch, size, start=step * batch))
        image, imu = preprocess([f.image for f in frames], [f.horizon for f in frames])
        loss = focal_loss(net(image, imu)["logits"], torch.stack([torch.from_numpy(f.labels) for f in frames]))
        optimizer.zero_grad()
        loss.backward()
        optimizer.step()
    return net.eval()


def run_benchmark(model: str, size: tuple[int, int] | None = None, backends=("torch", "torch-bf16", "onnxruntime"),
                  repeats: int = 5, weights=None, fit_steps: int = 0,
                  frames: int = 2) -> tuple[int, dict, list[BackendResult]]:
    """(MACs per frame, {"fp32": GFLOP/s, "bf16": GFLOP/s}, one result per backend) at ``size`` (None: the
    card's working size); agreement on ``frames`` probe frames (:func:`~.inference.auto.generated_probes`)."""
    import tempfile
    from pathlib import Path

    with tempfile.TemporaryDirectory() as folder:
        if weights is None:  # one set of (random) weights for every backend, so agreement means something
            torch.manual_seed(0)
            net = fit_to_scenes(build_model(model), fit_steps) if fit_steps else build_model(model)
            weights = str(save_weights(net, Path(folder) / "weights.safetensors"))
        return _run(model, size, backends, repeats, weights, frames)


def _run(model, size, backends, repeats, weights, frames):
    rates = {"fp32": matmul_rate(torch.float32), "bf16": matmul_rate(torch.bfloat16)}
    detector = Detector(model, weights, backend=backends[0], size=size)
    macs = count_macs(detector.net, detector.size)
    inputs = generated_probes(detector.preprocess, frames)
    logits = {b: outputs(detector.runner(b), inputs) for b in backends}
    times = latencies({b: detector.runner(b) for b in backends}, *inputs[0], repeats)
    reference = logits[backends[0]]
    results = []
    for backend in backends:
        median = times[backend]
        rate = rates["bf16" if registry.SPECS[backend].precision == "bf16" else "fp32"]
        results.append(BackendResult(
            backend, median, 1 / median, 2 * macs / median / 1e9, 2 * macs / median / 1e9 / rate,
            float((logits[backend].argmax(2) == reference.argmax(2)).mean()),
            float(np.abs(logits[backend] - reference).max() / max(np.abs(reference).max(), 1e-12))))
    return macs, rates, results


def benchmark_lines(model: str = "wasr_resnet18_imu", size: tuple[int, int] | None = None, backends=None,
                    repeats: int = 5, weights=None, fit_steps: int = 0) -> list[str]:
    """``wasr benchmark``: :func:`run_benchmark` of ``backends`` (None: every one installed for the CPU; a
    missing package is refused first) as the lines of its table, the first backend the reference."""
    backends = tuple(backends or registry.available_backends("cpu"))
    if problems := [reason for reason in (registry.spec(b).missing() for b in backends) if reason]:
        raise MissingPackage("; ".join(problems))
    width, height = get_config(model).working_size(size)
    macs, rates, results = run_benchmark(model, (width, height), backends, repeats, weights, fit_steps)
    lines = [f"weights: seeded random, fitted to generated scenes for {fit_steps} steps"] if fit_steps and not weights \
        else []
    lines += [f"{model} at {width}x{height}: {macs / 1e9:.2f} GMAC per frame; matmul here: fp32 {rates['fp32']:.0f} "
              f"GFLOP/s, bf16 {rates['bf16']:.0f} GFLOP/s",
              f"{'backend':<14}{'median ms':>10}{'fps':>8}{'GFLOP/s':>9}{'of matmul':>11}{'argmax':>9}{'rel err':>10}"
              f"{'speed-up':>10}"]
    base = results[0].median_s
    return lines + [f"{r.backend:<14}{r.median_s * 1000:>10.1f}{r.fps:>8.2f}{r.gflops:>9.1f}{r.share_of_matmul:>11.0%}"
                    f"{r.agreement:>9.2%}{r.relative_error:>10.1e}{base / r.median_s:>9.2f}x" for r in results]
