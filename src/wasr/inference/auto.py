"""``backend="auto"``: the fastest backend whose argmax agrees with float32 PyTorch, measured once per
machine and model.

:func:`choose` times every candidate on the working size (one probe frame, the median of the
runs after a warm-up) and takes the fastest one whose argmax agrees with float32 PyTorch on at
least :data:`AGREEMENT_NEEDED` of the pixels of the probe frames (float32 PyTorch itself always
qualifies); what it measured is logged.  The probe frames are an argument: by default
(:func:`generated_probes`) generated scenes, for a stateful model a generated sequence.  The
choice is kept in the user's cache folder (:mod:`.backend_cache`) and reused while its key holds.
"""

from __future__ import annotations

import logging
import statistics
import time
from dataclasses import asdict, dataclass, field

import numpy as np

from ..data.synthetic import generate_scenes, generate_sequence
from . import backend_cache, backends, registry

AGREEMENT_NEEDED = 0.995
AGREEMENT_FRAMES = 2  # probe frames the agreement is measured on (a stateful model: after its context)
#: What converting the network for ONNX Runtime or OpenVINO costs, in PyTorch frames at the working size (a
#: rough figure: 3-20 on a loaded 2-core VM, wasr_resnet18_imu at 256x192 and 512x384, 2026-12-23).
CONVERSION_FRAMES = 10
log = logging.getLogger("wasr.inference.detector")  # the name the choice has always been logged under


@dataclass
class BackendTrial:
    """What ``backend="auto"`` measured for one backend at the working size."""

    backend: str
    median_s: float  # one frame, median of the timed runs after a warm-up
    agreement: float | None  # argmax agreement with float32; None: not checked (a faster one passed)

    def __str__(self) -> str:
        checked = f", agreement {self.agreement:.2%}" if self.agreement is not None else ""
        return f"{self.backend} {self.median_s * 1000:.0f} ms{checked}"


@dataclass
class Choice:
    """``auto``'s pick, what it measured, and whether it came from the cache."""

    backend: str
    agreement: float
    trials: list[BackendTrial] = field(default_factory=list)
    cached: bool = False


def generated_probes(preprocess, frames: int = AGREEMENT_FRAMES) -> list[tuple[np.ndarray, np.ndarray | None]]:
    """The network's inputs of generated frames at the working size: ``frames`` scenes, or for a stateful
    model a sequence of its context and ``frames`` more (the path every frame after a sequence's first takes)."""
    card = preprocess.card
    scenes = (generate_sequence(0, card.context + frames, preprocess.size) if card.stateful
              else generate_scenes(0, frames, preprocess.size))
    return [(preprocess.arrays([s.image]), None if s.horizon is None else preprocess.masks([s.horizon]))
            for s in scenes]


def outputs(runner, probes) -> np.ndarray:
    """The logits ``runner`` gives for the probes, one after the other, its state fed from probe to probe."""
    state, logits = None, []
    for x, imu in probes:
        out, state = runner(x, imu, state)
        logits.append(out)
    return np.stack(logits)


def agreement(reference, other, probes) -> float:
    """Share of the probes' pixels whose class runner ``other`` gives as ``reference`` does (:func:`outputs`)."""
    return float((outputs(reference, probes).argmax(2) == outputs(other, probes).argmax(2)).mean())


def measure_agreement(network, backend: str, frames: int = AGREEMENT_FRAMES, probes=generated_probes) -> float:
    """:func:`agreement` of ``backend`` with float32 PyTorch on ``probes(network.preprocess, frames)``
    (``network``: a :class:`.backends.Network` or a Detector)."""
    return agreement(network.runner("torch"), network.runner(backend), probes(network.preprocess, frames))


def latencies(runners: dict, x: np.ndarray, imu: np.ndarray | None, repeats: int = 3) -> dict[str, float]:
    """Median seconds per frame of each runner on one input, after a warm-up, the runs interleaved (load
    from other processes falls on all of them)."""
    times = {name: [] for name in runners}
    for run in runners.values():
        run(x, imu)
    for _ in range(repeats):
        for name, run in runners.items():
            start = time.perf_counter()
            run(x, imu)
            times[name].append(time.perf_counter() - start)
    return {name: statistics.median(t) for name, t in times.items()}


