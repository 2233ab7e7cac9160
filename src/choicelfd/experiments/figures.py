"""The figures of the reproduction: policy maps (Fig. 3), option-class maps (Fig. 4 and 6), the
library (Fig. 5, drawn by :func:`choicelfd.plotting.plot_library`), learning curves and sweeps.

Every map uses the axes of :func:`~choicelfd.plotting.plot_library`: the lateral offset ``y``
horizontally (left of the post on the left, as the robot sees it walking up the page) and the
distance ``x`` still ahead of the post vertically. matplotlib is imported when a function is called.
"""

from __future__ import annotations

import functools
import logging
from collections.abc import Mapping, Sequence
from pathlib import Path
from typing import TYPE_CHECKING, Any

import numpy as np

from choicelfd.plotting import ACTION_COLOURS, _pyplot

if TYPE_CHECKING:
    from matplotlib.axes import Axes

    from choicelfd.experiments.table1 import Evaluation, Table1Result
    from choicelfd.policy import ConfidencePolicy

__all__ = [
    "OPTION_COLOURS",
    "plot_learning_curves",
    "plot_policy_map",
    "plot_sweep",
    "write_figures",
]

logger = logging.getLogger(__name__)

#: Shading of each option class, by its actions in F, L, R order.
OPTION_COLOURS: dict[str, str] = {
    "LR": "#CC79A7",
    "FL": "#F0E442",
    "FR": "#999933",
    "FLR": "#882255",
}
_ASK = (1.0, 1.0, 1.0)
_NOVEL = (0.90, 0.90, 0.90)
_EXTENT = ((-300.0, 1700.0), (-650.0, 650.0))  # (x range, y range) in mm


def _rgb(colour: str, lighten: float = 0.0) -> tuple[float, float, float]:
    from matplotlib.colors import to_rgb

    r, g, b = (c + (1.0 - c) * lighten for c in to_rgb(colour))
    return (r, g, b)


def _letters(actions: Any) -> str:
    from choicelfd.envs import Action

    return "".join(a.name for a in sorted(Action(x) for x in actions))


