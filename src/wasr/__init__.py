"""wasr: WaSR maritime obstacle detection for unmanned surface vehicles."""

from .models import (CheckpointError, ModelConfig, build_model, get_config, list_models,
                     load_weights, save_weights)

__version__ = "0.1.0"

__all__ = ["CheckpointError", "ModelConfig", "build_model", "get_config", "list_models",
           "load_weights", "save_weights", "__version__"]
