"""Progress where stderr is no terminal: a line every $WASR_PROGRESS_SECONDS (frames done, rate, ETA), from
the one helper every long command uses; a bad interval is one clear error."""

import io
import os
import re
import subprocess
import sys

import numpy as np
import pytest

from wasr.cli.progress import DEFAULT_SECONDS, ProgressLines, duration, interval
from wasr.errors import InputError
from wasr.imageio import write_image
from wasr.training.progress import StepProgress


class Clock:
    def __init__(self):
        self.now = 100.0

    def __call__(self):
        return self.now


def test_a_line_every_interval_with_rate_and_eta_then_a_last_line():
    clock, out = Clock(), io.StringIO()
    lines = ProgressLines("predicting (torch)", "frames", 10, out, clock)
    for done in range(1, 31):  # 1 frame/s after a 5 s start-up
        clock.now = 100 + 5 + done - 1
        lines(done, 100)
    lines.finish()
    assert out.getvalue().splitlines() == [
        "predicting (torch): 6/100 frames, 1.00 frames/s, ETA 1m34s, 10s elapsed",  # at 110 s
        "predicting (torch): 16/100 frames, 1.00 frames/s, ETA 1m24s, 20s elapsed",
        "predicting (torch): 26/100 frames, 1.00 frames/s, ETA 1m14s, 30s elapsed",
        "predicting (torch): done, 30 frames in 34s (1.00 frames/s)"]


def test_no_total_no_eta_and_a_new_pass_is_measured_afresh():
    clock, out = Clock(), io.StringIO()
    lines = ProgressLines("quantizing", "frames", 1, out, clock)
    for now, done in ((101, 1), (102, 3), (103, 1), (104, 2)):  # a second pass over the frames
        clock.now = now
        lines(done, None)
    assert out.getvalue().splitlines() == ["quantizing: 1 frames, 1s elapsed", "quantizing: 3 frames, 2.00 frames/s, "
                                           "2s elapsed", "quantizing: 1 frames, 3s elapsed",
                                           "quantizing: 2 frames, 1.00 frames/s, 4s elapsed"]


def test_durations():
    assert [duration(s) for s in (0, 59.4, 61, 3599, 7620)] == ["0s", "59s", "1m01s", "59m59s", "2h07m"]


def test_the_interval_comes_from_the_environment(monkeypatch):
    monkeypatch.delenv("WASR_PROGRESS_SECONDS", raising=False)
    assert interval() == DEFAULT_SECONDS == 30
    monkeypatch.setenv("WASR_PROGRESS_SECONDS", "2.5")
    assert interval() == 2.5
    for bad in ("0", "-1", "soon", "inf", "nan"):
        monkeypatch.setenv("WASR_PROGRESS_SECONDS", bad)
        with pytest.raises(InputError, match=re.escape(f"WASR_PROGRESS_SECONDS={bad!r}: give the seconds between "
                                                       "progress lines as a positive number, e.g. 30")):
            interval()


def test_training_reports_optimizer_steps_of_the_plan():
    seen = []

    class Trainer:
        is_global_zero, global_step, estimated_stepping_batches = True, 7, 40.0

    StepProgress(lambda done, total: seen.append((done, total))).on_train_batch_end(Trainer(), None, None, None, 0)
    Trainer.estimated_stepping_batches, Trainer.global_step = float("inf"), 8  # a budget of time alone
    StepProgress(lambda done, total: seen.append((done, total))).on_train_batch_end(Trainer(), None, None, None, 0)
    Trainer.is_global_zero = False
    StepProgress(lambda done, total: seen.append((done, total))).on_train_batch_end(Trainer(), None, None, None, 0)
    assert seen == [(7, 40), (8, None)]


def wasr(args, stderr_file, **environment):
    with open(stderr_file, "w") as stderr:
        return subprocess.run([sys.executable, "-m", "wasr", *args], stdout=subprocess.PIPE, stderr=stderr, text=True,
                              env={**os.environ, **environment})


def test_predict_writes_progress_lines_to_a_log_file(tmp_path):
    frames = tmp_path / "frames"
    frames.mkdir()
    rng = np.random.default_rng(0)
    for i in range(4):
        write_image(frames / f"f{i}.png", rng.integers(0, 255, (48, 64, 3), dtype=np.uint8))
    log = tmp_path / "stderr.log"
    result = wasr(["predict", str(frames), "--out", str(tmp_path / "out"), "--model", "wasr_resnet18",
                   "--random-weights", "--size", "64x48", "--backend", "torch"], log, WASR_PROGRESS_SECONDS="0.001")
    assert result.returncode == 0, log.read_text()
    lines = [line for line in log.read_text().splitlines() if line.startswith("predicting (torch): ")]
    assert lines[-1].startswith("predicting (torch): done, 4 frames in ")
    assert any(re.fullmatch(r"predicting \(torch\): [234]/4 frames, [\d.]+ frames/s, ETA \d+s, \d+s elapsed", line)
               for line in lines), lines


def test_synth_writes_progress_lines_and_a_bad_interval_is_refused(tmp_path):
    log = tmp_path / "stderr.log"
    args = ["synth", "--layout", "mastr", "--out", str(tmp_path / "s"), "--frames", "3", "--size", "64x48"]
    assert wasr(args, log, WASR_PROGRESS_SECONDS="0.001").returncode == 0
    text = log.read_text()
    assert re.search(r"^synthetic mastr: [123]/3 frames", text, re.M) and "synthetic mastr: done, 3 frames in" in text
    result = wasr(args + ["--overwrite"], log, WASR_PROGRESS_SECONDS="never")
    assert result.returncode == 2 and log.read_text() == ("error: WASR_PROGRESS_SECONDS='never': give the seconds "
                                                          "between progress lines as a positive number, e.g. 30\n")
