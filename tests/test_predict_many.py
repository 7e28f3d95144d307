"""`wasr predict SOURCE...` in one process (wasr.predict_many): a tree of runs, one per source or shard."""

import json

import pytest
from typer.testing import CliRunner

from wasr.cli import app
from wasr.data.frames import Selection
from wasr.data.synthetic import generate_scenes, generate_sequence
from wasr.data.synthetic.writers import write_video
from wasr.errors import InputError, MissingPackage
from wasr.imageio import write_image
from wasr.inference.detector import Detector
from wasr.inference.many import DetectorOptions, predict_many
from wasr.inference.predict import predict
from wasr.inference.spec import PredictSpec
from wasr.outputs import LOCK, MANIFEST, SOURCES

OPTIONS = DetectorOptions("wasr_resnet18", None, "torch", "cpu", (64, 48))


def tree_files(root) -> dict[str, bytes]:
    """Every file below ``root`` by its relative path, but the locks (they hold the writer's pid)."""
    return {p.relative_to(root).as_posix(): p.read_bytes() for p in sorted(root.rglob("*"))
            if p.is_file() and p.name != LOCK}


@pytest.fixture(scope="module")
def inputs(tmp_path_factory):
    """Two short videos, a folder of 5 images and a file that is no video."""
    root = tmp_path_factory.mktemp("many")
    for k in range(2):
        write_video(generate_sequence(k, 3, (96, 72)), root / f"v{k}.mp4", fps=5.0)
    for k, scene in enumerate(generate_scenes(0, 5, (96, 72))):
        write_image(root / "imgs" / f"{k:03d}.png", scene.image)
    (root / "bad.mp4").write_bytes(b"not a video")
    return root


@pytest.fixture(scope="module")
def tree(inputs, tmp_path_factory):
    """The videos (a glob), the folder in shards of 2 and the broken file, predicted into one tree."""
    out = tmp_path_factory.mktemp("tree") / "out"
    seen = []
    run = predict_many([str(inputs / "v*.mp4"), inputs / "imgs", inputs / "bad.mp4"], out, OPTIONS,
                       shard_frames=2, progress=lambda done, total, rate: seen.append((done, total)))
    return run, out, seen


def test_each_source_s_folder_holds_what_its_own_run_writes(inputs, tree, tmp_path):
    run, out, seen = tree
    detector = Detector("wasr_resnet18", backend="torch", device="cpu", size=(64, 48))
    for name in ("v0", "v1"):
        predict(detector, PredictSpec(inputs / f"{name}.mp4", tmp_path / name))
        assert tree_files(out / name) == tree_files(tmp_path / name)
        assert run.runs[name].written == 3
    predict(detector, PredictSpec(inputs / "imgs", tmp_path / "imgs"))
    single = tree_files(tmp_path / "imgs")
    shards = ["000000-000001", "000002-000003", "000004-000004"]
    masks = {}
    for shard in shards:
        masks |= {k: v for k, v in tree_files(out / "imgs" / shard).items() if k.endswith(".png")}
    assert masks == {k: v for k, v in single.items() if k.endswith(".png")} and len(masks) == 5
    lines = b"".join((out / "imgs" / shard / "detections.jsonl").read_bytes() for shard in shards)
    assert lines == single["detections.jsonl"]  # the shards' records, in order, are the one run's
    listed = json.loads((out / SOURCES).read_text())["sources"]
    assert list(listed) == ["v0", "v1", *(f"imgs/{s}" for s in shards), "bad"]
    assert seen == [(k, 6) for k in range(1, 7)]


def test_a_failing_source_is_named_and_the_others_finish(inputs, tree):
    run, out, _ = tree
    assert run.failed == {"bad": f"{inputs / 'bad.mp4'}: not a readable video (corrupt or an unsupported codec)"}
    assert len(run.runs) == 5 and run.written == 11
    lines, problems, code = run.summary()
    assert lines[0] == f"wrote 11 frames of 5 of 6 sources to {out}"
    assert problems == [f"failed: bad: {run.failed['bad']}"] and code == 1


