"""The routes of ``NearestIndex`` timed against each other, for its fixed "auto" rule.

For N points of d features, two kinds of data:

- *embedded*: the random band's 2-D states (``make_random_band``) rotated into d features with
  Gaussian noise of 5% of their spread in the others, as the obstacle states are embedded in
  ``benchmarks/run.py`` (few intrinsic dimensions: a KD-tree prunes well);
- *full*: standard normal points filling all d dimensions (a KD-tree prunes little), up to
  20,000 points.

Per route, three questions, with the radius the novelty test would use (its threshold: the mean
nearest-neighbour distance):

- *one state*: the nearest distance of one state (a decision outside an option class);
- *one state, k = 12*: the distance and the 12 nearest (a decision in an option class whose rule
  reads neighbours, or a novel state);
- *batch*: the nearest distances, bounded by the radius, of 100,000 states (a policy map).

The states are demonstrated states moved by noise of the radius. Each time is the best of three
rounds, the routes taken in turn. One BLAS thread. Run: ``python benchmarks/neighbours.py``
(``--quick`` for a smoke run); it prints one Markdown table per kind of data, and with
``--table PATH`` writes them there (the docs' Performance page includes
``docs/figures/neighbours.md``).
"""

from __future__ import annotations

import argparse
import math
import platform
import time
from collections.abc import Callable
from pathlib import Path

import numpy as np
from threadpoolctl import threadpool_limits

from choicelfd.accel.neighbours import NearestIndex, auto_algorithm
from choicelfd.datasets import make_random_band
from choicelfd.novelty import mean_nearest_neighbor_distance

ROUTES = ("brute", "kd_tree", "pca_tree", "cubes")
#: Routes timed for many states only (one state's query goes by the KD-tree).
BATCH_ONLY = ("pca_tree",)
#: The largest N of the *full* kind (its batch of 100,000 states against 100,000 points in
#: 32 features takes minutes a route: a KD-tree prunes little there).
FULL_MAX_N = 20_000
TABLE = Path(__file__).resolve().parents[1] / "docs" / "figures" / "neighbours.md"


def embedded(n: int, d: int, seed: int = 0) -> np.ndarray:
    X2 = make_random_band(n // 2, n - n // 2, random_state=seed)[0]
    if d == 2:
        return X2
    rng = np.random.default_rng(seed)
    noise = rng.normal(scale=0.05 * X2.std(), size=(n, d - 2))
    rotation, _ = np.linalg.qr(rng.normal(size=(d, d)))
    return np.hstack([X2, noise]) @ rotation.T


def full(n: int, d: int, seed: int = 0) -> np.ndarray:
    return np.random.default_rng(seed).normal(size=(n, d))


def best_of(fns: dict[str, Callable[[], object]], rounds: int = 3) -> dict[str, float]:
    """Each function's best time of ``rounds``, the functions taken in turn."""
    for fn in fns.values():
        fn()
    best = dict.fromkeys(fns, math.inf)
    for _ in range(rounds):
        for name, fn in fns.items():
            t0 = time.perf_counter()
            fn()
            best[name] = min(best[name], time.perf_counter() - t0)
    return best


def measure(X: np.ndarray, states: int, batch: int) -> dict[str, dict[str, float]]:
    """µs per state of each route, for one state, one state with k = 12, and a batch."""
    n, d = X.shape
    radius = mean_nearest_neighbor_distance(X)
    rng = np.random.default_rng(1)
    probes = X[rng.integers(0, n, states)] + rng.normal(
        scale=radius / math.sqrt(d), size=(states, d)
    )
    many = X[rng.integers(0, n, batch)] + rng.normal(scale=radius / math.sqrt(d), size=(batch, d))
    routes = [r for r in ROUTES if r != "cubes" or d <= 3]
    index = {r: NearestIndex(r).fit(X, radius=radius) for r in routes}
    out: dict[str, dict[str, float]] = {}
    single = [r for r in routes if r not in BATCH_ONLY]
    one = best_of({r: (lambda i=index[r]: [i.query(p, 1) for p in probes]) for r in single})
    k12 = best_of(
        {
            r: (lambda i=index[r]: [i.query(p, 12, eager=True).nearest() for p in probes])
            for r in single
        }
    )
    big = {
        r: (lambda i=index[r]: i.distances(many, bound=radius))
        for r in routes
        if r != "brute" or n * batch <= 4e8
    }
    blk = best_of(big, rounds=2)
    for r in routes:
        out[r] = {
            "one": one[r] / states * 1e6 if r in one else math.nan,
            "k12": k12[r] / states * 1e6 if r in k12 else math.nan,
            "batch": blk[r] / batch * 1e6 if r in blk else math.nan,
        }
    return out


def _fmt(v: float) -> str:
    return "–" if not math.isfinite(v) else (f"{v:.2f}" if v < 10 else f"{v:.0f}")


def table(kind: str, rows: list[tuple[int, int, dict[str, dict[str, float]]]]) -> list[str]:
    lines = [
        f"**{kind}** (µs per state; brute / kd_tree / pca_tree / cubes, pca_tree for a batch "
        "only; **auto's route** in bold)",
        "",
        "| d | N | one state | one state, k = 12 | batch of 100,000 |",
        "|---:|---:|---|---|---|",
    ]
    for d, n, m in rows:
        one_route, batch_route, _ = auto_algorithm(n, d, 1.0)
        cells = []
        for q, chosen in (("one", one_route), ("k12", one_route), ("batch", batch_route)):
            # a decision that reads neighbours on the cubes route asks the KD-tree for them
            parts = []
            for r in ROUTES:
                if r not in m or not math.isfinite(m[r][q]):
                    parts.append("–")
                    continue
                text = _fmt(m[r][q])
                parts.append(f"**{text}**" if r == chosen else text)
            cells.append(" / ".join(parts))
        lines.append(f"| {d} | {n:,} | " + " | ".join(cells) + " |")
    return lines


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    parser.add_argument("--quick", action="store_true", help="a few sizes, for a smoke run")
    parser.add_argument("--table", default=None, help="write the tables here")
    args = parser.parse_args()
    ns = (1000, 4000) if args.quick else (250, 1000, 2000, 4000, 10_000, 20_000, 100_000)
    ds = (2, 16) if args.quick else (2, 3, 8, 16, 32)
    states, batch = (50, 2000) if args.quick else (300, 100_000)
    out = [
        f"`benchmarks/neighbours.py` on python {platform.python_version()}, numpy "
        f"{np.__version__}, {platform.machine()}, 1 BLAS thread.",
        "",
    ]
    with threadpool_limits(1):
        for kind, make in (("embedded", embedded), ("full", full)):
            rows = []
            for d in ds:
                for n in ns:
                    if kind == "full" and (d <= 3 or n > FULL_MAX_N):
                        continue  # the same as embedded in so few dimensions; too slow
                    m = measure(make(n, d), states, batch)
                    rows.append((d, n, m))
                    print(
                        d, n, {r: {q: round(v, 2) for q, v in m[r].items()} for r in m}, flush=True
                    )
            out += [*table(kind, rows), ""]
    text = "\n".join(out)
    print(text)
    if args.table is not None or not args.quick:
        path = Path(args.table) if args.table else TABLE
        path.write_text(text, encoding="utf-8")
        print(f"wrote {path}")


if __name__ == "__main__":
    main()
