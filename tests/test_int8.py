"""int8 (``openvino-int8``, ``wasr quantize``): agreement with float32, auto's check, the file round trip, errors."""

import json
import os
import subprocess
import sys
import time

import numpy as np
import pytest

import wasr
from wasr.data.synthetic import generate_scenes
from wasr.errors import InputError
from wasr.files import sha256
from wasr.imageio import write_image
from wasr.inference import backends
from wasr.inference.auto import generated_probes, measure_agreement
from wasr.inference.detector import Detector
from wasr.models.described import read_facts
from wasr.inference.quantize import (CalibrationFrame, float_convolutions, generated_calibration, quantize_network,
                                     save_quantized)

pytest.importorskip("nncf")
pytest.importorskip("openvino")
SIZE = (128, 96)
#: Frames the accuracy-control tests calibrate and measure on: enough that the plain int8 network misses some
#: pixel of them (two open scenes can agree everywhere; of four generated scenes three disagree somewhere).
CONTROL_FRAMES = 4


@pytest.fixture(scope="module")
def weights(tmp_path_factory):
    """R18-IMU weights fitted briefly to generated scenes: trained-like logits, not near-ties everywhere."""
    import torch

    from wasr.benchmark import fit_to_scenes

    torch.manual_seed(0)
    net = fit_to_scenes(wasr.build_model("wasr_resnet18_imu"), steps=20, size=SIZE)
    return wasr.save_weights(net, tmp_path_factory.mktemp("fitted") / "w.safetensors")


@pytest.fixture(scope="module")
def int8(weights):
    return Detector("wasr_resnet18_imu", weights, backend="openvino-int8", size=SIZE)


def test_int8_agrees_with_float32_and_keeps_the_first_convolution_and_the_classifier_float(int8):
    assert int8.precision == "int8"
    # 99.13% measured with generator v6 (97.05% with v5: the fitted weights move with the generator); auto asks 99.5%
    assert measure_agreement(int8, "openvino-int8", frames=3) > 0.95
    kept = float_convolutions(int8.network.int8.model)
    classifier = [f"__module.net.decoder.aspp.convs.{i}.0/aten::_convolution/Convolution" for i in range(4)]
    assert kept[0] == first_convolution(int8) and sorted(kept[1:]) == classifier
    ops = int8.network.int8.model.get_ordered_ops()
    assert sum(op.get_type_name() == "Convolution" for op in ops) > len(kept) + 30  # the others int8
    assert sum(op.get_type_name() == "FakeQuantize" for op in ops) > 40
    sums = [op for op in ops if op.get_friendly_name().startswith("__module.net.decoder.aspp/aten::add")]
    assert len(sums) == 3 and not any(v.get_node().get_type_name() == "FakeQuantize"  # the logits' sums float
                                      for op in sums for v in op.input_values())


def test_int8_ewasr_runs_every_convolution_int8_but_those_kept_float():
    """eWaSR pools its maps to tokens by matrices of the maps' sizes: folded to constants when converted
    (``backends.fold_fixed_sizes``), the pooled maps and the convolutions sharing them run int8 (computed at run
    time, they kept 9 more convolutions float32, benchmarks/README.md); float32 keeps PyTorch's logits and a free
    batch."""
    detector = Detector("ewasr_resnet18", backend="openvino-int8", size=SIZE)
    assert not any(op.get_type_name() == "ShapeOf" for op in detector.network.openvino().get_ordered_ops())
    runtime = detector.runner().compiled.get_runtime_model().get_ordered_ops()
    info = [op.get_rt_info() for op in runtime]
    precisions = [i["runtimePrecision"].astype(str) for i in info if i["layerType"].astype(str) == "Convolution"]
    kept = float_convolutions(detector.network.int8.model)
    assert len(kept) == 2 and len(precisions) > 50 and precisions.count("f32") == len(kept)
    x = detector.preprocess.arrays([next(generate_scenes(9, 1, SIZE)).image])
    reference, converted = (detector.runner(b)(x)[0] for b in ("torch", "openvino"))
    assert np.abs(converted - reference).max() / np.abs(reference).max() < 1e-4
    assert detector.runner("openvino")(np.repeat(x, 2, 0))[0].shape == (2, 3, 24, 32)


def first_convolution(detector):
    return next(op.get_friendly_name() for op in detector.network.openvino().get_ordered_ops()
                if op.get_type_name() == "Convolution")


