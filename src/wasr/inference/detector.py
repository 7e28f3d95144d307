"""``Detector``: any image in; the full-size label map, probabilities, water edge and obstacles out.

Frames of any size become the network's input by the card's :class:`~wasr.models.Preprocess`
(resized to the working size, normalised), the logits are upsampled bilinearly back to the
frame (:func:`upsample`: half-pixel centres, PyTorch's ``align_corners=False``) and the label
map, counted as obstacle, water and sky by the card, is post-processed (:mod:`wasr.postprocess`); with the camera's roll, pitch,
calibration and height above the water its obstacles and water edge get metres
(:class:`~wasr.geometry.ranging.WaterPlane`), for any model.  The network runs on one of the
backends of :mod:`.backends`.  ``auto`` times every backend available here on the
working size and takes the fastest one whose argmax agrees with float32 PyTorch on at
least 99.5% of the pixels of generated scenes (float32 PyTorch itself always qualifies);
what it measured is ``Detector.trials`` and is logged.  The choice is measured once per
machine and model: it is kept in the user's cache folder (:mod:`.backend_cache`) with the
ONNX and OpenVINO conversions of a weights file, and reused while its key holds
(``Detector.cached_choice``); a named backend never reads or writes the choice.

Everything around the network is NumPy and OpenCV, and the network is built (PyTorch
imported) only when it is run by PyTorch or converted: a start on ONNX Runtime or OpenVINO
(named, or ``auto``'s cached choice) whose conversion of the weights is in the cache, on the
CPU, loads no PyTorch.  ``device="auto"`` asks PyTorch for a GPU only when a GPU driver is
loaded (:func:`.backends.gpu_possible`) and the backend can use one.

A temporal model (WaSR-T, a card with ``context``) keeps the memory of the frames it saw:
``detect(frame, sequence=KEY)`` continues the sequence of the previous call when KEY is
the same (also None), and starts a new one (the memory filled from this frame) when KEY
changes; ``reset()`` starts a new one too.  It runs on the backends that run temporal
models (:data:`.backends.TEMPORAL`; ``auto`` picks among those).

``openvino-int8`` quantizes the network when it is first needed, calibrated on generated
scenes (or on the ``calibration`` frames given), or reads a model ``wasr quantize`` wrote
(``quantized``): made for this model, working size and weights, or refused.  ``auto`` tries
it only with ``quantized`` or ``calibration``, so that a start-up does not pay for quantizing.
"""

from __future__ import annotations

import hashlib
import logging
import statistics
import time
from dataclasses import asdict, dataclass
from pathlib import Path

import numpy as np

from ..data.synthetic import generate_scenes, generate_sequence
from ..errors import InputError, MissingPackage
from ..files import sha256
from ..geometry import Calibration, horizon_mask
from ..geometry.ranging import WaterPlane
from ..imageio import read_image
from ..models.preprocess import Preprocess
from ..models.registry import get_config, weights_file
from ..postprocess import Scene, postprocess
from . import backend_cache
from . import backends as runtimes, quantize

AGREEMENT_NEEDED = 0.995
AGREEMENT_FRAMES = 2  # generated scenes the agreement is measured on
log = logging.getLogger(__name__)


@dataclass
class Detection:
    """One frame's result, at the frame's own size."""

    labels: np.ndarray  # uint8 (H, W): the card's class ids (WaSR: 0 obstacle, 1 water, 2 sky)
    scene: Scene  # water region, water edge, obstacles (the classes as the card counts them)
    probabilities: np.ndarray | None = None  # float32 (classes, H, W) when asked for
    imu: np.ndarray | None = None  # the horizon mask used, (H, W)


@dataclass
class BackendTrial:
    """What ``backend="auto"`` measured for one backend at the working size."""

    backend: str
    median_s: float  # one frame, median of the timed runs after a warm-up
    agreement: float | None  # argmax agreement with float32; None: not checked (a faster one passed)

    def __str__(self) -> str:
        checked = f", agreement {self.agreement:.2%}" if self.agreement is not None else ""
        return f"{self.backend} {self.median_s * 1000:.0f} ms{checked}"


