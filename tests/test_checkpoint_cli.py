"""Odd checkpoints and export destinations through the commands: a clear error naming the file, exit 2."""

import numpy as np
import pytest
import torch
from typer.testing import CliRunner

import wasr
from wasr.models import inspect_checkpoint
from wasr.cli import app
from wasr.errors import InputError
from wasr.imageio import write_image

ODD = {  # file name: (what torch.save writes, what the error says)
    "int_keys.pth": ({1: torch.zeros(1), "a": torch.zeros(1)},
                     "a state dict is keyed by parameter names (text); 1 key(s) are not: 1 (an int)"),
    "tuple_keys.pth": ({"model": {(1, 2): torch.zeros(1)}}, "key(s) are not: (1, 2) (a tuple)"),
    "bool_keys.pth": ({True: torch.zeros(1)}, "key(s) are not: True (a bool)"),
    "list.pth": ([torch.zeros(1)], "holds a list, not a state dict"),
    "tensor.pth": (torch.zeros(3), "holds a tensor, not a state dict"),
    "nested.pth": ({"backbone": {"conv": {"w": 1}}}, "entries that are not tensors: backbone (a dict)"),
    "none.pth": (None, "holds None, not a state dict"),
    "empty.pth": ({"state_dict": {}}, "holds an empty mapping, not a state dict"),
}


def run(*args):
    result = CliRunner().invoke(app, [str(a) for a in args])
    return result.exit_code, result.output  # stdout and stderr


@pytest.fixture(scope="module")
def odd(tmp_path_factory):
    folder = tmp_path_factory.mktemp("odd")
    for name, (content, _) in ODD.items():
        torch.save(content, folder / name)
    return folder


@pytest.mark.parametrize("name", ODD)
def test_an_odd_checkpoint_is_named_by_inspect_predict_and_export(odd, name, tmp_path):
    path, message = odd / name, ODD[name][1]
    write_image(tmp_path / "frame.png", np.zeros((48, 64, 3), np.uint8))
    for command in (["inspect", path],
                    ["predict", tmp_path / "frame.png", "--out", tmp_path / "pred", "--model", "wasr_resnet18",
                     "--weights", path, "--size", "64x48", "--backend", "torch"],
                    ["export", "--model", "wasr_resnet18", "--weights", path, "--size", "64x48",
                     "--out", tmp_path / "m.onnx"]):
        code, output = run(*command)
        assert code == 2 and f"error: {path}: " in output and message in output, (command[0], output)
    assert not (tmp_path / "m.onnx").exists() and not list((tmp_path / "pred").rglob("*.png"))


def test_export_into_a_folder_writes_the_model_name_there(tmp_path):
    code, output = run("export", "--model", "wasr_resnet18", "--random-weights", "--size", "64x48", "--out", tmp_path)
    assert code == 0, output
    assert f"wrote {tmp_path / 'wasr_resnet18.onnx'}: ONNX Runtime vs PyTorch" in output
    assert sorted(p.name for p in tmp_path.iterdir()) == ["wasr_resnet18.onnx"]


def test_export_refuses_a_name_that_is_no_onnx_file_and_a_folder_it_cannot_write(tmp_path):
    code, output = run("export", "--model", "wasr_resnet18", "--random-weights", "--size", "64x48", "--out", tmp_path / "model")
    assert code == 2 and f"{tmp_path / 'model'}: give a .onnx file to write, or an existing folder to write " \
                          "wasr_resnet18.onnx into" in output
    (tmp_path / "notes").write_text("a file where a folder would go")
    target = tmp_path / "notes" / "deeper" / "m.onnx"
    code, output = run("export", "--model", "wasr_resnet18", "--random-weights", "--size", "64x48", "--out", target)
    assert code == 2 and f"{target}: cannot write the ONNX file there ({tmp_path / 'notes'} is a file, " \
                          "not a folder)" in output
    assert "Traceback" not in output and sorted(p.name for p in tmp_path.iterdir()) == ["notes"]


def test_a_folder_given_as_a_checkpoint_is_named(tmp_path):
    code, output = run("inspect", tmp_path)
    assert code == 2 and f"error: {tmp_path}: a folder, not a checkpoint file" in output


def test_inspect_checkpoint_is_wasr_inspect(odd, tmp_path):
    path = wasr.save_weights(wasr.build_model("wasr_resnet18"), tmp_path / "w.safetensors")
    found = inspect_checkpoint(path)
    assert found.fits == ["wasr_resnet18"] and found.metadata["architecture"] == "wasr_resnet18"
    assert found.lines()[0] == f"{path}: {found.tensors} tensors, {found.values:,} values"
    assert found.lines()[-1] == "fits: wasr_resnet18"
    with pytest.raises(InputError, match="holds a list, not a state dict"):
        inspect_checkpoint(odd / "list.pth")
    with pytest.raises(FileNotFoundError, match="checkpoint file not found"):
        inspect_checkpoint(tmp_path / "absent.pth")
