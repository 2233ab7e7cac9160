"""The ``choicelfd`` command line: thin wiring over the library, one subcommand per job.

Each subcommand is a pair of functions: ``add_<name>(subparsers)`` declares its arguments and
returns ``run_<name>(args)``, which does the work. The commands whose declarations live with the
experiments are imported only when that command runs (the others are listed by their help line
alone), and every command imports what it needs when it runs, so ``choicelfd --help`` loads no
scientific library and extras are only needed by the subcommands that use them.
"""

from __future__ import annotations

import argparse
import importlib
import logging
import sys
from collections.abc import Callable, Sequence
from typing import Any

__all__ = ["main"]

_Runner = Callable[[argparse.Namespace], int]


class _HelpFormatter(argparse.ArgumentDefaultsHelpFormatter):
    """Show each option's default, except where there is none to show (flags, ``None``)."""

    def _get_help_string(self, action: argparse.Action) -> str | None:
        if action.default is None or isinstance(action.default, bool):
            return action.help
        return super()._get_help_string(action)


class _Parser(argparse.ArgumentParser):
    """An argument parser whose help shows the defaults; subcommands inherit it."""

    def __init__(self, *args: Any, **kwargs: Any) -> None:
        kwargs.setdefault("formatter_class", _HelpFormatter)
        super().__init__(*args, **kwargs)


def _add_demo(sub: argparse._SubParsersAction) -> _Runner:
    p = sub.add_parser(
        "demo",
        help="learn an option class from synthetic conflicting demonstrations and print it",
    )
    p.add_argument("--seed", type=int, default=0, help="random seed")
    p.add_argument("--points", type=int, default=60, help="demonstrations per region")
    return _run_demo


def _run_demo(args: argparse.Namespace) -> int:
    from choicelfd.experiments.demo import run_demo

    print(run_demo(seed=args.seed, n_per_region=args.points))
    return 0


def _add_record(sub: argparse._SubParsersAction) -> _Runner:
    p = sub.add_parser(
        "record",
        help="record a library of simulated-teacher trials in the obstacle domain (JSON Lines)",
    )
    p.add_argument("--trials", type=int, default=50, help="number of trials")
    p.add_argument("--seed", type=int, default=0, help="root random seed")
    p.add_argument("--out", required=True, help="file to write (choicelfd-trials JSON Lines)")
    p.add_argument(
        "--strictness",
        choices=("lenient", "strict"),
        default="lenient",
        help="what the teacher corrects, stored for the replay",
    )
    p.add_argument(
        "--inconsistency",
        type=float,
        default=1.0,
        help="0 = a perfectly consistent teacher, 1 = the paper's",
    )
    p.add_argument(
        "--sensor-noise",
        type=float,
        default=None,
        help="robot vision noise per unit of distance to the post (default: the domain's, 0.03)",
    )
    p.add_argument(
        "--actuation-noise",
        type=float,
        default=None,
        help="step noise as a fraction of the step (default: the domain's, 0.1)",
    )
    p.add_argument(
        "--plot",
        default=None,
        metavar="FILE",
        help="also save a Fig. 5-like PNG to FILE (needs matplotlib: the plot extra)",
    )
    return _run_record


def _run_record(args: argparse.Namespace) -> int:
    from choicelfd.teachers import record_library

    if args.plot:
        from choicelfd._extras import require

        require("matplotlib", "--plot")  # before recording, so nothing is wasted

    library = record_library(
        n_trials=args.trials,
        seed=args.seed,
        sensor_noise=args.sensor_noise,
        actuation_noise=args.actuation_noise,
        strictness=args.strictness,
        inconsistency=args.inconsistency,
    )
    path = library.save(args.out)
    sides = [t.side.name if t.side is not None else "-" for t in library]
    print(
        f"recorded {len(library)} trials, {library.n_steps} steps "
        f"({library.multi_valid_fraction:.0%} with several valid actions; "
        f"left {sides.count('L')}, right {sides.count('R')}, "
        f"collisions {sum(t.collided for t in library)}) to {path}"
    )
    if args.plot:
        import matplotlib

        matplotlib.use("Agg")
        from choicelfd.plotting import plot_library

        ax = plot_library(library)
        ax.get_figure().savefig(args.plot, dpi=120)  # type: ignore[union-attr]
        print(f"figure saved to {args.plot}")
    return 0


