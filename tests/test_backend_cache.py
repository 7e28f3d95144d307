"""``backend="auto"`` measures once per machine and model: the cache's hit, a miss on each part of its key,
corrupt and foreign files ignored and replaced, named backends untouched, conversions kept."""

import json
import re

import numpy as np
import pytest

import wasr
from wasr.inference import backend_cache
from wasr.inference.auto import generated_probes
from wasr.inference.detector import Detector

KEY = dict(model="wasr_resnet18", weights_digest="ab" * 32, size=(64, 48), device="cpu",
           candidates=("torch", "onnxruntime"))
TRIALS = [{"backend": "onnxruntime", "median_s": 0.01, "agreement": 1.0},
          {"backend": "torch", "median_s": 0.02, "agreement": None}]


def stored(**changes):
    """Store a choice under KEY, then look it up under KEY with ``changes``."""
    backend_cache.store_choice(backend_cache.choice_key(**KEY), "onnxruntime", 1.0, TRIALS)
    return backend_cache.load_choice(backend_cache.choice_key(**{**KEY, **changes}))


def test_the_cache_folder_follows_the_environment(monkeypatch, tmp_path):
    monkeypatch.setenv("WASR_CACHE_DIR", str(tmp_path / "mine"))
    assert backend_cache.cache_folder() == tmp_path / "mine"
    monkeypatch.delenv("WASR_CACHE_DIR")
    monkeypatch.setenv("XDG_CACHE_HOME", str(tmp_path / "xdg"))
    assert backend_cache.cache_folder() == tmp_path / "xdg" / "wasr"
    monkeypatch.delenv("XDG_CACHE_HOME")
    monkeypatch.setenv("HOME", str(tmp_path / "home"))
    assert backend_cache.cache_folder() == tmp_path / "home" / ".cache" / "wasr"


def test_a_choice_is_found_under_its_key():
    assert stored() == {"backend": "onnxruntime", "agreement": 1.0, "trials": TRIALS}


@pytest.mark.parametrize("changes", [dict(model="wasr_resnet18_imu"), dict(weights_digest="cd" * 32),
                                     dict(weights_digest=None), dict(size=(128, 96)), dict(device="cuda"),
                                     dict(candidates=("torch",))])
def test_another_model_weights_size_device_or_set_of_backends_misses(changes):
    assert stored(**changes) is None


@pytest.mark.parametrize("part", ["cpu", "cores", "usable_cores", "threads", "torch", "onnxruntime", "openvino"])
def test_another_cpu_core_count_or_backend_version_misses(part, monkeypatch):
    backend_cache.store_choice(backend_cache.choice_key(**KEY), "onnxruntime", 1.0, TRIALS)
    if part == "cpu":
        monkeypatch.setattr(backend_cache, "cpu_model", lambda: "Another CPU 9000")
    elif part == "cores":
        monkeypatch.setattr(backend_cache.os, "cpu_count", lambda: 128)
    elif part == "usable_cores":  # taskset
        monkeypatch.setattr(backend_cache.os, "sched_getaffinity", lambda pid: {0, 1, 2, 3, 4, 5, 6})
    elif part == "threads":
        monkeypatch.setenv("OMP_NUM_THREADS", "7")
    else:
        real = backend_cache.versions
        monkeypatch.setattr(backend_cache, "versions", lambda: {**real(), part: "0.0.1"})
    assert backend_cache.load_choice(backend_cache.choice_key(**KEY)) is None


@pytest.mark.parametrize("content", [b"{not json", b"", b"[1, 2]", b'{"key": {}, "backend": "torch"}',
                                     b'{"backend": "torch", "agreement": 1, "trials": 3}'])
def test_a_corrupt_or_foreign_cache_file_is_ignored_and_replaced(content):
    key = backend_cache.choice_key(**KEY)
    path = backend_cache.store_choice(key, "onnxruntime", 1.0, TRIALS)
    path.write_bytes(content)
    assert backend_cache.load_choice(key) is None
    backend_cache.store_choice(key, "torch", 1.0, TRIALS)
    assert backend_cache.load_choice(key)["backend"] == "torch"
    assert [p.name for p in path.parent.iterdir()] == [path.name]  # replaced atomically, no temporary left


