"""int8: post-training static quantization of a converted network (NNCF for OpenVINO), its
calibration frames, and the quantized model's files.

:func:`quantize_network` quantizes the weights (per output channel) and activations of every
convolution to int8 from activation statistics on calibration frames (NNCF's mixed preset:
asymmetric activations), except what :func:`kept_float` keeps in float32 (the first
convolution and the classifier head); given a minimum agreement it also puts back to float32
the layers that cost most agreement until the int8 network agrees that much with float32 on
the calibration frames.  The calibration frames are a user's folder
(:func:`calibration_frames`), or generated scenes of seeds apart from those on which
``backend="auto"`` scores agreement.

A quantized model is written as OpenVINO IR (``X.xml`` with its weights ``X.bin``, which
OpenVINO reads from Python, C++ and its model server; the ``.xml`` carries the model card's facts in
its ``rt_info``, :mod:`wasr.models.described`) and a record ``X.json``: the model, the
working size, the weights' digest, the calibration frames (names and SHA-256), the minimum
agreement asked for, the convolutions left float32, the agreement with float32 and the latency
measured when it was made, and the digests of the IR files.
:func:`read_quantized` refuses a file made for another model, size or weights, and IR files
that are not the ones the record names.

What ``openvino-int8`` runs is a network's :class:`Int8` (:func:`int8_settings`): a quantized
model's file, or the frames to quantize on when the backend is first built (:func:`int8_backend`,
its row in :data:`.registry.SPECS`); :func:`save_quantized` writes what was quantized, and
:func:`quantize_model` is ``wasr quantize``.
"""

from __future__ import annotations

import hashlib
import itertools
import json
import os
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from ..data.frames import IMAGE_SUFFIXES, walk_images
from ..data.synthetic import generate_scenes
from ..errors import InputError, MissingPackage
from ..files import sha256, write_bytes_atomic
from ..imageio import read_image, read_mask
from ..models.described import facts, set_openvino_facts, training_size
from ..models.registry import get_config
from . import auto, registry
from .backends import Network, OpenVINOBackend, feeds

FORMAT = "wasr-int8-openvino/1"
CALIBRATION_SEED = 7  # generated calibration scenes (others than the agreement is measured on)
CALIBRATION_FRAMES = 16


@dataclass
class CalibrationFrame:
    """One frame the activation statistics are gathered on."""

    name: str
    sha256: str  # of the image file, or of a generated frame's pixels
    image: np.ndarray  # RGB uint8
    horizon: np.ndarray | None  # the horizon mask (models with IMU input)
    horizon_sha256: str | None = None

    def record(self) -> dict:
        entry = {"name": self.name, "sha256": self.sha256}
        return {**entry, "horizon_sha256": self.horizon_sha256} if self.horizon_sha256 else entry


def generated_calibration(size: tuple[int, int], count: int = CALIBRATION_FRAMES,
                          imu: bool = True) -> list[CalibrationFrame]:
    """``count`` generated scenes at ``size`` (seed :data:`CALIBRATION_SEED`)."""
    return [CalibrationFrame(f"generated/{CALIBRATION_SEED}/{f.name}", hashlib.sha256(f.image.tobytes()).hexdigest(),
                             f.image, f.horizon if imu else None) for f in generate_scenes(CALIBRATION_SEED, count, size)]


def calibration_frames(folder, imu_dir=None, count: int = CALIBRATION_FRAMES, imu: bool = True) -> list[CalibrationFrame]:
    """The first ``count`` images of ``folder`` (sorted, recursive) and, for models with IMU input
    (``imu``), their horizon masks from ``imu_dir`` (the frame's path in ``folder`` with ``.png``, each its
    frame's size)."""
    folder = Path(folder)
    if not folder.is_dir():
        raise InputError(f"{folder}: no such folder of calibration frames")
    if imu and imu_dir is None:
        raise InputError(f"{folder}: a model with IMU input is calibrated on frames with their horizon masks: "
                         "give --imu-dir (masks named as the frames)")
    files = walk_images(folder)
    if not files:
        raise InputError(f"{folder}: no images ({', '.join(IMAGE_SUFFIXES)}) to calibrate on")
    frames = []
    for path in files[:count]:
        image, horizon, digest = read_image(path), None, None
        if imu:
            mask_path = Path(imu_dir) / path.relative_to(folder).with_suffix(".png")  # as `wasr predict --imu-dir`
            if not mask_path.is_file():
                raise InputError(f"{mask_path}: no horizon mask for the calibration frame {path}")
            horizon, digest = read_mask(mask_path), sha256(mask_path)
            if horizon.shape != image.shape[:2]:
                raise InputError(f"{mask_path}: the horizon mask is {horizon.shape[1]}x{horizon.shape[0]} but its "
                                 f"frame is {image.shape[1]}x{image.shape[0]}")
        frames.append(CalibrationFrame(path.relative_to(folder).as_posix(), sha256(path), image, horizon, digest))
    return frames


