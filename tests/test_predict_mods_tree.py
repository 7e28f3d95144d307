"""A MODS folder in `wasr predict SOURCE...` (wasr.predict_many): a task per sequence, whose masks lie where the run
of the whole folder puts them; `wasr evaluate --protocol mods` over the tree reads the finished sequences only."""

import json
import shutil
from dataclasses import replace

import pytest
from typer.testing import CliRunner

from test_predict_many import OPTIONS, tree_files
from wasr.cli import app
from wasr.data.synthetic import generate_sequence
from wasr.data.synthetic.writers import write_mods
from wasr.errors import InputError
from wasr.inference.detector import Detector
from wasr.inference.many import predict_many
from wasr.inference.predict import predict
from wasr.inference.spec import PredictSpec
from wasr.outputs import MANIFEST, SOURCES

SEQUENCES = [f"synth0{k}-00000000-00000001" for k in (1, 2, 3)]


def masks(root) -> dict[str, bytes]:
    """The mask files below ``root`` by their relative path, with their bytes."""
    return {name: data for name, data in tree_files(root).items() if name.endswith(".png")}


@pytest.fixture(scope="module")
def mods_set(tmp_path_factory):
    """A MODS folder of 3 sequences of 2 frames, predicted whole by one run (``one/mods``) and as a tree of a task
    per sequence (``tree``)."""
    root = tmp_path_factory.mktemp("modstree")
    dataset = write_mods([generate_sequence(k, 2, (64, 48)) for k in range(3)], root / "mods")
    detector = Detector("wasr_resnet18", backend="torch", device="cpu", size=(64, 48))
    single = predict(detector, PredictSpec(dataset, root / "one" / "mods", layout="mods"))
    assert single.written == 6
    run = predict_many([dataset], root / "tree", OPTIONS, layout="mods")
    return dataset, root / "one", root / "tree", run


def test_each_sequence_is_a_task_whose_masks_are_the_whole_run_s(mods_set):
    dataset, one, tree, run = mods_set
    assert sorted(run.runs) == [f"mods/{s}" for s in SEQUENCES] and not run.failed and run.written == 6
    assert masks(tree / "mods") == masks(one / "mods") and len(masks(one / "mods")) == 6  # same paths, same bytes
    listed = json.loads((tree / SOURCES).read_text())
    assert listed["sources"] == {f"mods/{s}": str(dataset) for s in SEQUENCES}
    assert listed["folders"] == {f"mods/{s}": s for s in SEQUENCES}
    settings = json.loads((tree / "mods" / SEQUENCES[1] / MANIFEST).read_text())["settings"]
    assert settings["sequence"] == SEQUENCES[1]


def test_a_stride_keeps_in_each_sequence_what_the_whole_run_keeps(mods_set, tmp_path):
    """Every 3rd frame of the folder (its 6 frames in order): frames 0 and 3, one of synth01 and one of synth02;
    synth03 holds none and is no task."""
    dataset, _, _, _ = mods_set
    detector = Detector("wasr_resnet18", backend="torch", device="cpu", size=(64, 48))
    predict(detector, PredictSpec.from_options(dataset, tmp_path / "one", layout="mods", stride=3))
    run = predict_many([dataset], tmp_path / "tree", OPTIONS, layout="mods", stride=3)
    assert sorted(run.runs) == [f"mods/{s}" for s in SEQUENCES[:2]]
    assert masks(tmp_path / "tree" / "mods") == masks(tmp_path / "one")
    assert sorted(masks(tmp_path / "one")) == [f"{SEQUENCES[0]}/00000000L.png", f"{SEQUENCES[1]}/00000001L.png"]


def test_a_rerun_resumes_each_sequence(mods_set, tmp_path):
    dataset, _, tree, _ = mods_set
    again = tmp_path / "tree"
    shutil.copytree(tree, again)
    before = masks(again)
    killed = again / "mods" / SEQUENCES[1]  # its worker was killed after one frame
    manifest = json.loads((killed / MANIFEST).read_text())
    (killed / MANIFEST).write_text(json.dumps({**manifest, "complete": False}))
    (killed / "00000001L.png").unlink()
    run = predict_many([dataset], again, OPTIONS, layout="mods")
    assert {name: (r.written, r.skipped) for name, r in run.runs.items()} == {
        f"mods/{SEQUENCES[0]}": (0, 2), f"mods/{SEQUENCES[1]}": (1, 1), f"mods/{SEQUENCES[2]}": (0, 2)}
    assert masks(again) == before
    assert json.loads((killed / MANIFEST).read_text())["complete"] is True