def plot_policy_map(
    policy: ConfidencePolicy,
    ax: Axes | None = None,
    *,
    X: np.ndarray | None = None,
    y: Sequence[Any] | None = None,
    mode: str = "action",
    extent: tuple[tuple[float, float], tuple[float, float]] = _EXTENT,
    resolution: int = 160,
    title: str | None = None,
    oracle: bool = False,
) -> Axes:
    """Draw a policy over the obstacle domain's state space, like the paper's Fig. 3, 4 and 6.

    Parameters
    ----------
    policy : ConfidencePolicy
        A fitted policy of the obstacle domain (actions :class:`~choicelfd.envs.Action`).
    ax : matplotlib Axes, optional
    X, y : optional
        The demonstrations, drawn as points coloured by action.
    mode : {"action", "option"}, default "action"
        ``"action"`` (Fig. 3): the background is the most likely action (an option class's most
        demonstrated one). ``"option"`` (Fig. 4, 6): each option class has its own shade and its
        name; actions are shaded lightly. In both, white is where the robot would ask.
    extent : ((x_min, x_max), (y_min, y_max)), mm
    resolution : int, default 160
        Grid cells along the longer side.
    title : str, optional
    oracle : bool, default False
        Outline where the oracle of valid actions (:func:`~choicelfd.envs.valid_actions`, at
        each grid position taken as the true one) accepts several actions: before any sidestep
        (F, L or R in the avoidance band; L or R close to the post, solid) and once committed
        to a side (that side or F, dashed). The policy never reads it; it shows how far the
        option classes are from the task's own choices.

    Returns
    -------
    matplotlib Axes
    """
    if mode not in ("action", "option"):
        raise ValueError(f"mode must be 'action' or 'option'; got {mode!r}")
    if not hasattr(policy, "classifier_"):
        raise TypeError("policy must be a fitted ConfidencePolicy")
    plt = _pyplot()
    if ax is None:
        _, ax = plt.subplots(figsize=(4.6, 6.0), layout="constrained")
    assert ax is not None
    (x0, x1), (y0, y1) = extent
    n_x = resolution
    n_y = max(int(resolution * (y1 - y0) / (x1 - x0)), 2)
    xs = np.linspace(x0, x1, n_x)
    ys = np.linspace(y1, y0, n_y)  # left (positive y) first
    gx, gy = np.meshgrid(xs, ys, indexing="ij")
    grid = np.column_stack([gx.ravel(), gy.ravel()])
    res = policy.classify(grid)
    img, handles = _background(policy, grid, res, mode)
    ax.imshow(
        img.reshape(n_x, n_y, 3),
        origin="lower",
        extent=(y1, y0, x0, x1),
        aspect="equal",
        interpolation="nearest",
        zorder=0,
    )
    if mode == "option":
        _outline_options(ax, policy, res, grid, xs, ys)
    if oracle:
        handles += _oracle_regions(ax, xs, ys)
    if X is not None and y is not None:
        _scatter_demonstrations(ax, np.asarray(X, dtype=float), y)
    from choicelfd.envs.domain import POST_RADIUS

    ax.add_patch(plt.Circle((0.0, 0.0), POST_RADIUS, color="#B22222", zorder=4))
    ax.set_xlim(y1, y0)
    ax.set_ylim(x0, x1)
    ax.set_xlabel("y: lateral offset, mm (left on the left)")
    ax.set_ylabel("x: distance ahead of the post, mm")
    pts, _ = ax.get_legend_handles_labels()
    ax.legend(handles=handles + pts, fontsize=7, loc="upper right", framealpha=0.9)
    if title:
        ax.set_title(title, fontsize=9)
    return ax


def _background(
    policy: ConfidencePolicy, grid: np.ndarray, res: Any, mode: str
) -> tuple[np.ndarray, list[Any]]:
    """The map's colour at each grid point, and the legend's patches.

    By the most likely action (``"action"``) or by label, each option class its own shade
    (``"option"``); white where the robot would ask, grey where it is far from the data.
    """
    from matplotlib.patches import Patch

    names = policy.label_names_
    img = np.empty((grid.shape[0], 3))
    handles = []
    if mode == "action":
        pred = policy.predict(grid)
        for a in sorted({_letters([p]) for p in pred}):
            sel = np.array([_letters([p]) == a for p in pred])
            img[sel] = _rgb(ACTION_COLOURS[a], 0.45)
            handles.append(Patch(color=_rgb(ACTION_COLOURS[a], 0.45), label=a))
    else:
        for k, labels in enumerate(policy.labels_):
            sel = res.label == k
            key = _letters(labels)
            colour = (
                _rgb(ACTION_COLOURS[key], 0.7) if len(labels) == 1 else _rgb(OPTION_COLOURS[key])
            )
            img[sel] = colour
            if sel.any():
                handles.append(Patch(color=colour, label=names[k]))
    img[~res.confident] = _ASK
    img[res.novel] = _NOVEL
    handles.append(Patch(facecolor="white", edgecolor="#888888", label="asks: low confidence"))
    if res.novel.any():
        handles.append(Patch(color=_NOVEL, label="asks: far from the data"))
    return img, handles


def _outline_options(
    ax: Axes, policy: ConfidencePolicy, res: Any, grid: np.ndarray, xs: np.ndarray, ys: np.ndarray
) -> None:
    """Outline each option class where the robot acts alone in it, and write its name."""
    names = policy.label_names_
    for k, labels in enumerate(policy.labels_):
        if len(labels) < 2:
            continue
        sel = (res.label == k) & res.autonomous
        if sel.sum() < 3:
            continue
        ax.contour(
            ys,
            xs,
            sel.reshape(len(xs), len(ys)).astype(float),
            levels=[0.5],
            colors="black",
            linewidths=0.8,
            zorder=2,
        )
        cx, cy = np.median(grid[sel], axis=0)
        ax.text(
            cy,
            cx,
            names[k],
            ha="center",
            va="center",
            fontsize=9,
            weight="bold",
            zorder=5,
            bbox={"boxstyle": "round,pad=0.2", "fc": "white", "ec": "none", "alpha": 0.75},
        )


