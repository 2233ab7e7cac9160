"""A small demonstration: a policy learns an option class from conflicting synthetic data.

Three regions in the unit square, as in the obstacle domain seen from above: far from the post
the teacher always walks forward (F); close to it, the teacher passes left (L) or right (R) at
random, so the demonstrations conflict. The plain Confident Execution policy (CE) cannot separate
L from R and stays unsure there; with option classes (CE-Opt) it learns the choice ``O-LR``.
"""

from __future__ import annotations

import numpy as np

from choicelfd.policy import ConfidencePolicy, Decision

__all__ = ["conflicting_band", "describe_decision", "run_demo"]


def conflicting_band(n_per_region: int = 60, seed: int = 0) -> tuple[np.ndarray, list[str]]:
    """Synthetic demonstrations: F on the left third, L or R at random on the right two thirds."""
    rng = np.random.default_rng(seed)
    X_f = np.column_stack(
        [rng.uniform(0.0, 1.0, n_per_region), rng.uniform(0.0, 1.0, n_per_region)]
    )
    n_band = 2 * n_per_region
    X_b = np.column_stack([rng.uniform(1.2, 3.0, n_band), rng.uniform(0.0, 1.0, n_band)])
    y = ["F"] * n_per_region + [str(a) for a in rng.choice(["L", "R"], size=n_band)]
    return np.vstack([X_f, X_b]), y


def describe_decision(decision: Decision, policy: ConfidencePolicy) -> str:
    """What the robot does with ``decision`` and why, in one phrase.

    For instance ``"acts alone: confidence 0.98 > threshold 0.00"`` or ``"asks the teacher: the
    state is novel (distance 0.31 to the nearest demonstration > threshold 0.05)"``.
    """
    d = decision
    if d.reason == "novel":
        limit = policy.novelty_.threshold if policy.novelty_ is not None else float("nan")
        return (
            f"asks the teacher: the state is novel (distance {d.distance:.2f} to the nearest "
            f"demonstration > threshold {limit:.2f})"
        )
    if d.reason == "low_confidence":
        return (
            f"asks the teacher: confidence {d.confidence:.2f} is not above the threshold "
            f"{d.threshold:.2f} of its decision boundary"
        )
    return f"acts alone: confidence {d.confidence:.2f} > threshold {d.threshold:.2f}"


def run_demo(seed: int = 0, n_per_region: int = 60) -> str:
    """Fit CE and CE-Opt policies on :func:`conflicting_band` data; return a report."""
    X, y = conflicting_band(n_per_region, seed)
    lines = [
        f"{len(y)} demonstrations: F in x < 1, L or R at random in 1.2 < x < 3 (seed {seed})",
        "",
        f"{'policy':<8} {'labels':<22} {'misclassified':>13} {'complete':>9}",
    ]
    for name, options in (("CE", False), ("CE-Opt", True)):
        p = ConfidencePolicy(random_state=seed)
        p = (p if options else p.set_params(options=None)).fit(X, y)
        lines.append(
            f"{name:<8} {', '.join(p.label_names_):<22} {int(p.misclassified_.sum()):>13} "
            f"{'yes' if p.is_complete_ else 'no':>9}"
        )
        for opt in p.option_classes_:
            w = ", ".join(f"{a} {v:.0%}" for a, v in opt.weights.items())
            lines.append(f"{'':<8} option class {opt.name}: {len(opt.indices)} points ({w})")
    p = ConfidencePolicy(random_state=seed).fit(X, y)
    lines += [
        "",
        "complete: every confidence threshold is 0. A complete policy still asks in a novel",
        "state: one farther from every demonstration than "
        f"{p.novelty_.threshold if p.novelty_ is not None else float('inf'):.2f} "
        f"({p.distance_multiplier} x the mean nearest-neighbour distance).",
        "",
    ]
    band = X[n_per_region]  # a demonstrated state in the band
    for where, state in (
        ("a demonstrated state in the band", band),
        ("between the regions", np.array([1.1, 0.5])),
        ("far from every demonstration", np.array([2.0, 3.0])),
    ):
        d = p.decide(state)
        lines.append(
            f"CE-Opt at {np.round(state, 2).tolist()} ({where}): label {d.label}, choices "
            f"{sorted(map(str, d.choices))}, action {d.action}; {describe_decision(d, p)}"
        )
    return "\n".join(lines)
