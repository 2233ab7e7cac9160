"""What the first page of ``choicelfd teach`` waits for (``python benchmarks/console_startup.py``).

Each scenario starts a real ``choicelfd teach --no-browser --port 0`` (``--repeats`` times, the
median is reported) and times, from the launch: the printed address, the first page (``GET /``
answered 200) and the first state (``GET /api/state``: the console built). A second child process
times the same start-up in steps, each step's own time: ``import choicelfd`` (scikit-learn,
SciPy), the web server's modules (FastAPI, uvicorn), opening the session file, and building the
console (the domain's environment, and the policy refitted on the stored demonstrations).

Scenarios: a new obstacle session, an obstacle session resumed with ``--demos`` stored
demonstrations, and a new highway session (needs the ``domains`` extra; skipped without it).
Target: the first page in under 5 s. Exits 1 when it is missed.
"""

from __future__ import annotations

import argparse
import json
import os
import re
import statistics
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import httpx

_STEPS = """
import json, sys, time
t0 = time.perf_counter()
out = {}
import choicelfd
out["import choicelfd"] = time.perf_counter() - t0
import choicelfd.web.app
out["import the web server"] = time.perf_counter() - t0
from choicelfd.web.task_console import console_for, open_store
store, task = open_store(sys.argv[1], domain=sys.argv[2])
out["open the session file"] = time.perf_counter() - t0
console = console_for(store, task)
out["build the console"] = time.perf_counter() - t0
console.close(); store.close()
print(json.dumps(out))
"""


def _fill(path: Path, n: int) -> None:
    """An obstacle session with ``n`` stored demonstrations at random places."""
    import numpy as np

    from choicelfd.envs.oracle import valid_actions
    from choicelfd.web.session import SessionStore

    rng = np.random.default_rng(0)
    with SessionStore(path, seed=0) as store:
        trial = store.begin_trial(seed=1)
        with store.transaction():
            for t in range(n):
                x, y = rng.uniform(-300, 1700), rng.uniform(-600, 600)
                valid = sorted(valid_actions((x, y)))
                store.add_step(
                    trial=trial,
                    t=t,
                    state=(x, y),
                    true_state=(x, y),
                    action=valid[int(rng.integers(len(valid)))],
                    source="ce",
                    valid_actions=frozenset(valid),
                )


def _served(session: Path, domain: str) -> dict[str, float]:
    cli = [sys.executable, "-m", "choicelfd.cli", "teach", "--no-browser", "--port", "0"]
    t0 = time.perf_counter()
    proc = subprocess.Popen(
        [*cli, "--session", str(session), "--domain", domain],
        stdout=subprocess.PIPE,
        stderr=subprocess.DEVNULL,
        text=True,
    )
    try:
        assert proc.stdout is not None
        line = proc.stdout.readline()
        announced = time.perf_counter() - t0
        match = re.search(r"http://\S+/", line)
        if match is None:
            raise RuntimeError(f"choicelfd teach did not start: {line!r}")
        with httpx.Client(base_url=match.group(0), timeout=120) as http:
            http.get("/").raise_for_status()
            page = time.perf_counter() - t0
            http.get("/api/state").raise_for_status()
            state = time.perf_counter() - t0
    finally:
        proc.terminate()
        proc.wait(60)
        if proc.stdout is not None:
            proc.stdout.close()
    return {"address printed": announced, "first page": page, "first state": state}


def _steps(session: Path, domain: str) -> dict[str, float]:
    done = subprocess.run(
        [sys.executable, "-c", _STEPS, str(session), domain],
        capture_output=True,
        text=True,
        check=True,
        env={**os.environ, "SDL_VIDEODRIVER": "offscreen"},
    )
    return dict(json.loads(done.stdout.strip().splitlines()[-1]))


def _median(runs: list[dict[str, float]]) -> dict[str, float]:
    return {k: statistics.median(r[k] for r in runs) for k in runs[0]}


def _durations(cumulative: dict[str, float]) -> dict[str, float]:
    """Each step's own time, from the times since the start."""
    out, before = {}, 0.0
    for key, at in cumulative.items():
        out[key], before = at - before, at
    return out


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--repeats", type=int, default=5)
    parser.add_argument("--demos", type=int, default=300)
    args = parser.parse_args(argv)
    scenarios = [("new obstacle session", "obstacle", 0)]
    scenarios.append((f"obstacle, {args.demos} demonstrations", "obstacle", args.demos))
    try:
        import highway_env  # noqa: F401

        scenarios.append(("new highway session", "highway", 0))
    except ImportError:
        print("highway-env is not installed: the highway scenario is skipped")
    print(f"{os.cpu_count()} CPUs, load average {os.getloadavg()[0]:.1f}, median of {args.repeats}")
    print(
        "| scenario | address printed | first page | first state | import choicelfd | "
        "import the web server | open the session file | build the console |"
    )
    print("|---|---|---|---|---|---|---|---|")
    worst = 0.0
    with tempfile.TemporaryDirectory() as tmp:
        for title, domain, demos in scenarios:
            served, steps = [], []
            for r in range(args.repeats):
                session = Path(tmp) / f"{domain}-{demos}-{r}.sqlite"
                if demos:
                    _fill(session, demos)
                served.append(_served(session, domain))
                if not demos:  # a new session each time
                    session.unlink()
                steps.append(_durations(_steps(session, domain)))
            s, t = _median(served), _median(steps)
            worst = max(worst, s["first page"])
            print(
                f"| {title} | "
                + " | ".join(f"{v:.2f} s" for v in s.values())
                + " | "
                + " | ".join(f"{v:.2f} s" for v in t.values())
                + " |"
            )
    print(f"first page: {worst:.2f} s at the slowest (target: under 5 s)")
    return 0 if worst < 5.0 else 1


if __name__ == "__main__":
    sys.exit(main())
