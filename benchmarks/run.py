"""Speed of decisions and updates, against the straightforward scikit-learn build (``make bench``).

Every comparison runs both arms in this one process, on the same data, one after the other:

- *decide*: ``ConfidencePolicy.decide`` on one state, against ``GaussianMixture.predict_proba``
  on one sample (target: at least 8x faster, about 20 µs or less);
- *update*: the retrain after one more demonstration with option classes, as ``CBALearner``
  does it, at 200 and 2,000 demonstrations, against the straightforward build (one
  ``GaussianMixture`` per label and per number of components, BIC over 1..4, fitted on the action
  labels and again on the relabelled ones, nothing reused). Target: at least 5x faster, with the
  same fitted policy;
- *batch*: ``ConfidencePolicy.classify`` on 10^6 states (target: under a second);
- *scaling*: update, cold fit and decide for N = 50 ... 20,000 demonstrations; the update's cost
  should grow no faster than N log N;
- *grid*: update, straightforward build and decide at d = 2, 8, 16, 32 features and N = 1,000,
  10,000, 20,000 demonstrations (the obstacle states embedded in d features, :func:`embed`).
  Targets: update at least 5x faster than the straightforward build at every point, with the
  same policy, and growing as N^1.2 or slower at every d (the log-log slope from 1,000 to
  20,000); decide at least 8x faster than ``predict_proba`` at d = 2 (also at N = 100,000) and
  4x at d = 32, and within 2.5x of the numpy floor (the same components' log-densities and the
  nearest demonstration's distance, hand-written, :func:`floor_decide`) everywhere;
- *forest*: one state's class probabilities from a ``RandomForestClassifier`` of 50 and 100 trees
  fitted on N = 300 and 3,000 states of d = 3 and 10 features (actions from axis-aligned rules,
  a tenth relabelled at random), scikit-learn's ``predict_proba`` on one sample against the
  compiled trees (``CompiledForest.predict_proba_one``, and ``ProbabilisticClassifier.classify_one``
  around it). Targets: identical probabilities, the compiled path at least 10x faster and under
  1 ms per state everywhere;
- *memory*: ``classify`` on 10^7 states with under 600 MiB of peak traced memory (tracemalloc),
  and its outputs identical to the path that forms the posterior per block and concatenates;
- *forest_batch*: ``classify`` by policies whose classifier is a ``RandomForestClassifier`` of
  50 trees (the one ``classifier="auto"`` may pick) and 100 trees, with and without option
  classes, fitted on 3,000 demonstrations: 10^6 states in under a second (best of 5 runs) and
  10^7 states under 600 MiB of peak traced memory, with the same labels, boundaries and
  reasons as the policy asking scikit-learn's ``predict_proba`` (on 10^5 states).
- *batch_by_d*: ``classify`` by the mixtures' and the 50-tree forest's policies on the obstacle
  states embedded in d = 8, 16 and 32 features (:func:`embed`), 3,000 demonstrations: 10^6
  states in under a second (best of 3 runs) at every d and 10^7 under 600 MiB of peak traced
  memory at d = 32, with the same decisions as the policy searching the nearest demonstrations
  on the features' own KD-tree (on 10^5 states).
- *cold_fit*: a cold ``fit`` of the default ``ConfidencePolicy()`` on the random band
  (``make_random_band``, half clean, half conflicting) embedded in d = 16 and 32 features
  (:func:`embed`), at N = 2,000, 4,000 and 8,000 demonstrations, each time the best of three
  rounds taken in turn. Target: growing as N^1.2 or slower at each d (the log-log slope from
  2,000 to 8,000), with the same policy as the KD-tree's route at 2,000.

The straightforward build is the policy with the acceleration wing's twins (``tests/twins.py``,
``straightforward``): the same algorithm with scikit-learn's ``GaussianMixture`` for every
candidate with two or more components, no cache, the einsum/logsumexp classifier and the
KD-tree for the neighbours. (Its one-component
candidate is the package's closed-form shrunk Gaussian, cheaper than a ``GaussianMixture(1)``, so
the baseline is if anything faster than the literal "one GaussianMixture per label and k".)

The data are demonstrations of the obstacle domain (``record_library``): the simulated teacher's
trials in a seeded random order, their noisy states and actions. BLAS and OpenMP are limited to
one thread for both arms (``--threads``): on a shared 2-core machine scikit-learn's ``KMeans``
otherwise loses 10-20x to thread contention, which would measure the machine, not the code.

Run: ``python benchmarks/run.py`` or ``make bench`` (several minutes here; ``--quick`` for a
smoke run). Exits 1 when a target is missed. A full run also writes one table of every target,
what was measured and whether it was met, to ``docs/figures/bench.md``, which the documentation's
Performance page includes (``--table PATH`` writes it elsewhere, ``--table ''`` not at all).
"""

from __future__ import annotations

import argparse
import itertools
import math
import os
import platform
import statistics
import sys
import time
import tracemalloc
import warnings
from collections.abc import Callable
from pathlib import Path
from typing import Any

import numpy as np
import sklearn
from scipy.spatial import cKDTree
from sklearn.ensemble import RandomForestClassifier
from sklearn.exceptions import ConvergenceWarning
from sklearn.mixture import GaussianMixture
from threadpoolctl import threadpool_limits

from choicelfd import ConfidencePolicy, GMMClassifier, ProbabilisticClassifier
from choicelfd.accel.cache import FitCache
from choicelfd.accel.forest import CompiledForest
from choicelfd.datasets import make_random_band
from choicelfd.teachers import record_library

sys.path.insert(0, str(Path(__file__).resolve().parents[1] / "tests"))
from twins import straightforward  # the wing's twins live with the tests

SCALING_N = (50, 100, 200, 500, 1000, 2000, 5000, 10000, 20000)
GRID_D = (2, 8, 16, 32)
GRID_N = (1000, 10000, 20000)
DECIDE_LARGE_N = 100_000
FOREST_TREES = (50, 100)
FOREST_N = (300, 3000)
FOREST_D = (3, 10)

#: Where a full run writes its table of targets (``--table``).
TABLE = Path(__file__).resolve().parents[1] / "docs" / "figures" / "bench.md"

#: One row per target, in the order the cases run: (what, target, measured, met).
SUMMARY: list[tuple[str, str, str, bool]] = []


