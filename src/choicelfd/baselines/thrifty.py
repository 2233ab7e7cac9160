"""ThriftyDAgger: the robot asks when its novelty or its risk exceeds a quantile threshold.

Hoque et al., CoRL 2021, without the networks: novelty is the disagreement of a bagged
ensemble of the same classifier (or the distance to the nearest labelled state), risk a
nearest-neighbour Monte Carlo estimate of success, and each threshold is recalibrated from a
target rate of requests (:class:`~choicelfd.baselines.QuantileGate`).
"""

from __future__ import annotations

from collections.abc import Hashable
from typing import Any

import numpy as np
from numpy.typing import NDArray
from scipy.spatial import cKDTree

from choicelfd.baselines.base import Deployment, PolicyDeployment, _Warmed
from choicelfd.baselines.gate import QuantileGate
from choicelfd.baselines.models import (
    BaggedEnsemble,
)
from choicelfd.tasks.base import Task

__all__ = ["ThriftyDAgger"]


class _Safety:
    """ThriftyDAgger's risk estimate without a network: a nearest-neighbour Monte Carlo Q.

    ThriftyDAgger learns ``Q_R(s, a)``, the discounted probability of reaching the goal from
    ``s`` after ``a``, from the transitions of every episode (reward 1 at success). Here the
    estimate at ``(s, a)`` is the mean discounted return ``gamma ** (steps to the end) *
    success`` of the ``k`` nearest states where ``a`` was executed; with no such state, the
    authors' a-priori guess 0.5.
    """

    def __init__(self, n_actions: int, gamma: float, k: int) -> None:
        self.gamma, self.k = float(gamma), int(k)
        self.states: list[list[NDArray[np.float64]]] = [[] for _ in range(n_actions)]
        self.returns: list[list[float]] = [[] for _ in range(n_actions)]
        self.trees: list[tuple[cKDTree, NDArray[np.float64]] | None] = [None] * n_actions
        self.episode: list[tuple[NDArray[np.float64], int]] = []

    def record(self, x: NDArray[np.float64], a: int) -> None:
        self.episode.append((np.array(x, dtype=np.float64), a))

    def end_episode(self, success: bool) -> None:
        n = len(self.episode)
        for t, (x, a) in enumerate(self.episode):
            self.states[a].append(x)
            self.returns[a].append(self.gamma ** (n - 1 - t) * float(success))
        self.episode = []
        self.trees = [
            (cKDTree(np.vstack(s)), np.asarray(r)) if s else None
            for s, r in zip(self.states, self.returns, strict=True)
        ]

    def __call__(self, x: NDArray[np.float64], a: int) -> float:
        tree = self.trees[a]
        if tree is None:
            return 0.5
        k = min(self.k, tree[1].size)
        _, idx = tree[0].query(x, k=k)
        return float(np.mean(tree[1][np.atleast_1d(idx)]))


