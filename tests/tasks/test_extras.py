"""The repository's tasks import without their simulators, and name the extra when called."""

from __future__ import annotations

import sys

import pytest

import choicelfd.tasks as tasks
from choicelfd._extras import MissingExtraError


@pytest.mark.parametrize(
    ("make", "module"),
    [
        (lambda: tasks.minigrid_task(), "minigrid"),
        (lambda: tasks.minigrid_task("empty"), "minigrid"),
        (lambda: tasks.highway_task(), "highway_env"),
    ],
)
def test_a_task_without_its_simulator_names_the_domains_extra(make, module, monkeypatch):
    monkeypatch.setitem(sys.modules, module, None)
    with pytest.raises(MissingExtraError, match=r"pip install 'choicelfd\[domains\]'"):
        make()


def test_the_tasks_package_imports_without_the_simulators(tmp_path):
    import subprocess

    code = (
        "import sys; sys.modules['minigrid'] = None; sys.modules['highway_env'] = None\n"
        "from choicelfd.tasks import highway_task, minigrid_task, obstacle_task\n"
        "obstacle_task()\n"
        "print('ok')\n"
    )
    done = subprocess.run(
        [sys.executable, "-c", code], capture_output=True, text=True, check=False, cwd=tmp_path
    )
    assert done.stdout == "ok\n", done.stderr