def _add_teach(sub: argparse._SubParsersAction) -> _Runner:
    p = sub.add_parser(
        "teach",
        help="teach the robot yourself in a browser (needs the web extra)",
        description="Serve the teaching console on 127.0.0.1: the robot walks towards the post, "
        "asks when it is unsure, and you answer or correct it with the arrow keys. With --domain "
        "highway or minigrid the page shows that simulator's own frames and one button (and key) "
        "per action. Every demonstration is stored in the session file before it is "
        "acknowledged; running the command again on the same file resumes the same policy.",
    )
    p.add_argument(
        "--domain",
        choices=("obstacle", "highway", "minigrid", "minigrid-empty"),
        default=None,
        help="what to teach in a new session (default: obstacle, the paper's domain; highway "
        "and minigrid need the domains extra); a resumed session keeps its own",
    )
    p.add_argument("--port", type=int, default=8000, help="port on 127.0.0.1 (0: any free port)")
    p.add_argument(
        "--session",
        default=None,
        help="session file, created or resumed (default: choicelfd-DOMAIN.sqlite here)",
    )
    p.add_argument("--no-browser", action="store_true", help="do not open a browser")
    p.add_argument(
        "--seed",
        type=int,
        default=None,
        help="root seed of a new session (default: 0; ignored when resuming one)",
    )
    p.add_argument(
        "--export",
        metavar="FILE",
        default=None,
        help="write the session as a choicelfd-trials JSON Lines library to FILE and exit",
    )
    return _run_teach


def _run_teach(args: argparse.Namespace) -> int:
    import contextlib
    import sqlite3
    from pathlib import Path

    try:
        from choicelfd.web.session import SessionStore
        from choicelfd.web.task_session import default_session

        if args.session is None:
            args.session = str(default_session(args.domain))
        if args.export is not None:
            from choicelfd.web.task_session import session_domain

            if not Path(args.session).exists():
                raise FileNotFoundError(f"no session file {args.session}")
            domain = session_domain(args.session)
            if domain not in (None, "obstacle"):
                raise ValueError(
                    f"--export writes a trial library of the obstacle domain; {args.session} is "
                    f"a {domain} session, whose steps the file itself holds "
                    "(choicelfd.web.TaskSessionStore reads it)"
                )
            with SessionStore(args.session) as store:
                library = store.to_library()
                library.save(args.export)
            print(f"exported {len(library)} trials, {library.n_steps} steps to {args.export}")
            return 0
        from choicelfd._extras import MissingExtraError, missing_extra, require_extra

        try:
            require_extra("web", "the teaching console")
            from choicelfd.web.app import serve
        except ImportError as exc:  # the web extra, or a module it needs, is missing
            if not isinstance(exc, MissingExtraError) and missing_extra(exc) is None:
                raise
            if not isinstance(exc, MissingExtraError):
                exc = MissingExtraError(
                    "the teaching console needs the web extra: pip install 'choicelfd[web]'"
                )
            print(f"choicelfd teach: {exc}", file=sys.stderr)
            return 2

        def announce(url: str) -> None:
            print(
                f"choicelfd teach: serving {url} (session {args.session}); Ctrl-C to stop",
                flush=True,
            )

        with contextlib.suppress(KeyboardInterrupt):
            serve(
                args.session,
                domain=args.domain,
                port=args.port,
                open_browser=not args.no_browser,
                seed=args.seed,
                announce=announce,
            )
        return 0
    except (ValueError, OSError, sqlite3.Error) as exc:  # a session that cannot be served
        message = " ".join(str(exc).split()) or type(exc).__name__
        print(f"choicelfd teach: error: {message}", file=sys.stderr)
        return 2