def _scatter_demonstrations(ax: Axes, X: np.ndarray, y: Sequence[Any]) -> None:
    """The demonstrations as points coloured by action."""
    letters = np.array([_letters([a]) for a in y])
    for a in ("F", "L", "R"):
        sel = letters == a
        if sel.any():
            ax.scatter(
                X[sel, 1],
                X[sel, 0],
                s=10,
                c=ACTION_COLOURS[a],
                edgecolors="black",
                linewidths=0.3,
                zorder=3,
                label=f"demo {a} ({sel.sum()})",
            )


@functools.lru_cache(maxsize=4)
def _oracle_keys(xs: tuple[float, ...], ys: tuple[float, ...]) -> tuple[np.ndarray, np.ndarray]:
    """The oracle's valid actions at each position of the grid ``xs`` by ``ys`` (``ij`` order),
    as letters ("" inside the post's contact zone): before a sidestep, and committed to the left.
    Kept for the figures that outline the same grid."""
    from choicelfd.envs import Action, collides, valid_actions

    gx, gy = np.meshgrid(np.asarray(xs), np.asarray(ys), indexing="ij")
    grid = np.column_stack([gx.ravel(), gy.ravel()])

    def keys(side: Action | None) -> np.ndarray:
        return np.array(
            [
                "" if collides(p) else "".join(sorted(a.name for a in valid_actions(p, side)))
                for p in grid
            ]
        )

    free, committed = keys(None), keys(Action.L)
    free.setflags(write=False)
    committed.setflags(write=False)
    return free, committed


def _oracle_regions(ax: Axes, xs: np.ndarray, ys: np.ndarray) -> list[Any]:
    """Outline the oracle's multi-valid regions on the grid ``xs`` by ``ys``; return their
    legend handles.

    Before a sidestep: F, L or R (the avoidance band) and L or R (close to the post), solid.
    Once committed, the region where F or the committed side is valid is the same for either
    side: one dotted outline. Positions inside the post's contact zone are left out.
    """
    from matplotlib.lines import Line2D

    from choicelfd.plotting import _REGION_STYLE

    free, committed = _oracle_keys(tuple(xs.tolist()), tuple(ys.tolist()))
    regions = (
        (free == "FLR", _REGION_STYLE["FLR"], "valid F, L or R (before a sidestep)"),
        (free == "LR", _REGION_STYLE["LR"], "valid L or R (before a sidestep)"),
        (committed == "FL", ("black", ":"), "valid F or the committed side"),
    )
    handles: list[Any] = []
    for sel, (colour, style), label in regions:
        if not sel.any():
            continue
        ax.contour(
            ys,
            xs,
            sel.reshape(xs.size, ys.size).astype(float),
            levels=[0.5],
            colors=[colour],
            linestyles=[style],
            linewidths=1.4,
            zorder=2.5,
        )
        handles.append(Line2D([], [], color=colour, ls=style, label=label))
    return handles


def _describe(e: Evaluation) -> str:
    opts = ", ".join(e.option_classes) or "no option class"
    state = "complete" if e.complete else f"{e.misclassified} misclassified"
    return f"{e.arm}, order {e.evaluation}: {e.total} demos, {state}; {opts}"


