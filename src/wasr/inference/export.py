"""ONNX export of a registered model (:func:`write_onnx`), and the export with a parity check
against PyTorch float32 (:func:`export_network`, :func:`export_onnx`).

The graph takes ``image`` (B x 3 x H x W, normalised float32) and, for models with IMU
input, ``imu_mask`` (B x H x W float32, 1 below the horizon) and returns the ``logits``
at the card's output stride.  The batch axis is dynamic; H and W are fixed at export
(the card's working size unless given) unless ``dynamic_size``.  No resize in the
network is antialiased, so every op exports to standard ONNX.

A temporal model (WaSR-T) is exported in its sequential mode, one frame per run, with its
memory explicit: inputs ``image``, ``memory`` (B x T x C x h x w float32, the previous
run's ``next_memory``) and ``start`` (B bool: True where a sequence starts, its
``memory`` ignored, e.g. zeros), outputs ``logits`` and ``next_memory``.  Its check runs a
sequence of generated frames through both.

The output is a ``.onnx`` file, or ``<model>.onnx`` inside an existing folder; its folder is
checked for writing before anything is built, and the file is written atomically.  It carries the
model card's facts as metadata (:func:`wasr.models.described.facts`: classes, colours, mean/std, size
rule, output stride, inputs, the wasr version, the weights' SHA-256), read back by ``wasr inspect``.
"""

from __future__ import annotations

import os
import warnings
from dataclasses import dataclass
from pathlib import Path

import numpy as np
import torch

from ..data.synthetic import generate_scenes
from ..errors import InputError, require_packages
from ..files import sha256
from ..models import Preprocess, build_model, get_config
from ..models.described import facts, training_size, write_onnx_facts
from ..models.registry import weights_file


@dataclass
class ExportReport:
    path: Path
    relative_error: float  # max |onnx - torch| / max |torch| on what ``checked_on`` says
    argmax_agreement: float
    checked_on: str = "a generated scene"


class Traced(torch.nn.Module):
    """What export and conversion trace: ``(image[, imu_mask]) -> logits``, or a stateful model's
    ``(image, memory, start) -> (logits, next_memory)``, its state explicit."""

    def __init__(self, net):
        super().__init__()
        self.net = net

    def forward(self, image, *inputs):
        if not self.net.config.stateful:
            return self.net(image, *inputs)["logits"]
        memory, start = inputs
        out = self.net(image, None, memory, start=start)
        return out["logits"], out["state"]


def example_inputs(net, size: tuple[int, int] | None = None, batch: int = 1, seed: int = 0) -> tuple[torch.Tensor, ...]:
    """A batch of generated scenes at ``size`` (W, H; None: the card's) as the network's input,
    with its horizon masks (float32) for models with IMU input, or (temporal models) a zero
    memory and ``start`` True."""
    preprocess = Preprocess(net.config, size)
    frames = list(generate_scenes(seed, batch, preprocess.size))
    image, imu = preprocess([f.image for f in frames], [f.horizon for f in frames])
    if net.config.stateful:
        memory = torch.zeros(net.memory_shape(batch, *image.shape[2:]))
        return image, memory, torch.ones(batch, dtype=torch.bool)
    return (image,) if imu is None else (image, imu.float())


def traced(net) -> torch.nn.Module:
    """:class:`Traced` of ``net``, in eval mode."""
    return Traced(net).eval()


def onnx_path(out, model: str) -> Path:
    """The file an export to ``out`` writes: ``out`` when it names a ``.onnx`` file, ``out/<model>.onnx``
    when it is an existing folder; any other name is refused (a file or a folder to create?)."""
    out = Path(out)
    if out.is_dir():
        return out / f"{model}.onnx"
    if out.suffix.lower() != ".onnx":
        raise InputError(f"{out}: give a .onnx file to write, or an existing folder to write {model}.onnx into")
    return out


def _temporary(path: Path) -> Path:
    """The temporary the export writes before renaming it to ``path``, created now: can it be written?"""
    temporary = path.with_name(f".{path.name}.tmp-{os.getpid()}")
    try:
        path.parent.mkdir(parents=True, exist_ok=True)
        temporary.touch()
    except OSError as e:
        blocking = next((p for p in path.parents if p.exists() and not p.is_dir()), None)
        reason = f"{blocking} is a file, not a folder" if blocking else e.strerror or str(e)
        raise InputError(f"{path}: cannot write the ONNX file there ({reason})") from None
    return temporary