# The subcommands, in the order ``--help`` lists them: their help line and where they are declared,
# a function of this module or "module:function" (imported only when that command runs).
_COMMANDS: list[tuple[str, str, Callable[[argparse._SubParsersAction], _Runner] | str]] = [
    (
        "demo",
        "learn an option class from synthetic conflicting demonstrations and print it",
        _add_demo,
    ),
    (
        "record",
        "record a library of simulated-teacher trials in the obstacle domain (JSON Lines)",
        _add_record,
    ),
    ("teach", "teach the robot yourself in a browser (needs the web extra)", _add_teach),
    (
        "reproduce",
        "rerun the paper's Table I (CE vs CE-Opt) and Figures 3-6; print the table",
        "choicelfd.experiments.commands:add_reproduce",
    ),
    (
        "sweep",
        "rerun Table I varying option_scale, distance_multiplier, sensor noise and the teacher, "
        "one at a time; write a CSV and a plot",
        "choicelfd.experiments.commands:add_sweep",
    ),
    (
        "benchmark",
        "compare teaching methods (BC, DAgger, HG-DAgger, ThriftyDAgger, CE variants) by teacher "
        "effort and success alone",
        "choicelfd.baselines.command:add_benchmark",
    ),
    (
        "study-options",
        "compare option-class methods on the Table I protocol and plot the "
        "completeness/safety frontier",
        "choicelfd.experiments.research:add_study_options",
    ),
]


def _declared_later(args: argparse.Namespace) -> int:  # pragma: no cover - never run
    raise AssertionError("a subcommand listed by its help line alone was run")


def build_parser(
    command: str | None = None,
) -> tuple[argparse.ArgumentParser, dict[str, _Runner]]:
    """Return the argument parser and the runner of each subcommand.

    Parameters
    ----------
    command : str, optional
        Declare only this subcommand's options (and those of the light ones defined here); the
        others are listed by their help line alone, so nothing they need is imported. Default:
        every subcommand in full.
    """
    from choicelfd._version import __version__

    parser = _Parser(
        prog="choicelfd",
        description="Learning equivalent action choices from demonstration "
        "(Chernova & Veloso 2008). Run 'choicelfd COMMAND --help' for a command's options.",
        epilog="The core install runs demo and record; reproduce, sweep and study-options "
        "draw figures and progress bars with the experiments extra "
        "(pip install 'choicelfd[experiments]') and run without it; teach needs the web extra "
        "(pip install 'choicelfd[web]').",
    )
    parser.add_argument("--version", action="version", version=f"choicelfd {__version__}")
    parser.add_argument("-v", "--verbose", action="store_true", help="log progress details")
    sub = parser.add_subparsers(dest="command", metavar="COMMAND")
    runners: dict[str, _Runner] = {}
    for name, help_line, add in _COMMANDS:
        if isinstance(add, str):
            if command is not None and command != name:
                sub.add_parser(name, help=help_line, add_help=False)
                runners[name] = _declared_later
                continue
            module, _, function = add.partition(":")
            add = getattr(importlib.import_module(module), function)
        runners[name] = add(sub)
    return parser, runners


def _command_in(argv: Sequence[str]) -> str:
    """The subcommand ``argv`` names: its first word that is not an option ("" for none)."""
    return next((a for a in argv if not a.startswith("-")), "")


def main(argv: Sequence[str] | None = None) -> int:
    """Run the ``choicelfd`` command line and return its exit status."""
    words = sys.argv[1:] if argv is None else list(argv)
    parser, runners = build_parser(_command_in(words))
    args = parser.parse_args(words)
    logging.basicConfig(
        level=logging.INFO if args.verbose else logging.WARNING,
        format="%(levelname)s %(name)s: %(message)s",
    )
    if args.command is None:
        parser.print_help()
        return 2
    from choicelfd._extras import MissingExtraError

    try:
        return runners[args.command](args)
    except (ValueError, TypeError, FileNotFoundError, MissingExtraError) as exc:
        print(f"choicelfd {args.command}: error: {exc}", file=sys.stderr)
        return 2


if __name__ == "__main__":  # pragma: no cover
    sys.exit(main())
