"""``Detector``: any image in; the full-size label map, probabilities, water edge and obstacles out.

Frames of any size become the network's input by the card's :class:`~wasr.models.Preprocess`
(resized to the working size, normalised, the horizon mask the card's IMU input needs), the
logits are upsampled bilinearly back to the frame (:func:`upsample`: half-pixel centres, PyTorch's
``align_corners=False``) and the label map, counted as obstacle, water and sky by the card, is
post-processed (:mod:`wasr.postprocess`); with the camera's roll, pitch, calibration and height
above the water its obstacles and water edge get metres (:class:`~wasr.geometry.ranging.WaterPlane`),
for any model.

The network runs on one of the backends of :data:`.registry.SPECS` (:class:`.backends.Network`);
``auto`` (:mod:`.auto`) takes the fastest one that agrees with float32 PyTorch on probe frames
(``probes``: generated scenes unless given), measured once per machine and model and kept in the
user's cache folder (``Detector.trials``, ``Detector.agreement``, ``Detector.cached_choice``); a
named backend never reads or writes the choice.  ``openvino-int8`` runs a model ``wasr quantize``
wrote (``quantized``), or one quantized when the backend is built (:mod:`.quantize`); ``auto``
tries it only with ``quantized`` or ``calibration``, so that a start-up does not pay for quantizing.

Everything around the network is NumPy and OpenCV, and the network is built (PyTorch imported)
only when it is run by PyTorch or converted: a start on ONNX Runtime or OpenVINO whose
conversion of the weights is in the cache, on the CPU, loads no PyTorch.  ``device="auto"`` asks
PyTorch for a GPU only when a GPU driver is loaded (:func:`.backends.gpu_possible`) and the
backend can use one.

A stateful model (WaSR-T, ``card.stateful``) keeps the state of the frames it saw:
``detect(frame, sequence=KEY)`` continues the sequence of the previous call when KEY is the same
(also None), and starts a new one when KEY changes; ``reset()`` starts a new one too.
"""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path

import numpy as np

from ..errors import InputError
from ..geometry.ranging import WaterPlane
from ..imageio import read_image
from ..models.preprocess import camera_for
from ..models.registry import get_config
from ..postprocess import MIN_AREA, Scene, postprocess
from . import auto, backends, quantize, registry


@dataclass
class Detection:
    """One frame's result, at the frame's own size."""

    labels: np.ndarray  # uint8 (H, W): the card's class ids (WaSR: 0 obstacle, 1 water, 2 sky)
    scene: Scene  # water region, water edge, obstacles (the classes as the card counts them)
    probabilities: np.ndarray | None = None  # float32 (classes, H, W) when asked for
    imu: np.ndarray | None = None  # the horizon mask used, (H, W)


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


def argmax_labels(logits: np.ndarray) -> np.ndarray:
    """``logits.argmax(1)`` of B x C x H x W logits as uint8 class ids (the first of equal maxima wins, as in
    argmax), a class plane at a time: a tenth of NumPy's argmax's time over the few classes of a frame."""
    best = logits[:, 0]
    labels = np.zeros(best.shape, np.uint8)
    for c in range(1, logits.shape[1]):
        higher = (logits[:, c] > best).view(np.uint8)
        labels += higher * (np.uint8(c) - labels)  # c where higher (every label so far is below c)
        best = np.maximum(best, logits[:, c])
    return labels


def softmax(logits: np.ndarray, axis: int = 1) -> np.ndarray:
    """The class probabilities of logits along ``axis`` (float32)."""
    e = np.exp(logits - logits.max(axis, keepdims=True))
    return e / e.sum(axis, keepdims=True)


def _device(device: str, backend) -> str:
    """The device ``device`` names; ``"auto"``: a CUDA GPU when PyTorch sees one and ``backend`` (a spec; None:
    auto) runs there."""
    if device == "auto":
        if (backend is not None and not backend.runs_on("cuda")) or not backends.gpu_possible():
            return "cpu"
        import torch

        return "cuda" if torch.cuda.is_available() else "cpu"
    if device.startswith("cuda"):
        import torch

        if not torch.cuda.is_available():
            raise InputError(f"device {device!r}: PyTorch sees no CUDA GPU here; use cpu (or auto)")
    return device