def test_a_rerun_skips_what_finished_and_redoes_the_source_of_a_killed_worker(inputs, tree, tmp_path):
    _, out, _ = tree
    rerun_out = tmp_path / "out"
    first = predict_many([inputs / "v0.mp4", inputs / "v1.mp4"], rerun_out, OPTIONS)
    assert first.written == 6
    before = tree_files(rerun_out)
    # v1's worker was killed mid-run: its manifest says incomplete, a staged file of a dead pid is left
    manifest = json.loads((rerun_out / "v1" / MANIFEST).read_text())
    (rerun_out / "v1" / MANIFEST).write_text(json.dumps({**manifest, "complete": False}))
    (rerun_out / "v1" / ".detections.tmp-999999.jsonl").write_text("half")
    again = predict_many([inputs / "v0.mp4", inputs / "v1.mp4"], rerun_out, OPTIONS)
    assert (again.runs["v0"].written, again.runs["v0"].skipped) == (0, 3)  # done whole: skipped
    assert again.runs["v1"].written == 3  # redone whole
    assert tree_files(rerun_out) == before  # the temporary is gone, the manifest complete again


@pytest.mark.parametrize("sources, message", [
    (["{a}/v0.mp4", "{b}/v0.mp4"], "would both write"),
    (["0"], "a camera or a stream runs until it is stopped"),
    (["{a}/nothing*.mp4"], "nothing*.mp4: no file or folder matches"),
])
def test_sources_a_tree_cannot_hold_are_refused(inputs, tmp_path, sources, message):
    (tmp_path / "b").mkdir()
    (tmp_path / "b" / "v0.mp4").write_bytes((inputs / "v0.mp4").read_bytes())
    given = [s.format(a=inputs, b=tmp_path / "b") for s in sources]
    with pytest.raises(InputError, match=message.replace("*", r"\*")):
        predict_many(given, tmp_path / "out", OPTIONS)
    assert not (tmp_path / "out").exists()


def test_shards_of_a_temporal_model_and_a_tree_over_one_run_are_refused(inputs, tmp_path):
    temporal = DetectorOptions("wasrt_mobilenet_v3", None, "torch", "cpu", (64, 48))
    with pytest.raises(InputError, match="carries its memory from frame to frame .*a shard would start without it"):
        predict_many([inputs / "imgs"], tmp_path / "t", temporal, shard_frames=2)
    (tmp_path / "one").mkdir()
    (tmp_path / "one" / MANIFEST).write_text("{}")
    with pytest.raises(InputError, match="holds the outputs of one run"):
        predict_many([inputs / "v0.mp4", inputs / "v1.mp4"], tmp_path / "one", OPTIONS)
    with pytest.raises(InputError, match="a run from a later frame on .* is for image folders"):
        PredictSpec(inputs / "v0.mp4", tmp_path / "x", selection=Selection(1, 2, first=2))


def test_the_command_line_predicts_several_sources_into_a_tree(inputs, tmp_path):
    result = CliRunner().invoke(app, ["predict", str(inputs / "v0.mp4"), str(inputs / "bad.mp4"), "--out",
                                      str(tmp_path / "out"), "--random-weights", "--model", "wasr_resnet18",
                                      "--size", "64x48", "--backend", "torch", "--device", "cpu"])
    assert result.exit_code == 1, result.output
    assert f"wrote 3 frames of 1 of 2 sources to {tmp_path / 'out'}" in result.stdout
    assert "failed: bad: " in result.stderr and "not a readable video" in result.stderr
    assert (tmp_path / "out" / "v0" / "detections.jsonl").is_file()


def test_ray_without_ray_installed_is_refused_before_anything_is_written(inputs, tmp_path, monkeypatch):
    import importlib.util

    real = importlib.util.find_spec
    monkeypatch.setattr(importlib.util, "find_spec", lambda name, *a: None if name == "ray" else real(name, *a))
    with pytest.raises(MissingPackage, match=r"--ray needs Ray; install the ray extra: pip install 'wasr\[ray\]'"):
        predict_many([inputs / "v0.mp4"], tmp_path / "out", OPTIONS, ray="local")
    assert not (tmp_path / "out").exists()


