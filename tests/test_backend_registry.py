"""The backend table: one row registered is a backend the Detector builds, the choices list, the errors
name, and ``auto`` tries."""

import numpy as np
import pytest

from wasr.data.synthetic import generate_scenes
from wasr.errors import InputError, MissingPackage
from wasr.inference import auto, registry
from wasr.inference.detector import Detector
from wasr.models import get_config

SIZE = (64, 48)


class Negated:
    """A toy backend: float32 PyTorch's logits, negated (so that it never agrees)."""

    def __init__(self, network, spec):
        self.torch, self.spec = network.runner("torch"), spec

    def __call__(self, x, imu=None, state=None):
        logits, state = self.torch(x, imu, state)
        return -logits, state


@pytest.fixture
def toy(monkeypatch):
    monkeypatch.setattr(registry, "SPECS", dict(registry.SPECS))  # the row goes with the test
    return registry.register_backend(registry.BackendSpec("toy", f"{__name__}:Negated"))


def test_a_registered_backend_is_built_and_run(toy):
    detector = Detector("wasr_resnet18", backend="toy", size=SIZE)
    assert isinstance(detector.runner(), Negated) and detector.runner().spec is toy
    assert detector.precision == "float32" and detector.device == "cpu"
    scene = next(generate_scenes(0, 1, (80, 60)))
    assert detector.detect(scene.image).labels.shape == (60, 80)


def test_a_registered_backend_is_a_choice_and_named_in_the_errors(toy):
    assert registry.available_backends("cpu")[-1] == "toy"
    assert "toy" not in registry.available_backends("cuda:0") and "toy" not in registry.available_backends(stateful=True)
    with pytest.raises(InputError, match="backend must be one of torch, .*, openvino-int8, toy or auto, got 'tensor'"):
        Detector("wasr_resnet18", backend="tensor", size=SIZE)
    with pytest.raises(InputError, match="backend 'toy' runs on the CPU only, not on cuda:0"):
        registry.check("toy", "cuda:0", get_config("wasr_resnet18"))
    with pytest.raises(InputError, match="'toy' does not run temporal models such as wasrt_mobilenet_v3; use torch, "
                                         "torch-bf16, onnxruntime or auto"):
        Detector("wasrt_mobilenet_v3", backend="toy", size=SIZE)
    registry.register_backend(registry.BackendSpec("toy-npu", f"{__name__}:Negated", modules=("no_such_package_here",),
                                                   extra="npu", stateful=True))
    with pytest.raises(MissingPackage, match=r"'toy-npu' needs no_such_package_here: pip install 'wasr\[npu\]'"):
        Detector("wasrt_mobilenet_v3", backend="toy-npu", size=SIZE)
    assert "toy-npu" not in registry.available_backends(stateful=True)


def test_auto_tries_a_registered_backend_and_refuses_it_when_it_disagrees(toy, monkeypatch):
    monkeypatch.setattr(registry, "available_backends", lambda device, stateful=False: ("toy", "torch"))
    chosen = Detector("wasr_resnet18", size=SIZE, probes=auto.generated_probes)
    assert chosen.backend == "torch" and chosen.agreement == 1.0
    trial = next(t for t in chosen.trials if t.backend == "toy")
    assert trial.agreement is None or trial.agreement < 0.5  # checked when it was timed faster
    assert auto.measure_agreement(chosen, "toy") < 0.5


def test_the_command_line_lists_the_table():
    from wasr.cli import options as cli

    assert [b.value for b in cli.Runtime] == list(registry.SPECS)
    assert [b.value for b in cli.Backend] == ["auto", *registry.SPECS]
    assert np.all([s.precision in ("float32", "bf16", "int8") for s in registry.SPECS.values()])