class Detector:
    """A registered model (WaSR or a baseline) ready to run on frames of any size.

    ``size`` (width, height) is the working size; None: the card's.  ``weights``: a file, or
    ``"published"`` for the weights the card names; None: random weights, the same seeded draw every
    time.  ``quantized``: the ``.xml`` of a quantized model that ``openvino-int8`` runs;
    ``calibration``: the frames (:class:`~.quantize.CalibrationFrame`) it is otherwise quantized on
    (None: generated scenes), to ``min_agreement`` (:func:`~.quantize.quantize_network`).
    ``probes(preprocess, frames)``: the inputs ``auto`` times and compares the backends on;
    ``notify(text)``: told what ``auto`` measures and for about how long, before it starts.
    """

    def __init__(self, model: str = "wasr_resnet18_imu", weights=None, backend: str = "auto", device: str = "auto",
                 size: tuple[int, int] | None = None, quantized=None, calibration=None,
                 min_agreement: float | None = None, probes=auto.generated_probes, notify=None):
        named = None if backend == "auto" else registry.spec(backend)
        self.device = _device(device, named)
        self.config = get_config(model)
        self.network = backends.Network(self.config, size, self.device, weights)
        self.preprocess, self.size, self.weights = self.network.preprocess, self.network.size, self.network.weights
        if self.weights is not None and not self.weights.is_file():
            self.net  # noqa: B018 -- refused as build_model refuses it (a folder, a missing file)
        self.network.int8 = quantize.int8_settings(self.network, backend, quantized, calibration, min_agreement)
        if named is not None and not (named.precision == "int8" and quantized):
            registry.check(backend, self.device, self.config)
        choice = auto.choose(self.network, probes, notify=notify) if named is None else auto.Choice(backend, None)
        self.backend, self.trials, self.agreement, self.cached_choice = (choice.backend, choice.trials,
                                                                         choice.agreement, choice.cached)
        self._state, self._sequence = None, None
        self.runner()  # built now, so that a failing conversion shows at once

    @property
    def net(self):
        """The network (PyTorch), built with the weights on first use."""
        return self.network.net

    @property
    def weights_digest(self) -> str | None:
        """SHA-256 of the weights file (None for random weights)."""
        return self.network.weights_digest

    @property
    def precision(self) -> str:
        """The arithmetic of the chosen backend: ``bf16``, ``float32`` or ``int8`` (with the quantized model's
        digest when read from a file); ``openvino-bf16`` on a CPU without bfloat16 arithmetic computes float32."""
        spec, int8 = registry.SPECS[self.backend], self.network.int8
        if spec.hinted and not backends.native_bf16():
            return "float32"
        return f"int8 {int8.record['files']['bin']}" if spec.precision == "int8" and int8.record else spec.precision

    def runner(self, backend: str | None = None):
        """The chosen backend's runner (or ``backend``'s): ``(x, imu=None, state=None) -> (logits, state)``."""
        return self.network.runner(backend or self.backend)

    def reset(self) -> None:
        """Forget the frames a stateful model saw: the next frame starts a sequence."""
        self._state = None

    @staticmethod
    def _water_plane(frame_size, roll, pitch, calibration, camera_height) -> WaterPlane | None:
        if camera_height is None:
            return None
        if roll is None or pitch is None or calibration is None:
            raise InputError("metres need the camera's roll, pitch and calibration besides its height: give "
                             "roll, pitch and calibration with camera_height")
        camera = camera_for(calibration, frame_size)
        return WaterPlane(camera.K, camera.dist, roll, pitch, camera_height)

    def detect(self, image, imu_mask=None, roll=None, pitch=None, calibration=None, channels: str = "rgb",
               probabilities: bool = False, min_area: float = MIN_AREA, camera_height: float | None = None,
               sequence=None) -> Detection:
        """Segment one frame (a path or an array) and find its water edge and obstacles.

        With ``camera_height`` (metres above the water) and ``roll``, ``pitch`` (degrees) and
        ``calibration`` (a :class:`~wasr.geometry.Calibration` or K), the scene is located:
        obstacles get range, bearing and range error, the water edge a range per vertex.
        ``sequence``: for a stateful model, the key of the frame's sequence (see the module notes).
        Obstacle boxes smaller than ``min_area`` pixels are dropped; each one kept gets its confidence.
        """
        rgb = as_rgb(image, channels)
        h, w = rgb.shape[:2]
        plane = self._water_plane((w, h), roll, pitch, calibration, camera_height)  # checked before the network runs
        imu = self.preprocess.horizon((w, h), imu_mask, roll, pitch, calibration)
        if sequence != self._sequence:
            self.reset()
        self._sequence = sequence
        logits, self._state = self.runner()(*self.preprocess.inputs([rgb], [imu]), self._state)
        full = upsample(logits, (w, h))
        labels = argmax_labels(full)[0]
        probs = softmax(full)[0] if probabilities else None
        scene = self._scored(postprocess(self.config.protocol_labels(labels), min_area=min_area), full[0], probs)
        return Detection(labels, scene.locate(plane) if plane else scene, probs, imu)

    def _scored(self, scene: Scene, logits: np.ndarray, probs: np.ndarray | None = None) -> Scene:
        """``scene`` with its obstacles' confidence from the frame's full-size ``logits`` (or ``probs``)."""
        if scene.obstacles:
            probs = softmax(logits, 0) if probs is None else probs
            scene.score(probs[np.asarray(self.config.protocol_ids) == 0].sum(0))
        return scene

    def detect_batch(self, images, imu_masks=None, channels: str = "rgb") -> list[Detection]:
        """Several frames of one size in one forward pass (not for stateful models: call detect per frame)."""
        if self.config.stateful:
            raise InputError(f"{self.config.name} sees the frames of a sequence one after the other: call "
                             "detect(frame, sequence=...) for each frame")
        frames = [as_rgb(i, channels) for i in images]
        if len({f.shape for f in frames}) > 1:
            raise ValueError("detect_batch needs frames of one size; call detect for mixed sizes")
        h, w = frames[0].shape[:2]
        masks = [self.preprocess.horizon((w, h), m) for m in (imu_masks or [None] * len(frames))]
        logits, _ = self.runner()(*self.preprocess.inputs(frames, masks))
        full = upsample(logits, (w, h))
        labels = argmax_labels(full)
        return [Detection(lab, self._scored(postprocess(self.config.protocol_labels(lab)), f), None, m)
                for lab, f, m in zip(labels, full, masks)]