def as_rgb(image, channels: str = "rgb") -> np.ndarray:
    """A path or an array (H x W grey, H x W x 3 RGB/BGR, H x W x 4 with alpha) as RGB uint8."""
    if isinstance(image, (str, Path)):
        return read_image(image)
    array = np.asarray(image)
    if array.dtype != np.uint8:
        if np.issubdtype(array.dtype, np.floating) and array.size and array.max() <= 1.0:
            array = (array * 255).round()
        array = np.clip(array, 0, 255).astype(np.uint8)
    if array.ndim == 2:
        return np.repeat(array[..., None], 3, axis=2)
    if array.ndim != 3 or array.shape[2] not in (3, 4):
        raise ValueError(f"an image must be H x W, H x W x 3 or H x W x 4, got shape {array.shape}")
    array = array[..., :3]
    if channels == "bgr":
        array = array[..., ::-1]
    elif channels != "rgb":
        raise ValueError(f"channels must be 'rgb' or 'bgr', got {channels!r}")
    return np.ascontiguousarray(array)


def upsample(logits: np.ndarray, size: tuple[int, int]) -> np.ndarray:
    """B x C x h x w logits resized to ``size`` (W, H), bilinear with half-pixel centres: PyTorch's
    ``F.interpolate(mode="bilinear", align_corners=False)`` (OpenCV's ``INTER_LINEAR``)."""
    import cv2

    width, height = size
    out = np.empty(logits.shape[:2] + (height, width), np.float32)
    for i, maps in enumerate(logits):
        resized = cv2.resize(np.ascontiguousarray(maps.transpose(1, 2, 0)), size, interpolation=cv2.INTER_LINEAR)
        out[i] = resized.reshape(height, width, -1).transpose(2, 0, 1)
    return out


def softmax(logits: np.ndarray, axis: int = 1) -> np.ndarray:
    """The class probabilities of logits along ``axis`` (float32)."""
    e = np.exp(logits - logits.max(axis, keepdims=True))
    return e / e.sum(axis, keepdims=True)


def _device(device: str, backend: str) -> str:
    """The device ``device`` names; ``"auto"``: a CUDA GPU when PyTorch sees one and the backend runs there."""
    if device == "auto":
        if (backend != "auto" and backend not in runtimes.GPU_BACKENDS) or not runtimes.gpu_possible():
            return "cpu"
        import torch

        return "cuda" if torch.cuda.is_available() else "cpu"
    if device.startswith("cuda"):
        import torch

        if not torch.cuda.is_available():
            raise InputError(f"device {device!r}: PyTorch sees no CUDA GPU here; use cpu (or auto)")
    return device


def _camera(calibration, frame_size) -> Calibration:
    """A calibration (or a bare K) for frames of ``frame_size`` (W, H)."""
    camera = calibration if isinstance(calibration, Calibration) else Calibration(np.asarray(calibration))
    return camera.for_size(frame_size) if camera.size else camera