def kept_float(model) -> list[str]:
    """The operations of a converted network that stay float32 in every int8 model: the first
    convolution (it reads the normalised colours) and the classifier head, i.e. the convolutions
    nearest the output and what lies between them and it (WaSR: the ASPP classifier's four
    convolutions and the sums that make the logits).  Measured on 30-step fitted R18-IMU weights
    at 512x384 (``benchmarks/README.md``, int8): the head's float32 lifts the argmax agreement from
    94.7% to 97.6% at no cost in time, as its outputs are the logits whose argmax is taken."""
    first = next(op for op in model.get_ordered_ops() if op.get_type_name() == "Convolution")
    names, stack = [first.get_friendly_name()], [r.input_value(0).get_node() for r in model.get_results()]
    while stack:
        op = stack.pop()
        if op.get_type_name() in ("Constant", "Parameter") or op.get_friendly_name() in names:
            continue
        names.append(op.get_friendly_name())
        if op.get_type_name() != "Convolution":
            stack.extend(value.get_node() for value in op.input_values())
    return names


def float_convolutions(quantized) -> list[str]:
    """The convolutions of an int8 model whose weights are float32 (not int8, dequantized)."""
    return [op.get_friendly_name() for op in quantized.get_ordered_ops()
            if op.get_type_name() == "Convolution" and op.input_value(1).get_node().get_type_name() == "Constant"]


def calibration_dataset(inputs: list, progress=None):
    """``inputs`` as NNCF's dataset; ``progress(done, len(inputs))`` as each is read (a pass over them
    again counts from 1)."""
    import nncf

    if progress is None:
        return nncf.Dataset(inputs)
    read = itertools.count()

    def reported(item):
        progress(next(read) % len(inputs) + 1, len(inputs))
        return item

    return nncf.Dataset(inputs, reported)


def quantize_network(model, inputs: list[list[np.ndarray]], min_agreement: float | None = None, progress=None):
    """The converted network ``model`` with int8 convolutions, calibrated on ``inputs`` (each the
    network's input arrays); :func:`kept_float` stays float32.  ``min_agreement``: then the layers
    that cost most agreement are also put back to float32, one group at a time (NNCF's accuracy
    control, ranked on 8 of the inputs), until the argmax of the int8 network agrees with that of
    the float32 one on ``inputs`` at least this much; minutes to hours (``benchmarks/README.md``).
    ``progress(done, total)`` as NNCF reads the calibration inputs (:func:`calibration_dataset`)."""
    import nncf

    settings = {"subset_size": len(inputs), "preset": nncf.QuantizationPreset.MIXED,
                "ignored_scope": nncf.IgnoredScope(names=kept_float(model), validate=False)}
    if min_agreement is None:
        return nncf.quantize(model, calibration_dataset(inputs, progress), **settings)
    from nncf.quantization.advanced_parameters import AdvancedAccuracyRestorerParameters

    reference = _compiled(model)
    items = [(feeds, reference(feeds)[0].argmax(1)) for feeds in inputs]

    def agreement(compiled, data) -> tuple[float, list[float]]:
        per_frame = [float((compiled(feeds)[0].argmax(1) == labels).mean()) for feeds, labels in data]
        return float(np.mean(per_frame)), per_frame

    quantized = nncf.quantize_with_accuracy_control(
        model, calibration_dataset(inputs, progress), nncf.Dataset(items, lambda item: item[0]), agreement,
        max_drop=1.0 - min_agreement, drop_type=nncf.DropType.ABSOLUTE, **settings,
        advanced_accuracy_restorer_parameters=AdvancedAccuracyRestorerParameters(
            ranking_subset_size=min(8, len(inputs))))
    reached = agreement(_compiled(quantized), items)[0]
    if reached < min_agreement:  # NNCF gives up with a warning and returns what it has
        raise InputError(f"int8 agrees only {reached:.2%} with float32 on the calibration frames after putting "
                         f"layers back to float32, below the {min_agreement:.2%} asked; ask less, or run float32")
    return quantized