def summary(what: str, target: str, measured: str, ok: bool) -> None:
    """Keep one row of the table of targets (:func:`write_table`)."""
    SUMMARY.append((what, target, measured, ok))


def write_table(path: Path, caption: str) -> None:
    """The table of targets as Markdown: what was measured, its target, the figure, met or not."""
    lines = [
        caption,
        "",
        "| measured | target | this run | met |",
        "|---|---|---|:---:|",
        *(f"| {w} | {t} | {m} | {'yes' if ok else '**no**'} |" for w, t, m, ok in SUMMARY),
    ]
    path.write_text("\n".join(lines) + "\n", encoding="utf-8")


def _span(values: list[float], fmt: str) -> str:
    """``lo–hi`` of ``values`` in ``fmt`` (one figure when they round alike)."""
    lo, hi = format(min(values), fmt), format(max(values), fmt)
    return lo if lo == hi else f"{lo}–{hi}"


def demonstrations(n: int, seed: int = 0) -> tuple[np.ndarray, list[Any]]:
    """At least ``n`` demonstrations of the obstacle domain, trials in a seeded random order."""
    n_trials = max(50, math.ceil(n / 17 * 1.1))
    lib = record_library(n_trials=n_trials, seed=seed)
    order = np.random.default_rng(seed).permutation(len(lib))
    X = np.vstack([lib[int(i)].states for i in order])
    y = [a for i in order for a in lib[int(i)].actions.tolist()]
    if X.shape[0] < n:
        raise RuntimeError(f"the library gave {X.shape[0]} steps, fewer than {n}")
    return X[:n], y[:n]


def embed(X: np.ndarray, d: int, seed: int = 0) -> np.ndarray:
    """The 2-D states ``X`` in ``d`` features: a seeded random rotation of the states with
    ``d - 2`` more coordinates of Gaussian noise (standard deviation 5% of the states' spread).

    The actions still depend on the plane the states span; the extra features carry noise only,
    as irrelevant sensor readings would.
    """
    if d == X.shape[1]:
        return X
    rng = np.random.default_rng(seed)
    spread = float(X.std(axis=0).mean())
    noise = rng.normal(scale=0.05 * spread, size=(X.shape[0], d - X.shape[1]))
    rotation, _ = np.linalg.qr(rng.normal(size=(d, d)))
    return np.hstack([X, noise]) @ rotation.T


def tiled(X: np.ndarray, y: list[Any], n: int, seed: int = 5) -> tuple[np.ndarray, list[Any]]:
    """``n`` demonstrations from the recorded ones: copies of them jittered by Gaussian noise of
    a quarter of their mean nearest-neighbour distance (recording 10^5 steps takes minutes).
    """
    if n <= X.shape[0]:
        return X[:n], y[:n]
    copies = math.ceil(n / X.shape[0])
    spacing = float(cKDTree(X).query(X, k=2)[0][:, 1].mean())
    rng = np.random.default_rng(seed)
    big = np.vstack(
        [X] + [X + rng.normal(scale=0.25 * spacing, size=X.shape) for _ in range(copies - 1)]
    )
    return big[:n], (y * copies)[:n]


def per_call(fn: Callable[[], Any], calls: int, repeats: int = 5) -> float:
    """Seconds per call: the best of ``repeats`` loops of ``calls`` calls (timeit's rule)."""
    fn()
    best = math.inf
    for _ in range(repeats):
        t0 = time.perf_counter()
        for _ in range(calls):
            fn()
        best = min(best, (time.perf_counter() - t0) / calls)
    return best


def per_call_side_by_side(
    states: np.ndarray, fns: dict[str, Callable[[np.ndarray], Any]], repeats: int = 5
) -> dict[str, float]:
    """Seconds per state of each ``fn`` over ``states``: each one's best of ``repeats`` loops,
    the loops taken in turn (fn 1, fn 2, ..., fn 1, ...) so that every ``fn`` meets the same
    phases of a shared machine; a ratio of two of them is then not one phase against another.
    """
    for fn in fns.values():
        fn(states[0])
    best = dict.fromkeys(fns, math.inf)
    for _ in range(repeats):
        for name, fn in fns.items():
            t0 = time.perf_counter()
            for x in states:
                fn(x)
            best[name] = min(best[name], (time.perf_counter() - t0) / len(states))
    return best


def cpu_ticks() -> tuple[int, int] | None:
    """(steal, all) CPU ticks since boot from /proc/stat, or None off Linux.

    Steal is the time this machine's virtual CPUs waited while the host ran other guests: on a
    shared machine it is what moves a run's timings from one run to the next.
    """
    try:
        with open("/proc/stat") as f:
            fields = [int(v) for v in f.readline().split()[1:]]
    except (OSError, ValueError):
        return None
    return (fields[7] if len(fields) > 7 else 0), sum(fields[:8])


def timed(fn: Callable[[], Any]) -> tuple[float, Any]:
    t0 = time.perf_counter()
    out = fn()
    return time.perf_counter() - t0, out


def policy(**kw: Any) -> ConfidencePolicy:
    """The policy whose fast paths are measured: the Gaussian mixtures on the raw states.

    The reference builds below fit scikit-learn's mixtures on the states as given, so the policy
    is pinned to the mixtures and raw features (the forest's compiled path has its own case).
    """
    kw = {"classifier": None, "scale": None, **kw}
    return ConfidencePolicy(random_state=0, **kw)


#: Label size from which the grid's warm-started arm starts each EM from the label's first
#: points (``GMMClassifier(warm_start_from=WARM_FROM)``).
WARM_FROM = 512


def warm_policy() -> ConfidencePolicy:
    """:func:`policy` with its mixtures warm-started (``warm_start_from=WARM_FROM``)."""
    return policy(classifier=GMMClassifier(warm_start_from=WARM_FROM))


def decisions_agree(a: ConfidencePolicy, b: ConfidencePolicy, states: np.ndarray) -> float:
    """Share of ``states`` on which both policies give the same label (an action or an
    option class) for the same reason (confident, low confidence, novel)."""
    same = 0
    for s in states:
        da, db = a.decide(s), b.decide(s)
        same += (da.label, da.reason) == (db.label, db.reason)
    return same / len(states)


