"""The ``choicelfd`` command line: thin wiring over the library, one subcommand per job.

Each subcommand is a pair of functions: ``_add_<name>(subparsers)`` declares its arguments and
``_run_<name>(args)`` does the work, importing what it needs lazily so that ``choicelfd --help``
stays fast and extras are only needed by the subcommands that use them.
"""

from __future__ import annotations

import argparse
import logging
import sys
from collections.abc import Callable, Sequence

__all__ = ["main"]

_Runner = Callable[[argparse.Namespace], int]


def _add_demo(sub: argparse._SubParsersAction) -> _Runner:
    p = sub.add_parser(
        "demo",
        help="learn an option class from synthetic conflicting demonstrations and print it",
    )
    p.add_argument("--seed", type=int, default=0, help="random seed (default 0)")
    p.add_argument("--points", type=int, default=60, help="demonstrations per region (default 60)")
    return _run_demo


def _run_demo(args: argparse.Namespace) -> int:
    from choicelfd.experiments.demo import run_demo

    print(run_demo(seed=args.seed, n_per_region=args.points))
    return 0


# Subcommands, in the order ``--help`` lists them.
_COMMANDS: list[Callable[[argparse._SubParsersAction], _Runner]] = [
    _add_demo,
]


def build_parser() -> tuple[argparse.ArgumentParser, dict[str, _Runner]]:
    """Return the argument parser and the runner of each subcommand."""
    parser = argparse.ArgumentParser(
        prog="choicelfd",
        description="Learning equivalent action choices from demonstration "
        "(Chernova & Veloso 2008).",
    )
    parser.add_argument("-v", "--verbose", action="store_true", help="log progress details")
    sub = parser.add_subparsers(dest="command", metavar="COMMAND")
    runners: dict[str, _Runner] = {}
    for add in _COMMANDS:
        before = set(sub.choices)
        runner = add(sub)
        for name in set(sub.choices) - before:
            runners[name] = runner
    return parser, runners


def main(argv: Sequence[str] | None = None) -> int:
    """Run the ``choicelfd`` command line and return its exit status."""
    parser, runners = build_parser()
    args = parser.parse_args(argv)
    logging.basicConfig(
        level=logging.INFO if args.verbose else logging.WARNING,
        format="%(levelname)s %(name)s: %(message)s",
    )
    if args.command is None:
        parser.print_help()
        return 2
    try:
        return runners[args.command](args)
    except (ValueError, TypeError, FileNotFoundError) as exc:
        print(f"choicelfd {args.command}: error: {exc}", file=sys.stderr)
        return 2


if __name__ == "__main__":  # pragma: no cover
    sys.exit(main())