def test_min_agreement_puts_layers_back_to_float_until_int8_agrees(weights):
    """NNCF's accuracy control with the argmax agreement on the calibration frames as its metric: layers go
    back to float32 until int8 agrees as much as asked (here every pixel), where the plain int8 network agreed
    less."""
    calibration = generated_calibration(SIZE, count=CONTROL_FRAMES)
    detector = Detector("wasr_resnet18_imu", weights, backend="openvino-int8", size=SIZE, calibration=calibration,
                        min_agreement=1.0)
    plain = Detector("wasr_resnet18_imu", weights, backend="openvino-int8", size=SIZE, calibration=calibration)

    def agreement(d):
        pairs = [[d.runner(b)(*d.preprocess.inputs([f.image], [f.horizon]))[0] for b in ("openvino", "openvino-int8")]
                 for f in calibration]
        return np.mean([(a.argmax(1) == b.argmax(1)).mean() for a, b in pairs])

    assert agreement(plain) < 1.0 == agreement(detector)
    assert len(float_convolutions(detector.network.int8.model)) > len(float_convolutions(plain.network.int8.model))
    with pytest.raises(InputError, match="min_agreement 1.5"):
        Detector("wasr_resnet18_imu", None, backend="openvino-int8", size=SIZE, min_agreement=1.5)


def test_min_agreement_not_reached_is_an_error(weights, monkeypatch):
    """Where NNCF's accuracy control gives up short of the agreement asked (here: it returns the plain
    int8 network), quantizing is refused with the agreement reached, not written as if it were met."""
    import nncf

    monkeypatch.setattr(nncf, "quantize_with_accuracy_control",
                        lambda model, calibration, *args, **settings: nncf.quantize(
                            model, calibration, **{k: settings[k] for k in ("subset_size", "preset", "ignored_scope")}))
    detector = Detector("wasr_resnet18_imu", weights, backend="openvino", size=SIZE)
    inputs = [backends.feeds(*detector.preprocess.inputs([f.image], [f.horizon]))
              for f in generated_calibration(SIZE, count=CONTROL_FRAMES)]
    with pytest.raises(InputError, match=r"agrees only \d+\.\d\d% .* below the 100\.00% asked"):
        quantize_network(detector.network.openvino(), inputs, min_agreement=1.0)


def black_frames(count=4):
    return [CalibrationFrame(f"black{i}", "-", np.zeros((SIZE[1], SIZE[0], 3), np.uint8),
                             np.zeros(SIZE[::-1], np.uint8)) for i in range(count)]


@pytest.mark.parametrize("broken", [False, True])
def test_auto_takes_int8_only_when_it_agrees(weights, monkeypatch, broken):
    """Float32 PyTorch made slow, so int8 is timed first and checked: auto takes it when it agrees (here
    with a lenient threshold of 90%; it agrees about 96%), and float32 when its calibration on black frames costs it the
    agreement asked (99.9% here: with the classifier head float32 such an int8 network still agrees
    about 99.6%)."""
    from wasr.inference import auto, registry

    monkeypatch.setattr(auto, "AGREEMENT_NEEDED", 0.999 if broken else 0.9)
    float32 = backends.TorchBackend.__call__
    monkeypatch.setattr(backends.TorchBackend, "__call__",
                        lambda self, x, imu=None, state=None: (time.sleep(0.5), float32(self, x, imu, state))[1])
    monkeypatch.setattr(registry, "available_backends", lambda device, stateful=False: ("torch", "openvino-int8"))
    calibration = black_frames() if broken else generated_calibration(SIZE)  # auto tries int8 given frames (or a file)
    auto = Detector("wasr_resnet18_imu", weights, backend="auto", size=SIZE, calibration=calibration)
    int8 = next(t for t in auto.trials if t.backend == "openvino-int8")
    assert auto.trials[0] is int8 and int8.agreement is not None
    if broken:
        assert int8.agreement < 0.999 and auto.backend == "torch" and auto.agreement == 1.0
    else:
        assert int8.agreement >= 0.9 and auto.backend == "openvino-int8" and auto.agreement == int8.agreement


