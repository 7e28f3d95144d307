"""ONNX export of a registered model, with a parity check against PyTorch float32.

The graph takes ``image`` (B x 3 x H x W, normalised float32) and, for ``_imu`` models,
``imu_mask`` (B x H x W float32, 1 below the horizon) and returns the ``logits`` (stride 4 for
WaSR, the model's own output stride for the baselines).
The batch axis is dynamic; H and W are fixed at export unless ``dynamic_size``.  No
resize in the network is antialiased, so every op exports to standard ONNX.

The output is a ``.onnx`` file, or ``<model>.onnx`` inside an existing folder; its folder is
checked for writing before anything is built, and the file is written atomically.
"""

from __future__ import annotations

import os
import warnings
from dataclasses import dataclass
from pathlib import Path

import numpy as np
import torch

from ..errors import InputError
from ..models import build_model
from .backends import LogitsOnly, example_inputs


@dataclass
class ExportReport:
    path: Path
    relative_error: float  # max |onnx - torch| / max |torch| on a generated scene
    argmax_agreement: float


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


def export_onnx(model: str, out, weights=None, size: tuple[int, int] = (512, 384), dynamic_size: bool = False,
                opset: int = 17) -> ExportReport:
    """Write ``model`` (with ``weights``) as ONNX to ``out`` (see :func:`onnx_path`), check it with ONNX Runtime."""
    path = onnx_path(out, model)
    _temporary(path).unlink()  # before the (slow) build
    return export_network(build_model(model, weights=weights), path, size, dynamic_size, opset)


def export_network(net: torch.nn.Module, path, size: tuple[int, int] = (512, 384), dynamic_size: bool = False,
                   opset: int = 17) -> ExportReport:
    """Export a built WaSR network (its current weights) and check it with ONNX Runtime."""
    import onnxruntime as ort

    wrapper = LogitsOnly(net).eval()
    args = example_inputs(net, size)
    imu = args[1] if len(args) > 1 else None
    names = ["image", "imu_mask"][:len(args)]
    axes = {"image": {0: "batch"}, "logits": {0: "batch"}}
    if imu is not None:
        axes["imu_mask"] = {0: "batch"}
    if dynamic_size:
        axes["image"].update({2: "height", 3: "width"})
        axes["logits"].update({2: "height4", 3: "width4"})
        if imu is not None:
            axes["imu_mask"].update({1: "height", 2: "width"})
    path = Path(path)
    temporary = _temporary(path)
    try:
        with warnings.catch_warnings():  # the tracer notes the (static) shape checks of the forward
            warnings.simplefilter("ignore")
            torch.onnx.export(wrapper, args, str(temporary), input_names=names, output_names=["logits"],
                              dynamic_axes=axes, opset_version=opset, dynamo=False)
        os.replace(temporary, path)
    finally:
        temporary.unlink(missing_ok=True)
    session = ort.InferenceSession(str(path), providers=["CPUExecutionProvider"])
    feeds = {name: a.numpy() for name, a in zip(names, args)}
    onnx_logits = session.run(None, feeds)[0]
    with torch.inference_mode():
        reference = wrapper(*args).numpy()
    error = float(np.abs(onnx_logits - reference).max() / max(np.abs(reference).max(), 1e-12))
    agreement = float((onnx_logits.argmax(1) == reference.argmax(1)).mean())
    return ExportReport(path, error, agreement)
