"""The console of a task other than the obstacle: MiniGrid over HTTP, its frames, its actions."""

from __future__ import annotations

import io
import sys
import warnings
from collections.abc import Iterator
from pathlib import Path
from typing import Any

import numpy as np
import pytest

pytest.importorskip("minigrid")
pytest.importorskip("httpx")
pytest.importorskip("fastapi")

with warnings.catch_warnings():  # starlette's notice about httpx's successor
    warnings.simplefilter("ignore")
    from fastapi.testclient import TestClient

from choicelfd._extras import MissingExtraError
from choicelfd.web import TaskConsole, TaskSessionStore, open_console
from choicelfd.web.app import create_app
from choicelfd.web.task_console import action_keys, console_task

pytestmark = pytest.mark.filterwarnings("ignore::UserWarning")  # GMM on integer grid states


@pytest.fixture
def minigrid(session_path: Path) -> Iterator[TaskConsole]:
    console = open_console(session_path, domain="minigrid-empty", seed=0)
    assert isinstance(console, TaskConsole)
    yield console
    console.close()
    console.store.close()


def _client(console: Any) -> TestClient:
    return TestClient(create_app(console), base_url="http://127.0.0.1")


def _teach(client: TestClient, console: TaskConsole, steps: int) -> dict[str, Any]:
    """Drive the session as a teacher who knows the optimal moves (the task's oracle)."""
    task = console.task
    rng = np.random.default_rng(1)
    st = client.post("/api/reset", json={}).json()
    for _ in range(steps):
        if st["phase"] == "done":
            st = client.post("/api/reset", json={}).json()
        best = sorted(task.valid(console.env))  # what is right where the robot decides
        st = client.post("/api/step", json={}).json()
        if st["phase"] == "asking":
            name = task.name_of(best[int(rng.integers(len(best)))])
            r = client.post(
                "/api/demonstrate", json={"action": name, "request": st["request"]["id"]}
            )
            assert r.status_code == 200, r.text
            st = r.json()
        elif st["last_step"]["source"] == "autonomous" and st["last_step"]["action"] not in {
            task.name_of(a) for a in best
        }:
            r = client.post(
                "/api/correct",
                json={"action": task.name_of(best[0]), "step": st["last_step"]["id"]},
            )
            assert r.status_code == 200, r.text
            st = r.json()
            assert st["last_step"]["source"] == "cd"
    return st


def test_ask_demonstrate_step_then_restart_replays_the_policy(
    minigrid: TaskConsole, session_path: Path
) -> None:
    with _client(minigrid) as client:
        st = client.post("/api/reset", json={}).json()
        st = client.post("/api/step", json={}).json()
        assert st["phase"] == "asking" and st["request"]["reason"] == "no_data"
        wrong = client.post("/api/demonstrate", json={"action": "JUMP", "request": "0-0"})
        assert wrong.status_code == 422
        assert "'LEFT', 'RIGHT', 'FORWARD'" in wrong.json()["error"]["message"]
        st = client.post("/api/demonstrate", json={"action": "forward", "request": "0-0"}).json()
        assert st["last_step"]["action"] == "FORWARD" and st["last_step"]["source"] == "ce"
        assert st["t"] == 1 and st["counts"]["demonstrations"] == 1
        st = _teach(client, minigrid, 60)
        # A strict teacher also corrects a right move it would not have made: the policy is
        # calibrated, so the lenient one above may never need to correct it.
        for _ in range(200):
            if st["phase"] == "done":
                st = client.post("/api/reset", json={}).json()
            st = client.post("/api/step", json={}).json()
            if st["phase"] == "asking":
                req = st["request"]["id"]
                st = client.post("/api/demonstrate", json={"action": "LEFT", "request": req}).json()
            elif st["last_step"]["source"] == "autonomous":
                other = "LEFT" if st["last_step"]["action"] != "LEFT" else "RIGHT"
                step = st["last_step"]["id"]
                st = client.post("/api/correct", json={"action": other, "step": step}).json()
                break
        records = client.get("/api/records").json()
    counts = st["counts"]
    assert counts["ce"] > 0 and counts["autonomous"] > 0 and counts["cd"] > 0
    assert len(records["demonstrations"]) == counts["demonstrations"]
    assert records["domain"] == "minigrid-empty" and records["actions"] == [
        "LEFT",
        "RIGHT",
        "FORWARD",
    ]
    assert st["trials"]["succeeded"] > 0
    # Every demonstration is in the file: a new console on it fits the same policy.
    X = minigrid.learner.X_
    before = [minigrid.learner.policy_.decide(x) for x in X]
    minigrid.close()
    minigrid.store.close()
    again = open_console(session_path, seed=5)  # the session's own domain and seed
    try:
        assert isinstance(again, TaskConsole) and again.store.seed == 0
        np.testing.assert_array_equal(again.learner.X_, X)
        assert again.learner.y_ == minigrid.learner.y_
        after = [again.learner.policy_.decide(x) for x in X]
        assert [(d.label, d.confidence, d.autonomous) for d in after] == [
            (d.label, d.confidence, d.autonomous) for d in before
        ]
    finally:
        again.close()
        again.store.close()