def same_policy(a: ConfidencePolicy, b: ConfidencePolicy) -> bool:
    """Same labels, option classes, training labels and misclassified points; thresholds to 1e-9."""
    return (
        a.labels_ == b.labels_
        and [o.indices.tolist() for o in a.option_classes_]
        == [o.indices.tolist() for o in b.option_classes_]
        and np.array_equal(a.train_labels_, b.train_labels_)
        and np.array_equal(a.misclassified_, b.misclassified_)
        and np.allclose(a.thresholds_, b.thresholds_, rtol=1e-9, atol=1e-12)
    )


def update_times(
    X: np.ndarray,
    y: list[Any],
    n: int,
    updates: int,
    make: Callable[[], ConfidencePolicy] = policy,
) -> tuple[list[float], Any]:
    """Seconds of each retrain at n, n+1, ... demonstrations, and the policy fitted at n.

    As in ``CBALearner``: every retrain fits a fresh clone of the policy (``make()``) on all
    the data so far, handed the fit cache the previous retrains filled.
    """
    cache = FitCache()
    make().fit(X[: n - 1], y[: n - 1], fit_cache=cache)
    times, fits = [], []
    for m in range(n, n + updates):
        p = make()
        t, fitted = timed(lambda p=p, m=m: p.fit(X[:m], y[:m], fit_cache=cache))
        times.append(t)
        fits.append(fitted)
    return times, fits[0]


def line(text: str = "") -> None:
    print(text, flush=True)


def verdict(ok: bool) -> str:
    return "PASS" if ok else "FAIL"


