"""Every prediction file is checked against the palette, given or detected, and 16-bit PNGs are read
exactly or refused: a mask in the wrong colours never turns into a score (MODS, MODD2, LaRS)."""

import json
import shutil
import subprocess
import sys
from pathlib import Path

import cv2
import numpy as np
import pytest

from wasr.evaluation.predictions import PALETTES, read_prediction
from wasr.imageio import ImageError, read_image, write_image

CASE = Path(__file__).parent / "data" / "toolkit_cases"
MODS = np.array(PALETTES["mods"], np.uint8)


def evaluate(*args):
    return subprocess.run([sys.executable, "-m", "wasr", "evaluate", *args], capture_output=True, text=True)


def recoloured(source: Path, target: Path, write) -> Path:
    """Each prediction of ``source`` (mods palette) as ``write(path, labels)`` writes it under ``target``."""
    for path in sorted(source.rglob("*.png")):
        rgb = read_image(path)
        labels = np.argmax(np.all(rgb[:, :, None, :] == MODS[None, None], axis=3), axis=2).astype(np.uint8)
        write(target / path.relative_to(source), labels)
    return target


def png16(path: Path, array: np.ndarray) -> None:
    path.parent.mkdir(parents=True, exist_ok=True)
    image = cv2.cvtColor(array, cv2.COLOR_RGB2BGR) if array.ndim == 3 else array
    assert cv2.imwrite(str(path), image.astype(np.uint16))


def test_mods_masks_scored_with_an_explicit_lars_palette_are_refused(tmp_path):
    result = evaluate("--dataset", str(CASE / "mods"), "--predictions", str(CASE / "mods_predictions"),
                      "--palette", "lars", "--out", str(tmp_path / "out"))
    assert result.returncode == 2, result.stdout  # today: exit 0 and a made-up F1
    assert "its colours are the mods palette, but the lars palette was given; give mods" in result.stderr
    assert "00000000L.png" in result.stderr and not (tmp_path / "out").exists()
    good = evaluate("--dataset", str(CASE / "mods"), "--predictions", str(CASE / "mods_predictions"),
                    "--palette", "mods", "--out", str(tmp_path / "good"))
    assert good.returncode == 0 and "47.5%" in good.stdout


def test_a_colour_outside_the_palette_is_named_with_its_pixels(tmp_path):
    predictions = tmp_path / "pred"
    shutil.copytree(CASE / "mods_predictions", predictions)
    odd = sorted(predictions.rglob("*.png"))[5]
    rgb = read_image(odd)
    rgb[:4, :5] = (12, 34, 56)  # 20 pixels the toolkit would count as obstacle
    write_image(odd, rgb)
    result = evaluate("--dataset", str(CASE / "mods"), "--predictions", str(predictions), "--out", str(tmp_path / "o"))
    assert result.returncode == 2
    message = " ".join(result.stderr.split())
    assert f"{odd.name}: 20 of 49152 pixels have colours outside the mods palette (the set's, detected from" in message
    assert "(12, 34, 56) (20 px)" in message and "match no known palette" in message


def test_modd2_and_lars_check_the_palette_too(tmp_path):
    result = evaluate("--protocol", "modd2", "--dataset", str(CASE / "modd2"), "--predictions",
                      str(CASE / "modd2_predictions"), "--method", "M", "--palette", "lars", "--out", str(tmp_path / "m"))
    assert result.returncode == 2 and "its colours are the modd2 palette, but the lars palette was given" in result.stderr
    lars = np.array(PALETTES["lars"], np.uint8)
    for path in sorted((CASE / "lars_predictions").glob("*.png")):  # the LaRS predictions in the mods colours
        rgb = read_image(path)
        labels = np.argmax(np.all(rgb[:, :, None, :] == lars[None, None], axis=3), axis=2)
        write_image(tmp_path / "lars_mods" / path.name, MODS[labels])
    result = evaluate("--protocol", "lars", "--dataset", str(CASE / "lars"), "--predictions",
                      str(tmp_path / "lars_mods"), "--out", str(tmp_path / "l"))
    assert result.returncode == 2
    assert "its colours are the mods palette, but the lars palette was given" in result.stderr
    fine = evaluate("--protocol", "lars", "--dataset", str(CASE / "lars"), "--predictions",
                    str(CASE / "lars_predictions"), "--out", str(tmp_path / "fine"))
    assert fine.returncode == 0 and "91.2" in fine.stdout  # a few odd pixels still count as wrong, as LaRS does