def test_a_quantized_file_round_trip(int8, weights, tmp_path):
    xml, record = save_quantized(int8.network, tmp_path, repeats=1)
    assert xml == tmp_path / "wasr_resnet18_imu-int8.xml" and xml.with_suffix(".bin").is_file()
    assert json.loads(xml.with_suffix(".json").read_text()) == record
    assert record["model"] == "wasr_resnet18_imu" and record["size"] == list(SIZE)
    assert record["weights"] == int8.weights_digest
    assert record["agreement"] == measure_agreement(int8, "openvino-int8") and record["min_agreement"] is None
    assert record["float_convolutions"] == float_convolutions(int8.network.int8.model)
    assert [c["name"] for c in record["calibration"]] == [f"generated/7/{i:04d}" for i in range(1, 17)]
    assert all(len(c["sha256"]) == 64 for c in record["calibration"])
    assert set(record["latency_s"]) == {"openvino-int8", "openvino", "torch"}
    assert not list(tmp_path.glob(".*"))  # no temporaries left
    facts = read_facts(xml)  # the card's facts in the .xml's text, read without OpenVINO
    assert json.loads(facts["classes"]) == ["obstacle", "water", "sky"] and json.loads(facts["std"]) == [0.229, 0.224,
                                                                                                        0.225]
    assert (facts["wasr_model"], facts["size"], facts["weights_sha256"]) == ("wasr_resnet18_imu", "128x96",
                                                                             int8.weights_digest)
    assert [i["name"] for i in json.loads(facts["inputs"])] == ["image", "imu_mask"]
    inspected = wasr_cli("inspect", xml)
    assert inspected.returncode == 0 and f"{xml}: wasr_resnet18_imu\n" in inspected.stdout
    assert "  output_stride   4\n" in inspected.stdout

    loaded = Detector("wasr_resnet18_imu", weights, backend="openvino-int8", size=SIZE, quantized=xml)
    assert loaded.precision == f"int8 {record['files']['bin']}"
    for x, imu in generated_probes(int8.preprocess, 2):
        assert np.array_equal(loaded.runner()(x, imu)[0], int8.runner()(x, imu)[0])

    import openvino as ov  # the IR alone, without wasr

    assert json.loads(ov.Core().read_model(str(xml)).get_rt_info(["wasr", "mean"]).astype(str)) == [0.485, 0.456, 0.406]
    x, imu = generated_probes(int8.preprocess, 1)[0]
    plain = ov.Core().compile_model(str(xml), "CPU", {"INFERENCE_PRECISION_HINT": "f32"})
    assert np.array_equal(plain([x, imu.astype(np.float32)])[0], int8.runner()(x, imu)[0])


def test_a_quantized_file_for_another_model_size_or_weights_is_refused(int8, weights, tmp_path):
    xml, _ = save_quantized(int8.network, tmp_path / "q.xml", repeats=1)
    with pytest.raises(InputError, match=r"q.xml was quantized for wasr_resnet18_imu at 128x96, not for "
                                         r"wasr_resnet18_imu at 64x48; quantize it for this model and size"):
        Detector("wasr_resnet18_imu", weights, backend="openvino-int8", size=(64, 48), quantized=xml)
    with pytest.raises(InputError, match="not for wasr_resnet34_imu at 128x96"):
        Detector("wasr_resnet34_imu", backend="openvino-int8", size=SIZE, quantized=xml)
    with pytest.raises(InputError, match="from other weights"):
        Detector("wasr_resnet18_imu", backend="openvino-int8", size=SIZE, quantized=xml)
    with pytest.raises(InputError, match="are for the backend openvino-int8 \\(or auto\\), not 'openvino'"):
        Detector("wasr_resnet18_imu", weights, backend="openvino", size=SIZE, quantized=xml)
    binary = xml.with_suffix(".bin")
    data = binary.read_bytes()
    binary.write_bytes(data[:-1] + bytes([data[-1] ^ 0xFF]))
    with pytest.raises(InputError, match=r"q.bin: not the file its record names \(SHA-256 in q.json\)"):
        Detector("wasr_resnet18_imu", weights, backend="openvino-int8", size=SIZE, quantized=xml)
    xml.with_suffix(".json").write_text("[]")
    with pytest.raises(InputError, match=r"q.json: not a quantized model's record"):
        Detector("wasr_resnet18_imu", weights, backend="openvino-int8", size=SIZE, quantized=xml)
    xml.with_suffix(".json").unlink()
    with pytest.raises(InputError, match="no record q.json beside it"):
        Detector("wasr_resnet18_imu", weights, backend="openvino-int8", size=SIZE, quantized=xml)
    with pytest.raises(InputError, match="give a .xml file to write"):
        save_quantized(int8.network, tmp_path / "q.onnx")


def wasr_cli(*args, **environment):
    return subprocess.run([sys.executable, "-m", "wasr", *map(str, args)], capture_output=True, text=True,
                          env={**os.environ, **environment})