def plot_learning_curves(result: Table1Result, axes: Sequence[Axes] | None = None) -> Any:
    """Demonstrations so far and autonomy, trial by trial, mean ± sd over the orders, both arms.

    Returns the figure.
    """
    from choicelfd.experiments.table1 import ARMS, PAPER

    plt = _pyplot()
    if axes is None:
        fig, axes = plt.subplots(1, 2, figsize=(9.0, 3.6), layout="constrained")
    else:
        fig = axes[0].figure
    colours = {"CE": "#555555", "CE-Opt": "#0072B2"}
    for arm in ARMS:
        evals = result.arm(arm)
        if not evals:
            continue
        demos = np.cumsum(np.array([e.demos_per_trial for e in evals]), axis=1)
        auto = np.array([e.autonomy_per_trial for e in evals])
        t = np.arange(1, demos.shape[1] + 1)
        for ax, data in ((axes[0], demos), (axes[1], auto)):
            m, s = data.mean(axis=0), data.std(axis=0)
            ax.plot(t, m, color=colours[arm], label=f"{arm} (ours, n={len(evals)})")
            ax.fill_between(t, m - s, m + s, color=colours[arm], alpha=0.18, lw=0)
        axes[0].errorbar(
            [t[-1] + 1.5],
            [PAPER[arm]["total"]["mean"]],
            yerr=[PAPER[arm]["total"]["std"]],
            fmt="s",
            color=colours[arm],
            mfc="white",
            capsize=3,
            label=f"{arm} (paper, final)",
        )
    axes[0].set_xlabel("trials presented")
    axes[0].set_ylabel("demonstrations so far (CE + CD)")
    axes[1].set_xlabel("trial")
    axes[1].set_ylabel("share of the trial's steps autonomous")
    axes[1].set_ylim(0, 1.02)
    for ax in axes:
        ax.grid(alpha=0.3)
        ax.legend(fontsize=7)
    fig.suptitle("Learning curves, mean ± sd over the trial orders", fontsize=10)
    return fig


def plot_sweep(rows: Sequence[Mapping[str, Any]], path: str | Path | None = None) -> Any:
    """One panel per swept parameter: total demonstrations, OR, completeness and closed-loop
    success of both arms against the parameter's value. Returns the figure (saved to ``path``)."""
    plt = _pyplot()
    params = list(dict.fromkeys(r["parameter"] for r in rows))
    metrics = (
        ("total_mean", "total demos"),
        ("or_mean", "OR demos"),
        ("behavioural_complete_rate", "behavioural complete"),
        ("closed_loop_success_mean", "closed-loop success"),
    )
    fig, axes = plt.subplots(
        len(metrics),
        len(params),
        figsize=(2.6 * len(params), 2.1 * len(metrics)),
        layout="constrained",
        squeeze=False,
    )
    colours = {"CE": "#555555", "CE-Opt": "#0072B2"}
    for j, p in enumerate(params):
        sub = [r for r in rows if r["parameter"] == p]
        values = list(dict.fromkeys(str(r["value"]) for r in sub))
        pos = {v: i for i, v in enumerate(values)}
        for i, (key, label) in enumerate(metrics):
            ax = axes[i, j]
            for arm in ("CE", "CE-Opt"):
                pts = [(pos[str(r["value"])], r[key]) for r in sub if r["arm"] == arm]
                if pts:
                    xs, vs = zip(*pts, strict=True)
                    ax.plot(xs, vs, "o-", color=colours[arm], label=arm, ms=4)
            ax.set_xticks(range(len(values)), values, fontsize=7)
            ax.tick_params(axis="y", labelsize=7)
            ax.grid(alpha=0.3)
            if "rate" in key or "success" in key:
                ax.set_ylim(-0.03, 1.03)
            if j == 0:
                ax.set_ylabel(label, fontsize=8)
            if i == len(metrics) - 1:
                ax.set_xlabel(p, fontsize=8)
            if i == 0 and j == 0:
                ax.legend(fontsize=7)
    fig.suptitle(
        "Sensitivity of Table I (one parameter at a time, others at defaults)", fontsize=10
    )
    if path is not None:
        fig.savefig(path, dpi=120)
    return fig


