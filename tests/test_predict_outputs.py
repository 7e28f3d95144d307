"""`wasr predict`, `synth` and `demo` on the paths users walk: reruns, --overwrite, partial and bad input."""

import errno
import json
import os
import subprocess
import sys

import cv2
import numpy as np
import pytest
from typer.testing import CliRunner

import wasr
from wasr.cli import app
from wasr.data.synthetic import generate_scenes, generate_sequence
from wasr.data.synthetic.writers import write_mods
from wasr.imageio import read_image, write_image
from wasr.outputs import MANIFEST, OutputFolder


def cli(*args):
    return CliRunner().invoke(app, [str(a) for a in args])


@pytest.fixture(scope="module")
def frames(tmp_path_factory):
    """Three frames in a folder, weights of two random models, and their horizon masks."""
    root = tmp_path_factory.mktemp("frames")
    for s in generate_scenes(5, 3, (96, 72)):
        write_image(root / "in" / f"{s.name}.jpg", s.image)
        write_image(root / "imus" / f"{s.name}.png", s.horizon)
    for seed, name in ((0, "a"), (1, "b")):
        import torch

        torch.manual_seed(seed)
        wasr.save_weights(wasr.build_model("wasr_resnet18"), root / f"{name}.safetensors")
    wasr.save_weights(wasr.build_model("wasr_resnet18_imu"), root / "imu.safetensors")
    return root


def predict(frames, out, *extra, weights="a"):
    return cli("predict", frames / "in", "--out", out, "--weights", frames / f"{weights}.safetensors",
               "--size", "64x48", "--backend", "torch", *extra)


def stamps(out):
    return {p.relative_to(out).as_posix(): p.stat().st_mtime_ns for p in out.rglob("*.png")}


# -- 6. a rerun keeps no stale result -------------------------------------------------------------------
def test_a_rerun_with_another_setting_is_refused_until_overwrite(frames, tmp_path):
    out = tmp_path / "pred"
    first = predict(frames, out)
    assert first.exit_code == 0, first.output
    assert "wrote 3 frames" in first.output
    lars = read_image(out / "0001.png")
    same = predict(frames, out)
    assert same.exit_code == 0 and "skipped 3 already done" in same.output  # the same settings resume
    for change, shown in ((["--palette", "mods"], "palette: 'lars' -> 'mods'"), (["--overlay"], "overlay"),
                          ([], "weights")):
        rerun = predict(frames, out, *change, weights="b" if not change else "a")
        assert rerun.exit_code == 2 and "other settings" in rerun.output and shown in rerun.output, rerun.output
        assert "--overwrite" in rerun.output
    assert np.array_equal(read_image(out / "0001.png"), lars)  # nothing was touched
    redo = predict(frames, out, "--palette", "mods", "--overlay", "--overwrite")
    assert redo.exit_code == 0 and "wrote 3 frames" in redo.output, redo.output
    mods = read_image(out / "0001.png")
    assert set(map(tuple, mods.reshape(-1, 3))) <= {(0, 0, 0), (255, 0, 0), (0, 255, 0)}  # redone in mods colours
    lines = (out / "detections.jsonl").read_text().splitlines()
    assert sorted(json.loads(line)["frame"] for line in lines) == ["0001", "0002", "0003"]  # one line per frame
    assert len(list((out / "overlays").glob("*.jpg"))) == 3


def test_a_rerun_with_another_horizon_source_redoes_nothing_silently(frames, tmp_path):
    out = tmp_path / "pred"
    args = ["--imu-dir", frames / "imus"]
    assert predict(frames, out, *args, weights="imu").exit_code == 0
    calib = tmp_path / "camera.yaml"
    calib.write_text("fx: 80\nfy: 80\ncx: 48\ncy: 36\n")
    other = predict(frames, out, "--roll", 0, "--pitch", 2, "--calib", calib, weights="imu")
    assert other.exit_code == 2 and "horizon" in other.output and "other settings" in other.output, other.output


