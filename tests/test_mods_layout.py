"""The one reader of the MODS layout (wasr.data.mods): its sequences, frames and their paths, coverage,
sequence mapping and offsets file; and no other module of the package spells the layout's names."""

import ast
import json
import shutil
from pathlib import Path

import pytest

from wasr.data import mods as layout_module
from wasr.data.mods import ModsLayout, read_mods_angles
from wasr.errors import InputError
from wasr.evaluation.common import EvaluationError

CASE = Path(__file__).parent / "data" / "toolkit_cases" / "mods"
SRC = Path(layout_module.__file__).parents[1]
FOLDERS = ["synth01-00000000-00000005", "synth02-00000000-00000005", "synth03-00000000-00000005"]


def test_sequences_frames_and_their_paths():
    layout = ModsLayout(CASE)
    assert [seq.folder for seq in layout.sequences] == FOLDERS and len(layout.frames) == 18
    first, second = layout.sequences[:2]
    assert first.calibration == CASE / "calibration" / "calibration-synth01.yaml"
    assert first.ignore_mask is None and second.ignore_mask == CASE / "sequences" / FOLDERS[1] / "ignore_mask.png"
    frame = second.frames[3]
    assert frame.name == "00000003L" and frame.sequence == FOLDERS[1]
    assert frame.image == CASE / "sequences" / FOLDERS[1] / "frames" / "00000003L.jpg"
    assert frame.imu == CASE / "sequences" / FOLDERS[1] / "imus" / "00000003L.png" and frame.imu.is_file()
    assert frame.prediction("pred") == Path("pred") / FOLDERS[1] / "00000003L.png"
    entry = json.loads((CASE / "mods.json").read_text())["dataset"]["sequences"][1]["frames"][3]
    assert (frame.roll, frame.pitch, frame.annotation) == (entry["roll"], entry["pitch"], entry)
    assert not layout.sequences[0].frames[1].exhaustive and frame.exhaustive  # the fixture's non-exhaustive frame
    coverage = layout.coverage_of(frame)
    assert {c["id"] for c in coverage} == {o["id"] for o in entry["obstacles"] if o["type"] != "negative"}
    assert ModsLayout(CASE / "mods.json").frames == layout.frames  # the folder or its mods.json
    assert ModsLayout(CASE, coverage=False).coverage_of(frame) is None
    assert read_mods_angles(CASE / "mods.json")[FOLDERS[1]]["00000003L"] == (entry["roll"], entry["pitch"])


def test_mapping_offsets_and_a_chosen_calibration_folder(tmp_path):
    layout = ModsLayout(CASE, calibration_dir=tmp_path)
    assert layout.sequences[2].calibration == tmp_path / "calibration-synth03.yaml"
    numbers, source = layout.sequence_numbers()
    assert numbers == {folder: k for k, folder in enumerate(FOLDERS, start=1)} and source.endswith("sequence_mapping.txt")
    mine = tmp_path / "mine.txt"
    mine.write_text(f"{FOLDERS[0]} seq40\n")
    assert layout.sequence_numbers(mine) == ({FOLDERS[0]: 40}, str(mine))
    copy = tmp_path / "mods"
    shutil.copytree(CASE, copy)
    (copy / "sequence_mapping.txt").unlink()
    numbers, source = ModsLayout(copy).sequence_numbers()
    assert len(numbers) == 94 and "toolkit" in source  # a real download has no mapping: the toolkit's table
    offsets = layout.offset_table()
    assert set(offsets) == set(FOLDERS) and all(len(v) == 2 for v in offsets.values())
    assert [seq.folder for seq in layout.select([FOLDERS[2]])] == [FOLDERS[2]]
    with pytest.raises(InputError, match="mods.json: no sequence synth09; it has synth01"):
        layout.select(["synth09"])


def test_errors_are_raised_as_the_caller_asks(tmp_path):
    with pytest.raises(EvaluationError, match="not a MODS folder"):
        ModsLayout(tmp_path, error=EvaluationError)
    (tmp_path / "mods.json").write_text('{"dataset": {"sequences": []}}')
    with pytest.raises(EvaluationError, match="mods.json: lists no sequences"):
        ModsLayout(tmp_path, error=EvaluationError)
    copy = tmp_path / "mods"
    shutil.copytree(CASE, copy)
    (copy / "imu_offsets.json").unlink()
    with pytest.raises(EvaluationError, match="imu_offsets.json: not found; offsets='file' reads"):
        ModsLayout(copy, error=EvaluationError).offset_table()


NAMES = {"mods.json", "dextr_coverage.json", "ignore_mask.png", "imu_offsets.json", "sequence_mapping.txt",
         "mods_sequence_mapping.txt"}


def test_no_other_module_spells_the_layout():
    """Every file name of the MODS layout is a constant of wasr.data.mods; the rest of the package uses those."""
    spelt = []
    for path in sorted(SRC.rglob("*.py")):
        if path == Path(layout_module.__file__):
            continue
        for node in ast.walk(ast.parse(path.read_text())):
            if isinstance(node, ast.Constant) and isinstance(node.value, str) and (
                    node.value in NAMES or node.value.startswith("calibration-")):
                spelt.append(f"{path.relative_to(SRC)}:{node.lineno} {node.value!r}")
    assert not spelt, spelt
