"""Which registered model a command runs, from its ``--weights``, ``--model`` and ``--random-weights``
(PyTorch imported only when the weights' own header does not name the model)."""

from __future__ import annotations

from ..errors import InputError
from .registry import recorded_architecture


def model_to_run(weights, model: str | None, random_weights: bool) -> str:
    """``model``, or the one the weights hold; random weights only when asked."""
    if weights is None and not random_weights:
        raise InputError("give --weights (a checkpoint); random weights are never what a prediction needs "
                         "(--random-weights --model NAME runs them anyway, to try the pipeline)")
    if weights is not None and random_weights:
        raise InputError("give --weights or --random-weights, not both")
    if random_weights and model is None:
        raise InputError("--random-weights needs --model NAME")
    found = model or recorded_architecture(weights)  # a safetensors header is read without PyTorch
    if found:
        return found
    from .building import model_of

    return model_of(weights)