def test_16_bit_predictions_give_the_8_bit_numbers_or_are_refused(tmp_path):
    source = CASE / "mods_predictions"
    scaled = recoloured(source, tmp_path / "colour16", lambda p, labels: png16(p, MODS[labels].astype(np.uint16) * 257))
    ids = recoloured(source, tmp_path / "labels16", lambda p, labels: png16(p, labels))
    for predictions in (scaled, ids):
        out = tmp_path / f"out-{predictions.name}"
        result = evaluate("--dataset", str(CASE / "mods"), "--predictions", str(predictions), "--out", str(out))
        assert result.returncode == 0, result.stderr
        o = json.loads((out / "summary.json").read_text())["obstacles"]["overall"]
        assert (o["tp"], o["fp"], o["fn"], round(100 * o["f1"], 1)) == (14, 19, 12, 47.5)
    odd = sorted(scaled.rglob("*.png"))[0]
    png16(odd, MODS[np.ones((192, 256), int)].astype(np.uint16) * 250)  # not 8-bit colours scaled
    result = evaluate("--dataset", str(CASE / "mods"), "--predictions", str(scaled), "--out", str(tmp_path / "x"))
    assert result.returncode == 2 and f"{odd.name}: a 16-bit colour PNG whose colours are not 8-bit" in result.stderr


def test_label_values_that_are_no_class_are_refused_for_mods(tmp_path):
    labels = recoloured(CASE / "mods_predictions", tmp_path / "labels", write_image)
    odd = sorted(labels.rglob("*.png"))[2]
    mask = cv2.imread(str(odd), cv2.IMREAD_UNCHANGED)
    mask[:3, :] = 4  # MaSTr1325's "unknown": no class of a prediction
    write_image(odd, mask)
    result = evaluate("--dataset", str(CASE / "mods"), "--predictions", str(labels), "--out", str(tmp_path / "o"))
    assert result.returncode == 2, result.stdout  # today: counted as obstacle, exit 0
    assert f"{odd.name}: label values 4 (768 px) are no class (class ids are 0 obstacle, 1 water, 2 sky)" in result.stderr


def test_read_prediction_counts_odd_pixels_wrong_for_lars_but_not_a_foreign_file(tmp_path):
    lars = np.array(PALETTES["lars"], np.uint8)
    rgb = lars[np.ones((10, 10), int)]
    rgb[0, 0] = (1, 2, 3)
    write_image(tmp_path / "a.png", rgb)
    labels = read_prediction(tmp_path / "a.png", "lars", outside="wrong")
    assert labels[0, 0] == 255 and (labels.reshape(-1)[1:] == 1).all()
    with pytest.raises(ImageError, match=r"a.png: 1 of 100 pixels have colours outside the lars palette \(given\)"):
        read_prediction(tmp_path / "a.png", "lars")
    rgb[:6] = (1, 2, 3)
    write_image(tmp_path / "b.png", rgb)
    with pytest.raises(ImageError, match="b.png: 60 of 100 pixels"):  # mostly no palette colour: refused
        read_prediction(tmp_path / "b.png", "lars", outside="wrong")
    write_image(tmp_path / "c.png", MODS[np.zeros((10, 10), int)])  # all obstacle: still the mods palette
    assert (read_prediction(tmp_path / "c.png") == 0).all()
