"""Self-describing files: an ONNX export carries the model card's facts, read back by ONNX Runtime alone and
by `wasr inspect` (a quantized model's: tests/test_int8.py); trained weights record their training size,
which inference takes as its working size."""

import hashlib
import json
import re

import numpy as np
import pytest
from typer.testing import CliRunner

import wasr
from wasr.cli import app
from wasr.inference.detector import Detector
from wasr.inference.export import export_onnx
from wasr.models.described import read_facts, training_size

MEAN, STD = [0.485, 0.456, 0.406], [0.229, 0.224, 0.225]


def inspect(path):
    result = CliRunner().invoke(app, ["inspect", str(path)])
    return result.exit_code, result.output


def test_an_onnx_export_tells_onnx_runtime_its_classes_and_preprocessing(tmp_path):
    import onnxruntime

    weights = wasr.save_weights(wasr.build_model("wasr_resnet18_imu"), tmp_path / "w.safetensors", (64, 48))
    export_onnx("wasr_resnet18_imu", tmp_path / "m.onnx", weights, (64, 48))
    meta = onnxruntime.InferenceSession(str(tmp_path / "m.onnx")).get_modelmeta().custom_metadata_map
    assert json.loads(meta["classes"]) == ["obstacle", "water", "sky"]
    assert json.loads(meta["mean"]) == MEAN and json.loads(meta["std"]) == STD
    assert json.loads(meta["colours"]) == [[247, 195, 37], [41, 167, 224], [90, 75, 164]]
    assert [i["name"] for i in json.loads(meta["inputs"])] == ["image", "imu_mask"]
    assert (meta["wasr_model"], meta["size"], meta["card_size"], meta["output_stride"], meta["wasr_version"],
            meta["training_size"]) == ("wasr_resnet18_imu", "64x48", "512x384", "4", wasr.__version__, "64x48")
    assert meta["size_rule"].startswith("height and width multiples of 8")
    assert meta["weights_sha256"] == hashlib.sha256(weights.read_bytes()).hexdigest()
    code, out = inspect(tmp_path / "m.onnx")
    assert code == 0 and out.splitlines()[0] == f"{tmp_path / 'm.onnx'}: wasr_resnet18_imu"
    assert re.search(r"^  classes +\[\"obstacle\", \"water\", \"sky\"\]$", out, re.M)
    assert re.search(r"^  weights_sha256 +" + meta["weights_sha256"] + "$", out, re.M)


def test_random_weights_and_a_dynamic_size_say_so(tmp_path):
    export_onnx("wasr_resnet18", tmp_path / "m.onnx", None, (64, 48), dynamic_size=True)
    facts = read_facts(tmp_path / "m.onnx")
    assert (facts["weights_sha256"], facts["size"], json.loads(facts["inputs"])[0]["name"]) == ("random", "dynamic",
                                                                                                 "image")
    assert "training_size" not in facts and len(json.loads(facts["inputs"])) == 1


def test_inspect_refuses_a_file_without_facts_and_a_broken_one(tmp_path):
    import onnx

    bare = onnx.helper.make_model(onnx.helper.make_graph([], "g", [], []))
    onnx.save(bare, str(tmp_path / "bare.onnx"))
    assert inspect(tmp_path / "bare.onnx") == (2, f"error: {tmp_path / 'bare.onnx'}: carries no wasr metadata (not "
                                               "written by `wasr export` or `wasr quantize` of this version); its "
                                               "model card is not known\n")
    (tmp_path / "junk.xml").write_text("<net><layers>")
    code, out = inspect(tmp_path / "junk.xml")
    assert code == 2 and out.startswith(f"error: {tmp_path / 'junk.xml'}: not a readable XML model (")


def test_trained_weights_set_the_working_size_unless_one_is_given(tmp_path):
    weights = wasr.save_weights(wasr.build_model("wasr_resnet18"), tmp_path / "w.safetensors", (128, 96))
    assert training_size(weights) == (128, 96)
    detector = Detector("wasr_resnet18", weights, backend="torch")
    assert detector.size == (128, 96) and detector.network.trained_size == (128, 96)
    given = Detector("wasr_resnet18", weights, backend="torch", size=(64, 48))
    assert given.size == (64, 48) and given.network.trained_size is None
    plain = wasr.save_weights(wasr.build_model("wasr_resnet18"), tmp_path / "p.safetensors")
    assert training_size(plain) is None and Detector("wasr_resnet18", plain, backend="torch").size == (512, 384)


def test_predict_runs_at_the_training_size_and_says_so(tmp_path):
    from wasr.imageio import write_image

    weights = wasr.save_weights(wasr.build_model("wasr_resnet18"), tmp_path / "w.safetensors", (64, 48))
    (tmp_path / "frames").mkdir()
    write_image(tmp_path / "frames" / "a.png", np.random.default_rng(0).integers(0, 255, (60, 80, 3), dtype=np.uint8))
    result = CliRunner().invoke(app, ["predict", str(tmp_path / "frames"), "--out", str(tmp_path / "out"),
                                      "--weights", str(weights), "--backend", "torch"])
    assert result.exit_code == 0, result.output
    assert "working size 64x48: the size the weights were trained at (--size to change it)" in result.output
