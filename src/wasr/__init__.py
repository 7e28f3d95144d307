"""wasr: WaSR maritime obstacle detection for unmanned surface vehicles.

The public API is re-exported here and imported on first use, so that tools which need no
network (``wasr horizon``, ``wasr.geometry``) start without loading PyTorch.
"""

from importlib import import_module

__version__ = "0.1.0"

_EXPORTS = {
    "CheckpointError": "wasr.models",
    "Detector": "wasr.inference.detector",
    "DetectorOptions": "wasr.inference.many",
    "Evaluation": "wasr.evaluation.summary",
    "LabelClass": "wasr.models",
    "LarsOptions": "wasr.evaluation.options",
    "Modd2Options": "wasr.evaluation.options",
    "ModelCard": "wasr.models",
    "ModsOptions": "wasr.evaluation.options",
    "Preprocess": "wasr.models",
    "build_model": "wasr.models",
    "evaluate": "wasr.evaluation.protocol",
    "export_onnx": "wasr.inference.export",
    "get_config": "wasr.models",
    "list_models": "wasr.models",
    "load_weights": "wasr.models",
    "predict_many": "wasr.inference.many",
    "register_model": "wasr.models",
    "save_weights": "wasr.models",
}

__all__ = [*_EXPORTS, "__version__"]


def __getattr__(name):
    if name in _EXPORTS:
        value = getattr(import_module(_EXPORTS[name]), name)
        globals()[name] = value
        return value
    raise AttributeError(f"module 'wasr' has no attribute {name!r}")


def __dir__():
    return sorted(__all__)
