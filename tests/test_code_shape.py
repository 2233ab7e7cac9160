"""Small units: no source file over 800 lines, no function over 80 lines of code.

A function's length runs from its first decorator (or its ``def``) to its last line, its
docstring aside; nested functions count within the function that holds them and on their own.
The whole package is held to the limits, the policy core included.

Run as a script (``python tests/test_code_shape.py``) to print every file and function over the
limits.
"""

from __future__ import annotations

import ast
from pathlib import Path

import pytest

PACKAGE = Path(__file__).resolve().parents[1] / "src" / "choicelfd"

MAX_FILE_LINES = 800
MAX_FUNCTION_LINES = 80


def sources() -> list[Path]:
    """Every source file of the package, relative to it."""
    return sorted(p.relative_to(PACKAGE) for p in PACKAGE.rglob("*.py"))


def file_lines(path: Path) -> int:
    """The number of lines of the source file ``path`` (relative to the package)."""
    return len((PACKAGE / path).read_text(encoding="utf-8").splitlines())


def _docstring_lines(node: ast.FunctionDef | ast.AsyncFunctionDef) -> int:
    first = node.body[0]
    if (
        isinstance(first, ast.Expr)
        and isinstance(first.value, ast.Constant)
        and isinstance(first.value.value, str)
    ):
        return int(first.end_lineno or first.lineno) - first.lineno + 1
    return 0


def function_lengths(path: Path) -> list[tuple[str, int, int]]:
    """``(qualified name, first line, lines of code)`` of every function in ``path``.

    ``path`` is relative to the package, or absolute.
    """
    tree = ast.parse((PACKAGE / path).read_text(encoding="utf-8"))
    out: list[tuple[str, int, int]] = []

    def visit(node: ast.AST, prefix: str) -> None:
        for child in ast.iter_child_nodes(node):
            if isinstance(child, ast.FunctionDef | ast.AsyncFunctionDef):
                start = min([child.lineno] + [d.lineno for d in child.decorator_list])
                end = int(child.end_lineno or child.lineno)
                length = end - start + 1 - _docstring_lines(child)
                out.append((prefix + child.name, start, length))
                visit(child, f"{prefix}{child.name}.")
            elif isinstance(child, ast.ClassDef):
                visit(child, f"{prefix}{child.name}.")
            else:
                visit(child, prefix)

    visit(tree, "")
    return out


def long_files() -> list[tuple[Path, int]]:
    """The files over :data:`MAX_FILE_LINES`."""
    return [(p, n) for p in sources() if (n := file_lines(p)) > MAX_FILE_LINES]


def long_functions() -> list[tuple[Path, str, int, int]]:
    """The functions over :data:`MAX_FUNCTION_LINES`."""
    return [
        (p, name, line, n)
        for p in sources()
        for name, line, n in function_lengths(p)
        if n > MAX_FUNCTION_LINES
    ]


def test_no_source_file_is_over_800_lines() -> None:
    over = [f"{p}: {n} lines" for p, n in long_files()]
    assert not over, "split these files by concept:\n" + "\n".join(over)


def test_no_function_is_over_80_lines_of_code() -> None:
    over = [f"{p}:{line} {name}: {n} lines" for p, name, line, n in long_functions()]
    assert not over, "split these functions into named steps:\n" + "\n".join(over)


def test_the_measure_counts_code_and_leaves_the_docstring_aside(tmp_path: Path) -> None:
    # The measure itself: a decorated function with a docstring and a nested one.
    source = tmp_path / "probe.py"
    body = "\n".join(f"    x{i} = {i}" for i in range(3))
    source.write_text(
        f'@staticmethod\ndef f():\n    """One.\n\n    Two.\n    """\n{body}\n'
        "    def g():\n        return 1\n    return g\n",
        encoding="utf-8",
    )
    lengths = {name: n for name, _, n in function_lengths(source)}
    assert lengths == {"f": 1 + 1 + 3 + 3, "f.g": 2}


if __name__ == "__main__":
    print(f"files over {MAX_FILE_LINES} lines:")
    for p, n in long_files():
        print(f"  {p}: {n}")
    print(f"functions over {MAX_FUNCTION_LINES} lines of code, docstring aside:")
    for p, name, line, n in long_functions():
        print(f"  {p}:{line} {name}: {n}")
elif not PACKAGE.is_dir():  # an installed copy without the source tree
    pytest.skip("the source tree is not beside the tests", allow_module_level=True)