class Detector:
    """A registered model (WaSR or a baseline) ready to run on frames of any size.

    ``size`` (width, height) is the working size; None: the card's.  ``weights``: a file, or
    ``"published"`` for the weights the card names; None: random weights, the same seeded draw every
    time.  ``quantized``: the ``.xml`` of a quantized model (:mod:`.quantize`) that ``openvino-int8``
    runs; ``calibration``: the frames (:class:`~.quantize.CalibrationFrame`) it is otherwise
    calibrated on (None: generated scenes); ``min_agreement``: the layers that cost most
    agreement stay float32 until the int8 network agrees this much with float32 on those frames
    (:func:`~.quantize.quantize_network`).
    """

    def __init__(self, model: str = "wasr_resnet18_imu", weights=None, backend: str = "auto", device: str = "auto",
                 size: tuple[int, int] | None = None, quantized=None, calibration=None,
                 min_agreement: float | None = None):
        self.device = _device(device, backend)
        self.config = get_config(model)
        self.preprocess = Preprocess(self.config, size)  # a size that cannot work is refused first
        self.size = self.preprocess.size
        self._given_weights, self._net = weights, None
        self.weights = Path(weights_file(model, weights)) if weights is not None else None
        self._weights_digest = None
        if self.weights is not None and not self.weights.is_file():
            self.net  # noqa: B018 -- refused as build_model refuses it (a folder, a missing file)
        temporal = self.config.context > 0
        self.quantized, self.calibration, self._int8_record = quantized and Path(quantized), calibration, None
        if (quantized or calibration) and backend not in ("auto", "openvino-int8"):
            raise InputError(f"a quantized model or calibration frames are for the backend openvino-int8 (or auto), "
                             f"not {backend!r}")
        if quantized and calibration:
            raise InputError("give a quantized model or calibration frames to quantize with, not both")
        if min_agreement is not None and (quantized or not 0 < min_agreement <= 1):
            raise InputError(f"min_agreement {min_agreement} is for quantizing (not with a quantized model), "
                             "a share in (0, 1]")
        self.min_agreement = min_agreement
        if quantized:  # refused before anything is converted; reading it needs OpenVINO alone
            if reason := runtimes.missing("openvino"):
                raise MissingPackage(reason)
            self._int8_record = quantize.check_record(quantized, self.config.name, self.size, self.weights_digest)
        if backend != "auto" and not (backend == "openvino-int8" and quantized):
            reason = runtimes.missing(backend)
            if reason:
                raise MissingPackage(reason)
            if backend not in runtimes.available_backends(self.device):
                raise InputError(f"backend {backend!r} runs on the CPU only, not on {self.device}")
            if temporal and backend not in runtimes.TEMPORAL:
                raise InputError(f"backend {backend!r} does not run temporal models such as {model}; "
                                 f"use {', '.join(runtimes.TEMPORAL)} or auto")
        self._runners, self._openvino_model, self._int8_model = {}, None, None
        self._memory, self._sequence = None, None
        self.trials: list[BackendTrial] = []
        self.agreement = None
        self.cached_choice = False  # auto's choice came from the cache
        if backend == "auto":  # int8 when there is a quantized model or frames to quantize with: minutes otherwise;
            # bf16 on the CPU only where it computes bf16 (else emulated, or float32 under the bf16 name)
            bf16 = self.device != "cpu" or runtimes.native_bf16()
            backend = self._choose([b for b in runtimes.available_backends(self.device, temporal)
                                    if (b != "openvino-int8" or quantized or calibration)
                                    and (bf16 or not b.endswith("-bf16"))])
        self.backend = backend
        self._runner(backend)  # built now, so that a failing conversion shows at once

    @property
    def net(self):
        """The network (PyTorch), built with the weights on first use."""
        if self._net is None:
            from ..models.building import build_model

            import torch

            with torch.random.fork_rng(devices=[]):  # random weights are one seeded draw: a rerun gives the same
                torch.manual_seed(0)
                self._net = build_model(self.config.name, weights=self._given_weights).eval().to(self.device)
        return self._net

    @property
    def weights_digest(self) -> str | None:
        """SHA-256 of the weights file (None for random weights), computed once."""
        if self._weights_digest is None and self.weights is not None:
            self._weights_digest = sha256(self.weights)
        return self._weights_digest

    @property
    def precision(self) -> str:
        """The arithmetic of the chosen backend: ``bf16``, ``float32`` or ``int8`` (with the
        quantized model's digest when read from a file); ``openvino-bf16`` on a CPU without bfloat16
        arithmetic computes float32."""
        if self.backend == "openvino-int8":
            return f"int8 {self._int8_record['files']['bin']}" if self._int8_record else "int8"
        if self.backend == "openvino-bf16" and not runtimes.native_bf16():
            return "float32"
        return "bf16" if self.backend.endswith("bf16") else "float32"

    def _runner(self, backend: str):
        if backend not in self._runners:
            if backend in ("torch", "torch-bf16"):
                self._runners[backend] = runtimes.TorchBackend(self.net, bf16=backend == "torch-bf16")
            elif backend == "onnxruntime":
                self._runners[backend] = runtimes.OnnxRuntimeBackend(lambda: self.net, self.size, self._converted(".onnx"),
                                                                     temporal=self.config.context > 0)
            elif backend == "openvino-int8":
                self._int8_model = (quantize.read_quantized(self.quantized, self._int8_record) if self.quantized
                                    else quantize.quantize_network(self._openvino(), self.calibration_inputs(),
                                                                   self.min_agreement))
                self._runners[backend] = runtimes.OpenVINOBackend(self._int8_model, "f32")
            else:
                precision = "bf16" if backend == "openvino-bf16" else "f32"
                self._runners[backend] = runtimes.OpenVINOBackend(self._openvino(), precision)
        return self._runners[backend]

    def _converted(self, suffix: str) -> Path | None:
        """Where this network's conversion for ONNX Runtime (``.onnx``) or OpenVINO (``.xml``) is kept."""
        return backend_cache.converted_file(self.config.name, self.weights_digest, self.size, suffix)

    def _int8_source(self) -> str:
        """What the int8 network is made from, for the cache key: the quantized file's digest, or the
        calibration frames' digests."""
        if self._int8_record:
            return self._int8_record["files"]["bin"]
        frames = self.calibration or quantize.generated_calibration(self.size, imu=self.config.imu)
        return hashlib.sha256(repr(([f.record() for f in frames], self.min_agreement)).encode()).hexdigest()

    def _openvino(self):
        if self._openvino_model is None:
            self._openvino_model = runtimes.openvino_model(lambda: self.net, self.size, self._converted(".xml"))
        return self._openvino_model

    def calibration_inputs(self) -> list[list[np.ndarray]]:
        """The network's input arrays of the calibration frames (generated scenes unless given)."""
        if self.calibration is None:
            self.calibration = quantize.generated_calibration(self.size, imu=self.config.imu)
        return [runtimes.feeds(self.prepare(f.image), self.prepare_imu(f.horizon)) for f in self.calibration]

    def save_quantized(self, out, repeats: int = 3) -> tuple[Path, dict]:
        """Write the int8 model (:mod:`.quantize`: ``out`` is a ``.xml`` file or an existing folder) with its
        record: calibration frames, agreement with float32 and the latency of it and of float32
        OpenVINO and PyTorch on this machine (median of ``repeats``, interleaved); returns the
        ``.xml`` path and the record."""
        if self.backend != "openvino-int8" or self.quantized:
            raise InputError("save_quantized writes the model this Detector quantized: make it with "
                             "backend='openvino-int8' and no quantized file")
        quantize.quantized_paths(out, self.config.name)  # a bad name is refused before the (slow) timing
        latency = self.latencies(("openvino-int8", "openvino", "torch"), repeats)
        record = {"model": self.config.name, "size": list(self.size), "weights": self.weights_digest,
                  "calibration": [f.record() for f in self.calibration], "min_agreement": self.min_agreement,
                  "float_convolutions": quantize.float_convolutions(self._int8_model),
                  "agreement": self.measure_agreement("openvino-int8"), "agreement_frames": AGREEMENT_FRAMES,
                  "latency_s": latency, "versions": quantize.versions()}
        return quantize.write_quantized(self._int8_model, out, record)

    def latencies(self, backends, repeats: int = 3) -> dict[str, float]:
        """Median seconds per frame of each backend on a generated scene, the runs interleaved after a warm-up."""
        x, imu = self.probe_inputs(1)[0]
        times = {b: [] for b in backends}
        for backend in backends:
            self.logits(x, imu, backend)
        for _ in range(repeats):
            for backend in backends:
                start = time.perf_counter()
                self.logits(x, imu, backend)
                times[backend].append(time.perf_counter() - start)
        return {b: statistics.median(t) for b, t in times.items()}

    def _choose(self, candidates, repeats: int = 3) -> str:
        """The fastest of ``candidates`` whose agreement with float32 passes (see the module notes), from the
        cache when it was measured before under the same key."""
        key = backend_cache.choice_key(self.config.name, self.weights_digest, self.size, self.device,
                                       [f"{b} {self._int8_source()}" if b == "openvino-int8" else b
                                        for b in candidates])
        kept = backend_cache.load_choice(key)
        if kept is not None:
            self.trials = [BackendTrial(**t) for t in kept["trials"]]
            self.agreement, self.cached_choice = kept["agreement"], True
            log.info("backend auto chose %s (cached): %s", kept["backend"], "; ".join(map(str, self.trials)))
            return kept["backend"]
        x, imu = self.probe_inputs(1)[0]
        timings = {}
        for backend in candidates:
            run = self._runner(backend)
            run(x, imu)  # warm-up
            times = []
            for _ in range(repeats):
                start = time.perf_counter()
                run(x, imu)
                times.append(time.perf_counter() - start)
            timings[backend] = statistics.median(times)
        chosen = None
        for backend in sorted(candidates, key=timings.get):
            agreement = None
            if chosen is None:
                agreement = 1.0 if backend == "torch" else self.measure_agreement(backend)
                if agreement >= AGREEMENT_NEEDED:
                    chosen, self.agreement = backend, agreement
            self.trials.append(BackendTrial(backend, timings[backend], agreement))
        self._runners = {b: run for b, run in self._runners.items() if b in ("torch", chosen)}  # free the others
        self._openvino_model = None
        log.info("backend auto chose %s: %s", chosen, "; ".join(map(str, self.trials)))
        backend_cache.store_choice(key, chosen, self.agreement, [asdict(t) for t in self.trials])
        return chosen

    # -- inputs ---------------------------------------------------------------------------
    def prepare(self, rgb: np.ndarray) -> np.ndarray:
        """An RGB frame as the network's input (:class:`~wasr.models.Preprocess`): 1 x 3 x H x W float32."""
        return self.preprocess.arrays([rgb])

    def probe_inputs(self, frames: int) -> list[tuple[np.ndarray, np.ndarray | None]]:
        """Inputs of generated scenes at the working size, on which backends are timed and compared."""
        return [(self.prepare(f.image), self.prepare_imu(f.horizon)) for f in generate_scenes(0, frames, self.size)]

    def _imu(self, frame_size, imu_mask, roll, pitch, calibration) -> np.ndarray | None:
        if not self.config.imu:
            return None
        if imu_mask is None:
            if roll is None or pitch is None or calibration is None:
                raise InputError(f"{self.config.name} needs a horizon mask: give imu_mask, or roll, pitch and a "
                                 f"calibration (or use {self.config.pair!r})")
            camera = _camera(calibration, frame_size)
            imu_mask = horizon_mask(roll, pitch, camera.K, frame_size, camera.dist)
        imu_mask = np.asarray(imu_mask)
        if imu_mask.shape != (frame_size[1], frame_size[0]):
            raise InputError(f"the horizon mask is {imu_mask.shape[1]}x{imu_mask.shape[0]} but the frame is "
                             f"{frame_size[0]}x{frame_size[1]}")
        return (imu_mask > 0).astype(np.uint8) if imu_mask.dtype != np.uint8 else np.minimum(imu_mask, 1)

    @staticmethod
    def _water_plane(frame_size, roll, pitch, calibration, camera_height) -> WaterPlane | None:
        if camera_height is None:
            return None
        if roll is None or pitch is None or calibration is None:
            raise InputError("metres need the camera's roll, pitch and calibration besides its height: give "
                             "roll, pitch and calibration with camera_height")
        camera = _camera(calibration, frame_size)
        return WaterPlane(camera.K, camera.dist, roll, pitch, camera_height)

    def prepare_imu(self, mask: np.ndarray | None) -> np.ndarray | None:
        """A horizon mask as the network's input: 1 x H x W uint8, or None (no mask, or no IMU input)."""
        return self.preprocess.masks(None if mask is None else [mask])

    # -- running --------------------------------------------------------------------------
    def logits(self, x: np.ndarray, imu: np.ndarray | None, backend: str | None = None) -> np.ndarray:
        """Raw logits (float32, at the model's output stride) of a normalised batch."""
        return self._runner(backend or self.backend)(x, imu)

    def reset(self) -> None:
        """Forget the frames a temporal model saw: the next frame starts a sequence."""
        self._memory = None

    def _temporal_logits(self, x: np.ndarray, sequence) -> np.ndarray:
        if sequence != self._sequence:
            self.reset()
        self._sequence = sequence
        logits, self._memory = self._runner(self.backend).step(x, self._memory)
        return logits

    def detect(self, image, imu_mask=None, roll=None, pitch=None, calibration=None, channels: str = "rgb",
               probabilities: bool = False, min_area: float = 25.0, camera_height: float | None = None,
               sequence=None) -> Detection:
        """Segment one frame (a path or an array) and find its water edge and obstacles.

        With ``camera_height`` (metres above the water) and ``roll``, ``pitch`` (degrees) and
        ``calibration`` (a :class:`~wasr.geometry.Calibration` or K), the scene is located:
        obstacles get range, bearing and range error, the water edge a range per vertex.
        ``sequence``: for a temporal model, the key of the frame's sequence (see the module notes).
        """
        rgb = as_rgb(image, channels)
        h, w = rgb.shape[:2]
        plane = self._water_plane((w, h), roll, pitch, calibration, camera_height)  # checked before the network runs
        imu = self._imu((w, h), imu_mask, roll, pitch, calibration)
        if self.config.context:
            logits = self._temporal_logits(self.prepare(rgb), sequence)
        else:
            logits = self.logits(self.prepare(rgb), self.prepare_imu(imu))
        full = upsample(logits, (w, h))
        labels = full.argmax(1)[0].astype(np.uint8)
        probs = softmax(full)[0] if probabilities else None
        scene = postprocess(self.config.protocol_labels(labels), min_area=min_area)
        return Detection(labels, scene.locate(plane) if plane else scene, probs, imu)

    def detect_batch(self, images, imu_masks=None, channels: str = "rgb") -> list[Detection]:
        """Several frames of one size in one forward pass (not for temporal models: call detect per frame)."""
        if self.config.context:
            raise InputError(f"{self.config.name} sees the frames of a sequence one after the other: call "
                             "detect(frame, sequence=...) for each frame")
        frames = [as_rgb(i, channels) for i in images]
        if len({f.shape for f in frames}) > 1:
            raise ValueError("detect_batch needs frames of one size; call detect for mixed sizes")
        h, w = frames[0].shape[:2]
        masks = [self._imu((w, h), m, None, None, None) for m in (imu_masks or [None] * len(frames))]
        x, imu = self.preprocess.arrays(frames), self.preprocess.masks(masks)
        labels = upsample(self.logits(x, imu), (w, h)).argmax(1).astype(np.uint8)
        return [Detection(lab, postprocess(self.config.protocol_labels(lab)), None, m) for lab, m in zip(labels, masks)]

    def measure_agreement(self, backend: str, frames: int = AGREEMENT_FRAMES) -> float:
        """Share of pixels whose class ``backend`` gives as float32 does, on generated scenes; for a
        temporal model on a generated sequence of its context and ``frames`` more, each backend fed
        its own memory from frame to frame (the path every frame after a sequence's first takes)."""
        agree = total = 0
        if self.config.context:
            frames_seen = generate_sequence(0, self.config.context + frames, self.size)
            reference_memory = other_memory = None
            for frame in frames_seen:
                x = self.prepare(frame.image)
                reference, reference_memory = self._runner("torch").step(x, reference_memory)
                other, other_memory = self._runner(backend).step(x, other_memory)
                agree += int((reference.argmax(1) == other.argmax(1)).sum())
                total += reference.argmax(1).size
            return agree / total
        for x, imu in self.probe_inputs(frames):
            reference = self.logits(x, imu, "torch").argmax(1)
            other = self.logits(x, imu, backend).argmax(1)
            agree += int((reference == other).sum())
            total += reference.size
        return agree / total
