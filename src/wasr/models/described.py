"""The model card's facts carried by the files made from a model, so that a user of the file alone knows
what goes in and what comes out: ONNX exports (``metadata_props``, which ONNX Runtime reads as
``InferenceSession(...).get_modelmeta().custom_metadata_map``), OpenVINO IR (``rt_info`` under ``wasr``)
and the training size recorded in trained weights.

Every value is a string (ONNX's metadata is text); lists are JSON.  ``wasr inspect FILE`` prints them.
"""

from __future__ import annotations

import json
import os
import xml.etree.ElementTree as ElementTree
from pathlib import Path

from ..errors import InputError
from .card import ModelCard

#: The key of the training size in a ``.safetensors`` file's metadata, a JSON [width, height].
TRAINING_SIZE = "training_size"


def facts(card: ModelCard, weights_sha256: str | None, size: tuple[int, int] | None,
          training_size: tuple[int, int] | None = None) -> dict[str, str]:
    """What a file made from ``card``'s network with weights of digest ``weights_sha256`` (None: random) at
    ``size`` (W, H; None: any multiple of the size rule) says about itself."""
    from .. import __version__

    inputs = [{"name": "image", "shape": "B x 3 x H x W", "what": "RGB in [0, 1], minus mean, over std"}]
    if card.imu:
        inputs.append({"name": "imu_mask", "shape": "B x H x W", "what": "1 below the horizon, 0 above (float32)"})
    if card.stateful:
        inputs += [{"name": "memory", "shape": "B x T x C x h x w", "what": "the previous run's next_memory"},
                   {"name": "start", "shape": "B", "what": "True where a sequence starts (bool)"}]
    rule = f"height and width multiples of {card.size_multiple}" + (f" ({card.size_reason})" if card.size_reason
                                                                    else "")
    found = {"wasr_model": card.name, "wasr_version": __version__,
             "classes": json.dumps(list(card.class_names)), "colours": json.dumps([list(c.colour) for c in card.classes]),
             "counts_as": json.dumps([c.counts_as for c in card.classes]),
             "mean": json.dumps(list(card.mean)), "std": json.dumps(list(card.std)),
             "size": "x".join(map(str, size)) if size else "dynamic", "card_size": "x".join(map(str, card.size)),
             "size_rule": rule, "output_stride": str(card.output_stride), "inputs": json.dumps(inputs),
             "outputs": json.dumps(["logits", "next_memory"] if card.stateful else ["logits"]),
             "weights_sha256": weights_sha256 or "random"}
    if training_size:
        found["training_size"] = "x".join(map(str, training_size))
    return found


def write_onnx_facts(path: Path, found: dict[str, str]) -> None:
    """Put ``found`` into the ONNX file at ``path`` (rewritten in place: the caller's temporary)."""
    import onnx

    model = onnx.load(str(path))
    del model.metadata_props[:]
    for key, value in found.items():
        model.metadata_props.add(key=key, value=value)
    onnx.save(model, str(path))


def set_openvino_facts(model, found: dict[str, str]) -> None:
    """Put ``found`` into an OpenVINO model's ``rt_info`` (under ``wasr``), saved with it in the ``.xml``."""
    for key, value in found.items():
        model.set_rt_info(value, ["wasr", key])


def read_facts(path) -> dict[str, str]:
    """The facts of an ``.onnx`` or OpenVINO ``.xml`` file (empty: it carries none), without ONNX Runtime
    or OpenVINO; other files, and files that are not what their name says, are refused."""
    path = Path(path)
    if not path.is_file():
        raise InputError(f"{path}: no such file")
    try:
        if path.suffix.lower() == ".onnx":
            import onnx

            model = onnx.load(str(path), load_external_data=False)
            return {p.key: p.value for p in model.metadata_props}
        if path.suffix.lower() == ".xml":
            node = ElementTree.parse(path).getroot().find("rt_info/wasr")
            return {} if node is None else {child.tag: child.get("value", "") for child in node}
    except (ElementTree.ParseError, OSError, ValueError) as e:
        raise InputError(f"{path}: not a readable {path.suffix.lstrip('.').upper()} model ({e})") from None
    except Exception as e:  # noqa: BLE001 -- onnx's DecodeError
        raise InputError(f"{path}: not a readable ONNX model ({type(e).__name__})") from None
    raise InputError(f"{path}: give a .onnx, OpenVINO .xml, .pth, .ckpt or .safetensors file")


def describe_file(path) -> list[str]:
    """``wasr inspect`` of an ``.onnx`` or ``.xml`` file: its facts, one a line."""
    found = read_facts(path)
    if not found:
        raise InputError(f"{path}: carries no wasr metadata (not written by `wasr export` or `wasr quantize` of "
                         "this version); its model card is not known")
    width = max(map(len, found))
    return [f"{path}: {found.get('wasr_model', '?')}", *(f"  {k:<{width}}  {v}" for k, v in found.items())]


def training_size(weights: str | os.PathLike) -> tuple[int, int] | None:
    """The size (W, H) a ``.safetensors`` file of :func:`wasr.save_weights` records it was trained at, read
    from its header without PyTorch; None for other files and files that record none."""
    from safetensors import safe_open

    try:
        with safe_open(str(weights), framework="numpy") as f:
            said = (f.metadata() or {}).get(TRAINING_SIZE)
        width, height = json.loads(said)
        return int(width), int(height)
    except Exception:  # noqa: BLE001 -- not a safetensors file, or none recorded
        return None
