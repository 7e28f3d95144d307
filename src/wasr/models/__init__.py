"""The model family: cards, blocks, encoders, decoders, the registry, preprocessing and checkpoints.

The names below are imported on first use, so that reading a card (:func:`get_config`) or
preprocessing a frame loads no PyTorch; building a model (:func:`build_model`) does.
"""

from importlib import import_module

_EXPORTS = {
    "CheckpointError": "checkpoints", "read_state_dict": "checkpoints", "save_weights": "checkpoints",
    "LabelClass": "card", "ModelCard": "card", "PublishedWeights": "card", "Reported": "card",
    "Preprocess": "preprocess",
    "build_model": "building", "fitting_models": "building", "load_weights": "building", "model_of": "building",
    "CheckpointSummary": "building", "describe_models": "building", "inspect_checkpoint": "building",
    "get_config": "registry", "list_models": "registry", "register_model": "registry", "weights_file": "registry",
    "WaSR": "wasr", "WaSRT": "wasr_t",
}

__all__ = sorted(_EXPORTS)


def __getattr__(name):
    if name in _EXPORTS:
        value = getattr(import_module(f"{__name__}.{_EXPORTS[name]}"), name)
        globals()[name] = value
        return value
    raise AttributeError(f"module {__name__!r} has no attribute {name!r}")


def __dir__():
    return sorted(__all__)
