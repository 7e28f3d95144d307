"""The evaluation interface: evaluate(protocol, dataset, predictions, options) -> Evaluation, options checked
when they are made, and one writer whose summary.json keeps the layout and values users' scripts read."""

import json
from pathlib import Path

import pytest
from typer.testing import CliRunner

from wasr import LarsOptions, Modd2Options, ModsOptions, evaluate
from wasr.cli import app
from wasr.evaluation.common import EvaluationError
from wasr.evaluation.options import OffsetSource, Palette, Protocol, Rule, SkyHoles, options_for
from wasr.evaluation.report import table, write_report

CASE = Path(__file__).parent / "data" / "toolkit_cases"

# summary.json of the toolkit fixtures as `wasr evaluate` wrote it before the typed summary (main at 5c12c47)
SETS = {
    "mods": ("mods", CASE / "mods", CASE / "mods_predictions", ModsOptions(palette="mods")),
    "mods_corr": ("mods", CASE / "mods", CASE / "mods_predictions", ModsOptions().corrected()),
    "lars": ("lars", CASE / "lars", CASE / "lars_predictions", LarsOptions()),
    "modd2": ("modd2", CASE / "modd2", CASE / "modd2_predictions", Modd2Options(method="M")),
}


def flat(record: dict, prefix: str = "") -> dict:
    out = {}
    for key, value in record.items():
        out.update(flat(value, f"{prefix}{key}.") if isinstance(value, dict) else {f"{prefix}{key}": value})
    return out


@pytest.mark.parametrize("name", SETS)
def test_summary_json_keeps_its_keys_and_values(name, tmp_path):
    protocol, dataset, predictions, options = SETS[name]
    evaluation = evaluate(protocol, dataset, predictions, options)
    paths = write_report(evaluation, tmp_path)
    written = json.loads(paths["summary"].read_text())
    expected = json.loads((CASE / "summaries" / f"{name}-summary.json").read_text())
    assert list(flat(written)) == list(flat(expected))  # the same keys, in the same order
    for key, value in flat(expected).items():
        assert flat(written)[key] == (pytest.approx(value, rel=1e-12) if isinstance(value, float) else value), key
    assert (tmp_path / "sequences.csv").is_file() == (protocol != "lars")


def test_the_typed_summary_is_what_summary_json_holds(tmp_path):
    evaluation = evaluate("mods", CASE / "mods", CASE / "mods_predictions")
    summary = evaluation.summary
    assert summary.protocol is Protocol.MODS and summary.missing == 0 and len(evaluation.frames) == 18
    s = summary.scores
    assert (s.obstacles.tp, s.obstacles.fp, s.obstacles.fn) == (14, 19, 12) and s.danger_zone.tp == 5
    assert sum(seq.frames for seq in summary.sequences.values()) == 18
    assert sum(seq.obstacles.tp for seq in summary.sequences.values()) == s.obstacles.tp
    record = json.loads(write_report(evaluation, tmp_path)["summary"].read_text())
    assert record["obstacles"]["danger_zone"]["f1"] == s.danger_zone.f1
    assert record["water_edge"]["mean_error_px"] == s.water_edge.mean_error_px
    assert "47.5%" in table(summary) and "30.3%" in table(summary).splitlines()[2]


def test_options_take_the_cli_words_and_name_a_wrong_one():
    options = ModsOptions(palette="mods", offsets="none", horizon_test="corrected", calibration="cal")
    assert options.palette is Palette.MODS and options.offsets is OffsetSource.NONE
    assert options.horizon_test is Rule.CORRECTED and options.overshoot is Rule.TOOLKIT
    assert options.calibration == Path("cal")
    with pytest.raises(EvaluationError, match=r"overshoot 'fixed': choose toolkit, corrected"):
        ModsOptions(overshoot="fixed")
    with pytest.raises(EvaluationError, match=r"palette 'rgb': choose auto, lars, mods, modd2"):
        Modd2Options(palette="rgb")
    with pytest.raises(EvaluationError, match="picks the toolkit's offsets; offsets='file' uses none"):
        ModsOptions(offsets="file", mapping="mapping.txt")
    with pytest.raises(EvaluationError, match="workers 0: give a whole number"):
        LarsOptions(workers=0)
    assert LarsOptions(palette="auto").palette is Palette.LARS  # LaRS reads its own colours, as its evaluator


def test_corrected_fixes_every_quirk_of_its_protocol():
    fixed = ModsOptions(workers=3).corrected()
    assert (fixed.horizon_test, fixed.overshoot, fixed.edge_reference) == (Rule.CORRECTED,) * 3 and fixed.workers == 3
    assert Modd2Options().corrected().sky_holes is SkyHoles.ENCLOSED
    with pytest.raises(EvaluationError, match="the LaRS evaluator has no quirk to correct"):
        LarsOptions().corrected()


def test_options_for_takes_what_a_protocol_has_and_names_what_it_has_not():
    assert options_for("modd2", True, method="M", palette="auto", offsets=None, rectified=False) == Modd2Options(
        method="M", sky_holes="enclosed")
    with pytest.raises(EvaluationError, match=r"method: not an option of the mods protocol \(it takes palette"):
        options_for("mods", method="M")
    with pytest.raises(EvaluationError, match=r"protocol 'mod': choose mods, modd2, lars"):
        options_for("mod")


def test_evaluate_refuses_another_protocols_options():
    with pytest.raises(EvaluationError, match="Modd2Options are not options of the mods protocol; give ModsOptions"):
        evaluate("mods", CASE / "mods", CASE / "mods_predictions", Modd2Options())


def test_cli_refuses_an_option_of_another_protocol(tmp_path):
    result = CliRunner().invoke(app, ["evaluate", "--dataset", str(CASE / "mods"), "--predictions",
                                      str(CASE / "mods_predictions"), "--method", "M", "--out", str(tmp_path / "o")])
    assert result.exit_code == 2 and "method: not an option of the mods protocol" in result.stderr
    assert not (tmp_path / "o").exists()
