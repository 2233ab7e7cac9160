"""The options every ``choicelfd`` command spells the same way: ``--seeds`` and ``--jobs``.

Imported by the commands' argument declarations, so it imports nothing but ``argparse``.
"""

from __future__ import annotations

import argparse

__all__ = ["JOBS", "add_jobs", "add_seeds", "seed_list"]

#: The default of ``--jobs`` in every command: every core.
JOBS = -1


def seed_list(text: str) -> list[int]:
    """``--seeds``: comma-separated seeds and ranges, ``"0,1,2"``, ``"0-4"`` or ``"0-2,7"``.

    A range includes both ends. Raises ``argparse.ArgumentTypeError`` naming what was given.
    """
    seeds: list[int] = []
    try:
        for part in text.split(","):
            part = part.strip()
            if not part:
                continue
            first, dash, last = part.partition("-")
            if not dash:
                seeds.append(int(part))
                continue
            lo, hi = int(first), int(last)
            if hi < lo:
                raise ValueError(part)
            seeds.extend(range(lo, hi + 1))
    except ValueError:
        raise argparse.ArgumentTypeError(
            f"expected seeds as comma-separated integers and ranges (0,1,2 or 0-4); got {text!r}"
        ) from None
    if not seeds or min(seeds) < 0:
        raise argparse.ArgumentTypeError(
            f"expected at least one seed, none negative (0,1,2 or 0-4); got {text!r}"
        )
    return seeds


def add_seeds(
    parser: argparse.ArgumentParser | argparse._ArgumentGroup, default: str, what: str
) -> None:
    """Declare ``--seeds`` (a list; ``0-4`` is a range) with ``default`` as it is typed."""
    parser.add_argument(
        "--seeds", type=seed_list, default=default, help=f"{what}: comma-separated, 0-4 a range"
    )


def add_jobs(parser: argparse.ArgumentParser | argparse._ArgumentGroup) -> None:
    """Declare ``--jobs`` with the one default of every command."""
    parser.add_argument(
        "--jobs",
        type=int,
        default=JOBS,
        help="worker processes, -1 for every core (one process without joblib); the results "
        "are the same whatever the number",
    )