def test_the_detections_file_is_rewritten_atomically(frames, tmp_path, monkeypatch):
    out = tmp_path / "pred"
    assert predict(frames, out).exit_code == 0
    before = (out / "detections.jsonl").read_bytes()
    (out / "0002.png").unlink()

    def killed(*args):  # the run dies between writing the new file and renaming it into place
        raise KeyboardInterrupt

    monkeypatch.setattr(os, "replace", killed)
    with pytest.raises(KeyboardInterrupt):
        from wasr.inference.detector import Detector
        from wasr.inference.predict import predict as run_predict
        from wasr.inference.spec import PredictSpec

        detector = Detector("wasr_resnet18", frames / "a.safetensors", backend="torch", size=(64, 48))
        run_predict(detector, PredictSpec(str(frames / "in"), out))
    assert (out / "detections.jsonl").read_bytes() == before  # never 0 bytes


def test_a_second_run_into_the_same_folder_is_refused_while_the_first_runs(frames, tmp_path):
    out = tmp_path / "pred"
    with OutputFolder(out, "predict", {"any": 1}):
        second = predict(frames, out)
    assert second.exit_code == 2 and f"pid {os.getpid()}" in second.output and "another wasr command" in second.output
    assert not list(out.glob("*.png"))
    assert predict(frames, tmp_path / "pred2").exit_code == 0