@pytest.mark.parametrize("device, wanted", [("cpu", {"num_cpus": 2, "num_gpus": 0}),
                                            ("cuda", {"num_cpus": 2, "num_gpus": 1}),
                                            ("cuda:1", {"num_cpus": 2, "num_gpus": 1})])
def test_a_ray_worker_asks_for_its_threads_and_a_gpu_when_its_model_runs_on_cuda(device, wanted):
    from wasr.inference.cluster import resources

    assert resources(DetectorOptions("wasr_resnet18", device=device), 2) == wanted


def test_a_live_view_or_a_coco_file_is_for_one_source_from_python_too(tmp_path):
    """predict_many refuses what would have every task serve on one port or write one file over the others'."""
    from wasr.errors import InputError
    from wasr.inference.many import DetectorOptions, predict_many

    for option in ({"coco": tmp_path / "all.json"}, {"foxglove": "127.0.0.1:0"}):
        with pytest.raises(InputError, match=f"--{next(iter(option))}: for the run of one source"):
            predict_many([tmp_path / "a", tmp_path / "b"], tmp_path / "out", DetectorOptions("wasr_resnet18"),
                         **option)
    assert not (tmp_path / "out").exists()


@pytest.mark.parametrize("args, ray, sources", [
    (["--ray", "{v0}"], "local", ["{v0}"]),  # a source after a bare --ray stays a source
    (["{v0}", "--ray"], "local", ["{v0}"]),
    (["{v0}", "--ray", "{v1}"], "local", ["{v0}", "{v1}"]),  # in their order
    (["--ray", "--workers", "1", "{v0}"], "local", ["{v0}"]),
    (["--ray", "local", "{v0}"], "local", ["{v0}"]),
    (["--ray", "auto", "{v0}"], "auto", ["{v0}"]),
    (["--ray=auto", "{v0}"], "auto", ["{v0}"]),
    (["--ray", "ray://head:10001", "{v0}"], "ray://head:10001", ["{v0}"]),
    (["--ray", "head:6379", "{v0}"], "head:6379", ["{v0}"]),
    (["--ray", "here:1"], "local", ["here:1"]),  # HOST:PORT, but a file of that name is here: a source
    (["{v0}"], None, ["{v0}"]),
])
def test_ray_alone_is_a_local_ray_and_the_word_after_it_is_its_address_only_when_it_is_one(
        inputs, tmp_path, monkeypatch, args, ray, sources):
    from wasr.inference import many

    monkeypatch.chdir(tmp_path)
    (tmp_path / "here:1").write_bytes(b"")
    called = {}

    def record(given, out, detector, ray=None, **_):
        called.update(sources=list(given), ray=ray)
        return many.ManyRun(out, 0, finished=1.0)

    monkeypatch.setattr(many, "predict_many", record)
    paths = {"v0": str(inputs / "v0.mp4"), "v1": str(inputs / "v1.mp4")}
    result = CliRunner().invoke(app, ["predict", *(a.format(**paths) for a in args), "--out", str(tmp_path / "out"),
                                      "--random-weights", "--model", "wasr_resnet18", "--shard-frames", "9"])
    assert result.exit_code == 0, result.output
    assert called == {"sources": [s.format(**paths) for s in sources], "ray": ray}


def test_a_ray_address_that_is_none_is_refused_before_anything_is_written(inputs, tmp_path):
    with pytest.raises(InputError, match=r"^--ray nowhere: give local, auto, ray://HOST:PORT or HOST:PORT \(or --ray "
                       r"alone: a Ray started for the run\)$"):
        predict_many([inputs / "v0.mp4"], tmp_path / "out", OPTIONS, ray="nowhere")
    result = CliRunner().invoke(app, ["predict", str(inputs / "v0.mp4"), "--ray=nowhere", "--out",
                                      str(tmp_path / "out"), "--random-weights", "--model", "wasr_resnet18"])
    assert result.exit_code == 2 and "error: --ray nowhere: give local, auto, ray://HOST:PORT" in result.stderr
    assert not (tmp_path / "out").exists()
