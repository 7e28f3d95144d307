"""``wasr benchmark``: latency of each backend, the work per frame, and the machine's rates.

For a model at a working size: multiply-accumulates per frame (convolutions, counted
with forward hooks), the host's measured matmul rate (fp32 and bf16, 2048^3 products),
and per backend the median latency over repeated runs after warm-up, frames per second,
achieved GFLOP/s (2 x MACs / latency), its share of the matching matmul rate, and its
agreement with the float32 reference (argmax agreement and relative error of logits on a
generated scene).
"""

from __future__ import annotations

import statistics
import time
from dataclasses import dataclass

import numpy as np
import torch

from .detector import Detector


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
        kh, kw = module.kernel_size
        total += output.numel() * (module.in_channels // module.groups) * kh * kw

    handles = [m.register_forward_hook(hook) for m in net.modules() if isinstance(m, torch.nn.Conv2d)]
    w, h = size
    try:
        with torch.inference_mode():
            net(torch.zeros(1, 3, h, w), torch.zeros(1, h, w) if net.config.imu else None)
    finally:
        for handle in handles:
            handle.remove()
    return total


def matmul_rate(dtype: torch.dtype, n: int = 2048, repeats: int = 5) -> float:
    """GFLOP/s of an n x n x n matrix product in ``dtype`` on this CPU."""
    a, b = torch.randn(n, n).to(dtype), torch.randn(n, n).to(dtype)
    torch.mm(a, b)
    times = []
    for _ in range(repeats):
        start = time.perf_counter()
        torch.mm(a, b)
        times.append(time.perf_counter() - start)
    return 2 * n ** 3 / statistics.median(times) / 1e9


def run_benchmark(model: str, size=(512, 384), backends=("torch", "torch-bf16", "onnxruntime"), repeats: int = 5,
                  weights=None) -> tuple[int, dict, list[BackendResult]]:
    """(MACs per frame, {"fp32": GFLOP/s, "bf16": GFLOP/s}, one result per backend)."""
    import tempfile
    from pathlib import Path

    from ..data.synthetic import generate_scenes
    from ..models import build_model, save_weights

    with tempfile.TemporaryDirectory() as folder:
        if weights is None:  # one set of (random) weights for every backend, so agreement means something
            torch.manual_seed(0)
            weights = str(save_weights(build_model(model), Path(folder) / "weights.safetensors"))
        return _run(model, size, backends, repeats, weights, generate_scenes)


def _run(model, size, backends, repeats, weights, generate_scenes):
    rates = {"fp32": matmul_rate(torch.float32), "bf16": matmul_rate(torch.bfloat16)}
    frame = next(generate_scenes(0, 1, size))
    results, reference, macs = [], None, None
    for backend in backends:
        detector = Detector(model, weights, backend=backend, size=size)
        macs = macs or count_macs(detector.net, size)
        x = detector.prepare(frame.image)
        imu = detector.prepare_imu(frame.horizon) if detector.config.imu else None
        detector.logits(x, imu)  # warm-up
        times, logits = [], None
        for _ in range(repeats):
            start = time.perf_counter()
            logits = detector.logits(x, imu)
            times.append(time.perf_counter() - start)
        logits = logits.cpu().numpy()
        if reference is None:
            reference = logits  # the first backend (float32) is the reference
        median = statistics.median(times)
        rate = rates["bf16" if backend == "torch-bf16" else "fp32"]
        results.append(BackendResult(
            backend, median, 1 / median, 2 * macs / median / 1e9, 2 * macs / median / 1e9 / rate,
            float((logits.argmax(1) == reference.argmax(1)).mean()),
            float(np.abs(logits - reference).max() / max(np.abs(reference).max(), 1e-12))))
    return macs, rates, results
