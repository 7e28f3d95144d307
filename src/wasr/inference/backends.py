"""Inference backends: one built network run by PyTorch, ONNX Runtime or OpenVINO.

Every backend maps a normalised B x 3 x H x W batch (and, for ``_imu`` models, a
B x H x W horizon mask) at the working size to the stride-4 float32 logits:

- ``torch``: float32 eager PyTorch, the reference;
- ``torch-bf16``: bfloat16 autocast with channels-last memory (AMX CPUs, GPUs);
- ``onnxruntime``: the network exported to ONNX (:mod:`.export`), CPU, float32;
- ``openvino`` / ``openvino-bf16``: the network converted by OpenVINO's PyTorch frontend
  and compiled for the CPU with the float32 or the bfloat16 inference-precision hint.

ONNX Runtime and OpenVINO are optional (``pip install 'wasr[onnx]'`` / ``'wasr[openvino]'``)
and run on the CPU only.
"""

from __future__ import annotations

import importlib.util
import tempfile
import warnings
from pathlib import Path

import torch

from ..errors import InputError
from . import BACKENDS

_NEEDS = {"onnxruntime": (("onnxruntime", "onnx"), "onnx"),  # backend: (modules, extra)
          "openvino": (("openvino",), "openvino"), "openvino-bf16": (("openvino",), "openvino")}


def missing(backend: str) -> str | None:
    """Why ``backend`` cannot run here (a sentence naming the extra to install), or None."""
    if backend not in BACKENDS:
        raise InputError(f"backend must be one of {', '.join(BACKENDS)} or auto, got {backend!r}")
    modules, extra = _NEEDS.get(backend, ((), None))
    absent = [m for m in modules if importlib.util.find_spec(m) is None]
    if absent:
        return f"backend {backend!r} needs {', '.join(absent)}: pip install 'wasr[{extra}]'"
    return None


def available_backends(device: torch.device) -> tuple[str, ...]:
    """The backends that can run on ``device`` with the packages installed here."""
    if device.type != "cpu":
        return ("torch", "torch-bf16")
    return tuple(b for b in BACKENDS if missing(b) is None)


class LogitsOnly(torch.nn.Module):
    """The network's stride-4 logits alone (what export and conversion trace)."""

    def __init__(self, net):
        super().__init__()
        self.net = net

    def forward(self, image, imu_mask=None):
        return self.net(image, imu_mask)["logits"]


def example_inputs(net, size: tuple[int, int], batch: int = 1) -> tuple[torch.Tensor, ...]:
    """A normalised batch of generated scenes at ``size`` (W, H), with its horizon masks for IMU models."""
    from ..data.synthetic import generate_scenes

    frames = list(generate_scenes(0, batch, size))
    mean = torch.tensor(net.config.mean).view(1, 3, 1, 1)
    std = torch.tensor(net.config.std).view(1, 3, 1, 1)
    image = (torch.stack([torch.from_numpy(f.image).permute(2, 0, 1) for f in frames]).float() / 255 - mean) / std
    if not net.config.imu:
        return (image,)
    return image, torch.stack([torch.from_numpy(f.horizon) for f in frames]).float()


class TorchBackend:
    def __init__(self, net, bf16: bool = False):
        self.net, self.bf16 = net, bf16
        if bf16:
            net.to(memory_format=torch.channels_last)

    def __call__(self, x: torch.Tensor, imu) -> torch.Tensor:
        with torch.inference_mode():
            if not self.bf16:
                return self.net(x, imu)["logits"].float()
            with torch.autocast(x.device.type, dtype=torch.bfloat16):
                return self.net(x.contiguous(memory_format=torch.channels_last), imu)["logits"].float()


def _feeds(x: torch.Tensor, imu) -> list:
    return [x.cpu().numpy()] + ([imu.float().cpu().numpy()] if imu is not None else [])


class OnnxRuntimeBackend:
    """The network exported to a temporary ONNX file, run by ONNX Runtime on the CPU."""

    def __init__(self, net, size: tuple[int, int]):
        import onnxruntime as ort

        from .export import export_network

        options = ort.SessionOptions()
        options.add_session_config_entry("session.intra_op.allow_spinning", "0")  # idle threads leave the cores
        with tempfile.TemporaryDirectory() as folder:
            report = export_network(net, Path(folder) / "model.onnx", size)
            self.session = ort.InferenceSession(str(report.path), options, providers=["CPUExecutionProvider"])
        self.names = [i.name for i in self.session.get_inputs()]

    def __call__(self, x: torch.Tensor, imu) -> torch.Tensor:
        return torch.from_numpy(self.session.run(None, dict(zip(self.names, _feeds(x, imu))))[0])


def openvino_model(net, size: tuple[int, int]):
    """``net`` converted by OpenVINO's PyTorch frontend: dynamic batch, fixed working size."""
    import openvino as ov

    w, h = size
    shapes = [ov.PartialShape([-1, 3, h, w])] + ([ov.PartialShape([-1, h, w])] if net.config.imu else [])
    with torch.no_grad(), warnings.catch_warnings():  # the tracer notes the (static) shape checks
        warnings.simplefilter("ignore")
        return ov.convert_model(LogitsOnly(net).eval(), example_input=example_inputs(net, size), input=shapes)


class OpenVINOBackend:
    """A converted network compiled for the CPU at float32 (``f32``) or bfloat16 (``bf16``) precision."""

    def __init__(self, model, precision: str):
        import openvino as ov

        self.compiled = ov.Core().compile_model(model, "CPU", {"INFERENCE_PRECISION_HINT": precision,
                                                                "PERFORMANCE_HINT": "LATENCY"})
        self.request = self.compiled.create_infer_request()

    def __call__(self, x: torch.Tensor, imu) -> torch.Tensor:
        return torch.from_numpy(self.request.infer(_feeds(x, imu))[0].copy())
