"""The ``choicelfd reproduce`` and ``choicelfd sweep`` subcommands, wired into :mod:`choicelfd.cli`.

Each is a pair, as in :mod:`choicelfd.cli`: ``add_<name>(subparsers)`` declares the arguments and
returns ``run_<name>(args)``, which does the work and prints; the library underneath only logs.
"""

from __future__ import annotations

import argparse
import json
import sys
import time
from collections.abc import Callable
from pathlib import Path
from typing import TYPE_CHECKING

__all__ = [
    "METHOD_DESCRIPTIONS",
    "add_reproduce",
    "add_sweep",
    "default_out",
    "method_name",
    "run_reproduce",
    "run_sweep_command",
]

from choicelfd._cli_options import add_jobs

if TYPE_CHECKING:
    from choicelfd.experiments.table1 import Table1Result

_Runner = Callable[[argparse.Namespace], int]


def _add_experiment_options(
    p: argparse.ArgumentParser, evaluations: int, out: str | None, episodes: int, out_help: str
) -> None:
    p.add_argument("--seed", type=int, default=0, help="root seed of the library and the orders")
    p.add_argument(
        "--closed-loop-episodes",
        type=int,
        default=episodes,
        help="episodes each final policy walks alone (0 skips)",
    )
    p.add_argument(
        "--evaluations", type=int, default=evaluations, help="random trial orders per arm"
    )
    p.add_argument("--trials", type=int, default=50, help="trials in the library")
    add_jobs(p)
    p.add_argument(
        "--backend",
        choices=("loky", "dask"),
        default="loky",
        help="run evaluations in local processes (loky) or on a Dask cluster (needs the dask "
        "extra)",
    )
    p.add_argument(
        "--scheduler",
        default=None,
        help="Dask scheduler address such as tcp://HOST:8786, with --backend dask",
    )
    p.add_argument("--out", default=out, help=out_help)
    p.add_argument(
        "--no-progress",
        action="store_true",
        help="no progress report (otherwise a bar on a terminal, a line every 20 s elsewhere)",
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
    _add_experiment_options(
        p,
        20,
        None,
        episodes=20,
        out_help="output directory (default: results for --method paper, results/library for "
        "--method library, results/<method>-<flag>-<value>... when flags below override parts); "
        "a directory holding another method's table1.json is refused",
    )
    _add_method_options(p)
    _add_domain_options(p)
    return run_reproduce


def _add_method_options(p: argparse.ArgumentParser) -> None:
    """``reproduce``'s method, the flags that override its parts, the teacher and the figures."""
    p.add_argument(
        "--distance-multiplier",
        type=float,
        default=1.0,
        help="novelty test multiplier; 0 switches it off",
    )
    p.add_argument(
        "--method",
        choices=("paper", "library"),
        default="paper",
        help="option classes as the paper's Algorithm 1 (paper) or as the library's default "
        "ConfidencePolicy (library: thresholds set out of sample at a stated risk, inseparable "
        "regions split by conflict, choices by the nearest demonstrations); the flags below "
        "override single parts",
    )
    p.add_argument(
        "--option-members",
        choices=("low_confidence", "conflict", "both", "inseparable"),
        default=None,
        help="which points form option classes: the paper's Algorithm 1 (low_confidence) or a "
        "variant (inseparable: where a local classifier cannot beat chance); default: the "
        "method's",
    )
    p.add_argument(
        "--option-weights",
        choices=("class", "local", "neighbours"),
        default=None,
        help="bias of the choice in an option class: its demonstration counts (class), the "
        "action posterior at the robot's state (local) or the nearest demonstrations "
        "(neighbours); default: the method's",
    )
    p.add_argument(
        "--option-split",
        choices=("yes", "no"),
        default=None,
        help="split inseparable regions where their conflict is with actions an option lacks; "
        "default: the method's",
    )
    p.add_argument(
        "--novel-action",
        choices=("classifier", "neighbours"),
        default=None,
        help="the unsupervised action in a novel state: the classifier's or the nearest "
        "demonstrations'; default: the method's",
    )
    p.add_argument(
        "--option-scale",
        type=float,
        default=1.5,
        help="Algorithm 1's linking radius, in mean nearest-neighbour distances",
    )
    p.add_argument(
        "--strictness",
        choices=("lenient", "strict"),
        default="lenient",
        help="what the replaying teacher corrects",
    )
    p.add_argument(
        "--heldout-episodes",
        type=int,
        default=20,
        help="held-out teacher trials judging each final policy's offered choices against the "
        "oracle's valid actions; 0 skips them",
    )
    p.add_argument(
        "--no-figures",
        action="store_true",
        help="skip the PNG figures (skipped with a notice when matplotlib is not installed)",
    )


def _add_domain_options(p: argparse.ArgumentParser) -> None:
    """``reproduce --domain``: CE against CE-Opt on a third-party task."""
    from choicelfd.experiments import domains

    group = p.add_argument_group(
        "third-party domains",
        "--domain runs CE against CE-Opt on a Gymnasium task (needs the domains extra), both "
        "arms the library's default ConfidencePolicy (CE with options=None). With --protocol "
        "table1 (the default) it is the Table I protocol: a library of --trials teacher trials "
        "recorded with the task's scripted teacher, replayed in --evaluations paired random "
        "orders; --seed, --evaluations, --trials, --jobs, --backend, --scheduler, "
        "--closed-loop-episodes (episodes alone in the task's env), --heldout-episodes, "
        "--strictness, --out (default results/<domain>), --no-figures and --no-progress apply, "
        "and table1.json, table1.md and <domain>_table1_choices.png are written. With "
        "--protocol live the scripted teacher answers during CBA episodes and only --seeds, "
        "--episodes, --alone, --heldout, --arm, --arms, --out, --no-figures "
        "apply. --method, --distance-multiplier and the option flags apply to neither",
    )
    domains.add_arguments(group, out=False)
    group.add_argument(
        "--protocol",
        choices=("table1", "live"),
        default="table1",
        help="with --domain: the paper's Table I on a recorded library, or CBA episodes taught "
        "live by the scripted teacher",
    )


def _policy_params(args: argparse.Namespace) -> tuple[tuple[str, object], ...]:
    """The policy parts of ``--method`` and the flags that override single parts.

    ``paper`` is :func:`~choicelfd.paper_policy`, what
    :class:`~choicelfd.experiments.Table1Config` runs by itself, so it adds nothing; ``library``
    takes the parts of the library's default :class:`~choicelfd.ConfidencePolicy`.
    """
    from choicelfd import choice
    from choicelfd.options import Algorithm1Options, InseparableOptions
    from choicelfd.presets import library_parts

    params: dict[str, object] = {}
    library = args.method == "library"
    if library:
        params = dict(library_parts())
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


#: What each ``--method`` runs, for the printed header and ``table1.md``.
METHOD_DESCRIPTIONS: dict[str, str] = {
    "paper": "the paper's Algorithm 1 (low-confidence option classes, class-wide choice weights)",
    "library": "the library's default option classes (thresholds set out of sample at a stated "
    "risk, inseparable regions split by conflict, choices by the nearest demonstrations)",
}

_OVERRIDES = ("option_members", "option_weights", "option_split", "novel_action")


def method_name(args: argparse.Namespace) -> str:
    """The name of the method ``args`` run: ``--method``, then each overriding flag and value.

    For instance ``"paper"``, ``"library"`` or ``"paper-option-weights-local"``. It names the
    default output directory and is stored in ``table1.json``.
    """
    parts = [args.method]
    for name in _OVERRIDES:
        value = getattr(args, name)
        if value is not None:
            parts += [name.replace("_", "-"), str(value)]
    return "-".join(parts)


def default_out(method: str) -> Path:
    """Where ``reproduce`` writes by default: ``results`` for the paper, else results/<method>."""
    return Path("results") if method == "paper" else Path("results") / method


def _stored_method(path: Path) -> str | None:
    """The method of an existing ``table1.json``; files that predate the ``method`` key and
    carry no policy parameters ran the paper's method. A third-party domain's is
    ``"<method> on <domain>"``."""
    try:
        doc = json.loads(path.read_text(encoding="utf-8"))
    except (OSError, ValueError):
        return None
    if not isinstance(doc, dict):
        return None
    if isinstance(doc.get("method"), str):
        if isinstance(doc.get("domain"), str):
            return f"{doc['method']} on {doc['domain']}"
        return str(doc["method"])
    config = doc.get("config")
    if isinstance(config, dict) and not config.get("policy_params"):
        return "paper"
    return None


def _check_out(out: Path, method: str, default: Path | None = None) -> None:
    """Refuse an output directory that holds another method's (or domain's) Table I."""
    table = out / "table1.json"
    if not table.exists():
        return
    stored = _stored_method(table)
    if stored != method:
        held = "an unreadable or unnamed run" if stored is None else f"method {stored!r}"
        default = default_out(method) if default is None else default
        raise ValueError(
            f"{table} holds {held}, not {method!r}; choose another --out (default for this "
            f"method: {default}) or remove it. Nothing was run or overwritten"
        )


def _run_domain(args: argparse.Namespace) -> int:
    """``choicelfd reproduce --domain NAME``: CE against CE-Opt on a third-party task."""
    from choicelfd._extras import require
    from choicelfd.experiments import domains

    require("highway_env" if args.domain == "highway" else "minigrid", "--domain")
    if args.out is None:
        args.out = str(Path("results") / args.domain)
    domains.main(args)
    return 0


#: The one method ``reproduce --domain`` runs, with its description.
DOMAIN_METHOD = "library"
_DOMAIN_DESCRIPTION = (
    "the library's default ConfidencePolicy on both arms (CE with options=None), bound to the "
    "task's binding actions"
)


def _domain_command(args: argparse.Namespace, out: Path) -> str:
    """The command line that reruns a ``reproduce --domain`` Table I."""
    return (
        f"choicelfd reproduce --domain {args.domain} --seed {args.seed} --trials {args.trials} "
        f"--evaluations {args.evaluations} --closed-loop-episodes {args.closed_loop_episodes} "
        f"--heldout-episodes {args.heldout_episodes} --strictness {args.strictness} "
        f"--jobs {args.jobs} --out {out}"
    )


def _run_domain_table1(args: argparse.Namespace) -> int:
    """``choicelfd reproduce --domain NAME``: the Table I protocol on a third-party task."""
    from choicelfd.experiments import domains
    from choicelfd.experiments.table1 import Table1Config, run_table1

    start = time.perf_counter()
    out, figures = _check_domain_args(args)
    task = domains.domain_task(args.domain)
    config = Table1Config(
        task,
        seed=args.seed,
        evaluations=args.evaluations,
        trials=args.trials,
        strictness=args.strictness,
        closed_loop_episodes=args.closed_loop_episodes,
        heldout_episodes=args.heldout_episodes,
    )
    library = config.record()
    recorded = time.perf_counter() - start
    result = run_table1(
        config,
        library=library,
        jobs=args.jobs,
        backend=args.backend,
        scheduler=args.scheduler,
        progress=not args.no_progress,
    )
    command = _domain_command(args, out)
    out.mkdir(parents=True, exist_ok=True)
    doc = {
        "method": DOMAIN_METHOD,
        "domain": args.domain,
        "method_description": _DOMAIN_DESCRIPTION,
        "command": command,
        "record_seconds": recorded,
        **result.to_json(),
    }
    written = [out / "table1.json", out / "table1.md"]
    if figures:
        # The CE-Opt policy of the first order, drawn against the oracle.
        policy = result.arm("CE-Opt")[0].policy
        written.append(
            domains.plot_choice_map(
                task, policy, out / f"{args.domain}_table1_choices.png", episodes=10, seed=0
            )
        )
    total = time.perf_counter() - start
    timing = (
        f"recording {recorded:.0f} s, evaluations {result.seconds:.0f} s, total {total:.0f} s "
        f"(--jobs {args.jobs})"
    )
    doc["seconds_total"] = total
    (out / "table1.json").write_text(json.dumps(doc, indent=1, default=str) + "\n")
    (out / "table1.md").write_text(_domain_markdown(args, result, figures, command, timing))
    print(f"Table I protocol on {args.domain}, method {DOMAIN_METHOD}: {_DOMAIN_DESCRIPTION}.")
    print(result.format_table())
    print(f"\nwrote {', '.join(str(p) for p in written)}")
    print(timing)
    return 0


def _check_domain_args(args: argparse.Namespace) -> tuple[Path, bool]:
    """Refuse flags that do not apply to ``--domain``; the output directory, and whether to draw.

    The extras are checked first, and an output directory holding another run is refused
    before anything runs.
    """
    from choicelfd._extras import available, install_hint, require

    require("highway_env" if args.domain == "highway" else "minigrid", "--domain")
    overrides = [f"--{n.replace('_', '-')}" for n in _OVERRIDES if getattr(args, n) is not None]
    if overrides:
        raise ValueError(
            f"{', '.join(overrides)} do not apply to --domain: both arms are the library's "
            "default ConfidencePolicy"
        )
    if args.backend == "dask":
        require("distributed", "--backend dask")
    default = Path("results") / args.domain
    out = Path(args.out) if args.out is not None else default
    _check_out(out, f"{DOMAIN_METHOD} on {args.domain}", default)
    figures = not args.no_figures
    if figures and not available("matplotlib"):
        figures = False
        print(
            "choicelfd reproduce: figure skipped, matplotlib is not installed "
            f"({install_hint('matplotlib')}); --no-figures silences this",
            file=sys.stderr,
        )
    return out, figures


def _domain_markdown(
    args: argparse.Namespace, result: Table1Result, figures: bool, command: str, timing: str
) -> str:
    """The ``table1.md`` of a ``reproduce --domain`` run."""
    config, library = result.config, result.library
    task = config.domain
    alone, fid = result.alone_markdown(), result.fidelity_markdown()
    return (
        f"# Table I protocol on {args.domain}\n\n{task.description.rstrip('.')}. Method "
        f"`{DOMAIN_METHOD}`: "
        f"{_DOMAIN_DESCRIPTION}. {len(library)} teacher trials recorded with seed {config.seed} "
        f"({library.n_steps} steps, {library.multi_valid_fraction:.0%} with several valid "
        f"actions; the teacher succeeded in {library.success_rate:.0%}), {config.evaluations} "
        f"paired orders per arm, teacher {config.strictness}.\n\n"
        f"{result.to_markdown()}\n"
        + (
            f"\nAlone in the environment, {config.closed_loop_episodes} episodes per final "
            f"policy:\n\n{alone}\n"
            if alone
            else ""
        )
        + (
            f"\nChoice-set fidelity on {config.heldout_episodes} held-out teacher trials "
            f"(another seed):\n\n{fid}\n"
            if fid
            else ""
        )
        + (
            f"\nFigure: `{args.domain}_table1_choices.png` (the first order's CE-Opt policy).\n"
            if figures
            else ""
        )
        + f"\nGenerated by `{command}`; {timing}.\n"
    )


def run_reproduce(args: argparse.Namespace) -> int:
    """Run ``choicelfd reproduce``."""
    from choicelfd._extras import available, install_hint, require
    from choicelfd.experiments.table1 import Table1Config, run_table1

    if getattr(args, "domain", None) is not None:
        if getattr(args, "protocol", "table1") == "live":
            return _run_domain(args)
        return _run_domain_table1(args)
    start = time.perf_counter()
    method = method_name(args)
    out = Path(args.out) if args.out is not None else default_out(method)
    _check_out(out, method)
    if args.backend == "dask":
        require("distributed", "--backend dask")
    figures = not args.no_figures
    if figures and not available("matplotlib"):
        figures = False
        print(
            "choicelfd reproduce: figures skipped, matplotlib is not installed "
            f"({install_hint('matplotlib')}); --no-figures silences this",
            file=sys.stderr,
        )
    config = Table1Config(
        seed=args.seed,
        evaluations=args.evaluations,
        trials=args.trials,
        distance_multiplier=args.distance_multiplier or None,
        option_scale=args.option_scale,
        strictness=args.strictness,
        closed_loop_episodes=args.closed_loop_episodes,
        heldout_episodes=args.heldout_episodes,
        policy_params=_policy_params(args),
    )
    result = run_table1(
        config,
        jobs=args.jobs,
        backend=args.backend,
        scheduler=args.scheduler,
        progress=not args.no_progress,
    )
    header = _method_header(args, method)
    out.mkdir(parents=True, exist_ok=True)
    doc = {"method": method, "method_description": header, **result.to_json()}
    (out / "table1.json").write_text(json.dumps(doc, indent=1) + "\n")
    (out / "table1.md").write_text(
        f"Table I, method `{method}`: {header}. Seed {config.seed}, {config.evaluations} orders "
        f"per arm.\n\n{result.to_markdown()}\n"
        + (
            f"\nChoice-set fidelity, held-out trials:\n\n{fid}\n"
            if (fid := result.fidelity_markdown())
            else ""
        )
    )
    print(f"Method {method}: {header}.")
    print(result.format_table())
    written = [out / "table1.json", out / "table1.md"]
    if figures:
        from choicelfd.experiments.figures import write_figures

        written += write_figures(result, out)
    if method == "library":
        from choicelfd.experiments.calibration import write_calibration

        # the library's thresholds keep a stated risk: shown on this seed's recorded trials
        written += write_calibration(out, seeds=(config.seed,), figure=figures)
    print(f"\nwrote {', '.join(str(p) for p in written)}")
    print(f"evaluations {result.seconds:.1f} s, total {time.perf_counter() - start:.1f} s")
    return 0


def _method_header(args: argparse.Namespace, method: str) -> str:
    text = METHOD_DESCRIPTIONS[args.method]
    changed = [
        f"{name}={getattr(args, name)}" for name in _OVERRIDES if getattr(args, name) is not None
    ]
    if changed:
        text += ", with " + ", ".join(changed)
    return text


def add_sweep(sub: argparse._SubParsersAction) -> _Runner:
    """Declare ``choicelfd sweep``."""
    from choicelfd.experiments.sweep import DEFAULT_GRID

    p = sub.add_parser(
        "sweep",
        help="rerun Table I varying option_scale, distance_multiplier, sensor noise and the "
        "teacher, one at a time; write a CSV and a plot",
        description="Rerun the Table I protocol (the paper's method) at every point of a "
        "one-at-a-time grid around the defaults: "
        + "; ".join(f"{k} in {' '.join(map(str, v))}" for k, v in DEFAULT_GRID.items())
        + ". Writes sweep.csv and, with matplotlib, sweep.png into --out.",
    )
    _add_experiment_options(p, 6, "results/sweep", episodes=10, out_help="output directory")
    p.add_argument(
        "--parameters",
        nargs="+",
        default=None,
        choices=list(DEFAULT_GRID),
        metavar="NAME",
        help=f"parameters to sweep (default: all of {' '.join(DEFAULT_GRID)})",
    )
    return run_sweep_command


def run_sweep_command(args: argparse.Namespace) -> int:
    """Run ``choicelfd sweep``."""
    from choicelfd._extras import available, install_hint, require
    from choicelfd.experiments.sweep import DEFAULT_GRID, run_sweep, write_csv
    from choicelfd.experiments.table1 import Table1Config

    start = time.perf_counter()
    if args.backend == "dask":
        require("distributed", "--backend dask")
    plot = available("matplotlib")
    if not plot:
        print(
            "choicelfd sweep: sweep.png skipped, matplotlib is not installed "
            f"({install_hint('matplotlib')}); the CSV is written",
            file=sys.stderr,
        )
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
        progress=not args.no_progress,
    )
    out = Path(args.out)
    out.mkdir(parents=True, exist_ok=True)
    written = [write_csv(rows, out / "sweep.csv")]
    if plot:
        import matplotlib

        matplotlib.use("Agg")
        from choicelfd.experiments.figures import plot_sweep

        plot_sweep(rows, out / "sweep.png")
        written.append(out / "sweep.png")
    print(f"Sweep of Table I, method paper: {METHOD_DESCRIPTIONS['paper']}.")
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
    print(f"\nwrote {' and '.join(str(p) for p in written)} in {time.perf_counter() - start:.1f} s")
    return 0