def candidates(network: backends.Network) -> list[str]:
    """The backends ``auto`` tries: those available here that run the model, int8 only with a quantized
    model or frames to quantize with (else minutes), bf16 on the CPU only where it computes bf16 (else
    emulated, or float32 under the bf16 name)."""
    bf16 = network.device != "cpu" or backends.native_bf16()
    specs = [registry.SPECS[b] for b in registry.available_backends(network.device, network.config.stateful)]
    return [s.name for s in specs if (s.precision != "int8" or network.int8 is not None)
            and (bf16 or s.precision != "bf16")]


def estimate(frame_s: float, names: list[str], repeats: int) -> float:
    """Seconds that measuring ``names`` may take, roughly, when one PyTorch frame takes ``frame_s``: each
    backend's warm-up and timed runs, the agreement runs of all but PyTorch, the conversions."""
    converted = len({registry.SPECS[b].modules[:1] for b in names} - {()})  # a conversion per toolkit
    others = len(names) - 1
    return frame_s * (len(names) * (1 + repeats) + others * 2 * AGREEMENT_FRAMES + converted * CONVERSION_FRAMES)


def announcement(network: backends.Network, names: list[str], repeats: int, seconds: float) -> str:
    """What ``auto`` says before it measures: the backends, what it times and compares, and for about how long."""
    w, h = network.size
    return (f"backend auto: measuring {', '.join(names)} for {network.config.name} at {w}x{h} on this machine "
            f"(one frame timed {repeats} times after a warm-up; argmax agreement with float32 on "
            f"{AGREEMENT_FRAMES} generated frames), about {max(1, round(seconds))} s; once: the choice is kept in "
            f"{backend_cache.cache_folder()}")


def choose(network: backends.Network, probes=generated_probes, repeats: int = 3, notify=None) -> Choice:
    """The fastest of :func:`candidates` whose agreement with float32 passes on ``probes(preprocess,
    frames)`` (see the module notes), from the cache when it was measured before under the same key.
    Before measuring, ``notify(text)`` (and the log) says what it measures and about how long it takes
    (:func:`estimate`, from one PyTorch frame)."""
    names = candidates(network)
    key = backend_cache.choice_key(network.config.name, network.weights_digest, network.size, network.device,
                                   [f"{b} {network.int8.source(network)}" if registry.SPECS[b].precision == "int8"
                                    else b for b in names])
    kept = backend_cache.load_choice(key)
    if kept is not None:
        choice = Choice(kept["backend"], kept["agreement"], [BackendTrial(**t) for t in kept["trials"]], True)
        log.info("backend auto chose %s (cached): %s", choice.backend, "; ".join(map(str, choice.trials)))
        return choice
    inputs = probes(network.preprocess, AGREEMENT_FRAMES)
    if len(names) > 1:
        torch_runner, start = network.runner("torch"), time.perf_counter()
        torch_runner(*inputs[0])
        text = announcement(network, names, repeats, estimate(time.perf_counter() - start, names, repeats))
        log.info("%s", text)
        if notify:
            notify(text)
    timings = {b: latencies({b: network.runner(b)}, *inputs[0], repeats)[b] for b in names}
    choice = None
    trials = []
    for backend in sorted(names, key=timings.get):
        checked = None
        if choice is None:
            checked = 1.0 if backend == "torch" else agreement(network.runner("torch"), network.runner(backend), inputs)
            if checked >= AGREEMENT_NEEDED:
                choice = Choice(backend, checked)
        trials.append(BackendTrial(backend, timings[backend], checked))
    choice.trials = trials
    network.keep("torch", choice.backend)
    log.info("backend auto chose %s: %s", choice.backend, "; ".join(map(str, trials)))
    backend_cache.store_choice(key, choice.backend, choice.agreement, [asdict(t) for t in trials])
    return choice