def _compiled(model):
    import openvino as ov

    return ov.Core().compile_model(model, "CPU", {"INFERENCE_PRECISION_HINT": "f32"})


def versions() -> dict[str, str]:
    """The versions of the packages that made a quantized model."""
    import nncf
    import openvino

    from .. import __version__

    return {"wasr": __version__, "openvino": openvino.__version__, "nncf": nncf.__version__}


def quantized_paths(out, model: str) -> tuple[Path, Path, Path]:
    """(``X.xml``, ``X.bin``, ``X.json``) for ``out``: an ``.xml`` file, or an existing folder
    (``<model>-int8.xml`` in it); any other name is refused."""
    out = Path(out)
    if out.is_dir():
        out = out / f"{model}-int8.xml"
    elif out.suffix.lower() != ".xml":
        raise InputError(f"{out}: give a .xml file to write (OpenVINO IR, with its .bin and .json beside it), or an "
                         f"existing folder to write {model}-int8.xml into")
    return out, out.with_suffix(".bin"), out.with_suffix(".json")


def write_quantized(model, out, record: dict) -> tuple[Path, dict]:
    """Write ``model`` as OpenVINO IR to ``out`` (:func:`quantized_paths`) and ``record`` (with the
    IR files' digests) beside it, each file atomically; returns the ``.xml`` path and the record."""
    import openvino as ov

    xml, binary, meta = quantized_paths(out, record["model"])
    temporary = xml.with_name(f".{xml.stem}.tmp-{os.getpid()}.xml")
    try:
        xml.parent.mkdir(parents=True, exist_ok=True)
        ov.save_model(model, str(temporary), compress_to_fp16=False)
    except (OSError, RuntimeError) as e:
        temporary.unlink(missing_ok=True)
        temporary.with_suffix(".bin").unlink(missing_ok=True)
        raise InputError(f"{xml}: cannot write the quantized model there ({e})") from None
    record = {**record, "format": FORMAT, "files": {"xml": sha256(temporary), "bin": sha256(temporary.with_suffix(".bin"))}}
    meta.unlink(missing_ok=True)  # no record names a half-replaced pair
    os.replace(temporary.with_suffix(".bin"), binary)
    os.replace(temporary, xml)
    write_bytes_atomic(meta, (json.dumps(record, indent=2) + "\n").encode())
    return xml, record


def read_record(path) -> dict:
    """The record beside a quantized model's ``.xml`` (or of its ``.json``), checked for form."""
    xml, _, meta = quantized_paths(Path(path).with_suffix(".xml"), "")
    if not meta.is_file():
        raise InputError(f"{xml}: no record {meta.name} beside it; write quantized models with `wasr quantize`")
    try:
        record = json.loads(meta.read_text())
    except (UnicodeDecodeError, json.JSONDecodeError) as e:
        raise InputError(f"{meta}: not a quantized model's record ({e})") from None
    if not isinstance(record, dict) or record.get("format") != FORMAT:
        raise InputError(f"{meta}: not a quantized model's record (format {FORMAT!r} expected)")
    for key, (check, form) in _RECORD.items():
        if key not in record or not check(record[key]):
            found = "missing" if key not in record else f"{record[key]!r}"
            raise InputError(f"{meta}: {key} is {found}, expected {form}; write the record again with `wasr quantize`")
    return record


def _text(value) -> bool:
    return isinstance(value, str) and bool(value)


#: The keys a quantized model's record must have, and their form (what the runner reads).
_RECORD = {
    "model": (_text, "a model name"),
    "size": (lambda v: isinstance(v, list) and len(v) == 2 and all(type(n) is int and n > 0 for n in v),
             "[width, height], two positive whole numbers"),
    "weights": (lambda v: v is None or _text(v), "the weights' SHA-256, or null (random weights)"),
    "files": (lambda v: isinstance(v, dict) and all(_text(v.get(k)) for k in ("xml", "bin")),
              "{xml: SHA-256, bin: SHA-256}"),
}


