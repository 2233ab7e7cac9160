"""The ``choicelfd reproduce`` and ``choicelfd sweep`` subcommands, wired into :mod:`choicelfd.cli`.

Each is a pair, as in :mod:`choicelfd.cli`: ``add_<name>(subparsers)`` declares the arguments and
returns ``run_<name>(args)``, which does the work and prints; the library underneath only logs.
"""

from __future__ import annotations

import argparse
import json
import time
from collections.abc import Callable
from pathlib import Path

__all__ = ["add_reproduce", "add_sweep", "run_reproduce", "run_sweep_command"]

_Runner = Callable[[argparse.Namespace], int]


def _add_experiment_options(
    p: argparse.ArgumentParser, evaluations: int, out: str, episodes: int
) -> None:
    p.add_argument("--seed", type=int, default=0, help="root seed (default 0)")
    p.add_argument(
        "--closed-loop-episodes",
        type=int,
        default=episodes,
        help=f"episodes each final policy walks alone (default {episodes}; 0 skips)",
    )
    p.add_argument(
        "--evaluations",
        type=int,
        default=evaluations,
        help=f"random trial orders per arm (default {evaluations})",
    )
    p.add_argument("--trials", type=int, default=50, help="trials in the library (default 50)")
    p.add_argument(
        "--jobs", type=int, default=-1, help="worker processes, -1 for every core (default -1)"
    )
    p.add_argument(
        "--backend",
        choices=("loky", "dask"),
        default="loky",
        help="run evaluations in local processes (loky) or on a Dask cluster (default loky)",
    )
    p.add_argument("--scheduler", default=None, help="Dask scheduler address, with --backend dask")
    p.add_argument("--out", default=out, help=f"output directory (default {out})")
    p.add_argument(
        "--no-progress", action="store_true", help="no progress bar (it is off without a TTY)"
    )


def add_reproduce(sub: argparse._SubParsersAction) -> _Runner:
    """Declare ``choicelfd reproduce``."""
    p = sub.add_parser(
        "reproduce",
        help="rerun the paper's Table I (CE vs CE-Opt) and Figures 3-6; print the table",
        description="Record the demonstration library, replay it in random orders through "
        "Confident Execution with and without option classes (the same orders for both), print "
        "Table I beside the paper's with paired tests, and write table1.json, table1.md and the "
        "figures into --out.",
    )
    _add_experiment_options(p, 20, "results", episodes=20)
    p.add_argument(
        "--distance-multiplier",
        type=float,
        default=1.0,
        help="novelty test multiplier; 0 switches it off (default 1.0)",
    )
    p.add_argument(
        "--method",
        choices=("paper", "library"),
        default="paper",
        help="option classes as the paper's Algorithm 1 (paper, the default) or as the "
        "library's default ConfidencePolicy (library: inseparable regions, split by conflict, "
        "choices by the nearest demonstrations); the flags below override single parts",
    )
    p.add_argument(
        "--option-members",
        choices=("low_confidence", "conflict", "both", "inseparable"),
        default=None,
        help="which points form option classes: the paper's Algorithm 1 (low_confidence) or a "
        "variant (inseparable: where a local classifier cannot beat chance)",
    )
    p.add_argument(
        "--option-weights",
        choices=("class", "local", "neighbours"),
        default=None,
        help="bias of the choice in an option class: its demonstration counts (class), the "
        "action posterior at the robot's state (local) or the nearest demonstrations "
        "(neighbours)",
    )
    p.add_argument(
        "--option-split",
        choices=("yes", "no"),
        default=None,
        help="split inseparable regions where their conflict is with actions an option lacks",
    )
    p.add_argument(
        "--novel-action",
        choices=("classifier", "neighbours"),
        default=None,
        help="the unsupervised action in a novel state: the classifier's or the nearest "
        "demonstrations'",
    )
    p.add_argument(
        "--option-scale", type=float, default=1.5, help="Algorithm 1 radius scale (default 1.5)"
    )
    p.add_argument(
        "--strictness",
        choices=("lenient", "strict"),
        default="lenient",
        help="what the replaying teacher corrects (default lenient)",
    )
    p.add_argument("--no-figures", action="store_true", help="skip the PNG figures")
    return run_reproduce


