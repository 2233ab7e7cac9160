"""``choicelfd benchmark``: its arguments and what it runs (wired in by :mod:`choicelfd.cli`)."""

from __future__ import annotations

import argparse
from collections.abc import Callable

from choicelfd._cli_options import add_jobs, add_seeds

__all__ = ["add_benchmark", "run_benchmark_command"]

_Runner = Callable[[argparse.Namespace], int]


def _int_list(text: str) -> list[int]:
    try:
        return [int(v) for v in text.split(",") if v.strip()]
    except ValueError:
        raise argparse.ArgumentTypeError(
            f"expected comma-separated integers, e.g. 0,1,2; got {text!r}"
        ) from None


def add_benchmark(sub: argparse._SubParsersAction) -> _Runner:
    """Declare ``choicelfd benchmark``."""
    from choicelfd.baselines.benchmark import DOMAINS
    from choicelfd.baselines.methods import METHODS

    p = sub.add_parser(
        "benchmark",
        help="compare teaching methods (BC, DAgger, HG-DAgger, ThriftyDAgger, CE variants) by "
        "teacher effort and success alone",
        description="Teach each domain by each method for each seed in one harness, count the "
        "teacher's effort the same way for all, judge the policies alone on held-out starts, "
        "and write benchmark.json, benchmark.md and one plot per domain into --out.",
    )
    p.add_argument(
        "--domains",
        default="obstacle",
        help=f"comma-separated domains (known: {','.join(DOMAINS)})",
    )
    p.add_argument(
        "--methods",
        default=None,
        help="comma-separated methods (known: " + ",".join(METHODS) + "; default all, or with "
        "--frontier those it sweeps)",
    )
    add_seeds(p, "0-4", "seeds, one run of each method on each domain each")
    p.add_argument("--episodes", type=int, default=20, help="training episodes")
    p.add_argument(
        "--eval-episodes",
        type=int,
        default=20,
        help="held-out starts each policy is judged on",
    )
    p.add_argument(
        "--checkpoints",
        type=_int_list,
        default=None,
        help="comma-separated episodes after which the policy is judged "
        "(1,2,3,5,8,12,16,20,... when not given)",
    )
    p.add_argument(
        "--threshold",
        type=float,
        default=0.9,
        help="the single fixed confidence threshold of ce-single[-opt]",
    )
    p.add_argument(
        "--target-rate",
        type=float,
        default=0.05,
        help="ThriftyDAgger's target rate of requests per gate",
    )
    p.add_argument(
        "--alpha",
        type=float,
        default=0.1,
        help="the conformal gate's miscoverage level (its sets hold the teacher's action with "
        "probability 1 - alpha)",
    )
    p.add_argument(
        "--frontier",
        action="store_true",
        help="instead, sweep each gated method's risk or threshold (conformal: alpha, thrifty: "
        "target rate, ce and ce-opt: the thresholds' risk) and write frontier.json, frontier.csv "
        "and frontier-<domain>.png: labels against the wrong rate of autonomous held-out steps",
    )
    add_jobs(p)
    p.add_argument(
        "--backend",
        choices=("loky", "dask"),
        default="loky",
        help="run in local processes (loky) or on a Dask cluster",
    )
    p.add_argument("--scheduler", default=None, help="Dask scheduler address, with --backend dask")
    p.add_argument("--out", default="results/benchmark", help="output directory")
    p.add_argument("--no-plots", action="store_true", help="write no PNG")
    p.add_argument("--no-progress", action="store_true", help="no progress bar")
    return run_benchmark_command


def run_benchmark_command(args: argparse.Namespace) -> int:
    """Run ``choicelfd benchmark``: print the Markdown table, write the files."""
    from pathlib import Path

    from choicelfd.baselines.benchmark import run_benchmark
    from choicelfd.baselines.methods import METHODS

    if args.frontier:
        return _run_frontier_command(args)
    options = {
        "ce-single": {"threshold": args.threshold},
        "ce-single-opt": {"threshold": args.threshold},
        "thrifty": {"target_rate": args.target_rate},
        "conformal": {"alpha": args.alpha},
    }
    methods = [m.strip() for m in (args.methods or ",".join(METHODS)).split(",") if m.strip()]
    run_benchmark(
        args.domains,
        methods,
        args.seeds,
        args.out,
        args.jobs,
        episodes=args.episodes,
        eval_episodes=args.eval_episodes,
        checkpoints=args.checkpoints,
        method_options={k: v for k, v in options.items() if k in methods},
        backend=args.backend,
        scheduler=args.scheduler,
        plots=not args.no_plots,
        progress=False if args.no_progress else None,
    )
    out = Path(args.out)
    print((out / "benchmark.md").read_text())
    print(f"wrote {out / 'benchmark.json'}, {out / 'benchmark.md'}")
    return 0


def _run_frontier_command(args: argparse.Namespace) -> int:
    """``choicelfd benchmark --frontier``: sweep, write the files, print the points."""
    import csv
    from pathlib import Path

    from choicelfd.baselines.frontier import run_frontier

    run_frontier(
        args.domains,
        args.methods,
        args.seeds,
        args.out,
        args.jobs,
        episodes=args.episodes,
        eval_episodes=args.eval_episodes,
        backend=args.backend,
        scheduler=args.scheduler,
        plots=not args.no_plots,
        progress=False if args.no_progress else None,
    )
    out = Path(args.out)
    with open(out / "frontier.csv", newline="") as fh:
        for row in csv.DictReader(fh):
            wrong = row["wrong_rate"]
            print(
                f"{row['domain']:>9} {row['method']:>9} {row['parameter']}={row['value']:<6} "
                f"labels {float(row['labels']):6.1f}  wrong "
                + ("  -  " if not wrong else f"{100 * float(wrong):5.1f}%")
                + f"  alone {100 * float(row['autonomous_share'] or 'nan'):5.1f}% of steps"
            )
    print(f"wrote {out / 'frontier.json'}, {out / 'frontier.csv'}")
    return 0
