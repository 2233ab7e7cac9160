"""The paper's Table I: Confident Execution with and without option classes, on a replayed library.

The protocol is ALGORITHM.md section 6 (paper, section VI). A library of demonstration trials is
recorded once. Each *evaluation* presents all its trials to a fresh learner in a random order; the
two arms, CE (no option classes, ``options=None``) and CE-Opt (:func:`~choicelfd.paper_policy`, or
the policy ``policy_params`` make of it), see the same orders (a paired design). Replaying a trial,
the learner decides at each recorded state:

* a request for help is answered with the recorded action (**CE**);
* an autonomous action the teacher rejects is corrected with the recorded action (**CD**). The
  lenient teacher rejects an action outside the step's tolerated set (the oracle's verdict,
  recorded with the trial); the strict one rejects any action but the recorded one
  (ALGORITHM.md section 7);
* **OR** counts the demonstrations given where more than one action is valid (the regions of
  equivalent choice the paper circles in Fig. 5).

At the end of the sequence the policy is *complete* (strict) when every confidence threshold is 0,
the paper's definition. It is *behaviourally complete* when one more pass over all the trials,
without learning, never asks for help (the paper: "repeatedly able to perform the correct behavior
without requesting additional demonstrations"); that pass also gives the share of autonomous steps
and the share of the autonomous actions the teacher would have rejected. Finally each policy walks
the simulator alone (:mod:`choicelfd.experiments.closed_loop`).

:class:`Table1Config` runs the protocol over a :class:`~choicelfd.tasks.Task` with an oracle:
the paper's obstacle domain by default, with the paper's method, recording, closed-loop check
and published table, or any other task (``Table1Config(task)``), whose library its own teacher
records (:func:`~choicelfd.teachers.record_task_library`), whose arms are the library's default
:class:`~choicelfd.ConfidencePolicy` bound to its binding actions, and whose final policies run
alone in its environment (:func:`~choicelfd.tasks.run_alone`), which also counts their wrong
actions there.

This module holds no algorithm: it wires :class:`~choicelfd.CBALearner` and a teacher answering
from the recorded trials together and does the statistics.
"""

from __future__ import annotations

import logging
import math
import time
from collections.abc import Mapping, Sequence
from dataclasses import dataclass
from typing import Any

from choicelfd.data.library import TrialLibrary
from choicelfd.data.task_library import TaskLibrary
from choicelfd.experiments._table1_config import (
    ARMS,
    COUNTS,
    FIDELITY,
    PAPER,
    Table1Config,
    TaskTable1Config,
    _check_library,
)
from choicelfd.experiments._table1_replay import Evaluation, _run_task, _Task, evaluate_order
from choicelfd.experiments._table1_stats import _MEASURES, paired_tests, summarize
from choicelfd.experiments.runner import run_tasks

__all__ = [
    "ARMS",
    "COUNTS",
    "FIDELITY",
    "PAPER",
    "Evaluation",
    "Table1Config",
    "Table1Result",
    "TaskTable1Config",
    "evaluate_order",
    "paired_tests",
    "run_table1",
    "summarize",
]

logger = logging.getLogger(__name__)


