"""The paper's method as one named policy, the one ``choicelfd reproduce`` runs.

The library's own default is ``ConfidencePolicy()``; this is what the paper describes.
"""

from __future__ import annotations

from typing import Any

from choicelfd.choice import ClassifierAction, ClassShares
from choicelfd.commitment import NoReverse
from choicelfd.options import Algorithm1Options
from choicelfd.policy import ConfidencePolicy
from choicelfd.thresholds import PaperThresholds

__all__ = ["LIBRARY_PARTS", "library_parts", "paper_policy"]

#: The parts of the library's default :class:`~choicelfd.ConfidencePolicy` that differ from
#: the paper's method (``choicelfd reproduce --method library`` puts them on
#: :func:`paper_policy`; the commitment stays the paper's).
LIBRARY_PARTS: tuple[str, ...] = (
    "options",
    "choice",
    "novel",
    "thresholds",
    "classifier",
    "scale",
    "novelty_quantile",
)


def paper_policy(**overrides: Any) -> ConfidencePolicy:
    """The paper's Confident Execution with option classes (CE-Opt), as Table I reproduces it.

    Algorithm 1 on the low-confidence points (linking radius 1.5 mean nearest-neighbour
    distances, more than 3 points, at least 2 actions), the choice inside an option by its
    class-wide demonstration counts (paper, section V), the classifier's label in novel states,
    a commitment that never reverses a binding action, and the raw features (no scaling).

    Parameters
    ----------
    **overrides
        :meth:`~choicelfd.ConfidencePolicy.set_params` arguments, nested ones included
        (``options=None`` for plain CE, ``commitment__actions=("L", "R")``, ``random_state=0``).

    Returns
    -------
    ConfidencePolicy

    Examples
    --------
    >>> from choicelfd import paper_policy
    >>> paper_policy(random_state=0).options
    Algorithm1Options()
    >>> paper_policy(options=None).options is None
    True
    """
    policy = ConfidencePolicy(
        options=Algorithm1Options(),
        choice=ClassShares(),
        novel=ClassifierAction(),
        commitment=NoReverse(),
        thresholds=PaperThresholds(),
        classifier=None,
        scale=None,
        novelty_quantile=None,
    )
    return policy.set_params(**overrides) if overrides else policy


def library_parts(**options: Any) -> tuple[tuple[str, Any], ...]:
    """The library's default parts (:data:`LIBRARY_PARTS`) as ``(name, value)`` pairs.

    Parameters
    ----------
    **options
        Parameters of the default option finder to change
        (:class:`~choicelfd.InseparableOptions`, for instance ``confirm=None``).

    Returns
    -------
    tuple of (str, value)
        Fresh objects: ``Table1Config(policy_params=...)`` and
        :meth:`~choicelfd.ConfidencePolicy.set_params` accept them as they are.

    Examples
    --------
    >>> from choicelfd.presets import library_parts
    >>> dict(library_parts(confirm=None))["options"]
    InseparableOptions(confirm=None)
    """
    parts = ConfidencePolicy().get_params(deep=False)
    if options:
        parts["options"].set_params(**options)
    return tuple((name, parts[name]) for name in LIBRARY_PARTS)
