"""The model family: blocks, encoders, decoders, the registry and checkpoints."""

from .checkpoints import CheckpointError, read_state_dict, save_weights
from .config import ModelConfig
from .registry import build_model, fitting_models, get_config, list_models, load_weights, model_of
from .wasr import WaSR
from . import bisenet, deeplab, pspnet, segnet  # noqa: E402,F401  (registers the baselines)

__all__ = ["CheckpointError", "ModelConfig", "WaSR", "build_model", "fitting_models",
           "get_config", "list_models", "load_weights", "model_of", "read_state_dict", "save_weights"]
