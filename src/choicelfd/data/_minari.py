"""Export of a :class:`~choicelfd.data.TrialLibrary` to Minari (the optional ``minari`` extra)."""

from __future__ import annotations

import dataclasses
from collections.abc import Iterator
from typing import Any, Protocol

import numpy as np

from choicelfd.envs.domain import Action
from choicelfd.envs.oracle import valid_actions


class _Library(Protocol):
    """What the export reads of a :class:`~choicelfd.data.TrialLibrary` (this module does not
    import the library, which imports it)."""

    @property
    def config(self) -> dict[str, Any]: ...

    def __len__(self) -> int: ...

    def __iter__(self) -> Iterator[Any]: ...


__all__ = ["to_minari"]


def _mask(actions: frozenset[Any]) -> list[bool]:
    return [a in actions for a in Action]


def to_minari(library: _Library, dataset_id: str, **kwargs: Any) -> Any:
    """Write ``library`` as Minari dataset ``dataset_id``; see :meth:`TrialLibrary.to_minari`."""
    try:
        import gymnasium as gym
        import minari
        from minari.data_collector import EpisodeBuffer
    except ImportError as exc:  # pragma: no cover - exercised only without the extra
        raise ImportError(
            "exporting to Minari needs the optional dependency: pip install 'choicelfd[minari]'"
        ) from exc
    from choicelfd.envs import ENV_ID

    if not isinstance(dataset_id, str) or not dataset_id:
        raise ValueError(f"dataset_id must be a non-empty string, got {dataset_id!r}")
    if len(library) == 0:
        raise ValueError("library is empty: there are no trials to export")
    buffers = []
    for n, trial in enumerate(library):
        if trial.final_state is None or trial.final_true_state is None:
            raise ValueError(
                f"trial {trial.index} has no final_state; Minari needs the observation after "
                "the last step (record the library with record_library)"
            )
        k = len(trial)
        obs = np.array([*(s.state for s in trial.steps), trial.final_state], dtype=np.float32)
        true = np.array([*(s.true_state for s in trial.steps), trial.final_true_state])
        valid = [_mask(s.valid_actions) for s in trial.steps]
        valid.append(_mask(valid_actions(trial.final_true_state, trial.side)))
        rewards = np.zeros(k)
        terminations = np.zeros(k, dtype=bool)
        truncations = np.zeros(k, dtype=bool)
        if k:
            rewards[-1] = 1.0 if trial.passed else (-1.0 if trial.collided else 0.0)
            terminations[-1] = trial.passed or trial.collided
            truncations[-1] = trial.truncated
        buffers.append(
            EpisodeBuffer(
                id=n,
                seed=trial.seed,
                observations=obs,
                actions=trial.actions,
                rewards=rewards,
                terminations=terminations,
                truncations=truncations,
                infos={"true_state": true, "valid_actions": np.array(valid, dtype=bool)},
            )
        )
    env_kwargs = dict(library.config.get("env_kwargs", {}))
    spec = dataclasses.replace(gym.spec(ENV_ID), kwargs=env_kwargs)
    kwargs.setdefault("eval_env", spec)
    kwargs.setdefault("author", "choicelfd")
    kwargs.setdefault("algorithm_name", "choicelfd SimulatedTeacher")
    kwargs.setdefault(
        "description",
        "Demonstrations of a simulated teacher avoiding a post (Chernova & Veloso, IROS 2008).",
    )
    return minari.create_dataset_from_buffers(dataset_id, buffers, env=spec, **kwargs)
