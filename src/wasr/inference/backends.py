"""Inference backends: one built network run by PyTorch, ONNX Runtime or OpenVINO.

:class:`Network` is a registered model at a working size as the backends get it; the rows of
:data:`.registry.SPECS` build their runners from it.  Every runner is one call,
``runner(x, imu=None, state=None) -> (logits, state)``: a normalised B x 3 x H x W batch (and, for
models with IMU input, a B x H x W horizon mask) at the working size to the float32 logits, NumPy
arrays in and out, with a stateful (temporal) model's state from the previous frame in (None: the
sequence starts here) and for the next frame out (None for other models):

- ``torch``: float32 eager PyTorch, the reference;
- ``torch-bf16``: bfloat16 autocast with channels-last memory (AMX CPUs, GPUs);
- ``onnxruntime``: the network exported to ONNX (:func:`.export.write_onnx`, without its
  parity check), CPU, float32;
- ``openvino`` / ``openvino-bf16``: the network converted by OpenVINO's PyTorch frontend
  and compiled for the CPU with the float32 or the bfloat16 inference-precision hint;
- ``openvino-int8``: that conversion quantized to int8 (:mod:`.quantize`), compiled with the
  float32 hint (the layers left float stay float32).

ONNX Runtime, OpenVINO and NNCF are optional (``pip install 'wasr[onnx]'`` / ``'wasr[openvino]'``
/ ``'wasr[int8]'``) and run on the CPU only.  The network is built (PyTorch imported) only when
a conversion has to be made: one that was kept (:mod:`.backend_cache`) runs without PyTorch.
OpenVINO does not run stateful models.
"""

from __future__ import annotations

import os
import sys
import tempfile
import warnings
from pathlib import Path

import numpy as np

from ..files import sha256
from ..models.described import training_size
from ..models.preprocess import Preprocess
from ..models.registry import PUBLISHED, weights_file
from . import backend_cache, cache, registry


class Network:
    """A registered model (``config``, its card) at the working ``size`` on ``device``, as the backends
    run it: the PyTorch network built with ``weights`` on first use (None: random weights, the same
    seeded draw every time), its conversions kept in the cache for a weights file, one runner per
    backend (:meth:`runner`).  ``int8``: what ``openvino-int8`` runs (:class:`.quantize.Int8`).  With no
    ``size`` and weights that record the size they were trained at, that is the working size
    (``trained_size``; else None)."""

    def __init__(self, config, size, device: str, weights=None):
        self.config, self.device, self.int8 = config, device, None
        self.preprocess = Preprocess(config, size)  # a size that cannot work is refused first
        self.size = self.preprocess.size
        self._given_weights, self._net, self._digest, self._openvino = weights, None, None, None
        self.weights = Path(weights_file(config.name, weights)) if weights is not None else None
        if str(weights) == PUBLISHED:  # downloaded now, or read from the cache: used
            cache.added(self.weights)
        self.trained_size = training_size(self.weights) if size is None and self.weights is not None else None
        if self.trained_size:
            self.preprocess = Preprocess(config, self.trained_size)
            self.size = self.preprocess.size
        self.runners: dict = {}

    @property
    def net(self):
        """The network (PyTorch), built with the weights on first use."""
        if self._net is None:
            import torch

            from ..models.building import build_model

            with torch.random.fork_rng(devices=[]):  # random weights are one seeded draw: a rerun gives the same
                torch.manual_seed(0)
                self._net = build_model(self.config.name, weights=self._given_weights).eval().to(self.device)
        return self._net

    @property
    def weights_digest(self) -> str | None:
        """SHA-256 of the weights file (None for random weights), computed once."""
        if self._digest is None and self.weights is not None:
            self._digest = sha256(self.weights)
        return self._digest

    def converted(self, suffix: str) -> Path | None:
        """Where this network's conversion for ONNX Runtime (``.onnx``) or OpenVINO (``.xml``) is kept."""
        return backend_cache.converted_file(self.config.name, self.weights_digest, self.size, suffix)

    def openvino(self):
        """The network converted by OpenVINO (float32), made once (:func:`openvino_model`)."""
        if self._openvino is None:
            self._openvino = openvino_model(lambda: self.net, self.size, self.converted(".xml"))
        return self._openvino

    def runner(self, backend: str):
        """The runner of ``backend`` (a row of :data:`.registry.SPECS`), built on first use."""
        if backend not in self.runners:
            self.runners[backend] = registry.spec(backend).build(self)
        return self.runners[backend]

    def keep(self, *backends: str) -> None:
        """Free the runners (and the in-memory conversion) of the other backends."""
        self.runners = {b: run for b, run in self.runners.items() if b in backends}
        self._openvino = None