def test_a_failing_sequence_is_named_and_the_others_finish(mods_set, tmp_path):
    """A sequence whose frames cannot be read names each of them; one whose folder holds another run's outputs is
    refused by name; the other sequences are written."""
    dataset, _, tree, _ = mods_set
    broken = tmp_path / "mods"
    shutil.copytree(dataset, broken)
    frames = broken / "sequences" / SEQUENCES[1] / "frames"
    for image in frames.iterdir():
        image.write_bytes(b"not an image")
    run = predict_many([broken], tmp_path / "tree", OPTIONS, layout="mods")
    unreadable = [f"{frames / name}: not a readable image (empty, corrupt or an unsupported format)"
                  for name in ("00000000L.jpg", "00000001L.jpg")]
    assert (run.runs[f"mods/{SEQUENCES[1]}"].written, run.runs[f"mods/{SEQUENCES[1]}"].failed) == (0, unreadable)
    lines, problems, code = run.summary()
    assert problems == [f"failed: mods/{SEQUENCES[1]}: {why}" for why in unreadable] and code == 1
    assert lines[0] == f"wrote 4 frames of 3 of 3 sources to {tmp_path / 'tree'}"

    other = tmp_path / "other"  # synth02 holds the outputs of a run at another size
    shutil.copytree(tree, other)
    for sequence in (SEQUENCES[0], SEQUENCES[2]):
        shutil.rmtree(other / "mods" / sequence)
    run = predict_many([dataset], other, replace(OPTIONS, size=(32, 24)), layout="mods")
    assert sorted(run.runs) == [f"mods/{SEQUENCES[0]}", f"mods/{SEQUENCES[2]}"] and run.written == 4
    assert run.failed == {f"mods/{SEQUENCES[1]}": f"{other / 'mods' / SEQUENCES[1]}: holds 'wasr predict' outputs "
                          "made with other settings (size: [64, 48] -> [32, 24]); give --overwrite to replace them "
                          "(only the files wasr wrote there are removed), or choose another --out"}


def test_a_folder_that_is_no_mods_folder_is_one_task_named_when_it_fails(mods_set, tmp_path):
    dataset, _, _, _ = mods_set
    (tmp_path / "empty").mkdir()
    run = predict_many([tmp_path / "empty", dataset], tmp_path / "tree", OPTIONS, layout="mods", max_frames=1)
    assert run.failed == {"empty": f"{tmp_path / 'empty'}: not a MODS folder (no mods.json)"}
    assert sorted(run.runs) == [f"mods/{SEQUENCES[0]}"] and run.written == 1  # --max-frames 1: of the whole folder


def test_a_run_of_one_sequence_is_for_a_mods_folder_and_one_of_its_sequences(mods_set, tmp_path):
    dataset, _, _, _ = mods_set
    with pytest.raises(InputError, match=r"^sequence 'synth01': a run of one sequence is for a MODS folder "
                       r"\(--source-layout mods\)$"):
        PredictSpec(dataset, tmp_path / "out", mods_sequence="synth01")
    detector = Detector("wasr_resnet18", backend="torch", device="cpu", size=(64, 48))
    with pytest.raises(InputError, match=f"^{dataset / 'mods.json'}: no sequence synth09; it has {SEQUENCES[0]}, "):
        predict(detector, PredictSpec(dataset, tmp_path / "out", layout="mods", mods_sequence="synth09"))
    assert not (tmp_path / "out").exists()


def evaluate_cli(dataset, predictions, out, *more):
    return CliRunner().invoke(app, ["evaluate", "--protocol", "mods", "--dataset", str(dataset), "--predictions",
                                    str(predictions), "--out", str(out), *map(str, more)])


def test_evaluate_over_the_tree_scores_as_the_whole_run_s_masks(mods_set, tmp_path):
    dataset, one, tree, _ = mods_set
    for name, predictions in (("tree", tree), ("one", one / "mods")):
        result = evaluate_cli(dataset, predictions, tmp_path / name)
        assert result.exit_code == 0, result.output
    summaries = [json.loads((tmp_path / name / "summary.json").read_text()) for name in ("tree", "one")]
    assert summaries[0]["frames"] == 6 and summaries[0] == summaries[1]


def test_evaluate_over_the_tree_reads_finished_sequences_only_and_names_the_others(mods_set, tmp_path):
    dataset, one, tree, _ = mods_set
    partial = tmp_path / "tree"
    shutil.copytree(tree, partial)
    unfinished = f"mods/{SEQUENCES[2]}"
    manifest = json.loads((partial / unfinished / MANIFEST).read_text())  # its masks are there, its run not done
    (partial / unfinished / MANIFEST).write_text(json.dumps({**manifest, "complete": False}))
    result = evaluate_cli(dataset, partial, tmp_path / "scores")
    assert result.exit_code == 2
    error = " ".join(result.stderr.split())  # the terminal's line breaks aside
    assert (f"error: 2 of 6 prediction files are missing, e.g. {partial / SEQUENCES[2] / '00000000L.png'} "
            f"{partial / SEQUENCES[2] / '00000001L.png'} {partial}: 1 sources did not finish, their predictions are "
            f"not read: {unfinished} (rerun the same wasr predict to finish them)") in error
    result = evaluate_cli(dataset, partial, tmp_path / "scores", "--skip-missing")
    assert result.exit_code == 0, result.output
    assert f"sources not finished (not read): {unfinished}" in result.stdout
    summary = json.loads((tmp_path / "scores" / "summary.json").read_text())
    assert (summary["frames"], summary["unfinished_sources"]) == (4, [unfinished])
    two = tmp_path / "two"  # the whole run's masks of the two finished sequences, in one folder
    for sequence in SEQUENCES[:2]:
        shutil.copytree(one / "mods" / sequence, two / sequence, ignore=shutil.ignore_patterns(".*"))
    result = evaluate_cli(dataset, two, tmp_path / "two_scores", "--skip-missing")
    assert result.exit_code == 0, result.output
    expected = json.loads((tmp_path / "two_scores" / "summary.json").read_text())
    assert {k: v for k, v in summary.items() if k != "unfinished_sources"} == expected