class ThriftyDAgger(_Warmed):
    """ThriftyDAgger-style gating: the robot asks on novelty or risk (Hoque et al., CoRL 2021).

    After ``warmup`` trials the teacher performs, the robot acts; a bagged ensemble
    (:class:`~choicelfd.baselines.models.BaggedEnsemble`) of the same classifier is fitted
    beside its policy. The robot hands control to the teacher
    when the state is novel (``novelty="ensemble"``: the members' disagreement;
    ``"distance"``: the distance to the nearest labelled state) above a threshold, or, if
    ``risk``, when the estimated probability of success of its action is below one. The
    thresholds are set as the authors' code does: from ``target_rate`` as quantiles of the
    estimates seen so far at robot-controlled states, recalibrated after every episode
    (:class:`~choicelfd.baselines.gate.QuantileGate`); the initial novelty threshold from the
    warm-up data. The teacher labels every state while it is in control and hands back when
    the robot's proposal equals its own action (the discrete form of the authors' "action
    discrepancy below its mean on the data") and, with ``risk``, the proposal's estimated
    success reaches the median estimate (at or above it: these estimates tie often). The
    teacher does not watch the robot otherwise.

    The authors' robot acts with the ensemble's mean; here, by default, it acts with the single
    classifier every other method fits (``act_with="single"``), so that only the gate differs:
    with a few dozen labels, mixtures fitted on bootstrap resamples disagree widely, and their
    mean walked into the post where the single fit did not. ``act_with="ensemble"`` is the
    authors' choice.

    Parameters
    ----------
    classifier : estimator, optional
    target_rate : float, default 0.05
        The target share of robot-controlled states at which the robot asks (per gate).
    novelty : {"ensemble", "distance"}, default "ensemble"
    risk : bool, default True
    n_members : int, default 5
        The authors' default ensemble size.
    gamma : float, default 0.9999
        Discount of the risk estimate (the authors' default).
    neighbours : int, default 5
        Neighbours of the risk estimate.
    act_with : {"single", "ensemble"}, default "single"
    warmup : int, default 1
    """

    name = "thrifty"
    monitors = False

    def __init__(
        self,
        classifier: Any = None,
        *,
        target_rate: float = 0.05,
        novelty: str = "ensemble",
        risk: bool = True,
        n_members: int = 5,
        gamma: float = 0.9999,
        neighbours: int = 5,
        act_with: str = "single",
        warmup: int = 1,
        model: str = "classifier",
    ) -> None:
        super().__init__(classifier, warmup=warmup, model=model)
        if novelty not in ("ensemble", "distance"):
            raise ValueError(f"novelty must be 'ensemble' or 'distance'; got {novelty!r}")
        if act_with not in ("single", "ensemble"):
            raise ValueError(f"act_with must be 'single' or 'ensemble'; got {act_with!r}")
        self.act_with = act_with
        QuantileGate(target_rate)  # validates target_rate
        self.target_rate = target_rate
        self.novelty = novelty
        self.risk = risk
        self.n_members = n_members
        self.gamma = gamma
        self.neighbours = neighbours

    def begin(self, task: Task, teacher: Any, robot: np.random.SeedSequence) -> None:
        super().begin(task, teacher, robot)
        self.novelty_gate = QuantileGate(self.target_rate)
        self.risk_gate = QuantileGate(self.target_rate, initial=1.0 - 0.48)
        self.back_threshold = 0.495  # the authors' a-priori switch-back safety
        self.safety = _Safety(len(task.actions), self.gamma, self.neighbours)
        self._index = {a: i for i, a in enumerate(task.actions)}
        self.switches = {"to_teacher_novelty": 0, "to_teacher_risk": 0, "to_robot": 0}
        self._tree: cKDTree | None = None

    def fit(self) -> None:
        if not self.y:
            return
        X = np.vstack(self.X)
        self.ensemble = BaggedEnsemble(
            self.task.actions, self.classifier, self.n_members, self.seed
        ).fit(X, self.y)
        if self.act_with == "ensemble":
            self.model = self.ensemble
        else:
            super().fit()
        self._tree = cKDTree(X)

    def novelty_of(self, x: NDArray[np.float64]) -> float:
        if self.novelty == "ensemble":
            return float(self.ensemble.disagreement(x[None, :])[0])
        assert self._tree is not None
        return float(self._tree.query(x, k=1)[0])

    def start_episode(self, episode: int) -> None:
        super().start_episode(episode)
        self.in_control = False

    def act(self, x: NDArray[np.float64]) -> tuple[Hashable, str]:
        if self.warming:
            a, kind = self.demonstrate(x)
            self.safety.record(x, self._index[a])
            return a, kind
        proposal = self.propose(x)
        if not self.in_control:
            nov = self.novelty_of(x)
            risk = 1.0 - self.safety(x, self._index[proposal]) if self.risk else 0.0
            self.novelty_gate.observe(nov)
            if self.risk:
                self.risk_gate.observe(risk)
            if self.novelty_gate.opens(nov):
                self.switches["to_teacher_novelty"] += 1
                self.in_control = True
            elif self.risk and self.risk_gate.opens(risk):
                self.switches["to_teacher_risk"] += 1
                self.in_control = True
            else:
                self.safety.record(x, self._index[proposal])
                return proposal, "auto"
        a = self.teacher.demonstrate(x)
        self.label(x, a)
        self.safety.record(x, self._index[a])
        safe = not self.risk or self.safety(x, self._index[proposal]) >= self.back_threshold
        if proposal == a and safe:
            self.in_control = False
            self.switches["to_robot"] += 1
        return a, "request"

    def end_episode(self, success: bool) -> None:
        warmed_up = self.model is None
        self.safety.end_episode(success)
        self.fit()
        if warmed_up and self.model is not None:
            # the initial novelty threshold, from the data (the authors use held-out data)
            X = np.vstack(self.X)
            if self.novelty == "ensemble":
                values = self.ensemble.disagreement(X).tolist()
            else:
                assert self._tree is not None
                d, _ = self._tree.query(X, k=2)
                values = d[:, -1].tolist()
            self.novelty_gate.calibrate_on(values)
        self.novelty_gate.recalibrate()
        if self.risk and len(self.risk_gate.values) > self.risk_gate.min_count:
            self.risk_gate.recalibrate()
            safeties = sorted(1.0 - r for r in self.risk_gate.values)
            self.back_threshold = safeties[int(0.5 * len(safeties))]

    def info(self) -> dict[str, Any]:
        return {
            "interventions": self.switches["to_teacher_novelty"] + self.switches["to_teacher_risk"],
            **self.switches,
            "novelty_threshold": self.novelty_gate.threshold,
            "risk_threshold": self.risk_gate.threshold if self.risk else None,
        }

    def deployment(self, rng: np.random.Generator) -> Deployment | None:
        """The final gates at work: their thresholds, risk estimates and hand-back frozen."""
        return None if self.model is None else _ThriftyDeployment(self, rng)


class _ThriftyDeployment(PolicyDeployment):
    """ThriftyDAgger's switching (:meth:`ThriftyDAgger.act`) without learning or recalibrating."""

    def __init__(self, method: ThriftyDAgger, rng: np.random.Generator) -> None:
        super().__init__(method.model, rng)
        self.method = method

    def start(self) -> None:
        super().start()
        self.in_control = False

    def step(self, x: NDArray[np.float64], teacher: Any) -> tuple[Hashable, bool]:
        m = self.method
        proposal, _ = self.propose(x)
        if not self.in_control:
            risk = 1.0 - m.safety(x, m._index[proposal]) if m.risk else 0.0
            if not (m.novelty_gate.opens(m.novelty_of(x)) or (m.risk and m.risk_gate.opens(risk))):
                return proposal, True
            self.in_control = True
        a = teacher.demonstrate(x)
        safe = not m.risk or m.safety(x, m._index[proposal]) >= m.back_threshold
        if proposal == a and safe:
            self.in_control = False
        return a, False
