"""The inference backends as data: one :class:`BackendSpec` per backend, in :data:`SPECS`.

The Detector, ``backend="auto"``, the command line's ``--backend`` choices, the error messages
(a missing package, a device or a stateful model a backend does not run) and ``wasr benchmark``
read this table; a new backend is one :func:`register_backend` call.  A row names its runner by
import path (imported when it is built), so listing the backends imports no PyTorch and no runtime.
"""

from __future__ import annotations

import importlib.util
from dataclasses import dataclass
from importlib import import_module

from ..errors import InputError, MissingPackage


@dataclass(frozen=True)
class BackendSpec:
    """One backend: its runner ``"module:callable"``, called as ``callable(network, spec)`` with a
    :class:`.backends.Network` and this spec and giving ``runner(x, imu, state) -> (logits, state)``;
    the arithmetic it computes (``float32``, ``bf16``, ``int8``); the packages it needs (import names)
    and wasr's extra that installs them (None: none does); the devices it runs on; whether it runs stateful (temporal)
    models; ``hinted``: its bf16 is a hint, computed as float32 on a CPU without bfloat16 arithmetic."""

    name: str
    runner: str
    precision: str = "float32"
    modules: tuple[str, ...] = ()
    extra: str | None = None
    devices: tuple[str, ...] = ("cpu",)
    stateful: bool = False
    hinted: bool = False

    def build(self, network):
        """The runner of ``network`` on this backend."""
        module, _, name = self.runner.partition(":")
        return getattr(import_module(module), name)(network, self)

    def missing(self) -> str | None:
        """Why this backend cannot run here (a sentence naming the extra to install), or None."""
        absent = [m for m in self.modules if importlib.util.find_spec(m) is None]
        if not absent:
            return None
        return f"backend {self.name!r} needs {', '.join(absent)}" + (f": pip install 'wasr[{self.extra}]'" if self.extra
                                                                      else "")

    def runs_on(self, device: str) -> bool:
        return str(device).partition(":")[0] in self.devices


SPECS: dict[str, BackendSpec] = {}


def register_backend(spec: BackendSpec) -> BackendSpec:
    """Add ``spec`` to the table (a name registered again is replaced)."""
    SPECS[spec.name] = spec
    return spec


def spec(name: str) -> BackendSpec:
    """The row of backend ``name``, or a clear error listing the backends."""
    if name not in SPECS:
        raise InputError(f"backend must be one of {', '.join(SPECS)} or auto, got {name!r}")
    return SPECS[name]


def available_backends(device: str = "cpu", stateful: bool = False) -> tuple[str, ...]:
    """The backends that run on ``device`` (``"cpu"``, ``"cuda:0"`` ...) with the packages installed
    here (``stateful``: that run temporal models)."""
    return tuple(s.name for s in SPECS.values()
                 if s.runs_on(device) and (s.stateful or not stateful) and s.missing() is None)


def check(name: str, device: str, card) -> BackendSpec:
    """The row of ``name``, refused unless its packages are here and it runs on ``device`` and the model of ``card``."""
    found = spec(name)
    if reason := found.missing():
        raise MissingPackage(reason)
    if not found.runs_on(device):
        where = "the CPU" if found.devices == ("cpu",) else " and ".join(found.devices)
        raise InputError(f"backend {name!r} runs on {where} only, not on {device}")
    if card.stateful and not found.stateful:
        raise InputError(f"backend {name!r} does not run temporal models such as {card.name}; use "
                         f"{', '.join(s.name for s in SPECS.values() if s.stateful)} or auto")
    return found


for _row in (
        BackendSpec("torch", "wasr.inference.backends:TorchBackend", devices=("cpu", "cuda"), stateful=True),
        BackendSpec("torch-bf16", "wasr.inference.backends:TorchBackend", "bf16", devices=("cpu", "cuda"),
                    stateful=True),
        BackendSpec("onnxruntime", "wasr.inference.backends:OnnxRuntimeBackend", modules=("onnxruntime", "onnx"),
                    extra="onnx", stateful=True),
        BackendSpec("openvino", "wasr.inference.backends:openvino_backend", modules=("openvino",), extra="openvino"),
        BackendSpec("openvino-bf16", "wasr.inference.backends:openvino_backend", "bf16", modules=("openvino",),
                    extra="openvino", hinted=True),
        BackendSpec("openvino-int8", "wasr.inference.quantize:int8_backend", "int8", modules=("openvino", "nncf"),
                    extra="int8")):
    register_backend(_row)