def test_the_state_has_the_same_entries_before_and_after_the_first_answer(
    minigrid: TaskConsole,
) -> None:
    before = minigrid.reset()
    assert before["policy"]["choices"] == [] and before["policy"]["labels"] == []
    assert before["phase"] == "ready" and before["last_step"] is None
    asking = minigrid.step()
    assert asking["phase"] == "asking" and asking["request"]["reason"] == "no_data"
    name = minigrid.task.name_of(minigrid.task.actions[0])
    after = minigrid.demonstrate(name, asking["request"]["id"])
    assert set(after) == set(before) and set(after["policy"]) == set(before["policy"])
    assert after["policy"]["choices"] == [[name]]
    assert after["last_step"]["source"] == "ce" and after["last_step"]["action"] == name


def test_the_frame_is_a_png_of_the_environments_size(minigrid: TaskConsole) -> None:
    image = pytest.importorskip("PIL.Image")
    with _client(minigrid) as client:
        client.post("/api/reset", json={})
        first = client.get("/api/frame")
        assert first.status_code == 200 and first.headers["content-type"] == "image/png"
        assert first.content.startswith(b"\x89PNG\r\n\x1a\n")
        frame = np.asarray(minigrid.env.render())
        decoded = np.asarray(image.open(io.BytesIO(first.content)))
        assert decoded.shape == frame.shape == (192, 192, 3)  # 6 x 6 tiles of 32 pixels
        np.testing.assert_array_equal(decoded, frame)
        st = client.post("/api/step", json={}).json()
        client.post("/api/demonstrate", json={"action": "LEFT", "request": st["request"]["id"]})
        turned = client.get("/api/frame").content
        assert turned != first.content  # the agent turned: a new frame
        assert client.get("/api/map").json()["error"]["code"] == "not_found"


def test_action_names_are_on_the_buttons_and_keys(minigrid: TaskConsole) -> None:
    with _client(minigrid) as client:
        page = client.get("/")
        assert page.status_code == 200 and "/static/task.js" in page.text
        assert client.get("/static/task.js").status_code == 200
        st = client.get("/api/state").json()
    assert st["domain"] == "minigrid-empty" and st["phase"] == "idle"
    assert st["actions"] == [
        {"name": "LEFT", "keys": ["ArrowLeft", "1"]},
        {"name": "RIGHT", "keys": ["ArrowRight", "2"]},
        {"name": "FORWARD", "keys": ["ArrowUp", "3"]},
    ]


def test_action_keys_give_an_arrow_only_where_one_name_says_it() -> None:
    names = ["LANE_LEFT", "IDLE", "LANE_RIGHT", "FASTER", "SLOWER"]
    assert action_keys(names) == [
        ["ArrowLeft", "1"],
        ["2"],
        ["ArrowRight", "3"],
        ["ArrowUp", "4"],
        ["ArrowDown", "5"],
    ]
    assert action_keys(["LEFT", "TURN_LEFT", "x"]) == [["1"], ["2"], ["3"]]
    assert action_keys([f"a{i}" for i in range(11)])[9:] == [[], []]


def test_a_session_of_another_domain_is_refused(minigrid: TaskConsole, session_path: Path) -> None:
    minigrid.close()
    minigrid.store.close()
    with pytest.raises(
        ValueError, match="holds a session of the domain 'minigrid-empty', not 'minigrid'"
    ):
        open_console(session_path, domain="minigrid")
    with pytest.raises(
        ValueError, match="holds a session of the domain 'minigrid-empty', not 'obstacle'"
    ):
        open_console(session_path, domain="obstacle")
    with pytest.raises(ValueError, match="unknown domain 'chess'"):
        open_console(session_path.with_name("new.sqlite"), domain="chess")
    assert not session_path.with_name("new.sqlite").exists()


def test_a_missing_extra_is_one_clear_error_and_leaves_no_file(
    monkeypatch: pytest.MonkeyPatch, session_path: Path
) -> None:
    monkeypatch.setitem(sys.modules, "highway_env", None)  # import highway_env fails
    with pytest.raises(MissingExtraError, match=r"pip install 'choicelfd\[domains\]'"):
        open_console(session_path, domain="highway")
    assert not session_path.exists()