def native_bf16() -> bool:
    """Whether this CPU computes bfloat16 natively (AMX or AVX-512 BF16, as Linux's /proc/cpuinfo says).
    Elsewhere PyTorch emulates bfloat16, many times slower than float32, and OpenVINO computes float32
    under its bf16 hint."""
    try:
        flags = Path("/proc/cpuinfo").read_text()
    except OSError:
        return False
    return "amx_bf16" in flags or "avx512_bf16" in flags


def gpu_possible() -> bool:
    """Whether PyTorch might see a GPU here; on Linux, False when no NVIDIA or AMD GPU driver is loaded, so
    that the answer costs no PyTorch import."""
    if not sys.platform.startswith("linux"):
        return True
    return any(Path(p).exists() for p in ("/proc/driver/nvidia", "/dev/nvidiactl", "/dev/kfd"))


class TorchBackend:
    """The network run by PyTorch on its own device (float32, or bfloat16 autocast channels-last)."""

    def __init__(self, network: Network, spec):
        from ..models.memory_format import channels_last

        self.net, self.bf16 = network.net, spec.precision == "bf16"
        self.device = next(self.net.parameters()).device
        if self.bf16:
            channels_last(self.net)

    def __call__(self, x: np.ndarray, imu: np.ndarray | None = None, state=None):
        import torch

        x = torch.from_numpy(x).to(self.device)
        imu = None if imu is None else torch.from_numpy(imu).to(self.device)
        with torch.inference_mode():
            if not self.bf16:
                out = self.net(x, imu, state)
            else:
                with torch.autocast(self.device.type, dtype=torch.bfloat16):
                    out = self.net(x.contiguous(memory_format=torch.channels_last), imu, state)
        return out["logits"].float().cpu().numpy(), out["state"]


def feeds(x: np.ndarray, imu: np.ndarray | None) -> list[np.ndarray]:
    """A batch (and its horizon masks) as the converted networks' input arrays."""
    return [x] + ([imu.astype(np.float32)] if imu is not None else [])


class OnnxRuntimeBackend:
    """The network exported to ONNX, run by ONNX Runtime on the CPU.

    The export is loaded from the network's conversion in the cache when it is there, else
    written there (a temporary file for random weights); the network (PyTorch) is built only to
    export it.  The export is not checked here: ``backend="auto"`` measures every backend's
    agreement with float32 PyTorch itself, and ``wasr export`` checks the files it writes.  A
    stateful model's export takes its state as ``memory`` with ``start`` (:mod:`.export`).
    """

    def __init__(self, network: Network, spec):
        import onnxruntime as ort

        options = ort.SessionOptions()
        options.add_session_config_entry("session.intra_op.allow_spinning", "0")  # idle threads leave the cores
        path = network.converted(".onnx")
        if path is not None:
            try:
                self.session = ort.InferenceSession(str(path), options, providers=["CPUExecutionProvider"])
                cache.used(path)
            except Exception:  # noqa: BLE001 -- absent or damaged: exported afresh
                from .export import write_onnx

                path.parent.mkdir(parents=True, exist_ok=True)
                write_onnx(network.net, path, network.size, weights=network.weights)
                self.session = ort.InferenceSession(str(path), options, providers=["CPUExecutionProvider"])
                cache.added(path)
        else:
            from .export import write_onnx

            with tempfile.TemporaryDirectory() as folder:
                written, _ = write_onnx(network.net, Path(folder) / "model.onnx", network.size, weights=network.weights)
                self.session = ort.InferenceSession(str(written), options, providers=["CPUExecutionProvider"])
        inputs = self.session.get_inputs()
        self.names = [i.name for i in inputs]
        self.memory_shape = tuple(inputs[1].shape[1:]) if network.config.stateful else None

    def __call__(self, x: np.ndarray, imu: np.ndarray | None = None, state: np.ndarray | None = None):
        if self.memory_shape is None:
            return self.session.run(None, dict(zip(self.names, feeds(x, imu))))[0], None
        start = state is None
        if start:
            state = np.zeros((x.shape[0], *self.memory_shape), np.float32)
        logits, state = self.session.run(None, {"image": x, "memory": state, "start": np.full(x.shape[0], start)})
        return logits, state


