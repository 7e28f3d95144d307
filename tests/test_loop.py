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


# ---- the water edge simplified (--edge-tolerance)


def test_the_water_edge_is_simplified_per_run_of_columns_and_its_ranges_follow():
    from wasr.postprocess import edge_vertices, postprocess

    cols = np.array([0, 1, 2, 3, 4, 8, 9, 10, 11])  # a gap between columns 4 and 8
    straight = [[float(c), 10.0] for c in cols]
    assert edge_vertices(straight, cols, 1.0) == [0, 4, 5, 8]  # each run's ends: no segment crosses the gap
    assert edge_vertices(straight, cols, 0.0) == list(range(9))
    labels = np.full((60, 100), 2, np.uint8)
    labels[30:] = 1
    labels[20:40, 40:45] = 0  # an obstacle on the edge
    scene = postprocess(labels)
    full, simple = scene.to_dict(), scene.to_dict(1.0)
    assert len(full["water_edge"]) == 100 and simple["water_edge"] == [
        [0.0, 30.0], [39.0, 30.0], [40.0, 40.0], [44.0, 40.0], [45.0, 30.0], [99.0, 30.0]]
    assert all(vertex in full["water_edge"] for vertex in simple["water_edge"])  # vertices kept, never moved


def test_predict_simplifies_the_water_edge_of_every_record_and_names_the_tolerance(detector, frames, tmp_path):
    from wasr.postprocess import EDGE_TOLERANCE

    assert PredictSpec(frames, tmp_path / "x").edge_tolerance == EDGE_TOLERANCE == 1.0  # the default simplifies
    full = predict(detector, PredictSpec(frames, tmp_path / "full", edge_tolerance=0.0))
    simple = predict(detector, PredictSpec(frames, tmp_path / "simple", edge_tolerance=2.0))
    assert full.written == simple.written == 3

    def records(out):
        return [json.loads(line) for line in (out / "detections.jsonl").read_text().splitlines()]

    for a, b in zip(records(tmp_path / "full"), records(tmp_path / "simple")):
        assert len(b["water_edge"]) < len(a["water_edge"]) and all(v in a["water_edge"] for v in b["water_edge"])
        assert a["obstacles"] == b["obstacles"]
    assert json.loads((tmp_path / "simple" / MANIFEST).read_text())["settings"]["edge_tolerance"] == 2.0
    with pytest.raises(InputError, match="--edge-tolerance -1: give the water edge's tolerance in pixels"):
        PredictSpec(frames, tmp_path / "x", edge_tolerance=-1)


def test_a_bag_s_water_edge_messages_carry_the_records_simplified_edge_and_its_ranges(tmp_path):
    from mcap.reader import make_reader
    from mcap_ros2.decoder import DecoderFactory

    from golden_cases import BAG_TOPICS, INPUTS
    from wasr.inference.spec import PredictSpec as Spec

    spec = Spec.from_options(INPUTS / "bag" / "synthetic.mcap", tmp_path / "out", image_topic=BAG_TOPICS[1],
                             imu_topic=BAG_TOPICS[3], camera_info_topic=BAG_TOPICS[5], camera_height=2.0,
                             edge_tolerance=1.5)
    imu_model = Detector("wasr_resnet18_imu", backend="torch", size=(64, 48))
    assert predict(imu_model, spec).written == 3
    records = [json.loads(line) for line in (tmp_path / "out" / "detections.jsonl").read_text().splitlines()]
    with (tmp_path / "out" / "synthetic.wasr.mcap").open("rb") as f:
        reader = make_reader(f, decoder_factories=[DecoderFactory()])
        polygons = [m.polygon.points for _, _, _, m in reader.iter_decoded_messages(topics=["/wasr/water_edge"])]
    for record, points in zip(records, polygons, strict=True):
        assert [[p.x, p.y] for p in points] == record["water_edge"] and len(points) < record["size"][0] / 2
        assert [round(p.z, 3) for p in points] == [d or 0.0 for d in record["edge_distance_m"]]
