"""The README's and docs/'s commands: every `wasr` line parses against the real CLI, and the walk-through runs."""

import re
import shlex
import subprocess
import sys
from pathlib import Path

import pytest
from typer.main import get_command

from wasr.cli import app

ROOT = Path(__file__).resolve().parents[1]


PAGES = [ROOT / "README.md", *sorted((ROOT / "docs").glob("*.md"))]


def readme_commands() -> list[list[str]]:
    """Every `wasr ...` command in the shell blocks of the README and docs/, continuation lines joined, comments
    dropped."""
    text = "\n".join(page.read_text() for page in PAGES)
    commands = []
    for block in re.findall(r"```(?:bash|sh)\n(.*?)```", text, re.S):
        for line in block.replace("\\\n", " ").splitlines():
            words = shlex.split(line, comments=True)
            if words and words[0] == "wasr":
                commands.append(words[1:])
    return commands


def test_the_readme_is_short_and_links_every_page_of_docs():
    """A newcomer's README (under 300 lines) that leads to every reference page, and every link it has resolves."""
    text = (ROOT / "README.md").read_text()
    assert len(text.splitlines()) < 300
    links = set(re.findall(r"\]\(([^)#]+)\)", text))
    assert {f"docs/{page.name}" for page in PAGES[1:]} <= links
    assert all((ROOT / link).exists() for link in links), sorted(link for link in links if not (ROOT / link).exists())


def test_the_readme_shows_the_commands_users_need():
    names = {words[0] for words in readme_commands()}
    assert names >= {"demo", "predict", "train", "evaluate", "export", "benchmark", "horizon", "synth", "inspect"}


@pytest.mark.parametrize("words", readme_commands(), ids=lambda w: " ".join(w)[:60])
def test_every_readme_command_parses(words):
    group = get_command(app)
    context = group.make_context("wasr", list(words))
    command = group.get_command(context, words[0])
    assert command is not None, f"wasr {words[0]}: no such command"
    command.make_context(words[0], list(words[1:]), parent=context)  # raises on unknown or missing options


def test_the_commands_table_lists_every_command():
    text = (ROOT / "README.md").read_text()
    table = set(re.findall(r"^\| `wasr ([a-z0-9-]+)", text, re.M))
    assert table == set(get_command(app).commands)


def test_the_walk_through_runs(tmp_path):
    """The README's "your own frames" walk-through, on generated frames instead of a camera's."""
    script = re.search(r"<!-- walk-through -->\n```bash\n(.*?)```", (ROOT / "README.md").read_text(), re.S).group(1)
    import wasr as package

    package.save_weights(package.build_model("ewasr_resnet18"), tmp_path / "runs/demo/train/synthetic/final.safetensors")
    wasr = f"{shlex.quote(sys.executable)} -m wasr"
    result = subprocess.run(["bash", "-euo", "pipefail", "-c", re.sub(r"^wasr ", wasr + " ", script, flags=re.M)],
                            cwd=tmp_path, capture_output=True, text=True, timeout=600)
    assert result.returncode == 0, result.stdout[-2000:] + result.stderr[-3000:]
    assert len(list((tmp_path / "pred").glob("*.png"))) == len(list((tmp_path / "pred" / "overlays").glob("*.jpg"))) == 4
    assert (tmp_path / "pred" / "detections.jsonl").read_text().count("\n") == 4
    assert (tmp_path / "eval" / "summary.json").is_file() and (tmp_path / "model.onnx").is_file()
