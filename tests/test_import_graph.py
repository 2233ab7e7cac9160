"""The package's import graph has no cycle and no import from a lower layer to a higher one.

The graph is built from the import statements of every module of ``src/choicelfd``: those at
the top, those inside functions and those under ``TYPE_CHECKING`` alike. ``from a.b import c``
is an edge to the module ``a.b.c`` where there is one, else to ``a.b``.

The layers, bottom to top: the acceleration wing (which imports nothing of the package outside
itself) and the private helpers, the classifiers, the paper's maths; the policy
and its presets; the environments, the data, the teachers, the learner (and the policy files),
the tasks; the package root; and the applications (experiments, baselines, web, the command
line). A module may import its own layer or those below it.
"""

from __future__ import annotations

import ast
from pathlib import Path

import pytest

PACKAGE = Path(__file__).resolve().parents[1] / "src" / "choicelfd"

if not PACKAGE.is_dir():  # an installed copy without the source tree
    pytest.skip("the source tree is not beside the tests", allow_module_level=True)

#: The paper's maths, as pure functions and the parts built on them.
MATHS = (
    "confidence",
    "novelty",
    "separability",
    "choice_regions",
    "options",
    "choice",
    "commitment",
    "decision",
    "thresholds",
)

#: Each layer's rank, bottom (0) to top, by the module's first name under ``choicelfd``.
RANKS: dict[str, int] = {
    **dict.fromkeys(("_private",), 0),
    "accel": 0,  # the acceleration wing: it imports nothing of the package outside itself
    "classifiers": 1,
    **dict.fromkeys(MATHS, 2),
    "policy": 3,
    "presets": 3,
    "envs": 4,
    "data": 5,
    "datasets": 5,
    "teachers": 6,
    "learner": 7,
    "policy_file": 7,
    "_policy_spec": 7,  # the policy file's spec: it names the parts a file may hold
    "tasks": 8,
    "plotting": 8,
    "": 9,  # the package root: the public API, over everything but the applications
    "experiments": 10,
    "baselines": 10,
    "web": 10,
    "cli": 10,
}


def module_name(path: Path) -> str:
    """The dotted name of the module at ``path`` (under the package's parent)."""
    parts = list(path.relative_to(PACKAGE.parent).with_suffix("").parts)
    if parts[-1] == "__init__":
        parts.pop()
    return ".".join(parts)


def modules() -> dict[str, Path]:
    """Every module of the package, by its dotted name."""
    return {module_name(p): p for p in sorted(PACKAGE.rglob("*.py"))}


def _imported(node: ast.AST, name: str, is_package: bool, known: dict[str, Path]) -> set[str]:
    """The package's modules one import statement names."""
    out: set[str] = set()
    if isinstance(node, ast.Import):
        for alias in node.names:
            target = alias.name
            while target not in known and "." in target:
                target = target.rpartition(".")[0]
            if target.split(".")[0] == "choicelfd":
                out.add(target)
    elif isinstance(node, ast.ImportFrom):
        if node.level:
            base = name.split(".") if is_package else name.split(".")[:-1]
            base = base[: len(base) - node.level + 1]
            source = ".".join([*base, node.module] if node.module else base)
        else:
            source = node.module or ""
        if source.split(".")[0] == "choicelfd":
            for alias in node.names:
                sub = f"{source}.{alias.name}"
                out.add(sub if sub in known else source)
    return out


def import_graph() -> dict[str, set[str]]:
    """Each module and the package's modules it imports, anywhere in its text."""
    known = modules()
    graph: dict[str, set[str]] = {}
    for name, path in known.items():
        tree = ast.parse(path.read_text(encoding="utf-8"))
        targets: set[str] = set()
        for node in ast.walk(tree):
            targets |= _imported(node, name, path.name == "__init__.py", known)
        graph[name] = targets - {name}
    return graph


def rank(module: str) -> int:
    """The layer of ``module``."""
    first = module.split(".")[1] if "." in module else ""
    if first in RANKS:
        return RANKS[first]
    if first.startswith("_"):
        return RANKS["_private"]
    raise KeyError(f"{module} is in no layer: add it to RANKS")


def cycles(graph: dict[str, set[str]]) -> list[list[str]]:
    """The strongly connected components of more than one module (Tarjan's algorithm)."""
    index: dict[str, int] = {}
    low: dict[str, int] = {}
    stack: list[str] = []
    on_stack: set[str] = set()
    found: list[list[str]] = []

    def visit(v: str) -> None:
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


def test_every_module_is_in_a_layer() -> None:
    for name in modules():
        rank(name)


def test_the_import_graph_has_no_cycle() -> None:
    found = cycles(import_graph())
    assert not found, "import cycles:\n" + "\n".join(" <-> ".join(c) for c in found)


def test_no_module_imports_a_higher_layer() -> None:
    graph = import_graph()
    upward = [
        f"{a} (layer {rank(a)}) imports {b} (layer {rank(b)})"
        for a, targets in sorted(graph.items())
        for b in sorted(targets)
        if rank(b) > rank(a)
    ]
    assert not upward, "imports from a lower layer to a higher one:\n" + "\n".join(upward)


def test_the_acceleration_wing_imports_nothing_outside_itself() -> None:
    outside = [
        f"{a} imports {b}"
        for a, targets in sorted(import_graph().items())
        if a.startswith("choicelfd.accel")
        for b in sorted(targets)
        if not b.startswith("choicelfd.accel")
    ]
    assert not outside, "the wing must stand alone:\n" + "\n".join(outside)


def test_the_graph_sees_imports_in_functions_and_under_type_checking(tmp_path: Path) -> None:
    # The graph builder itself, on the package's own modules: the root imports the policy
    # only under TYPE_CHECKING, the command line imports the web console inside a function.
    graph = import_graph()
    assert "choicelfd.policy" in graph["choicelfd"]
    assert "choicelfd.web.app" in graph["choicelfd.cli"]
    # and a cycle and an upward edge are found where there are some
    assert cycles({"a": {"b"}, "b": {"c"}, "c": {"a"}, "d": {"a"}}) == [["a", "b", "c"]]
    assert rank("choicelfd.teachers.recording") < rank("choicelfd.tasks.base")
