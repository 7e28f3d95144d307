"""The one prediction loop (wasr.inference.loop): a toy sink registered from outside the package runs
through `predict` beside the shipped ones; a toy source runs through `loop.run`; failed frames,
sequence resets and a stop request behave the same whatever the source."""

import json

import numpy as np
import pytest

from wasr.data.frames import Frame
from wasr.data.synthetic import generate_scenes
from wasr.errors import InputError
from wasr.imageio import write_image
from wasr.inference import loop
from wasr.inference.detector import Detector
from wasr.inference.predict import predict
from wasr.inference.sinks import SINKS, register_sink
from wasr.inference.spec import PredictSpec
from wasr.outputs import MANIFEST


@pytest.fixture(scope="module")
def detector():
    return Detector("wasr_resnet18", backend="torch", size=(64, 48))


@pytest.fixture
def frames(tmp_path):
    folder = tmp_path / "in"
    for k, scene in enumerate(generate_scenes(0, 3, (96, 72))):
        write_image(folder / f"{k:03d}.png", scene.image)
    return folder


class Areas:
    """A toy sink: a line per frame, the frame's name and its obstacles' pixel count, written at commit."""

    def __init__(self, target):
        self.path, self.lines = target.out / "areas.txt", []

    def done(self, frame):
        return self.path.is_file()

    def begin(self, kept):
        pass

    def write(self, frame, detection):
        self.lines.append(f"{frame.name} {sum(o.pixels for o in detection.scene.obstacles)}")

    def commit(self):
        self.path.write_text("".join(f"{line}\n" for line in self.lines))

    def abort(self):
        pass


def test_a_sink_registered_from_outside_is_one_more_output_of_a_run(detector, frames, tmp_path):
    register_sink("areas")(Areas)
    try:
        run = predict(detector, PredictSpec(frames, tmp_path / "out", sinks=("areas",)))
    finally:
        del SINKS["areas"]
    assert run.written == 3
    records = [json.loads(line) for line in (tmp_path / "out" / "detections.jsonl").read_text().splitlines()]
    expected = [f"{r['frame']} {sum(o['pixels'] for o in r['obstacles'])}" for r in records]
    assert (tmp_path / "out" / "areas.txt").read_text().splitlines() == expected
    manifest = json.loads((tmp_path / "out" / MANIFEST).read_text())
    assert "areas.txt" in manifest["files"] and manifest["settings"]["sinks"] == ["areas"]


def test_an_unknown_output_is_refused_naming_the_known_ones(detector, frames, tmp_path):
    with pytest.raises(InputError, match="unknown output nope: the outputs are bag, detections, masks"):
        predict(detector, PredictSpec(frames, tmp_path / "out", sinks=("nope",)))
    assert not (tmp_path / "out").exists()


class Toy:
    """A toy source: frames in memory, the second unreadable, two sequences."""

    resume, total = "never", 4

    def __init__(self, images):
        self.images, self.closed = images, False

    def __iter__(self):
        def broken():
            raise InputError("frame b: unreadable")

        for k, image in enumerate(self.images):
            read = broken if k == 1 else (lambda image=image: image)
            yield Frame("abcd"[k], k, None, sequence="one" if k < 2 else "two", read=read)

    def finish(self, run):
        pass

    def close(self):
        self.closed = True


class Collect:
    def __init__(self):
        self.written, self.committed, self.aborted = [], False, False

    def done(self, frame):
        return False

    def begin(self, kept):
        pass

    def write(self, frame, detection):
        self.written.append((frame.name, detection.labels.shape))

    def commit(self):
        self.committed = True

    def abort(self):
        self.aborted = True


def test_a_toy_source_runs_through_the_loop_its_failures_named_and_its_sequences_reset(detector):
    images = [s.image for s in generate_scenes(1, 4, (80, 60))]
    seen = []

    class Recording:  # the detector, with the loop's own resets counted
        config = detector.config

        def detect(self, image, **inputs):
            return detector.detect(image, **inputs)

        def reset(self):
            seen.append("reset")
            detector.reset()

    source, sink = Toy(images), Collect()
    run = loop.run(Recording(), source, [sink])
    assert run.written == 3 and run.failed == ["frame b: unreadable"]
    assert sink.written == [("a", (60, 80)), ("c", (60, 80)), ("d", (60, 80))]
    assert sink.committed and not sink.aborted and source.closed
    assert seen == ["reset", "reset"]  # before the first frame, and after the failed one


def test_a_stop_request_ends_the_loop_after_the_frame_in_hand(detector):
    images = [s.image for s in generate_scenes(2, 4, (80, 60))]
    stop, sink = loop.StopOnSignal(), Collect()
    source = Toy(images)

    def request(done, total):
        stop.requested = done == 1

    run = loop.run(detector, source, [sink], stop=stop, progress=request)
    assert run.interrupted and [name for name, _ in sink.written] == ["a"] and sink.committed


def test_an_error_that_is_no_frame_s_aborts_every_sink(detector):
    class Failing(Toy):
        def finish(self, run):
            raise RuntimeError("disk gone")

    sink = Collect()
    with pytest.raises(RuntimeError, match="disk gone"):
        loop.run(detector, Failing([np.zeros((60, 80, 3), np.uint8)] * 4), [sink])
    assert sink.aborted and not sink.committed


def test_a_long_run_names_its_first_failures_and_counts_them_all(detector):
    from wasr.inference.runs import KEPT_FAILURES, PredictRun

    run = PredictRun()
    for k in range(KEPT_FAILURES + 7):
        run.fail(f"frame {k}: unreadable")
    assert run.failures == KEPT_FAILURES + 7 and len(run.failed) == KEPT_FAILURES
    lines, problems, code = run.summary("out", "torch", 1.0, "never")
    assert problems[-1] == f"failed: 7 more frames (only the first {KEPT_FAILURES} are named)" and code == 1