def openvino_model(network, size: tuple[int, int], path: Path | None = None):
    """The network ``network()`` builds, converted by OpenVINO's PyTorch frontend: dynamic batch, fixed
    working size.

    ``path`` (an ``.xml``, its weights beside it as ``.bin``): read from there when it is
    there (``network`` not called), else converted and saved there (float32 kept, the
    ``.xml`` renamed into place last).
    """
    import openvino as ov

    if path is not None and path.is_file() and path.with_suffix(".bin").is_file():
        try:
            model = ov.Core().read_model(str(path))
            cache.used(path, path.with_suffix(".bin"))
            return model
        except Exception:  # noqa: BLE001 -- damaged: converted afresh
            pass
    import torch

    from .export import example_inputs, traced

    net = network()
    w, h = size
    shapes = [ov.PartialShape([-1, 3, h, w])] + ([ov.PartialShape([-1, h, w])] if "imu_mask" in net.config.inputs else [])
    with torch.no_grad(), warnings.catch_warnings():  # the tracer notes the (static) shape checks
        warnings.simplefilter("ignore")
        model = ov.convert_model(traced(net), example_input=example_inputs(net, size), input=shapes)
    fold_fixed_sizes(model)
    if path is not None:
        path.parent.mkdir(parents=True, exist_ok=True)
        temporary = path.with_name(f".{path.stem}.tmp-{os.getpid()}.xml")
        try:
            ov.save_model(model, str(temporary), compress_to_fp16=False)
            os.replace(temporary.with_suffix(".bin"), path.with_suffix(".bin"))
            os.replace(temporary, path)
            cache.added(path)
        finally:
            temporary.unlink(missing_ok=True)
            temporary.with_suffix(".bin").unlink(missing_ok=True)
    return model


def fold_fixed_sizes(model) -> None:
    """Make constants of what ``model`` computes from its inputs' fixed dimensions (the working height and
    width; the batch stays free): each size read from a shape, then all that follows from it (eWaSR's and
    PSPNet's pooling matrices).  Otherwise computed at run time, those matrices keep the int8 model's
    pooled maps, and every convolution sharing them, in float32 (benchmarks/README.md, int8 eWaSR)."""
    import openvino as ov
    from openvino import passes

    for op in model.get_ordered_ops():
        if op.get_type_name() != "Gather" or op.input_value(0).get_node().get_type_name() != "ShapeOf":
            continue
        index, axis = (op.input_value(i).get_node() for i in (1, 2))
        if index.get_type_name() != "Constant" or axis.get_type_name() != "Constant" or axis.get_data().any():
            continue
        shape = op.input_value(0).get_node().input_value(0).get_partial_shape()
        dims = [shape[int(i)] for i in index.get_data().ravel()]
        if all(d.is_static for d in dims):
            sizes = np.array([d.get_length() for d in dims], op.get_output_element_type(0).to_dtype())
            op.output(0).replace(ov.op.Constant(sizes.reshape(index.get_data().shape)).output(0))
    manager = passes.Manager()
    manager.register_pass(passes.ConstantFolding())
    manager.run_passes(model)


class OpenVINOBackend:
    """A converted network compiled for the CPU at float32 (``f32``) or bfloat16 (``bf16``) precision."""

    def __init__(self, model, precision: str):
        import openvino as ov

        self.compiled = ov.Core().compile_model(model, "CPU", {"INFERENCE_PRECISION_HINT": precision,
                                                                "PERFORMANCE_HINT": "LATENCY"})
        self.request = self.compiled.create_infer_request()

    def __call__(self, x: np.ndarray, imu: np.ndarray | None = None, state=None):
        return self.request.infer(feeds(x, imu))[0].copy(), None


def openvino_backend(network: Network, spec) -> OpenVINOBackend:
    """The ``openvino`` and ``openvino-bf16`` runner: the network's OpenVINO conversion at the spec's precision."""
    return OpenVINOBackend(network.openvino(), "bf16" if spec.precision == "bf16" else "f32")