def _pick_option_policies(evals: Sequence[Evaluation], n: int) -> list[Evaluation]:
    """Up to ``n`` evaluations whose final policies have different sets of option classes."""
    seen: set[tuple[str, ...]] = set()
    out = []
    for e in sorted(evals, key=lambda e: (-len(e.option_classes), e.evaluation)):
        key = tuple(sorted(e.option_classes))
        if key and key not in seen:
            seen.add(key)
            out.append(e)
    out.sort(key=lambda e: e.evaluation)
    for e in evals:  # fill up with whatever there is
        if len(out) >= n:
            break
        if e not in out:
            out.append(e)
    return out[:n]


def write_figures(result: Table1Result, out: str | Path, *, dpi: int = 120) -> list[Path]:
    """Write the reproduction's figures as PNG files into ``out``; return their paths.

    ``fig3_policy_maps.png`` (a CE and a CE-Opt final policy, most likely action, white where
    asking), ``fig4_option_map.png`` (a CE-Opt policy's option classes), ``fig5_library.png``
    (the library), ``fig6_option_maps.png`` (three CE-Opt policies with different option classes)
    and ``learning_curves.png``.
    """
    import matplotlib

    if matplotlib.get_backend().lower() not in ("agg", "module://matplotlib_inline.backend_inline"):
        matplotlib.use("Agg")
    plt = _pyplot()
    from choicelfd.plotting import plot_library

    out = Path(out)
    out.mkdir(parents=True, exist_ok=True)
    paths: list[Path] = []

    def save(fig: Any, name: str) -> None:
        path = out / name
        fig.savefig(path, dpi=dpi)
        plt.close(fig)
        paths.append(path)

    ce, opt = result.arm("CE"), result.arm("CE-Opt")
    if ce and opt:
        fig, axes = plt.subplots(1, 2, figsize=(9.4, 6.4), layout="constrained")
        for ax, e in zip(axes, (ce[0], opt[0]), strict=True):
            plot_policy_map(e.policy, ax, X=e.states, y=e.actions, title=_describe(e))
        fig.suptitle(
            "Fig. 3: final policies, background the most likely action; white (low confidence) "
            "or grey (far from the data) where the robot would ask",
            fontsize=10,
        )
        save(fig, "fig3_policy_maps.png")
    if opt:
        chosen = _pick_option_policies(opt, 3)
        fig, ax = plt.subplots(figsize=(5.2, 6.6), layout="constrained")
        e = max(opt, key=lambda e: (len(e.option_classes), -e.evaluation))
        plot_policy_map(e.policy, ax, X=e.states, y=e.actions, mode="option", title=_describe(e))
        fig.suptitle("Fig. 4: a CE-Opt policy's option classes", fontsize=10)
        save(fig, "fig4_option_map.png")
        fig, axes = plt.subplots(
            1, len(chosen), figsize=(4.7 * len(chosen), 6.4), layout="constrained", squeeze=False
        )
        for ax, e in zip(axes[0], chosen, strict=True):
            plot_policy_map(
                e.policy,
                ax,
                X=e.states,
                y=e.actions,
                mode="option",
                title=_describe(e),
                oracle=True,
            )
        fig.suptitle(
            "Fig. 6: CE-Opt policies with different option classes; outlined, where the task's "
            "oracle accepts several actions (evaluation only)",
            fontsize=10,
        )
        save(fig, "fig6_option_maps.png")
    fig, ax = plt.subplots(figsize=(5.2, 6.6), layout="constrained")
    plot_library(result.library, ax)  # type: ignore[arg-type]  # the obstacle domain's
    fig.suptitle("Fig. 5: the demonstration library", fontsize=10)
    save(fig, "fig5_library.png")
    fig = plot_learning_curves(result)
    save(fig, "learning_curves.png")
    logger.info("wrote %d figures to %s", len(paths), out)
    return paths
