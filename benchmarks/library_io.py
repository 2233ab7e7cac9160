"""Loading a large trial library: time and peak traced memory (``python benchmarks/library_io.py``).

A ~200 MB ``choicelfd-trials`` file is made from a recorded library, its trials repeated with
jittered states (so the floats have their usual length) until the file reaches ``--mb``; then
``TrialLibrary.load`` is timed (best of ``--repeats``) and run once more under ``tracemalloc`` for
its peak. The same data is also written as version 1 (the header and the bare trial lines) and
loaded. Target: the peak stays within a few times the library's own arrays, not the file's
Python objects.
"""

from __future__ import annotations

import argparse
import gc
import hashlib
import json
import sys
import tempfile
import time
import tracemalloc
from pathlib import Path

import numpy as np

from choicelfd.data import TrialLibrary
from choicelfd.teachers import record_library


def big_library(mb: float, seed: int = 0) -> TrialLibrary:
    """A library whose version 4 file is about ``mb`` megabytes."""
    base = record_library(n_trials=100, seed=seed)
    per_trial = len(base.dumps()) / len(base)
    copies = max(1, round(mb * 1e6 / per_trial / len(base)))
    c = base._cols
    rng = np.random.default_rng(seed)
    n, m = len(base), base.n_steps
    cols = {
        "offsets": np.concatenate(
            [[0], np.cumsum(np.tile(np.diff(c["offsets"]), copies), dtype=np.int64)]
        ),
        "index": np.arange(n * copies, dtype=np.int64),
        "seed": list(c["seed"]) * copies,
    }
    for key in ("states", "true_states"):
        cols[key] = np.tile(c[key], (copies, 1)) + rng.normal(0.0, 1e-3, (m * copies, 2))
    for key in ("actions", "valid", "side", "passed", "collided", "truncated", "avoid_distance"):
        cols[key] = np.tile(c[key], copies)
    for key in ("final_state", "final_true_state"):
        cols[key] = np.tile(c[key], (copies, 1))
    cols["tolerated"] = None
    return TrialLibrary._from_columns(cols, dict(base.config))


def as_version_1(library: TrialLibrary, v1: Path) -> None:
    """Write ``library`` as version 1 (choicelfd 0.1): the header and the bare trial lines."""
    letters = "FLR"
    with v1.open("wb") as dst:
        header = {"config": library.config, "format": "choicelfd-trials", "n_trials": len(library)}
        dst.write(json.dumps({**header, "version": 1}, sort_keys=True).encode() + b"\n")
        for t in library:
            trial = {
                "avoid_distance": t.avoid_distance,
                "collided": t.collided,
                "final_state": None if t.final_state is None else list(t.final_state),
                "final_true_state": None
                if t.final_true_state is None
                else list(t.final_true_state),
                "index": t.index,
                "passed": t.passed,
                "seed": t.seed,
                "side": None if t.side is None else letters[int(t.side)],
                "steps": {
                    "action": "".join(letters[int(s.action)] for s in t.steps),
                    "state": [list(s.state) for s in t.steps],
                    "true_state": [list(s.true_state) for s in t.steps],
                    "valid": [
                        "".join(letters[int(a)] for a in sorted(s.valid_actions)) for s in t.steps
                    ],
                },
                "truncated": t.truncated,
            }
            dst.write(json.dumps(trial, sort_keys=True, separators=(",", ":")).encode() + b"\n")


def measure(path: Path, repeats: int) -> tuple[float, float, TrialLibrary]:
    """Best load time in s and peak traced memory in MB."""
    best = float("inf")
    for _ in range(repeats):
        gc.collect()
        t0 = time.perf_counter()
        lib = TrialLibrary.load(path)
        best = min(best, time.perf_counter() - t0)
        del lib
    gc.collect()
    tracemalloc.start()
    lib = TrialLibrary.load(path)
    _, peak = tracemalloc.get_traced_memory()
    tracemalloc.stop()
    return best, peak / 1e6, lib


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--mb", type=float, default=200.0, help="file size (default 200)")
    parser.add_argument("--repeats", type=int, default=2, help="timed loads (default 2)")
    parser.add_argument("--keep", default=None, help="write the files to this directory, keep them")
    args = parser.parse_args(argv)
    lib = big_library(args.mb)
    arrays = sum(v.nbytes for v in lib._cols.values() if isinstance(v, np.ndarray)) / 1e6
    with tempfile.TemporaryDirectory() as scratch:
        tmp = args.keep or scratch
        Path(tmp).mkdir(parents=True, exist_ok=True)
        v2, v1 = Path(tmp) / "big.jsonl", Path(tmp) / "big-v1.jsonl"
        t0 = time.perf_counter()
        lib.save(v2)
        save_s = time.perf_counter() - t0
        as_version_1(lib, v1)
        size = v2.stat().st_size / 1e6
        print(
            f"library: {len(lib):,} trials, {lib.n_steps:,} steps, arrays {arrays:.0f} MB; "
            f"version 4 file {size:.0f} MB (saved in {save_s:.1f} s), "
            f"sha256 {hashlib.sha256(v2.read_bytes()[:4096]).hexdigest()[:12]}..."
        )
        ok = True
        for name, path in (("version 4", v2), ("version 1", v1)):
            seconds, peak, loaded = measure(path, args.repeats)
            same = loaded == lib
            ok &= same
            print(
                f"load {name}: {seconds:.1f} s ({path.stat().st_size / 1e6 / seconds:.0f} MB/s), "
                f"peak traced memory {peak:.0f} MB ({peak / arrays:.1f}x the arrays), "
                f"{'equal' if same else 'NOT EQUAL'} to the saved library"
            )
            del loaded
    return 0 if ok else 1


if __name__ == "__main__":
    sys.exit(main())