def export_onnx(model: str, out, weights=None, size: tuple[int, int] | None = None, dynamic_size: bool = False,
                opset: int = 17) -> ExportReport:
    """Write ``model`` (with ``weights``) as ONNX to ``out`` (see :func:`onnx_path`), check it with ONNX Runtime."""
    model = get_config(model).name  # an unknown name is refused before anything is made
    require_packages("ONNX export", "onnx", "onnxruntime")
    path = onnx_path(out, model)
    _temporary(path).unlink()  # before the (slow) build
    file = weights_file(model, weights) if weights is not None else None
    return export_network(build_model(model, weights=weights), path, size, dynamic_size, opset, file)


def write_onnx(net: torch.nn.Module, path, size: tuple[int, int] | None = None, dynamic_size: bool = False,
               opset: int = 17, weights=None) -> tuple[Path, tuple[torch.Tensor, ...]]:
    """Export a built network (its current weights, from the file ``weights``; None: random) to ``path`` with
    its card's facts as metadata, atomically; return the path and the example inputs it was traced with."""
    args = example_inputs(net, size)
    temporal = net.config.stateful
    imu = args[1] if len(args) > 1 and not temporal else None
    names = ["image", "memory", "start"] if temporal else ["image", "imu_mask"][:len(args)]
    outputs = ["logits", "next_memory"] if temporal else ["logits"]
    axes = {"image": {0: "batch"}, "logits": {0: "batch"}}
    if imu is not None:
        axes["imu_mask"] = {0: "batch"}
    if temporal:
        axes.update({"memory": {0: "batch"}, "start": {0: "batch"}, "next_memory": {0: "batch"}})
        if dynamic_size:
            axes["memory"].update({3: "memory_height", 4: "memory_width"})
            axes["next_memory"].update({3: "memory_height", 4: "memory_width"})
    if dynamic_size:
        axes["image"].update({2: "height", 3: "width"})
        axes["logits"].update({2: "logits_height", 3: "logits_width"})
        if imu is not None:
            axes["imu_mask"].update({1: "height", 2: "width"})
    path = Path(path)
    temporary = _temporary(path)
    try:
        with warnings.catch_warnings():  # the tracer notes the (static) shape checks of the forward
            warnings.simplefilter("ignore")
            torch.onnx.export(traced(net), args, str(temporary), input_names=names,
                              output_names=outputs, dynamic_axes=axes, opset_version=opset, dynamo=False)
        traced_size = None if dynamic_size else (args[0].shape[3], args[0].shape[2])
        write_onnx_facts(temporary, facts(net.config, sha256(weights) if weights else None, traced_size,
                                          training_size(weights) if weights else None))
        os.replace(temporary, path)
    finally:
        temporary.unlink(missing_ok=True)
    return path, args


def export_network(net: torch.nn.Module, path, size: tuple[int, int] | None = None, dynamic_size: bool = False,
                   opset: int = 17, weights=None) -> ExportReport:
    """Export a built network (:func:`write_onnx`; ``weights``: its file) and check the file with ONNX Runtime
    against PyTorch."""
    import onnxruntime as ort

    path, args = write_onnx(net, path, size, dynamic_size, opset, weights)
    session = ort.InferenceSession(str(path), providers=["CPUExecutionProvider"])
    if net.config.stateful:
        onnx_logits, reference = _sequence_outputs(net, session, args, size)
        checked = f"a sequence of {len(reference)} generated frames, the memory fed back"
    else:
        checked = ExportReport.checked_on
        onnx_logits = session.run(None, {i.name: a.numpy() for i, a in zip(session.get_inputs(), args)})[0]
        with torch.inference_mode():
            reference = traced(net)(*args).numpy()
    error = float(np.abs(onnx_logits - reference).max() / max(np.abs(reference).max(), 1e-12))
    agreement = float((onnx_logits.argmax(1) == reference.argmax(1)).mean())
    return ExportReport(path, error, agreement, checked)


def _sequence_outputs(net, session, args, size) -> tuple[np.ndarray, np.ndarray]:
    """The logits of ONNX Runtime and PyTorch over a sequence of generated frames (T + 2, so that
    the memory turns over), each feeding its memory to the next frame."""
    image, memory, start = args
    frames = [image] + [example_inputs(net, size, seed=seed)[0] for seed in range(1, net.config.context + 2)]
    onnx_memory, torch_memory, onnx_logits, reference = memory.numpy(), None, [], []
    for index, frame in enumerate(frames):
        logits, onnx_memory = session.run(None, {"image": frame.numpy(), "memory": onnx_memory,
                                                 "start": np.full(frame.shape[0], index == 0)})
        with torch.inference_mode():
            out = net.eval()(frame, None, torch_memory)
        torch_memory = out["state"]
        onnx_logits.append(logits)
        reference.append(out["logits"].numpy())
    return np.concatenate(onnx_logits), np.concatenate(reference)