def bench_decide(X: np.ndarray, y: list[Any], calls: int) -> bool:
    line("## One decision (one state, one process, both arms on the same states)")
    rng = np.random.default_rng(1)
    states = X[rng.integers(0, X.shape[0], calls)]
    gm = GaussianMixture(4, random_state=0).fit(X)
    fitted = policy().fit(X, y)
    t = per_call_side_by_side(
        states, {"sk": lambda x: gm.predict_proba(x[None, :]), "fast": fitted.decide}
    )
    t_sk, t_fast = t["sk"], t["fast"]
    it = itertools.cycle(states)
    twin = straightforward(policy()).fit(X, y)
    t_ref = per_call(lambda: twin.decide(next(it)), max(calls // 4, 50))
    ratio = t_sk / t_fast
    line(f"demonstrations: {X.shape[0]}, policy components: {fitted.classifier_.n_boundaries_}")
    line("| path | µs per state | vs predict_proba |")
    line("|---|---:|---:|")
    line(f"| GaussianMixture(4).predict_proba(x[None]) | {t_sk * 1e6:.1f} | 1.0x |")
    line(f"| decide(), straightforward build | {t_ref * 1e6:.1f} | {t_sk / t_ref:.1f}x |")
    line(f"| decide(), fast path | {t_fast * 1e6:.1f} | {ratio:.1f}x |")
    ok = ratio >= 8.0
    line(f"target: decide at least 8x faster than predict_proba -> {ratio:.1f}x {verdict(ok)}")
    summary(
        f"one decision, {X.shape[0]} demonstrations: `decide` against "
        "`GaussianMixture.predict_proba` on one sample",
        "≥ 8x",
        f"{ratio:.1f}x ({t_fast * 1e6:.0f} against {t_sk * 1e6:.0f} µs)",
        ok,
    )
    line()
    return ok


def bench_update(X: np.ndarray, y: list[Any], sizes: tuple[int, ...], updates: int) -> bool:
    line("## Policy update with option classes (one more demonstration, then retrain)")
    line(
        "| N | straightforward build s | fast cold fit s | fast update s (median) | "
        "speed-up | same policy |"
    )
    line("|---:|---:|---:|---:|---:|:---:|")
    ok = True
    for n in sizes:
        t_ref, ref = timed(lambda n=n: straightforward(policy()).fit(X[:n], y[:n]))
        t_cold, cold = timed(lambda n=n: policy().fit(X[:n], y[:n]))
        times, looped = update_times(X, y, n, updates)
        t_upd = statistics.median(times)
        speed = t_ref / t_upd
        # The cold fit and the retrain at n in the loop must both equal the reference fit at n.
        same = same_policy(cold, ref) and same_policy(looped, ref)
        ok &= speed >= 5.0 and same
        summary(
            f"retrain after one demonstration, N = {n:,} (options on), against the "
            "straightforward build",
            "≥ 5x, the same policy",
            f"{speed:.1f}x ({t_upd:.3f} against {t_ref:.3f} s)"
            + ("" if same else ", **not the same policy**"),
            speed >= 5.0 and same,
        )
        line(
            f"| {n} | {t_ref:.3f} | {t_cold:.3f} | {t_upd:.4f} | {speed:.1f}x | "
            f"{'yes' if same else 'NO'} |"
        )
    line(f"target: update at least 5x faster with the same fitted policy -> {verdict(ok)}")
    line()
    return ok


def bench_batch(X: np.ndarray, y: list[Any], n_states: int) -> bool:
    line(f"## Batch classification of {n_states:,} states")
    rng = np.random.default_rng(2)
    lo, hi = X.min(axis=0), X.max(axis=0)
    states = rng.uniform(lo, hi, size=(n_states, X.shape[1]))
    fitted = policy().fit(X, y)
    gm = GaussianMixture(4, random_state=0).fit(X)
    t_sk, _ = timed(lambda: gm.predict_proba(states))
    t_fast, res = timed(lambda: fitted.classify(states))
    t_clf, _ = timed(lambda: fitted.classifier_.classify_codes(states))
    twin = straightforward(policy()).fit(X, y)
    t_ref, ref = timed(lambda: twin.classify(states))
    same = np.array_equal(res.label, ref.label) and np.allclose(
        res.confidence, ref.confidence, rtol=1e-9, atol=1e-12
    )
    line("| path | seconds |")
    line("|---|---:|")
    line(f"| GaussianMixture(4).predict_proba | {t_sk:.3f} |")
    line(f"| ConfidencePolicy.classify, reference path | {t_ref:.3f} |")
    line(f"| ConfidencePolicy.classify, fast path | {t_fast:.3f} |")
    line(f"| of which the GMM classifier | {t_clf:.3f} |")
    line(
        "| of which beyond the classifier (the nearest-demonstration search runs in a second "
        f"thread beside it) | {t_fast - t_clf:.3f} |"
    )
    ok = t_fast < 1.0 and same
    summary(
        f"`ConfidencePolicy.classify` on {n_states:,} states",
        "< 1 s, the same labels",
        f"{t_fast:.2f} s (straightforward {t_ref:.2f} s)"
        + ("" if same else ", **not the same labels**"),
        ok,
    )
    line(f"same labels and confidences as the reference: {'yes' if same else 'NO'}")
    line(f"target: 10^6 states in under a second -> {t_fast:.2f} s {verdict(ok)}")
    line()
    return ok


def bench_scaling(
    X: np.ndarray, y: list[Any], sizes: tuple[int, ...], updates: int, reference_max: int
) -> bool:
    line("## Scaling with the number of demonstrations")
    line("| N | update s (median) | fast cold fit s | straightforward build s | decide µs |")
    line("|---:|---:|---:|---:|---:|")
    rows = []
    for n in sizes:
        times, fitted = update_times(X, y, n, updates)
        t_upd = statistics.median(times)
        t_cold, _ = timed(lambda n=n: policy().fit(X[:n], y[:n]))
        if n <= reference_max:
            t_ref, _ = timed(lambda n=n: straightforward(policy()).fit(X[:n], y[:n]))
            ref_txt = f"{t_ref:.3f}"
        else:
            ref_txt = "-"
        it = itertools.cycle(X[np.random.default_rng(3).integers(0, n, 500)])
        t_dec = per_call(lambda f=fitted, it=it: f.decide(next(it)), 500, repeats=3)
        rows.append((n, t_upd))
        line(f"| {n} | {t_upd:.4f} | {t_cold:.3f} | {ref_txt} | {t_dec * 1e6:.1f} |")
    # Growth no worse than N log N: the update's time divided by N log N must not trend upwards.
    # Compare the large end with the middle (small N is dominated by fixed per-call costs).
    norm = {n: t / (n * math.log(n)) for n, t in rows}
    ns = [n for n, _ in rows]
    mid = [n for n in ns if 500 <= n <= 2000] or ns[: len(ns) // 2]
    top = [n for n in ns if n >= 5000] or ns[len(ns) // 2 :]
    growth = statistics.median(norm[n] for n in top) / statistics.median(norm[n] for n in mid)
    slope = math.log(rows[-1][1] / rows[0][1]) / math.log(rows[-1][0] / rows[0][0])
    ok = growth <= 1.5
    summary(
        f"retrain time from N = {rows[0][0]:,} to {rows[-1][0]:,} demonstrations",
        "no worse than N log N",
        f"{_span([t for _, t in rows], '.3f')} s, log-log slope {slope:.2f}",
        ok,
    )
    line(f"log-log slope of the update time from N={rows[0][0]} to N={rows[-1][0]}: {slope:.2f}")
    line(
        f"update time / (N log N), large N over mid N: {growth:.2f} "
        f"(<= 1.5 means no worse than N log N) -> {verdict(ok)}"
    )
    line()
    return ok


def floor_decide(fitted: ConfidencePolicy, X: np.ndarray) -> Callable[[np.ndarray], Any]:
    """The numpy floor of one decision: the acting classifier's component log-densities and
    arg-max, and the nearest demonstration's distance, by the faster of a scan of the points
    (feature by feature) and one ``cKDTree.query`` (chosen here by timing both).
    """
    clf = fitted.classifier_
    k, d = clf.means_.shape
    whiten = np.ascontiguousarray(clf.precisions_cholesky_.transpose(1, 0, 2).reshape(d, k * d))
    shift = np.einsum("kd,kde->ke", clf.means_, clf.precisions_cholesky_).reshape(k * d)
    offset = clf.log_component_offset_
    cols = np.ascontiguousarray(X.T)
    tree = cKDTree(X)

    def densities(x: np.ndarray) -> int:
        z = x @ whiten - shift
        return int((offset - 0.5 * (z * z).reshape(k, d).sum(axis=1)).argmax())

    def scan(x: np.ndarray) -> float:
        d2 = (cols[0] - x[0]) ** 2
        for j in range(1, d):
            d2 += (cols[j] - x[j]) ** 2
        return float(d2.min())

    x0 = X[0]
    t_scan = per_call(lambda: scan(x0), 100, repeats=3)
    t_tree = per_call(lambda: tree.query(x0, k=1), 100, repeats=3)
    if t_scan < t_tree:
        return lambda x: (densities(x), scan(x))
    return lambda x: (densities(x), tree.query(x, k=1))


def decide_times(fitted: ConfidencePolicy, X: np.ndarray, calls: int) -> tuple[float, float, float]:
    """µs per state of decide(), of GaussianMixture(4).predict_proba on one sample, of the floor.

    The mixture is fitted on at most 2,000 of the states: the cost of ``predict_proba`` on one
    sample does not depend on how many points fitted it.
    """
    states = X[np.random.default_rng(3).integers(0, X.shape[0], calls)]
    gm = GaussianMixture(4, random_state=0).fit(X[:2000])
    floor = floor_decide(fitted, X)
    t = per_call_side_by_side(
        states,
        {"sk": lambda x: gm.predict_proba(x[None, :]), "decide": fitted.decide, "floor": floor},
        repeats=3,
    )
    return t["decide"] * 1e6, t["sk"] * 1e6, t["floor"] * 1e6


def bench_grid(
    X2: np.ndarray, y: list[Any], dims: tuple[int, ...], sizes: tuple[int, ...], quick: bool
) -> bool:
    line("## Grid over features d and demonstrations N (both arms in this process)")
    line(
        "Update: the exact default (the same policy as the straightforward build). Warm: "
        f"`GMMClassifier(warm_start_from={WARM_FROM})`, checked against its own straightforward "
        "build (GaussianMixture started from the same mixtures); 'as cold' is the share of "
        "demonstrated states on which it gives the exact policy's label for the same reason."
    )
    line(
        "| d | N | straightforward build s | update s (median) | speed-up | same policy | "
        "warm update s | warm speed-up | warm same | warm as cold | "
        "decide µs | predict_proba µs | floor µs | decide vs predict_proba | decide / floor |"
    )
    line("|---:|---:|---:|---:|---:|:---:|---:|---:|:---:|---:|---:|---:|---:|---:|---:|")
    ok_decide = True
    speeds: list[float] = []
    speeds_warm: list[float] = []
    ratios: dict[int, list[float]] = {d: [] for d in dims}
    floors: list[float] = []
    missed: list[str] = []
    missed_warm: list[str] = []
    slopes, slopes_warm = {}, {}
    for d in dims:
        X = embed(X2, d)
        rows, rows_warm = [], []
        for n in sizes:
            updates = 3 if n >= 10000 or quick else 5
            t_ref, ref = timed(lambda n=n, X=X: straightforward(policy()).fit(X[:n], y[:n]))
            warm_ref = straightforward(warm_policy()).fit(X[:n], y[:n])
            times, looped = update_times(X, y, n, updates)
            warm_times, warm = update_times(X, y, n, updates, warm_policy)
            t_upd, t_warm = statistics.median(times), statistics.median(warm_times)
            same, warm_same = same_policy(looped, ref), same_policy(warm, warm_ref)
            probes = X[np.random.default_rng(4).integers(0, n, 300)]
            agree = decisions_agree(warm, looped, probes)
            t_dec, t_sk, t_floor = decide_times(looped, X[:n], 300 if quick else 1000)
            speed, speed_warm = t_ref / t_upd, t_ref / t_warm
            need = 8.0 if d == 2 else 4.0 if d == 32 else 0.0
            if not (speed >= 5.0 and same):
                missed.append(f"d={d} N={n}")
            if not (speed_warm >= 5.0 and warm_same):
                missed_warm.append(f"d={d} N={n}")
            ok_decide &= t_sk / t_dec >= need and t_dec / t_floor <= 2.5
            speeds.append(speed)
            speeds_warm.append(speed_warm)
            ratios[d].append(t_sk / t_dec)
            floors.append(t_dec / t_floor)
            rows.append((n, t_upd))
            rows_warm.append((n, t_warm))
            line(
                f"| {d} | {n} | {t_ref:.3f} | {t_upd:.4f} | {speed:.1f}x | "
                f"{'yes' if same else 'NO'} | {t_warm:.4f} | {speed_warm:.1f}x | "
                f"{'yes' if warm_same else 'NO'} | {agree:.1%} | {t_dec:.1f} | {t_sk:.1f} | "
                f"{t_floor:.1f} | {t_sk / t_dec:.1f}x | {t_dec / t_floor:.2f} |"
            )
        slopes[d] = math.log(rows[-1][1] / rows[0][1]) / math.log(rows[-1][0] / rows[0][0])
        slopes_warm[d] = math.log(rows_warm[-1][1] / rows_warm[0][1]) / math.log(
            rows_warm[-1][0] / rows_warm[0][0]
        )
    for d in slopes:
        line(
            f"d = {d}: update grows as N^{slopes[d]:.2f} (warm N^{slopes_warm[d]:.2f}) from "
            f"N={sizes[0]} to N={sizes[-1]}"
        )
    ok_update, ok_warm = not missed, not missed_warm
    ok_growth = all(s <= 1.2 for s in [*slopes.values(), *slopes_warm.values()])
    line(
        "target: update at least 5x the straightforward build, same policy, at every point -> "
        f"{verdict(ok_update)}" + (f" (missed at {', '.join(missed)})" if missed else "")
    )
    line(
        f"target: the same with warm_start_from={WARM_FROM} -> {verdict(ok_warm)}"
        + (f" (missed at {', '.join(missed_warm)})" if missed_warm else "")
    )
    line(f"target: update growth exponent <= 1.2 at every d, both arms -> {verdict(ok_growth)}")
    grid = f"d = {', '.join(map(str, dims))} by N = {', '.join(f'{n:,}' for n in sizes)}"
    summary(
        f"retrain after one demonstration, {grid}",
        "≥ 5x at every point, the same policy",
        f"{_span(speeds, '.1f')}x" + (f"; missed at {', '.join(missed)}" if missed else ""),
        ok_update,
    )
    summary(
        f"the same, warm-started (`GMMClassifier(warm_start_from={WARM_FROM})`)",
        "≥ 5x at every point, the same policy as its own straightforward build",
        f"{_span(speeds_warm, '.1f')}x"
        + (f"; missed at {', '.join(missed_warm)}" if missed_warm else ""),
        ok_warm,
    )
    summary(
        f"growth of the retrain from N = {sizes[0]:,} to {sizes[-1]:,}, exact / warm",
        "≤ N^1.2 at every d",
        ", ".join(f"d = {d}: N^{slopes[d]:.2f} / N^{slopes_warm[d]:.2f}" for d in slopes),
        ok_growth,
    )
    summary(
        f"one decision, {grid}: `decide` against `predict_proba`, and against the numpy floor",
        "≥ 8x at d = 2, ≥ 4x at d = 32, ≤ 2.5x the floor everywhere",
        "; ".join(f"d = {d}: {_span(r, '.1f')}x" for d, r in ratios.items())
        + f"; {_span(floors, '.2f')}x the floor",
        ok_decide,
    )
    line(
        "target: decide >= 8x predict_proba at d = 2, >= 4x at d = 32, within 2.5x of the "
        f"floor everywhere -> {verdict(ok_decide)}"
    )
    line()
    return ok_update and ok_warm and ok_growth and ok_decide


def bench_decide_large(X: np.ndarray, y: list[Any], n: int) -> bool:
    line(
        f"## One decision with {n:,} demonstrations (d = {X.shape[1]}; the recorded ones and "
        "jittered copies)"
    )
    t_fit, fitted = timed(lambda: policy().fit(X[:n], y[:n]))
    t_dec, t_sk, t_floor = decide_times(fitted, X[:n], 1000)
    line(
        f"fit {t_fit:.1f} s; decide {t_dec:.1f} µs, predict_proba {t_sk:.1f} µs, floor "
        f"{t_floor:.1f} µs"
    )
    ok = t_sk / t_dec >= 8.0 and t_dec / t_floor <= 2.5
    summary(
        f"one decision, {n:,} demonstrations (d = {X.shape[1]})",
        "≥ 8x `predict_proba`, ≤ 2.5x the floor",
        f"{t_sk / t_dec:.1f}x ({t_dec:.0f} µs), {t_dec / t_floor:.2f}x the floor",
        ok,
    )
    line(
        f"target: decide >= 8x predict_proba ({t_sk / t_dec:.1f}x) and within 2.5x of the "
        f"floor ({t_dec / t_floor:.2f}) -> {verdict(ok)}"
    )
    line()
    return ok


def axis_rules(n: int, d: int, seed: int = 0) -> tuple[np.ndarray, np.ndarray]:
    """``n`` states of ``d`` features and four actions from axis-aligned rules, a tenth of them
    relabelled at random (a teacher that thresholds sensor readings, with slips)."""
    rng = np.random.default_rng(seed)
    X = rng.normal(size=(n, d))
    y = (X[:, 0] > 0.2).astype(int) + 2 * (X[:, 1] < -0.3)
    slips = rng.random(n) < 0.1
    y[slips] = rng.integers(0, 4, slips.sum())
    return X, y


def bench_forest(quick: bool) -> bool:
    line("## One state through a random forest (scikit-learn against the compiled trees)")
    line(
        "| trees | N | d | nodes | depth | predict_proba µs | compiled µs | classify_one µs | "
        "speed-up | same |"
    )
    line("|---:|---:|---:|---:|---:|---:|---:|---:|---:|:---:|")
    calls = 100 if quick else 500
    ok = True
    forest_speeds: list[float] = []
    slowest = 0.0
    for trees, n, d in itertools.product(FOREST_TREES, FOREST_N, FOREST_D):
        X, y = axis_rules(n, d)
        rf = RandomForestClassifier(trees, random_state=0).fit(X, y)
        wrapped = ProbabilisticClassifier(RandomForestClassifier(trees, random_state=0)).fit(X, y)
        compiled = CompiledForest.build(rf)
        states = np.random.default_rng(1).normal(size=(calls, d))
        same = np.array_equal(
            np.vstack([compiled.predict_proba_one(s) for s in states]), rf.predict_proba(states)
        )
        it = itertools.cycle(states)
        t_sk = per_call(
            lambda rf=rf, it=it: rf.predict_proba(next(it)[None, :]), 20 if quick else 50
        )
        t_one = per_call(lambda c=compiled, it=it: c.predict_proba_one(next(it)), calls)
        t_clf = per_call(lambda w=wrapped, it=it: w.classify_one(next(it)), calls)
        speed = t_sk / t_one
        ok &= same and speed >= 10.0 and max(t_one, t_clf) < 1e-3
        forest_speeds.append(speed)
        slowest = max(slowest, t_one, t_clf)
        line(
            f"| {trees} | {n} | {d} | {compiled.value.shape[0]} | {compiled.depth} | "
            f"{t_sk * 1e6:.0f} | {t_one * 1e6:.0f} | {t_clf * 1e6:.0f} | {speed:.0f}x | "
            f"{'yes' if same else 'NO'} |"
        )
    line(
        "target: identical probabilities, compiled at least 10x faster than predict_proba and "
        f"under 1 ms per state -> {verdict(ok)}"
    )
    summary(
        f"one state through a random forest of {' and '.join(map(str, FOREST_TREES))} trees: "
        "the compiled trees against scikit-learn's `predict_proba`",
        "identical, ≥ 10x, < 1 ms",
        f"{_span(forest_speeds, '.0f')}x, at most {slowest * 1e6:.0f} µs",
        ok,
    )
    line()
    return ok


def bench_memory(X: np.ndarray, y: list[Any], n_states: int) -> bool:
    line(f"## Memory of classifying {n_states:,} states")
    fitted = policy().fit(X, y)
    rng = np.random.default_rng(4)
    lo, hi = X.min(axis=0), X.max(axis=0)
    check = rng.uniform(lo, hi, size=(10**6, X.shape[1]))
    res = fitted.classify(check)
    _, pred, conf, bnd = fitted.classifier_.classify_codes(check)  # posterior per block
    same = (
        np.array_equal(res.label, fitted.classifier_.classes_[pred])
        and np.array_equal(res.confidence, conf)
        and np.array_equal(res.boundary, bnd)
    )
    del check, res, pred, conf, bnd
    states = rng.uniform(lo, hi, size=(n_states, X.shape[1]))
    tracemalloc.start()
    t, out = timed(lambda: fitted.classify(states))
    peak = tracemalloc.get_traced_memory()[1] / 2**20
    tracemalloc.stop()
    outputs = sum(getattr(out, f).nbytes for f in out.__dataclass_fields__) / 2**20
    line(
        f"input {states.nbytes / 2**20:.0f} MiB, outputs {outputs:.0f} MiB, peak traced "
        f"{peak:.0f} MiB, {t:.1f} s (traced)"
    )
    line(f"same outputs as the per-block posterior path (10^6 states): {'yes' if same else 'NO'}")
    ok = peak < 600 and same
    summary(
        f"`classify` on {n_states:,} states, peak traced memory",
        "< 600 MiB, the same outputs",
        f"{peak:.0f} MiB ({t:.1f} s traced)" + ("" if same else ", **not the same outputs**"),
        ok,
    )
    line(f"target: peak traced memory under 600 MiB -> {peak:.0f} MiB {verdict(ok)}")
    line()
    return ok


def _same_classification(got: Any, ref: Any) -> bool:
    """The same labels, boundaries, confidence and novelty; confidences and distances to 1e-9."""
    return (
        all(
            np.array_equal(getattr(got, f), getattr(ref, f))
            for f in ("label", "boundary", "confident", "novel")
        )
        and np.allclose(got.confidence, ref.confidence, rtol=1e-9, atol=0)
        and np.allclose(got.distance, ref.distance, rtol=1e-9, atol=0, equal_nan=False)
    )


#: The forest policies of ``forest_batch``: the 50-tree forest ``classifier="auto"`` may pick,
#: and a user's 100-tree ``RandomForestClassifier()``, each with and without option classes.
FOREST_POLICIES: dict[str, dict[str, Any]] = {
    "50 trees, option classes": {"trees": 50},
    "50 trees, options=None": {"trees": 50, "options": None},
    "100 trees, option classes": {"trees": 100},
    "100 trees, options=None": {"trees": 100, "options": None},
}


def bench_forest_batch(n_states: int, n_memory: int, repeats: int) -> bool:
    """``classify`` of forest policies: 10^6 states' time, 10^7 states' peak traced memory."""
    from choicelfd.accel.forest import threads
    from twins import UncompiledClassifier  # scikit-learn's own predict_proba

    line(f"## Batch classification by a forest policy ({n_states:,} and {n_memory:,} states)")
    X, y = demonstrations(3000)
    rng = np.random.default_rng(2)
    lo, hi = X.min(axis=0), X.max(axis=0)
    states = rng.uniform(lo, hi, size=(n_states, X.shape[1]))
    big = rng.uniform(lo, hi, size=(n_memory, X.shape[1]))
    line(
        f"3,000 obstacle-domain demonstrations, d = 2; {threads(None)} thread(s) through the "
        "compiled trees (the forest's n_jobs=None rule: every CPU)"
    )
    line("| policy | labels | seconds (best of runs) | peak traced MiB | same as sklearn |")
    line("|---|---:|---:|---:|:---:|")
    ok = True
    for name, kw in FOREST_POLICIES.items():
        kw = dict(kw)
        trees = kw.pop("trees")
        fitted = ConfidencePolicy(
            random_state=0, classifier=RandomForestClassifier(trees), **kw
        ).fit(X, y)
        twin = ConfidencePolicy(
            random_state=0, classifier=UncompiledClassifier(RandomForestClassifier(trees)), **kw
        ).fit(X, y)
        check = states[:100_000]
        got, ref = fitted.classify(check), twin.classify(check)
        same = _same_classification(got, ref)
        times = [timed(lambda p=fitted: p.classify(states))[0] for _ in range(repeats)]
        tracemalloc.start()
        out = fitted.classify(big)
        peak = tracemalloc.get_traced_memory()[1] / 2**20
        tracemalloc.stop()
        del out
        met = min(times) < 1.0 and peak < 600 and same
        ok &= met
        line(
            f"| {name} | {len(fitted.labels_)} | {_span(times, '.2f')} | {peak:.0f} | "
            f"{'yes' if same else 'NO'} |"
        )
        summary(
            f"forest policy ({name}) `classify`: {n_states:,} states; peak of {n_memory:,}",
            "< 1 s; < 600 MiB; the same decisions",
            f"{min(times):.2f} s; {peak:.0f} MiB" + ("" if same else "; **not the same**"),
            met,
        )
    line(
        f"target: {n_states:,} states under 1 s and {n_memory:,} under 600 MiB traced, the "
        f"same decisions as scikit-learn's predict_proba -> {verdict(ok)}"
    )
    line()
    return ok


#: The features of ``batch_by_d``, and the one whose 10^7 states' memory is traced.
BATCH_D = (8, 16, 32)


def bench_batch_by_d(n_states: int, n_memory: int, repeats: int, ds: tuple[int, ...]) -> bool:
    """``classify`` of policies in d features: 10^6 states' time, 10^7 states' peak (largest d)."""
    from choicelfd.classifiers.select import default_forest

    line(f"## Batch classification in d features ({n_states:,} states; peak of {n_memory:,})")
    X2, y = demonstrations(3000)
    lo, hi = X2.min(axis=0), X2.max(axis=0)
    flat = np.random.default_rng(2).uniform(lo, hi, size=(n_states, 2))
    line(
        "3,000 obstacle-domain demonstrations and uniform states of their box, embedded in d "
        "features (`embed`); the mixtures (`classifier=None`) and the 50-tree forest "
        '`classifier="auto"` may pick, default option classes; the same decisions as the '
        'policy searching on the features\' own KD-tree (`neighbour_algorithm="kd_tree"`, '
        "10^5 states)"
    )
    line(
        "| d | classifier | labels | novelty route | seconds (best of runs) | peak traced MiB "
        "| same |"
    )
    line("|---:|---|---:|---|---:|---:|:---:|")
    ok = True
    for d in ds:
        X = embed(X2, d)
        states = embed(flat, d, seed=0)
        for name, clf in (("mixtures", None), ("forest", default_forest(0))):
            fitted = ConfidencePolicy(random_state=0, classifier=clf).fit(X, y)
            plain = ConfidencePolicy(
                random_state=0, classifier=clf, neighbour_algorithm="kd_tree"
            ).fit(X, y)
            check = states[:100_000]
            same = _same_classification(fitted.classify(check), plain.classify(check))
            times = [timed(lambda p=fitted, s=states: p.classify(s))[0] for _ in range(repeats)]
            peak = math.nan
            if d == max(ds):
                big = np.tile(states, (math.ceil(n_memory / n_states), 1))[:n_memory]
                tracemalloc.start()
                out = fitted.classify(big)
                peak = tracemalloc.get_traced_memory()[1] / 2**20
                tracemalloc.stop()
                del out, big
            met = min(times) < 1.0 and (math.isnan(peak) or peak < 600) and same
            ok &= met
            route = fitted.novelty_.index.batch_algorithm_
            peak_text = "–" if math.isnan(peak) else f"{peak:.0f}"
            line(
                f"| {d} | {name} | {len(fitted.labels_)} | {route} | {_span(times, '.2f')} | "
                f"{peak_text} | {'yes' if same else 'NO'} |"
            )
            summary(
                f"{name} policy `classify` in {d} features: {n_states:,} states"
                + ("" if math.isnan(peak) else f"; peak of {n_memory:,}"),
                "< 1 s" + ("" if math.isnan(peak) else "; < 600 MiB") + "; the same decisions",
                f"{min(times):.2f} s"
                + ("" if math.isnan(peak) else f"; {peak:.0f} MiB")
                + ("" if same else "; **not the same**"),
                met,
            )
    line(
        f"target: {n_states:,} states under 1 s in every d, {n_memory:,} under 600 MiB traced, "
        f"the same decisions -> {verdict(ok)}"
    )
    line()
    return ok


COLD_D = (16, 32)
COLD_N = (2000, 4000, 8000)


def bench_cold_fit(quick: bool) -> bool:
    line("## Cold fit of the default policy (random band embedded in d features)")
    sizes = COLD_N if not quick else tuple(n // 4 for n in COLD_N)
    rounds = 3 if not quick else 1
    data = {}
    for d in COLD_D:
        for n in sizes:
            X2, y, _ = make_random_band(n // 2, n - n // 2, random_state=0)
            data[d, n] = embed(X2, d, seed=0), y
    ConfidencePolicy(random_state=0).fit(*data[COLD_D[0], sizes[0]])  # imports, caches
    best = dict.fromkeys(data, math.inf)
    for _ in range(rounds):  # the sizes in turn, so that each meets the same phases
        for key, (X, y) in data.items():
            t, _ = timed(lambda X=X, y=y: ConfidencePolicy(random_state=0).fit(X, y))
            best[key] = min(best[key], t)
    ok_all = True
    line("| d | " + " | ".join(f"N = {n:,} s" for n in sizes) + " | slope | same policy |")
    line("|---:|" + "---:|" * len(sizes) + "---:|:---:|")
    for d in COLD_D:
        times = [best[d, n] for n in sizes]
        slope = math.log(times[-1] / times[0]) / math.log(sizes[-1] / sizes[0])
        X, y = data[d, sizes[0]]
        same = same_policy(
            ConfidencePolicy(random_state=0).fit(X, y),
            ConfidencePolicy(random_state=0, neighbour_algorithm="kd_tree").fit(X, y),
        )
        ok = slope <= 1.2 and same
        ok_all &= ok
        line(
            f"| {d} | " + " | ".join(f"{t:.2f}" for t in times) + f" | {slope:.2f} | "
            f"{'yes' if same else 'NO'} |"
        )
        summary(
            f"cold fit, N = {sizes[0]:,} to {sizes[-1]:,} (d = {d})",
            "≤ N^1.2, the KD-tree's policy",
            f"{_span(times, '.2f')} s, log-log slope {slope:.2f}"
            + ("" if same else ", **not the same policy**"),
            ok,
        )
    line(f"target: log-log slope <= 1.2 at every d, same policy -> {verdict(ok_all)}")
    line()
    return ok_all


#: The cases, in the order they run (``--only`` picks some).
CASES = (
    "decide",
    "update",
    "batch",
    "scaling",
    "grid",
    "decide_large",
    "forest",
    "memory",
    "forest_batch",
    "batch_by_d",
    "cold_fit",
)


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--quick", action="store_true", help="fewer repeats, N up to 2,000")
    ap.add_argument("--threads", type=int, default=1, help="BLAS/OpenMP threads (default 1)")
    ap.add_argument(
        "--only",
        choices=sorted(CASES),
        action="append",
        help="run only this case (repeatable; default: all)",
    )
    ap.add_argument(
        "--reference-max-n",
        type=int,
        default=5000,
        help="largest N at which the scaling table also times the reference build",
    )
    ap.add_argument(
        "--table",
        default=None,
        help=f"write the table of targets here (default after a full run: {TABLE}; '' for none)",
    )
    args = ap.parse_args(argv)
    warnings.simplefilter("ignore", ConvergenceWarning)
    sizes = tuple(n for n in SCALING_N if not args.quick or n <= 2000)
    updates = 3 if args.quick else 7
    line("# choicelfd benchmarks")
    line(
        f"python {platform.python_version()}, numpy {np.__version__}, scikit-learn "
        f"{sklearn.__version__}, {platform.machine()}, threads={args.threads}"
    )
    t0 = time.perf_counter()
    grid_n = GRID_N if not args.quick else (1000, 2000)
    grid_d = GRID_D if not args.quick else (2, 32)
    n_large = DECIDE_LARGE_N if not args.quick else 10000
    only = set(args.only or CASES)
    if only - {"forest", "forest_batch", "batch_by_d", "cold_fit"}:
        X, y = demonstrations(max(max(sizes), max(grid_n)) + updates + 1)
        line(
            f"data: {X.shape[0]} obstacle-domain demonstrations "
            f"({time.perf_counter() - t0:.1f} s to record)"
        )
        line()
    cases: dict[str, Callable[[], bool]] = {
        "decide": lambda: bench_decide(X[:954], y[:954], 500 if args.quick else 2000),
        "update": lambda: bench_update(X, y, (200, 2000), updates),
        "batch": lambda: bench_batch(X[:954], y[:954], 10**5 if args.quick else 10**6),
        "scaling": lambda: bench_scaling(
            X, y, sizes, updates, min(args.reference_max_n, max(sizes))
        ),
        "grid": lambda: bench_grid(X, y, grid_d, grid_n, args.quick),
        "decide_large": lambda: bench_decide_large(*tiled(X, y, n_large), n_large),
        "forest": lambda: bench_forest(args.quick),
        "memory": lambda: bench_memory(X[:954], y[:954], 10**6 if args.quick else 10**7),
        "forest_batch": lambda: bench_forest_batch(
            10**5 if args.quick else 10**6, 10**6 if args.quick else 10**7, 2 if args.quick else 5
        ),
        "batch_by_d": lambda: bench_batch_by_d(
            10**5 if args.quick else 10**6,
            10**6 if args.quick else 10**7,
            2 if args.quick else 3,
            (8, 32) if args.quick else BATCH_D,
        ),
        "cold_fit": lambda: bench_cold_fit(args.quick),
    }
    ticks = cpu_ticks()
    with threadpool_limits(limits=args.threads):
        results = [run() for name, run in cases.items() if name in only]
    after = cpu_ticks()
    steal = None
    if ticks is not None and after is not None and after[1] > ticks[1]:
        steal = (after[0] - ticks[0]) / (after[1] - ticks[1])
        line(f"CPU steal time during the run (the host's other guests): {steal:.1%}")
    seconds = time.perf_counter() - t0
    line(f"all targets met: {'yes' if all(results) else 'NO'} ({seconds:.0f} s in all)")
    table = args.table
    if table is None and not args.quick and not args.only:
        table = str(TABLE)
    if table:
        steal_text = "" if steal is None else f", CPU steal {steal:.1%}"
        write_table(
            Path(table),
            f"`make bench` on python {platform.python_version()}, numpy {np.__version__}, "
            f"scikit-learn {sklearn.__version__}, {platform.machine()}, {os.cpu_count()} CPUs, "
            f"{args.threads} BLAS thread(s); {seconds:.0f} s in all{steal_text}.",
        )
        line(f"wrote {table}")
    return 0 if all(results) else 1


if __name__ == "__main__":
    sys.exit(main())
