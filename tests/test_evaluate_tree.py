"""`wasr evaluate` over a tree that `wasr predict SOURCE...` wrote: only finished sources are read, the others named."""

import json
import shutil

import pytest
from typer.testing import CliRunner

from test_predict_many import OPTIONS
from wasr.cli import app
from wasr.data.synthetic import generate_scenes
from wasr.data.synthetic.writers import write_lars
from wasr import LarsOptions, evaluate
from wasr.evaluation.common import EvaluationError
from wasr.inference.many import predict_many
from wasr.outputs import MANIFEST

UNFINISHED = "images/000002-000003"


@pytest.fixture(scope="module")
def lars_tree(tmp_path_factory):
    """A LaRS split of 4 frames predicted in shards of 2 into a tree, and the same masks in one folder."""
    root = tmp_path_factory.mktemp("lars")
    split = write_lars(generate_scenes(3, 4, (96, 72)), root / "split")
    run = predict_many([split / "images"], root / "tree", OPTIONS, shard_frames=2)
    assert run.written == 4 and not run.failed
    flat = root / "flat"
    flat.mkdir()
    for mask in (root / "tree").rglob("*.png"):
        shutil.copy(mask, flat / mask.name)
    return split, root / "tree", flat


def test_a_tree_of_finished_sources_scores_as_one_folder_of_its_masks(lars_tree):
    split, tree, flat = lars_tree
    assert evaluate("lars", split, tree).summary == evaluate("lars", split, flat).summary


def test_an_unfinished_source_is_not_read_and_is_named(lars_tree, tmp_path):
    split, tree, _ = lars_tree
    partial = tmp_path / "tree"
    shutil.copytree(tree, partial)
    manifest = partial / UNFINISHED / MANIFEST  # its worker was killed: its masks are there, its run not done
    manifest.write_text(json.dumps({**json.loads(manifest.read_text()), "complete": False}))
    with pytest.raises(EvaluationError, match=f"2 of 4 prediction files are missing(.|\n)*{partial}: 1 sources did "
                       f"not finish, their predictions are not read: {UNFINISHED} "
                       r"\(rerun the same wasr predict to finish them\)"):
        evaluate("lars", split, partial)
    summary = evaluate("lars", split, partial, LarsOptions(missing="skip")).summary
    assert (summary.scores.frames, summary.missing, summary.unfinished) == (2, 2, [UNFINISHED])
    result = CliRunner().invoke(app, ["evaluate", "--protocol", "lars", "--dataset", str(split), "--predictions",
                                      str(partial), "--out", str(tmp_path / "scores"), "--skip-missing"])
    assert result.exit_code == 0, result.output
    assert f"sources not finished (not read): {UNFINISHED}" in result.stdout
    assert json.loads((tmp_path / "scores" / "summary.json").read_text())["unfinished_sources"] == [UNFINISHED]


def test_two_finished_sources_with_a_mask_of_one_name_are_refused(lars_tree, tmp_path):
    split, tree, _ = lars_tree
    both = tmp_path / "tree"
    shutil.copytree(tree, both)
    listed = json.loads((both / ".wasr-sources.json").read_text())
    shutil.copytree(both / "images" / "000000-000001", both / "again")
    listed["sources"]["again"] = listed["sources"]["images/000000-000001"]
    (both / ".wasr-sources.json").write_text(json.dumps(listed))
    name = sorted(p.name for p in (both / "again").glob("*.png"))[0]
    with pytest.raises(EvaluationError, match=f"the sources images/000000-000001 and again both hold {name}; "
                       "score each source's folder alone"):
        evaluate("lars", split, both)
