"""Optional dependencies: which extra installs each, and one clear error when one is missing.

The core install (numpy, scipy, scikit-learn, gymnasium) runs every algorithm; figures, progress
bars, process pools, the teaching console and the Dask backend come with extras. A command that
needs an extra for what the user asked says which one; a command that only benefits from it
(a progress bar, parallel workers) runs without it.
"""

from __future__ import annotations

import importlib

__all__ = [
    "EXTRA_OF",
    "MissingExtraError",
    "available",
    "install_hint",
    "missing_extra",
    "require",
    "require_extra",
]

#: The extra of ``pyproject.toml`` that installs each optional module.
EXTRA_OF: dict[str, str] = {
    "matplotlib": "plot",
    "tqdm": "experiments",
    "joblib": "experiments",
    "distributed": "dask",
    "fastapi": "web",
    "starlette": "web",
    "uvicorn": "web",
    "minari": "minari",
    "highway_env": "domains",
    "minigrid": "domains",
}


class MissingExtraError(ImportError):
    """An optional dependency that the requested work needs is not installed."""


def available(module: str) -> bool:
    """Whether ``module`` can be imported."""
    try:
        importlib.import_module(module)
    except ImportError:
        return False
    return True


def install_hint(module: str) -> str:
    """The command that installs ``module``, such as ``pip install 'choicelfd[plot]'``."""
    return f"pip install 'choicelfd[{EXTRA_OF.get(module, 'experiments')}]'"


def require(module: str, purpose: str) -> None:
    """Raise :class:`MissingExtraError` naming the extra when ``module`` is not installed.

    Parameters
    ----------
    module : str
        The module to import, e.g. ``"matplotlib"``.
    purpose : str
        What needs it, the start of the message (e.g. ``"--plot"``).
    """
    if not available(module):
        raise MissingExtraError(
            f"{purpose} needs {module}, which is not installed: {install_hint(module)}"
        )


def _extra_modules(extra: str) -> list[str]:
    return [module for module, of in EXTRA_OF.items() if of == extra]


def missing_extra(exc: ImportError) -> str | None:
    """The extra that would install the module ``exc`` failed to import (``None``: no extra's).

    An ``ImportError`` raised for a module of the library itself is a bug, not a missing extra,
    and gives ``None``.
    """
    cause = exc.__cause__
    name = exc.name or (cause.name if isinstance(cause, ImportError) else None) or ""
    return EXTRA_OF.get(name.split(".")[0])


def require_extra(extra: str, purpose: str) -> None:
    """Raise :class:`MissingExtraError` unless every module of ``extra`` is installed.

    The message is ``"<purpose> needs the <extra> extra: pip install 'choicelfd[<extra>]'"``,
    for instance ``"the teaching console needs the web extra: pip install 'choicelfd[web]'"``.
    """
    modules = _extra_modules(extra)
    if not modules:
        raise ValueError(f"unknown extra {extra!r}; known: {sorted(set(EXTRA_OF.values()))}")
    if not all(available(module) for module in modules):
        raise MissingExtraError(
            f"{purpose} needs the {extra} extra: pip install 'choicelfd[{extra}]'"
        )