@dataclass(frozen=True)
class Table1Result:
    """The outcome of :func:`run_table1`.

    Attributes
    ----------
    config : Table1Config
    library : TrialLibrary or TaskLibrary
    evaluations : tuple of Evaluation
        Both arms, evaluation by evaluation (CE then CE-Opt).
    seconds : float
        Wall-clock time of the evaluations.
    """

    config: Table1Config
    library: TrialLibrary | TaskLibrary
    evaluations: tuple[Evaluation, ...]
    seconds: float = 0.0

    @property
    def arms(self) -> dict[str, dict[str, Any]]:
        """:func:`summarize` of the evaluations."""
        return summarize(self.evaluations)

    @property
    def tests(self) -> dict[str, dict[str, Any]]:
        """:func:`paired_tests` of the evaluations."""
        return paired_tests(self.evaluations)

    def arm(self, name: str) -> list[Evaluation]:
        """The evaluations of one arm, in order."""
        return [e for e in self.evaluations if e.arm == name]

    def to_json(self) -> dict[str, Any]:
        """The ``table1.json`` document: config, paper, arms, evaluations, tests."""
        lib = self.library
        config = self.config.to_dict()
        config["library"] = {
            "n_trials": len(lib),
            "n_steps": lib.n_steps,
            "multi_valid_fraction": lib.multi_valid_fraction,
            "recording": dict(lib.config),
        }
        if isinstance(lib, TaskLibrary):
            config["library"]["teacher_success"] = lib.success_rate
        config["seconds"] = self.seconds
        doc: dict[str, Any] = {"config": config}
        if self.config.paper is not None:
            doc["paper"] = self.config.paper
        doc.update(
            arms=self.arms, evaluations=[e.row() for e in self.evaluations], tests=self.tests
        )
        return doc

    def to_markdown(self) -> str:
        """Table I, ours beside the paper's (if any), with the paired p-values, in Markdown."""
        arms, tests, paper_table = self.arms, self.tests, self.config.paper
        head = (
            "| arm | source | complete (strict) | complete (behavioural) | total | CE | CD | OR "
            "| final autonomy | final wrong | closed-loop success |"
        )
        lines = [head, "|" + "---|" * 11]

        def ms(d: Mapping[str, float], digits: int = 1, pct: bool = False) -> str:
            if pct:
                return f"{100 * d['mean']:.0f}% ± {100 * d['std']:.0f}"
            return f"{d['mean']:.{digits}f} ± {d['std']:.{digits}f}"

        for arm in ARMS:
            if paper_table is not None:
                paper = paper_table[arm]
                lines.append(
                    f"| {arm} | paper | {paper['complete_rate']:.0%} | – | "
                    + " | ".join(ms(paper[c], 0 if c != "ce" or arm == "CE" else 1) for c in COUNTS)
                    + " | – | – | – |"
                )
            if arm not in arms:
                continue
            a = arms[arm]
            lines.append(
                f"| {arm} | ours | {a['complete_rate']:.0%} | "
                f"{a['behavioural_complete_rate']:.0%} | "
                + " | ".join(ms(a[c]) for c in COUNTS)
                + f" | {ms(a['final_autonomy'], pct=True)} | {ms(a['final_wrong'], pct=True)} | "
                + (
                    f"{ms(a['closed_loop_success'], pct=True)} |"
                    if not math.isnan(a["closed_loop_success"]["mean"])
                    else "– |"
                )
            )
        cols = ("complete", "behavioural_complete", *COUNTS, *_MEASURES)
        lines.append(
            "| paired test | p-value | " + " | ".join(_p(tests[c]["p_value"]) for c in cols) + " |"
        )
        return "\n".join(lines)

    def alone_markdown(self) -> str:
        """Success and wrong actions of the final policies alone on a task ("" otherwise)."""
        arms = self.arms
        if not arms or not all("closed_loop_wrong" in a for a in arms.values()):
            return ""
        lines = [
            "| arm | success alone | wrong actions alone (share of steps) | steps it would have "
            "asked |",
            "|---|---|---|---|",
        ]
        for arm in ARMS:
            rows = [e for e in self.arm(arm) if e.closed_loop]
            if not rows:
                continue
            a = arms[arm]
            steps = sum(e.closed_loop["steps"] for e in rows)
            asked = sum(e.closed_loop["unconfident_steps"] for e in rows)
            lines.append(
                f"| {arm} | {100 * a['closed_loop_success']['mean']:.0f}% ± "
                f"{100 * a['closed_loop_success']['std']:.0f} | "
                f"{100 * a['closed_loop_wrong']['mean']:.1f}% ± "
                f"{100 * a['closed_loop_wrong']['std']:.1f} | "
                f"{100 * asked / steps if steps else 0:.1f}% |"
            )
        return "\n".join(lines)

    def fidelity_markdown(self) -> str:
        """Choice-set fidelity of the final policies on the held-out trials ("" if skipped)."""
        arms = self.arms
        if not all("fidelity" in a for a in arms.values()):
            return ""
        lines = [
            "| arm | precision vs valid | precision vs tolerated | recall | steps offering an "
            "invalid action | held-out wrong, strict / lenient |",
            "|" + "---|" * 6,
        ]

        def m(f: Mapping[str, Mapping[str, float]], k: str, pct: bool = False) -> str:
            v = f[k]["mean"]
            return "–" if math.isnan(v) else (f"{100 * v:.1f}%" if pct else f"{v:.2f}")

        for arm, a in arms.items():
            f = a["fidelity"]

            lines.append(
                f"| {arm} | {m(f, 'precision')} | {m(f, 'precision_tolerated')} | "
                f"{m(f, 'recall')} | {m(f, 'invalid_offer_share', True)} | "
                f"{m(f, 'wrong_share', True)} / {m(f, 'wrong_share_tolerated', True)} |"
            )
        return "\n".join(lines)

    def format_table(self) -> str:
        """A plain-text report for the terminal: the table and how it was made."""
        cfg, lib = self.config, self.library
        n = len(self.arm("CE"))
        lines = [
            f"Table I: {n} evaluations per arm, each presenting {len(lib)} trials "
            f"({lib.n_steps} steps, {lib.multi_valid_fraction:.0%} with several valid actions) "
            f"in a random order, the same orders for both arms. {cfg.describe()}.",
            "",
            self.to_markdown(),
            "",
            "complete (strict): every threshold 0 at the end; (behavioural): a final pass without "
            "learning asked for nothing. final wrong: share of that pass's autonomous actions the "
            "teacher rejects. p-values: McNemar exact for completeness, Wilcoxon signed-rank for "
            "the rest, paired by order.",
        ]
        alone = self.alone_markdown()
        if alone:
            lines += [
                "",
                f"Alone in the task's environment, {cfg.closed_loop_episodes} episodes per final "
                f"policy (the teacher succeeded in {getattr(lib, 'success_rate', math.nan):.0%} "
                "of the recorded trials; wrong: actions outside the oracle's valid set):",
                "",
                alone,
            ]
        fidelity = self.fidelity_markdown()
        if fidelity:
            lines += [
                "",
                f"Choice-set fidelity on {cfg.heldout_episodes} held-out teacher trials (a seed of "
                "their own, never trained on): at every step the final policy's offered choices "
                + (
                    "at the noisy state against the oracle's valid actions at the true state "
                    if cfg.paper is not None
                    else "at the state the robot sees against the oracle's valid actions "
                )
                + "(means over evaluations).",
                "",
                fidelity,
            ]
        return "\n".join(lines)


