"""The package's import graph: no cycle, and every arrow runs down the layers.

files -> data -> models -> inference/postprocess -> evaluation -> CLI/demo, with the
modules the order does not name placed where they belong.  Every module's imports are
read with ``ast`` (function-level and ``TYPE_CHECKING`` ones too), relative imports
resolved; an import may only reach its own part of the package or a lower layer, and
parts of one layer may not import each other.
"""

from __future__ import annotations

import ast
from pathlib import Path

import wasr

PACKAGE = Path(wasr.__file__).parent

#: Lowest first.  A module belongs to the longest prefix listed; parts of one layer are independent.
LAYERS = (
    ("wasr.errors",),
    ("wasr.files", "wasr.image_header"),
    ("wasr.imageio", "wasr.videoio", "wasr.outputs", "wasr.masks", "wasr.palettes"),  # files and formats
    ("wasr.geometry",),
    ("wasr.viz",),
    ("wasr.data",),
    ("wasr.models",),
    ("wasr.postprocess",),
    ("wasr.training", "wasr.inference"),
    ("wasr.evaluation",),
    ("wasr.benchmark", "wasr.demo"),
    ("wasr.cli",),
    ("wasr.__main__",),
    ("wasr",),  # the package itself: the public API, imported on first use
)


def module_name(path: Path) -> str:
    parts = path.relative_to(PACKAGE.parent).with_suffix("").parts
    return ".".join(parts[:-1] if parts[-1] == "__init__" else parts)


def imports(path: Path, package: str) -> set[str]:
    """Every module an import statement anywhere in the file names (``from a import b``: ``a`` and ``a.b``),
    relative imports resolved from ``package``."""
    targets = set()
    for node in ast.walk(ast.parse(path.read_text(), str(path))):
        if isinstance(node, ast.Import):
            targets.update(a.name for a in node.names)
        elif isinstance(node, ast.ImportFrom):
            if node.level:
                base = package.split(".")[:len(package.split(".")) - node.level + 1]
                source = ".".join(base + ([node.module] if node.module else []))
            else:
                source = node.module
            targets.add(source)
            targets.update(f"{source}.{a.name}" for a in node.names)  # `from . import module`
    return targets


def import_graph() -> dict[str, set[str]]:
    """{module: the package's modules it imports}, every import statement anywhere in the module."""
    modules = {module_name(p): p for p in PACKAGE.rglob("*.py")}

    def known(name: str) -> str | None:
        while name and name not in modules:
            name = name.rpartition(".")[0]
        return name or None

    graph = {}
    for name, path in modules.items():
        targets = imports(path, name if path.name == "__init__.py" else name.rpartition(".")[0])
        graph[name] = {t for t in map(known, (t for t in targets if t.split(".")[0] == "wasr"))
                       if t is not None and t != name and t != "wasr"}
    return graph


def place(module: str) -> tuple[int, str]:
    """(layer, part) of a module: the layer of the longest prefix naming it."""
    best = None
    for rank, parts in enumerate(LAYERS):
        for part in parts:
            inside = module == part or (part != "wasr" and module.startswith(part + "."))
            if inside and (best is None or len(part) > len(best[1])):
                best = (rank, part)
    assert best is not None, f"{module} is in no layer of LAYERS: place it"
    return best


def cycles(graph: dict[str, set[str]]) -> list[list[str]]:
    """The strongly connected components of more than one module (Tarjan)."""
    index, low, stack, on_stack, found = {}, {}, [], set(), []

    def visit(v):
        index[v] = low[v] = len(index)
        stack.append(v)
        on_stack.add(v)
        for w in sorted(graph.get(v, ())):
            if w not in index:
                visit(w)
                low[v] = min(low[v], low[w])
            elif w in on_stack:
                low[v] = min(low[v], index[w])
        if low[v] == index[v]:
            component = []
            while True:
                w = stack.pop()
                on_stack.discard(w)
                component.append(w)
                if w == v:
                    break
            if len(component) > 1:
                found.append(sorted(component))

    for v in sorted(graph):
        if v not in index:
            visit(v)
    return found


def wrong_way(graph: dict[str, set[str]]) -> list[str]:
    arrows = []
    for source, targets in sorted(graph.items()):
        (rank, part) = place(source)
        for target in sorted(targets):
            (to_rank, to_part) = place(target)
            if to_part != part and to_rank >= rank:
                arrows.append(f"{source} -> {target}")
    return arrows


def test_the_graph_is_read_whole():
    graph = import_graph()
    assert "wasr.data.synthetic" in graph["wasr.inference.auto"]  # module level
    assert "wasr.evaluation.report" in graph["wasr.demo.pipeline"]  # inside a function
    assert "wasr.models.card" in graph["wasr.models.contract"]  # relative
    assert "wasr.models.catalog.baselines" in graph["wasr.models.catalog"]  # `from . import baselines`


def test_the_detector_imports_neither_the_scene_generator_nor_nncf():
    """Probe frames come to the Detector from its caller (``.auto``), and int8 models from ``.quantize``."""
    found = imports(PACKAGE / "inference" / "detector.py", "wasr.inference")
    assert "wasr.inference.auto" in found  # the walk sees the detector's imports
    assert not [t for t in found if t.split(".")[0] == "nncf" or t.startswith("wasr.data.synthetic")]


def test_the_import_graph_has_no_cycle():
    assert cycles(import_graph()) == []


def test_every_import_runs_down_the_layers():
    assert wrong_way(import_graph()) == []


def test_the_checks_fail_on_a_cycle_and_a_wrong_way_arrow():
    graph = {"wasr.inference.backends": {"wasr.inference.export"}, "wasr.inference.export": {"wasr.inference.backends"},
             "wasr.inference.benchmark": {"wasr.training.losses"}, "wasr.training.losses": set()}
    assert cycles(graph) == [["wasr.inference.backends", "wasr.inference.export"]]
    assert wrong_way(graph) == ["wasr.inference.benchmark -> wasr.training.losses"]


def test_the_prediction_loop_imports_no_source_or_sink():
    """The loop meets its frames and outputs through protocols: a new source or sink touches it not."""
    reached = import_graph()["wasr.inference.loop"]
    assert reached and not {m for m in reached if m.startswith(("wasr.inference.sources", "wasr.inference.sinks"))}
