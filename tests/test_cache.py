"""``wasr cache``: what wasr keeps (published weights, conversions, backend choices) listed with kind, model,
size and file; cleared all or one model's; held under $WASR_CACHE_MAX by removing the least recently used."""

import os
import re

import pytest
from typer.testing import CliRunner

import wasr
from wasr.inference import cache
from wasr.cli import app
from wasr.errors import InputError
from wasr.inference import backend_cache
from wasr.inference.detector import Detector
from wasr.models import get_config
from wasr.models.hub import cache_path


@pytest.fixture
def kept(tmp_path, monkeypatch):
    """Published weights of wasr_resnet101 (torch hub's folder under tmp), an OpenVINO conversion of
    wasr_resnet18 and a backend choice of wasr_resnet18_imu, each used an hour after the one before."""
    monkeypatch.setenv("TORCH_HOME", str(tmp_path / "torch"))
    weights = cache_path(get_config("wasr_resnet101"))
    weights.parent.mkdir(parents=True)
    weights.write_bytes(b"w" * 3000)
    xml = backend_cache.converted_file("wasr_resnet18", "ab" * 32, (64, 48), ".xml")
    xml.parent.mkdir(parents=True)
    xml.write_bytes(b"x" * 1000)
    xml.with_suffix(".bin").write_bytes(b"b" * 5000)
    choice = backend_cache.store_choice(backend_cache.choice_key("wasr_resnet18_imu", None, (128, 96), "cpu",
                                                                 ("torch",)), "torch", 1.0, [])
    for hour, files in enumerate(([weights], [xml, xml.with_suffix(".bin")], [choice])):
        for path in files:
            os.utime(path, (1e9 + 3600 * hour,) * 2)
    return {"weights": weights, "converted": xml, "choice": choice}


def run(*args):
    result = CliRunner().invoke(app, ["cache", *args])
    return result.exit_code, result.output


def test_list_shows_kind_model_size_and_file_most_recent_first(kept):
    code, out = run("list")
    rows = out.splitlines()
    assert code == 0 and re.split(r"\s{2,}", rows[0]) == ["kind", "model", "size", "what", "file"]
    assert [re.split(r"\s{2,}", r.strip()) for r in rows[1:4]] == [
        ["choice", "wasr_resnet18_imu", f"{kept['choice'].stat().st_size} B", "backend auto chose at 128x96",
         str(kept["choice"])],
        ["converted", "wasr_resnet18", "6.0 KB", "64x48 for OpenVINO", str(kept["converted"])],
        ["weights", "wasr_resnet101", "3.0 KB", f"published weights {kept['weights'].name}", str(kept["weights"])]]
    assert rows[4] == (f"3 entries, {cache.human(9000 + kept['choice'].stat().st_size)}; cap 4.0 GB "
                       f"($WASR_CACHE_MAX); folder {cache.cache_folder()}")


def test_clear_one_model_then_all(kept):
    assert run("clear", "--model", "wasr_resnet18") == (0, "removed 1 entries (6.0 KB) of wasr_resnet18\n")
    assert not kept["converted"].exists() and not kept["converted"].with_suffix(".bin").exists()
    assert kept["weights"].exists() and kept["choice"].exists()
    code, out = run("clear")
    assert code == 0 and out.startswith("removed 2 entries (")
    assert not kept["weights"].exists() and not kept["choice"].exists() and cache.entries() == []


def test_clearing_an_unknown_model_is_refused(kept):
    code, out = run("clear", "--model", "wasr_resnet19")
    assert code == 2 and out.startswith("error: unknown model 'wasr_resnet19'. Did you mean wasr_resnet18")
    assert len(cache.entries()) == 3


def test_over_the_cap_the_least_recently_used_go_first(kept, monkeypatch):
    monkeypatch.setenv("WASR_CACHE_MAX", "7KB")
    os.utime(kept["weights"])  # read just now: the most recently used
    removed = cache.added(kept["choice"])  # 9 KB and the choice: over 7 KB
    assert [e.kind for e in removed] == ["converted"]  # the least recently used; enough to fit
    assert kept["weights"].exists() and kept["choice"].exists() and not kept["converted"].exists()
    monkeypatch.setenv("WASR_CACHE_MAX", "10B")
    assert [e.kind for e in cache.added(kept["choice"])] == ["weights"]  # the one added stays, alone over the cap
    assert [e.kind for e in cache.entries()] == ["choice"]
    monkeypatch.setenv("WASR_CACHE_MAX", "0")  # no cap
    assert cache.cap() is None and cache.added(kept["choice"]) == []


@pytest.mark.parametrize("text, size", [("2GB", 2 * 10**9), ("500 MB", 5 * 10**8), ("1.5kb", 1500), ("123", 123)])
def test_sizes(text, size):
    assert cache.parse_bytes(text) == size


def test_a_bad_cap_is_refused(monkeypatch):
    monkeypatch.setenv("WASR_CACHE_MAX", "lots")
    with pytest.raises(InputError, match=re.escape("WASR_CACHE_MAX='lots': give a size such as 500MB or 2GB (0: no "
                                                   "cap)")):
        cache.cap()


def test_a_real_conversion_is_listed_and_pushes_out_an_older_entry(kept, tmp_path, monkeypatch):
    monkeypatch.setenv("WASR_CACHE_MAX", "1MB")  # a resnet18 conversion at 64x48 is ~50 MB: the rest must go
    weights = wasr.save_weights(wasr.build_model("wasr_resnet18"), tmp_path / "w.safetensors")
    Detector("wasr_resnet18", weights, backend="onnxruntime", size=(64, 48))
    [entry] = cache.entries()
    assert (entry.kind, entry.model, entry.what) == ("converted", "wasr_resnet18", "64x48 for ONNX Runtime")
    assert entry.key.name.startswith("wasr_resnet18-64x48-") and entry.key.suffix == ".onnx"