def test_an_environment_without_frames_is_refused(session_path: Path) -> None:
    from choicelfd.tasks.minigrid import minigrid_task

    task = minigrid_task("empty")  # render_mode None
    store = TaskSessionStore(
        session_path, domain=task.name, actions=[task.name_of(a) for a in task.actions]
    )
    try:
        with pytest.raises(ValueError, match="render_mode='rgb_array'"):
            TaskConsole(store, task)
    finally:
        store.close()


def test_highway_smoke(session_path: Path) -> None:
    pytest.importorskip("highway_env")
    image = pytest.importorskip("PIL.Image")
    console = open_console(session_path, domain="highway", seed=0)
    try:
        with _client(console) as client:
            st = client.post("/api/reset", json={}).json()
            assert [a["name"] for a in st["actions"]] == [
                "LANE_LEFT",
                "IDLE",
                "LANE_RIGHT",
                "FASTER",
                "SLOWER",
            ]
            assert len(st["features"]) == 10
            st = client.post("/api/step", json={}).json()
            st = client.post(
                "/api/demonstrate", json={"action": "IDLE", "request": st["request"]["id"]}
            ).json()
            assert st["t"] == 1 and st["counts"]["ce"] == 1
            png = client.get("/api/frame").content
        assert np.asarray(image.open(io.BytesIO(png))).shape == (150, 600, 3)
    finally:
        assert isinstance(console, TaskConsole)
        console.close()
        console.store.close()


def test_console_task_names_the_domains() -> None:
    with pytest.raises(ValueError, match="unknown domain 'chess'"):
        console_task("chess")
    assert console_task("minigrid").name == "minigrid"
    assert console_task("obstacle").name == "obstacle"  # one console for every domain


def test_a_task_of_your_own(session_path: Path) -> None:
    import dataclasses

    from choicelfd.tasks.minigrid import minigrid_task

    mine = dataclasses.replace(minigrid_task("empty", size=5, render_mode="rgb_array"), name="mine")
    console = open_console(session_path, task=mine)
    assert isinstance(console, TaskConsole)
    st = console.reset()
    st = console.demonstrate("RIGHT", console.step()["request"]["id"])
    assert st["domain"] == "mine" and st["counts"]["demonstrations"] == 1
    console.close()
    console.store.close()
    with pytest.raises(ValueError, match=r"taught on the task 'mine'.*serve\(path, task=task\)"):
        open_console(session_path)
    again = open_console(session_path, task=mine)
    try:
        assert again.learner.n_demonstrations == 1
    finally:
        assert isinstance(again, TaskConsole)
        again.close()
        again.store.close()
    # One console for every domain: the obstacle task is taught as any other.
    from choicelfd.tasks import obstacle_task

    obstacle = open_console(session_path.with_name("o.sqlite"), task=obstacle_task())
    try:
        assert obstacle.state()["actions"] == ["F", "L", "R"] and obstacle.view.page == "index.html"
    finally:
        obstacle.close()
        obstacle.store.close()


@pytest.mark.slow  # a real server process: about 10 s of it is importing choicelfd
def test_kill_9_of_a_minigrid_server_loses_nothing_acknowledged(session_path: Path) -> None:
    from web_helpers import Server

    acked: list[tuple[tuple[float, ...], str, str]] = []
    server = Server(session_path, "--domain", "minigrid-empty")
    try:
        st = server.post("/api/reset", {})
        # 30 steps: the calibrated policy asks until its demonstrations can show its risk held
        for _ in range(30):
            if st["phase"] == "done":
                st = server.post("/api/reset", {})
            st = server.post("/api/step", {})
            if st["phase"] == "asking":
                req = st["request"]
                st = server.post("/api/demonstrate", {"action": "FORWARD", "request": req["id"]})
                acked.append((tuple(req["state"]), "FORWARD", "ce"))
            elif st["last_step"]["action"] != "LEFT":
                seen = tuple(server.http.get("/api/records").json()["steps"][-1]["state"])
                last = st["last_step"]
                st = server.post("/api/correct", {"action": "LEFT", "step": last["id"]})
                acked.append((seen, "LEFT", "cd"))
        before = server.http.get("/api/state").json()
    finally:
        server.kill()  # SIGKILL: no clean close
    with TaskSessionStore(session_path) as store:
        rows = [(d.state, d.action, d.source) for d in store.demonstrations()]
    assert rows == acked and {s for *_, s in acked} == {"ce", "cd"}
    again = open_console(session_path)  # its own domain, from the file
    try:
        after = again.state()
    finally:
        assert isinstance(again, TaskConsole)
        again.close()
        again.store.close()
    assert after["domain"] == "minigrid-empty"
    assert after["counts"] == before["counts"] and after["policy"] == before["policy"]