def _policy_params(args: argparse.Namespace) -> tuple[tuple[str, object], ...]:
    """The policy parts of ``--method`` and the flags that override single parts.

    ``paper`` is :func:`~choicelfd.paper_policy`, what
    :class:`~choicelfd.experiments.Table1Config` runs by itself, so it adds nothing; ``library``
    takes the parts of the library's default :class:`~choicelfd.ConfidencePolicy`.
    """
    from choicelfd import choice
    from choicelfd.options import Algorithm1Options, InseparableOptions
    from choicelfd.policy import ConfidencePolicy

    params: dict[str, object] = {}
    library = args.method == "library"
    if library:
        defaults = ConfidencePolicy().get_params(deep=False)
        params = {name: defaults[name] for name in ("options", "choice", "novel")}
    split = None if args.option_split is None else args.option_split == "yes"
    if args.option_members == "inseparable":
        params["options"] = InseparableOptions(split=library if split is None else split)
    elif args.option_members is not None:
        params["options"] = Algorithm1Options(members=args.option_members)
    elif library and split is not None:
        params["options"] = InseparableOptions(split=split)
    weights = {
        "class": choice.ClassShares,
        "local": choice.LocalPosterior,
        "neighbours": choice.NeighbourShares,
    }
    if args.option_weights is not None:
        params["choice"] = weights[args.option_weights]()
    novel = {"classifier": choice.ClassifierAction, "neighbours": choice.NearestDemonstrations}
    if args.novel_action is not None:
        params["novel"] = novel[args.novel_action]()
    return tuple(params.items())


def run_reproduce(args: argparse.Namespace) -> int:
    """Run ``choicelfd reproduce``."""
    from choicelfd.experiments.table1 import Table1Config, run_table1

    start = time.perf_counter()
    config = Table1Config(
        seed=args.seed,
        evaluations=args.evaluations,
        trials=args.trials,
        distance_multiplier=args.distance_multiplier or None,
        option_scale=args.option_scale,
        strictness=args.strictness,
        closed_loop_episodes=args.closed_loop_episodes,
        policy_params=_policy_params(args),
    )
    result = run_table1(
        config,
        jobs=args.jobs,
        backend=args.backend,
        scheduler=args.scheduler,
        progress=False if args.no_progress else None,
    )
    out = Path(args.out)
    out.mkdir(parents=True, exist_ok=True)
    (out / "table1.json").write_text(json.dumps(result.to_json(), indent=1) + "\n")
    (out / "table1.md").write_text(result.to_markdown() + "\n")
    print(result.format_table())
    written = [out / "table1.json", out / "table1.md"]
    if not args.no_figures:
        from choicelfd.experiments.figures import write_figures

        written += write_figures(result, out)
    print(f"\nwrote {', '.join(str(p) for p in written)}")
    print(f"evaluations {result.seconds:.1f} s, total {time.perf_counter() - start:.1f} s")
    return 0


def add_sweep(sub: argparse._SubParsersAction) -> _Runner:
    """Declare ``choicelfd sweep``."""
    from choicelfd.experiments.sweep import DEFAULT_GRID

    p = sub.add_parser(
        "sweep",
        help="rerun Table I varying option_scale, distance_multiplier, sensor noise and the "
        "teacher, one at a time; write a CSV and a plot",
    )
    _add_experiment_options(p, 6, "results/sweep", episodes=10)
    p.add_argument(
        "--parameters",
        nargs="+",
        default=None,
        choices=list(DEFAULT_GRID),
        metavar="NAME",
        help=f"parameters to sweep (default all: {' '.join(DEFAULT_GRID)})",
    )
    return run_sweep_command


def run_sweep_command(args: argparse.Namespace) -> int:
    """Run ``choicelfd sweep``."""
    import matplotlib

    matplotlib.use("Agg")
    from choicelfd.experiments.figures import plot_sweep
    from choicelfd.experiments.sweep import DEFAULT_GRID, run_sweep, write_csv
    from choicelfd.experiments.table1 import Table1Config

    start = time.perf_counter()
    names = args.parameters or list(DEFAULT_GRID)
    base = Table1Config(
        seed=args.seed,
        evaluations=args.evaluations,
        trials=args.trials,
        closed_loop_episodes=args.closed_loop_episodes,
    )
    rows = run_sweep(
        base,
        {n: DEFAULT_GRID[n] for n in names},
        jobs=args.jobs,
        backend=args.backend,
        scheduler=args.scheduler,
        progress=False if args.no_progress else None,
    )
    out = Path(args.out)
    out.mkdir(parents=True, exist_ok=True)
    csv_path = write_csv(rows, out / "sweep.csv")
    plot_sweep(rows, out / "sweep.png")
    print(
        f"{'parameter':<20} {'value':>8} {'arm':<7} {'total':>6} {'OR':>5} {'strict':>6} "
        f"{'behav':>6} {'wrong':>6} {'closed':>6}"
    )
    for r in rows:
        print(
            f"{r['parameter']:<20} {r['value']!s:>8} {r['arm']:<7} {r['total_mean']:>6.1f} "
            f"{r['or_mean']:>5.1f} {r['complete_rate']:>6.0%} "
            f"{r['behavioural_complete_rate']:>6.0%} {r['final_wrong_mean']:>6.1%} "
            f"{r['closed_loop_success_mean']:>6.0%}"
        )
    print(f"\nwrote {csv_path} and {out / 'sweep.png'} in {time.perf_counter() - start:.1f} s")
    return 0