def test_an_entry_for_another_key_in_the_right_place_is_ignored():
    key = backend_cache.choice_key(**KEY)
    path = backend_cache.store_choice(key, "onnxruntime", 1.0, TRIALS)
    entry = json.loads(path.read_text())
    entry["key"]["model"] = "pspnet"  # copied from elsewhere, or a collision
    path.write_text(json.dumps(entry))
    assert backend_cache.load_choice(key) is None


def test_auto_measures_once_then_reuses_its_choice(tmp_path):
    weights = wasr.save_weights(wasr.build_model("wasr_resnet18"), tmp_path / "w.safetensors")
    said = []
    first = Detector("wasr_resnet18", weights, size=(64, 48), notify=said.append)
    assert not first.cached_choice and first.trials
    names = ", ".join(t.backend for t in first.trials)  # said before measuring: what, and about how long
    assert len(said) == 1 and re.fullmatch(
        rf"backend auto: measuring ({'|'.join(t.backend for t in first.trials)})(, \S+)* for wasr_resnet18 at 64x48 "
        r"on this machine \(one frame timed 3 times after a warm-up; argmax agreement with float32 on 2 generated "
        rf"frames\), about \d+ s; once: the choice is kept in {re.escape(str(backend_cache.cache_folder()))}", said[0])
    assert sorted(said[0].split(" for ")[0].removeprefix("backend auto: measuring ").split(", ")) == sorted(
        names.split(", "))
    assert len(list((backend_cache.cache_folder() / "backends").glob("*.json"))) == 1
    second = Detector("wasr_resnet18", weights, size=(64, 48), probes=lambda *a: pytest.fail("measured again"),
                      notify=said.append)
    assert len(said) == 1  # a cached choice measures nothing and says nothing
    assert second.cached_choice and second.backend == first.backend and second.agreement == first.agreement
    assert [(t.backend, t.median_s, t.agreement) for t in second.trials] == [
        (t.backend, t.median_s, t.agreement) for t in first.trials]
    other_size = Detector("wasr_resnet18", weights, size=(96, 64))
    assert not other_size.cached_choice


def test_a_named_backend_skips_the_choice_and_a_conversion_is_kept(tmp_path, monkeypatch):
    weights = wasr.save_weights(wasr.build_model("wasr_resnet18"), tmp_path / "w.safetensors")
    detector = Detector("wasr_resnet18", weights, backend="onnxruntime", size=(64, 48))
    assert not (backend_cache.cache_folder() / "backends").exists() and not detector.trials
    kept = list((backend_cache.cache_folder() / "converted").glob("*.onnx"))
    assert len(kept) == 1
    from wasr.inference import export

    with monkeypatch.context() as patch:
        patch.setattr(export, "write_onnx", lambda *a, **k: pytest.fail("exported again"))
        again = Detector("wasr_resnet18", weights, backend="onnxruntime", size=(64, 48))
    x, imu = generated_probes(again.preprocess, 1)[0]
    assert np.array_equal(again.runner()(x, imu)[0], detector.runner()(x, imu)[0])
    kept[0].write_bytes(b"damaged")  # a damaged conversion is made afresh
    repaired = Detector("wasr_resnet18", weights, backend="onnxruntime", size=(64, 48))
    assert np.array_equal(repaired.runner()(x, imu)[0], detector.runner()(x, imu)[0]) and kept[0].stat().st_size > 1000


def test_random_weights_share_a_choice_but_never_a_conversion():
    assert backend_cache.converted_file("wasr_resnet18", None, (64, 48), ".onnx") is None
    key = backend_cache.choice_key("wasr_resnet18", None, (64, 48), "cpu", ("torch",))
    assert key["weights"] == "random"


def test_a_choice_among_candidates_with_int8_is_found_again():
    """int8 is a candidate under its source's name ("openvino-int8 <digest>"); its trials name the backend."""
    key = backend_cache.choice_key(**{**KEY, "candidates": ("torch", "openvino-int8 quantized cd34")})
    trials = [{"backend": "openvino-int8", "median_s": 0.01, "agreement": 0.999},
              {"backend": "torch", "median_s": 0.02, "agreement": None}]
    backend_cache.store_choice(key, "openvino-int8", 0.999, trials)
    assert backend_cache.load_choice(key)["backend"] == "openvino-int8"
    other = backend_cache.choice_key(**{**KEY, "candidates": ("torch", "openvino-int8 quantized ef56")})
    assert backend_cache.load_choice(other) is None  # another quantized file