def test_quantize_cli_on_a_folder_then_predict_with_the_file(weights, tmp_path):
    for s in generate_scenes(4, 3, (160, 120)):  # in a sequence folder: masks have the frames' relative names
        write_image(tmp_path / "frames" / "seq" / f"{s.name}.jpg", s.image)
        write_image(tmp_path / "imus" / "seq" / f"{s.name}.png", s.horizon)
    out = tmp_path / "q" / "r18.xml"
    quantize = ("quantize", "--weights", weights, "--size", "64x48", "--frames", tmp_path / "frames",
                "--imu-dir", tmp_path / "imus", "--count", "2", "--out", out)
    result = wasr_cli(*quantize, WASR_PROGRESS_SECONDS="0.001")  # stderr a pipe: progress lines
    assert result.returncode == 0, result.stderr
    assert "quantizing: calibration: done, 2 frames in " in result.stderr
    assert f"wrote {out} (+ .bin, .json): wasr_resnet18_imu at 64x48, calibrated on 2 frames" in result.stdout
    record = json.loads(out.with_suffix(".json").read_text())
    assert [c["name"] for c in record["calibration"]] == ["seq/0001.jpg", "seq/0002.jpg"]
    masks = [sha256(tmp_path / "imus" / "seq" / name) for name in ("0001.png", "0002.png")]
    assert [c["horizon_sha256"] for c in record["calibration"]] == masks
    again = wasr_cli(*quantize)
    assert again.returncode == 2 and "a quantized model is already there" in again.stderr, again.stderr
    assert json.loads(out.with_suffix(".json").read_text()) == record  # nothing replaced unasked

    predicted = wasr_cli("predict", tmp_path / "frames", "--weights", weights, "--imu-dir", tmp_path / "imus",
                         "--size", "64x48", "--backend", "openvino-int8", "--quantized", out, "--out", tmp_path / "p")
    assert predicted.returncode == 0, predicted.stderr
    assert "backend openvino-int8" in predicted.stdout and len(list((tmp_path / "p" / "seq").glob("*.png"))) == 3
    refused = wasr_cli("predict", tmp_path / "frames", "--weights", weights, "--imu-dir", tmp_path / "imus",
                       "--size", "96x72", "--quantized", out, "--out", tmp_path / "p2")
    assert refused.returncode == 2 and "was quantized for wasr_resnet18_imu at 64x48, not for" in refused.stderr


def test_quantize_cli_errors(weights, tmp_path):
    (tmp_path / "frames").mkdir()
    write_image(tmp_path / "frames" / "a.png", np.zeros((48, 64, 3), np.uint8))
    cases = [(("--out", tmp_path / "q.bin"), "give a .xml file to write"),
             (("--out", tmp_path / "q.xml", "--frames", tmp_path / "none"), "no such folder of calibration frames"),
             (("--out", tmp_path / "q.xml", "--frames", tmp_path / "frames"), "give --imu-dir"),
             (("--out", tmp_path / "q.xml", "--frames", tmp_path / "frames", "--imu-dir", tmp_path),
              "a.png: no horizon mask for the calibration frame")]
    for args, message in cases:
        result = wasr_cli("quantize", "--weights", weights, "--size", "64x48", *args)
        assert result.returncode == 2 and message in result.stderr, (args, result.stderr)
    assert not (tmp_path / "q.xml").exists()


def test_quantize_cli_warns_when_the_asked_agreement_holds_on_the_calibration_frames_only(monkeypatch, tmp_path):
    """--min-agreement is reached on the calibration frames; where the recorded agreement (other frames) is
    below it, `wasr quantize` says so instead of printing the lower figure alone."""
    from typer.testing import CliRunner

    from wasr.cli import app
    from wasr.inference import quantize

    monkeypatch.setattr(quantize, "save_quantized",
                        lambda network, xml: (xml, {"agreement": 0.9966, "latency_s": {"openvino-int8": 0.1}}))
    args = ["quantize", "--random-weights", "--model", "wasr_resnet18_imu", "--size", "64x48", "--count", "1"]
    result = CliRunner().invoke(app, args + ["--out", str(tmp_path / "a.xml"), "--min-agreement", "0.999"])
    assert result.exit_code == 0, result.output
    assert "argmax agreement with float32 99.66% (on 2 generated scenes)" in result.output
    assert "the 99.90% asked was reached on the calibration frames only" in result.output
    met = CliRunner().invoke(app, args + ["--out", str(tmp_path / "b.xml"), "--min-agreement", "0.99"])
    assert met.exit_code == 0 and "asked was reached" not in met.output, met.output
