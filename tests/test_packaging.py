"""The quick start's two commands install and run what the README says they do."""

from __future__ import annotations

import re
import tomllib
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]
EXTRAS = tomllib.loads((ROOT / "pyproject.toml").read_text(encoding="utf-8"))["project"][
    "optional-dependencies"
]
MAKEFILE = (ROOT / "Makefile").read_text(encoding="utf-8")


def _names(requirements: list[str]) -> set[str]:
    return {re.split(r"[\[<>=~! ]", r, maxsplit=1)[0].lower() for r in requirements}


def _recipe(target: str) -> str:
    """The commands of a Makefile target (its tab-indented lines, continuations joined)."""
    m = re.search(rf"^{re.escape(target)}:.*\n((?:\t.*\n)+)", MAKEFILE, flags=re.M)
    assert m, f"no target {target!r} in the Makefile"
    return m.group(1).replace("\\\n", " ")


def test_make_test_runs_the_suite_in_worker_processes_with_one_blas_thread_each():
    assert "pytest-xdist" in _names(EXTRAS["dev"])
    recipe = _recipe("test")
    assert re.search(r"pytest .*-n ", recipe), recipe
    assert "OPENBLAS_NUM_THREADS=1" in recipe and "OMP_NUM_THREADS=1" in recipe


def _dry_run(target: str, tmp_path: Path) -> str:
    """What ``make TARGET`` would run in a fresh clone (no .venv yet), without running it."""
    import shutil
    import subprocess

    if shutil.which("make") is None:
        pytest.skip("make is not installed")
    for name in ("Makefile", "pyproject.toml"):
        shutil.copy(ROOT / name, tmp_path / name)
    done = subprocess.run(
        ["make", "-n", target], cwd=tmp_path, capture_output=True, text=True, check=True
    )
    return done.stdout


def test_make_reproduce_installs_only_what_the_reproduction_needs(tmp_path):
    commands = _dry_run("reproduce", tmp_path)
    installs = re.findall(r'pip install --quiet -e "\.\[([^\]]*)\]"', commands)
    assert installs == ["experiments,plot"], commands
    assert "choicelfd reproduce" in commands
    needed = _names(EXTRAS["experiments"]) | _names(EXTRAS["plot"])
    assert {"matplotlib", "joblib", "tqdm"} <= needed
    assert not needed & {"pytest", "ruff", "mypy", "playwright", "dask", "minari"}


def test_make_test_installs_the_dev_extra(tmp_path):
    commands = _dry_run("test", tmp_path)
    assert re.findall(r'pip install --quiet -e "\.\[([^\]]*)\]"', commands) == ["dev"], commands
    assert "pytest" in commands