def check_record(path, model: str, size: tuple[int, int], weights: str | None) -> dict:
    """The record of the quantized model at ``path``, refused unless it was made for ``model`` at
    ``size`` from the weights of digest ``weights`` (None: random weights)."""
    record = read_record(path)
    made = f"{Path(path).with_suffix('.xml')} was quantized for {record.get('model')} at " \
           f"{'x'.join(map(str, record.get('size', [])))}"
    if record.get("model") != model or list(record.get("size", [])) != list(size):
        raise InputError(f"{made}, not for {model} at {size[0]}x{size[1]}; quantize it for this model and size")
    if record.get("weights") != weights:
        raise InputError(f"{made} from other weights (SHA-256 {record.get('weights')}, these are {weights}); "
                         "quantize these weights")
    return record


def read_quantized(path, record: dict):
    """The OpenVINO model of a quantized model's files, refused unless they are the ones ``record`` names."""
    import openvino as ov

    xml, binary, _ = quantized_paths(Path(path).with_suffix(".xml"), "")
    for file, key in ((xml, "xml"), (binary, "bin")):
        if not file.is_file() or sha256(file) != record["files"][key]:
            raise InputError(f"{file}: {'missing' if not file.is_file() else 'not the file its record names'} "
                             f"(SHA-256 in {xml.with_suffix('.json').name}); write it again with `wasr quantize`")
    return ov.Core().read_model(str(xml), str(binary))


@dataclass
class Int8:
    """What ``openvino-int8`` runs for a network: the quantized model at ``path`` (its checked ``record``),
    or one quantized on ``calibration`` (None: generated scenes) to ``min_agreement`` when first needed
    (``progress(done, total)`` over the calibration frames); ``model``: the int8 OpenVINO model, once read
    or made."""

    path: Path | None = None
    record: dict | None = None
    calibration: list[CalibrationFrame] | None = None
    min_agreement: float | None = None
    model: object = None
    progress: object = None

    def frames(self, network: Network) -> list[CalibrationFrame]:
        """The calibration frames (generated scenes at the working size unless given)."""
        if self.calibration is None:
            self.calibration = generated_calibration(network.size, imu=network.config.imu)
        return self.calibration

    def source(self, network: Network) -> str:
        """What the int8 network is made from, for ``auto``'s cache key: the quantized file's digest, or
        the calibration frames' digests and the minimum agreement."""
        if self.record:
            return self.record["files"]["bin"]
        records = [f.record() for f in self.frames(network)]
        return hashlib.sha256(repr((records, self.min_agreement)).encode()).hexdigest()

    def made(self, network: Network):
        """The int8 model: read from its file, or quantized now (:func:`quantize_network`)."""
        if self.model is None:
            p = network.preprocess
            self.model = (read_quantized(self.path, self.record) if self.path else quantize_network(
                network.openvino(), [feeds(p.arrays([f.image]), p.masks(None if f.horizon is None else [f.horizon]))
                                     for f in self.frames(network)], self.min_agreement, self.progress))
        return self.model


def int8_settings(network: Network, backend: str, quantized=None, calibration=None,
                  min_agreement: float | None = None) -> Int8 | None:
    """The :class:`Int8` of ``network`` for ``backend`` (None where no int8 is asked for), refused before anything
    is converted: a quantized file (reading it needs OpenVINO alone) made for another model, size or weights,
    settings for another backend, or a file with frames to quantize on."""
    if (quantized or calibration) and backend not in ("auto", "openvino-int8"):
        raise InputError(f"a quantized model or calibration frames are for the backend openvino-int8 (or auto), "
                         f"not {backend!r}")
    if quantized and calibration:
        raise InputError("give a quantized model or calibration frames to quantize with, not both")
    if min_agreement is not None and (quantized or not 0 < min_agreement <= 1):
        raise InputError(f"min_agreement {min_agreement} is for quantizing (not with a quantized model), "
                         "a share in (0, 1]")
    if quantized:
        if reason := registry.spec("openvino").missing():
            raise MissingPackage(reason)
        record = check_record(quantized, network.config.name, network.size, network.weights_digest)
        return Int8(Path(quantized), record)
    if calibration or backend == "openvino-int8":
        return Int8(calibration=calibration, min_agreement=min_agreement)
    return None


def int8_backend(network: Network, spec):
    """The ``openvino-int8`` runner (its row in :data:`.registry.SPECS`): the network's int8 model compiled."""
    return OpenVINOBackend(network.int8.made(network), "f32")