# -- 7. partial input is said ---------------------------------------------------------------------------
def test_a_truncated_video_is_reported_and_exits_1(frames, tmp_path):
    video = tmp_path / "run.avi"
    writer = cv2.VideoWriter(str(video), cv2.VideoWriter_fourcc(*"MJPG"), 10.0, (96, 72))
    for frame in generate_sequence(3, 20, (96, 72)):
        writer.write(cv2.cvtColor(frame.image, cv2.COLOR_RGB2BGR))
    writer.release()
    data = video.read_bytes()
    video.write_bytes(data[: len(data) // 2])
    result = cli("predict", video, "--out", tmp_path / "out", "--weights", frames / "a.safetensors",
                 "--size", "64x48", "--backend", "torch", "--masks")
    assert result.exit_code == 1, result.output
    read = len(list((tmp_path / "out" / "run").glob("*.png")))
    assert 0 < read < 20 and f"read {read} of the 20 frames" in result.output


def test_an_empty_source_folder_is_an_error(frames, tmp_path):
    (tmp_path / "empty" / "sub").mkdir(parents=True)
    result = cli("predict", tmp_path / "empty", "--out", tmp_path / "out", "--weights", frames / "a.safetensors")
    assert result.exit_code == 2 and "no images" in result.output and "empty" in result.output


# -- 8. errors instead of tracebacks ---------------------------------------------------------------------
@pytest.mark.parametrize("size", ["0x0", "64x0", "-64x48", "64", "axb"])
def test_a_bad_size_is_refused_once(frames, tmp_path, size):
    result = predict(frames, tmp_path / "out", "--size", size)
    assert result.exit_code == 2 and "--size" in result.output and "WIDTHxHEIGHT" in result.output, result.output
    assert result.exception is None or isinstance(result.exception, SystemExit)


def test_a_size_the_model_cannot_take_names_one_that_works(frames, tmp_path):
    result = predict(frames, tmp_path / "out", "--size", "60x45")
    assert result.exit_code == 2 and "multiples of 8" in result.output


def test_predict_refuses_random_weights_unless_asked(frames, tmp_path):
    refused = cli("predict", frames / "in", "--out", tmp_path / "out", "--model", "wasr_resnet18")
    assert refused.exit_code == 2 and "give --weights" in refused.output and not (tmp_path / "out").exists()
    asked = cli("predict", frames / "in", "--out", tmp_path / "out", "--model", "wasr_resnet18", "--random-weights",
                "--size", "64x48", "--backend", "torch")
    assert asked.exit_code == 0, asked.output


def test_the_model_defaults_to_the_one_the_weights_hold(frames, tmp_path):
    result = cli("predict", frames / "in", "--out", tmp_path / "out", "--weights", frames / "imu.safetensors",
                 "--imu-dir", frames / "imus", "--size", "64x48", "--backend", "torch")
    assert result.exit_code == 0, result.output
    manifest = json.loads((tmp_path / "out" / MANIFEST).read_text())
    assert manifest["settings"]["model"] == "wasr_resnet18_imu"


def test_an_imu_model_without_horizons_fails_once_before_the_first_frame(frames, tmp_path):
    result = predict(frames, tmp_path / "out", weights="imu")
    assert result.exit_code == 2 and result.output.count("needs a horizon") == 1, result.output
    assert "--imu-dir" in result.output and "'wasr_resnet18'" in result.output
    assert not list((tmp_path / "out").glob("*.png"))


def test_out_naming_a_file_is_refused(frames, tmp_path):
    (tmp_path / "taken").write_text("mine")
    result = predict(frames, tmp_path / "taken")
    assert result.exit_code == 2 and "is a file" in result.output
    assert (tmp_path / "taken").read_text() == "mine"


def test_a_full_disk_is_an_error_naming_the_file_and_leaves_no_temporary(frames, tmp_path, monkeypatch):
    import wasr.files

    real = wasr.files.os.replace

    def full(source, target):
        if str(target).endswith(".png"):
            raise OSError(errno.ENOSPC, "No space left on device", str(target))
        return real(source, target)

    monkeypatch.setattr(wasr.files.os, "replace", full)
    result = predict(frames, tmp_path / "out")
    assert result.exit_code == 2 and "No space left on device" in result.output and "0001.png" in result.output
    assert not [p for p in (tmp_path / "out").rglob("*") if ".tmp-" in p.name]


# -- 4. names from dataset files stay inside ----------------------------------------------------------
def test_a_mods_frame_name_that_climbs_out_is_refused(frames, tmp_path):
    dataset = write_mods([generate_sequence(4, 2, (96, 72))], tmp_path / "mods")
    annotations = json.loads((dataset / "mods.json").read_text())
    annotations["dataset"]["sequences"][0]["frames"][0]["image_file_name"] = "../../../../secret.jpg"
    (dataset / "mods.json").write_text(json.dumps(annotations))
    write_image(tmp_path / "secret.jpg", np.zeros((72, 96, 3), np.uint8))
    result = cli("predict", dataset, "--source-layout", "mods", "--out", tmp_path / "out", "--weights",
                 frames / "imu.safetensors", "--size", "64x48", "--backend", "torch")
    assert result.exit_code == 2 and "secret.jpg" in result.output and "image_file_name" in result.output
    assert not (tmp_path / "out").exists() or not list((tmp_path / "out").rglob("*.png"))


# -- 5. --overwrite removes only what wasr wrote --------------------------------------------------------
def test_synth_overwrite_removes_only_its_own_files(tmp_path):
    out = tmp_path / "proj"
    assert cli("synth", "--layout", "mastr", "--out", out, "--frames", 2, "--size", "64x48").exit_code == 0
    again = cli("synth", "--layout", "mastr", "--out", out, "--frames", 2, "--size", "64x48")
    assert again.exit_code == 2 and "--overwrite" in again.output
    (out / "images" / "notes.csv").write_text("keep me")
    refused = cli("synth", "--layout", "mastr", "--out", out, "--frames", 1, "--size", "64x48", "--overwrite")
    assert refused.exit_code == 2 and "images/notes.csv" in refused.output and "nothing was removed" in refused.output
    assert (out / "images" / "notes.csv").read_text() == "keep me" and len(list(out.rglob("*.jpg"))) == 2
    (out / "images" / "notes.csv").unlink()
    replaced = cli("synth", "--layout", "mastr", "--out", out, "--frames", 1, "--size", "64x48", "--overwrite")
    assert replaced.exit_code == 0 and len(list(out.rglob("*.jpg"))) == 1  # the earlier two frames are gone


def test_overwrite_refuses_a_folder_no_wasr_command_wrote(tmp_path):
    (tmp_path / "thesis.tex").write_text("keep me")
    result = cli("synth", "--layout", "mastr", "--out", tmp_path, "--frames", 1, "--overwrite")
    assert result.exit_code == 2 and "thesis.tex" in result.output and "no wasr command wrote" in result.output
    assert [p.name for p in tmp_path.iterdir() if not p.name.startswith(".")] == ["thesis.tex"]


def test_overwrite_refuses_another_commands_output(frames, tmp_path):
    out = tmp_path / "pred"
    assert predict(frames, out).exit_code == 0
    result = cli("synth", "--layout", "mastr", "--out", out, "--frames", 1, "--overwrite")
    assert result.exit_code == 2 and "wasr predict" in result.output
    assert len(list(out.glob("*.png"))) == 3


def test_the_demo_overwrite_keeps_a_file_it_did_not_write(tmp_path):
    out = tmp_path / "proj"
    with OutputFolder(out, "demo"):  # an earlier demo's folder, as its manifest lists it
        write_image(out / "data" / "mastr" / "images" / "0001.jpg", np.zeros((8, 8, 3), np.uint8))
    (out / "data" / "important.csv").write_text("keep me")
    result = subprocess.run([sys.executable, "-m", "wasr", "demo", "--quick", "--out", str(out), "--overwrite"],
                            capture_output=True, text=True, timeout=120)
    assert result.returncode == 2 and "data/important.csv" in result.stderr, result.stderr[-2000:]
    assert (out / "data" / "important.csv").read_text() == "keep me"
    assert (out / "data" / "mastr" / "images" / "0001.jpg").is_file()


def test_an_unknown_backend_is_an_error_listing_the_choices(frames, tmp_path):
    result = predict(frames, tmp_path / "out", "--backend", "tensorrt")
    assert result.exit_code == 2 and "'tensorrt'" in result.output and "openvino-bf16" in result.output


def test_a_horizon_mask_of_the_wrong_size_names_its_file(frames, tmp_path):
    for s in generate_scenes(5, 3, (96, 72)):
        write_image(tmp_path / "imus" / f"{s.name}.png", np.zeros((10, 10), np.uint8))
    result = predict(frames, tmp_path / "out", "--imu-dir", tmp_path / "imus", weights="imu")
    assert result.exit_code == 1 and result.output.count("the horizon mask is 10x10 but its frame is 96x72") == 3
    assert str(tmp_path / "imus" / "0001.png") in result.output


def test_a_frame_replaced_in_place_is_redone_on_a_rerun(frames, tmp_path):
    import shutil

    source = tmp_path / "in"
    shutil.copytree(frames / "in", source)
    out = tmp_path / "pred"
    args = ["--out", out, "--weights", frames / "a.safetensors", "--size", "64x48", "--backend", "torch",
            "--palette", "labels"]
    assert cli("predict", source, *args).exit_code == 0
    before = stamps(out)
    write_image(source / "0002.jpg", np.zeros((72, 96, 3), np.uint8))  # same name, other pixels
    again = cli("predict", source, *args)
    assert again.exit_code == 0 and "wrote 1 frames" in again.output and "skipped 2" in again.output, again.output
    after = stamps(out)
    assert after["0002.png"] != before["0002.png"] and after["0001.png"] == before["0001.png"]


def test_a_mods_frame_replaced_in_place_is_redone_on_a_rerun(frames, tmp_path):
    dataset = write_mods([generate_sequence(4, 2, (96, 72))], tmp_path / "mods")
    out = tmp_path / "out"
    args = ["predict", dataset, "--source-layout", "mods", "--out", out, "--weights", frames / "imu.safetensors",
            "--size", "64x48", "--backend", "torch"]
    assert cli(*args).exit_code == 0
    same = cli(*args)
    assert same.exit_code == 0 and "skipped 2" in same.output
    frame = sorted((dataset / "sequences").glob("*/frames/*.jpg"))[0]
    write_image(frame, np.zeros((72, 96, 3), np.uint8))  # replaced after its prediction was written
    again = cli(*args)
    assert again.exit_code == 0 and "wrote 1 frames" in again.output and "skipped 1" in again.output, again.output


def test_a_rerun_into_an_out_folder_inside_the_source_never_reads_its_own_masks(frames, tmp_path):
    import shutil

    source = tmp_path / "frames"
    shutil.copytree(frames / "in", source / "day1")
    args = ["--out", source / "pred", "--weights", frames / "a.safetensors", "--size", "64x48", "--backend",
            "torch", "--overlay"]
    first = cli("predict", source, *args)
    assert first.exit_code == 0 and "wrote 3 frames" in first.output, first.output
    again = cli("predict", source, *args)
    assert again.exit_code == 0 and "skipped 3 already done" in again.output and "wrote 0" in again.output, \
        again.output
    assert not (source / "pred" / "pred").exists()
    other = cli("predict", source, "--out", tmp_path / "elsewhere", *args[2:])  # an earlier run's folder, too
    assert other.exit_code == 0 and "wrote 3 frames" in other.output, other.output
    assert sorted(json.loads(line)["frame"] for line in (tmp_path / "elsewhere" / "detections.jsonl").open()) == [
        "day1/0001", "day1/0002", "day1/0003"]


def test_frame_times_by_relative_name_and_a_corrected_csv_is_another_run(frames, tmp_path):
    import shutil

    for day in ("a", "b"):
        shutil.copytree(frames / "in", tmp_path / "in" / day)
    times = tmp_path / "frames.csv"
    times.write_text("frame,timestamp\n" + "".join(f"{d}/000{i}.jpg,{k * 10 + i}\n" for k, d in enumerate("ab")
                                                   for i in (1, 2, 3)))
    args = ["predict", tmp_path / "in", "--out", tmp_path / "out", "--weights", frames / "a.safetensors",
            "--size", "64x48", "--backend", "torch", "--frame-times", times]
    assert cli(*args).exit_code == 0
    read = lambda: {r["frame"]: r["time"] for r in map(json.loads, (tmp_path / "out" / "detections.jsonl").open())}  # noqa: E731
    assert read() == {"a/0001": 1, "a/0002": 2, "a/0003": 3, "b/0001": 11, "b/0002": 12, "b/0003": 13}
    times.write_text(times.read_text().replace("b/0003.jpg,13", "b/0003.jpg,14"))  # corrected
    again = cli(*args)
    assert again.exit_code == 2 and "frame_times" in again.output and "--overwrite" in again.output, again.output
    redone = cli(*args, "--overwrite")
    assert redone.exit_code == 0 and "wrote 6 frames" in redone.output and read()["b/0003"] == 14
    times.write_text(times.read_text() + "a/0001,5\n")
    twice = cli(*args)
    assert twice.exit_code == 2 and "frames.csv, line 8: frame a/0001 has a time already (line 2)" in twice.output


def test_stride_max_frames_apply_to_a_mods_set_and_horizon_options_are_refused(frames, tmp_path):
    dataset = write_mods([generate_sequence(4, 4, (96, 72))], tmp_path / "mods")
    args = ["predict", dataset, "--source-layout", "mods", "--out", tmp_path / "out", "--weights",
            frames / "imu.safetensors", "--size", "64x48", "--backend", "torch"]
    result = cli(*args, "--stride", 2, "--max-frames", 1)
    assert result.exit_code == 0 and "wrote 1 frames" in result.output, result.output
    assert len(list((tmp_path / "out").rglob("*.png"))) == 1
    settings = json.loads((tmp_path / "out" / MANIFEST).read_text())["settings"]
    assert settings["stride"] == 2 and settings["max_frames"] == 1
    more = cli(*args, "--stride", 2, "--max-frames", 1)
    assert more.exit_code == 0 and "skipped 1" in more.output
    for extra in (("--roll", 1, "--pitch", 2), ("--frame-times", tmp_path / "t.csv"), ("--imu-dir", tmp_path)):
        refused = cli(*args, *extra)
        assert refused.exit_code == 2 and "--source-layout mods takes each frame's horizon mask" in refused.output