def _p(p: float) -> str:
    return "<0.001" if p < 0.001 else f"{p:.3f}"


def _evaluate(
    tasks: Sequence[_Task],
    jobs: int | None,
    backend: str,
    scheduler: str | None,
    progress: bool | None,
    desc: str,
) -> list[Evaluation]:
    """Run the evaluations ``tasks``, in order, on :func:`~choicelfd.experiments.run_tasks`."""
    return run_tasks(
        _run_task,
        tasks,
        jobs=jobs,
        backend=backend,
        scheduler=scheduler,
        progress=progress,
        desc=desc,
    )


def run_table1(
    config: Table1Config | None = None,
    *,
    library: TrialLibrary | TaskLibrary | None = None,
    jobs: int | None = 1,
    backend: str = "loky",
    scheduler: str | None = None,
    progress: bool | None = None,
    arms: Sequence[str] = ARMS,
) -> Table1Result:
    """Run the Table I experiment.

    Parameters
    ----------
    config : Table1Config, optional
        Defaults to ``Table1Config()`` (the paper's 20 evaluations of 50 trials in the obstacle
        domain); ``Table1Config(task)`` runs the protocol on ``task``.
    library : TrialLibrary or TaskLibrary, optional
        The library to replay, recorded on the configuration's task (the obstacle domain's
        :class:`~choicelfd.data.TrialLibrary` for the paper's); recorded from ``config`` when
        omitted.
    jobs, backend, scheduler, progress
        See :func:`~choicelfd.experiments.runner.run_tasks`. The result does not depend on them.
    arms : sequence of str, default ("CE", "CE-Opt")

    Returns
    -------
    Table1Result

    Examples
    --------
    >>> from choicelfd.experiments import Table1Config, run_table1
    >>> res = run_table1(Table1Config(evaluations=1, trials=2, closed_loop_episodes=1))
    >>> sorted(res.arms)
    ['CE', 'CE-Opt']
    """
    config = Table1Config() if config is None else config
    if not isinstance(config, Table1Config):
        raise TypeError(f"config must be a Table1Config; got {type(config).__name__}")
    if library is not None:
        _check_library(config, library)
    for arm in arms:
        if arm not in ARMS:
            raise ValueError(f"arms must be among {ARMS}; got {arm!r}")
    library = config.record() if library is None else library
    tasks = [_Task(library, config, arm, e) for e in range(config.evaluations) for arm in arms]
    start = time.perf_counter()
    evaluations = _evaluate(tasks, jobs, backend, scheduler, progress, "Table I")
    seconds = time.perf_counter() - start
    logger.info("%d evaluations in %.1f s", len(evaluations), seconds)
    return Table1Result(config, library, tuple(evaluations), seconds)