def save_quantized(network: Network, out, repeats: int = 3) -> tuple[Path, dict]:
    """Write the int8 model quantized for ``network`` (``out``: a ``.xml`` file or an existing folder) with its
    record: calibration frames, agreement with float32 and the latency of it and of float32 OpenVINO and
    PyTorch on this machine (median of ``repeats``, interleaved); returns the ``.xml`` path and the record."""
    int8 = network.int8
    if int8 is None or int8.path:
        raise InputError("save_quantized writes the model quantized for a network: make it with "
                         "backend='openvino-int8' and no quantized file")
    quantized_paths(out, network.config.name)  # a bad name is refused before the (slow) timing
    runners = {b: network.runner(b) for b in ("openvino-int8", "openvino", "torch")}
    latency = auto.latencies(runners, *auto.generated_probes(network.preprocess, 1)[0], repeats)
    record = {"model": network.config.name, "size": list(network.size), "weights": network.weights_digest,
              "calibration": [f.record() for f in int8.calibration], "min_agreement": int8.min_agreement,
              "float_convolutions": float_convolutions(int8.model),
              "agreement": auto.measure_agreement(network, "openvino-int8"), "agreement_frames": auto.AGREEMENT_FRAMES,
              "latency_s": latency, "versions": versions()}
    set_openvino_facts(int8.model, facts(network.config, network.weights_digest, network.size,
                                         training_size(network.weights) if network.weights else None))
    return write_quantized(int8.model, out, record)


@dataclass
class QuantizeReport:
    """What ``wasr quantize`` wrote: the ``.xml`` and its record, and what it says about them."""

    xml: Path
    record: dict
    model: str
    size: tuple[int, int]
    frames: int  # calibration frames
    min_agreement: float | None = None

    def summary(self) -> str:
        return (f"wrote {self.xml} (+ .bin, .json): {self.model} at {self.size[0]}x{self.size[1]}, calibrated on "
                f"{self.frames} frames; argmax agreement with float32 {self.record['agreement']:.2%} (on "
                f"{auto.AGREEMENT_FRAMES} generated scenes); "
                + ", ".join(f"{b} {s * 1000:.0f} ms" for b, s in self.record["latency_s"].items()))

    def warnings(self) -> list[str]:
        agreement, asked = self.record["agreement"], self.min_agreement
        found = []
        if asked is not None and agreement < asked:
            found.append(f"the {asked:.2%} asked was reached on the calibration frames only; on the generated "
                         f"scenes int8 agrees {agreement:.2%} (calibrate on more frames like yours)")
        if agreement < auto.AGREEMENT_NEEDED:
            found.append(f"agreement below {auto.AGREEMENT_NEEDED:.1%}: backend auto would not choose it")
        return found


def quantize_model(model: str, out, weights=None, size: tuple[int, int] | None = None, frames=None, imu_dir=None,
                   count: int = CALIBRATION_FRAMES, min_agreement: float | None = None,
                   overwrite: bool = False, progress=None) -> QuantizeReport:
    """``wasr quantize``: quantize ``model`` (with ``weights``; None: random) at ``size`` (None: the card's),
    calibrated on the first ``count`` images of ``frames`` (their horizon masks in ``imu_dir``; None:
    generated scenes), and write it to ``out`` (:func:`save_quantized`); a model already there is kept
    unless ``overwrite``; ``progress(done, total)`` over the calibration frames."""
    config = get_config(model)
    xml = quantized_paths(out, config.name)[0]  # a bad name is refused before the (slow) work
    if not overwrite and (there := [p.name for p in quantized_paths(xml, config.name) if p.exists()]):
        raise InputError(f"{xml}: a quantized model is already there ({', '.join(there)}); give --overwrite to "
                         "replace it, or another --out")
    if frames is None and imu_dir is not None:
        raise InputError("--imu-dir gives the horizon masks of --frames: give --frames too")
    network = Network(config, size, "cpu", weights)
    calibration = (calibration_frames(frames, imu_dir, count, config.imu) if frames is not None
                   else generated_calibration(network.size, count, config.imu))
    registry.check("openvino-int8", "cpu", config)
    network.int8 = int8_settings(network, "openvino-int8", calibration=calibration, min_agreement=min_agreement)
    network.int8.progress = progress
    xml, record = save_quantized(network, xml)
    return QuantizeReport(xml, record, config.name, network.size, len(calibration), min_agreement)
