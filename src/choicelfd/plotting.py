"""Figures: demonstration libraries and policy maps (matplotlib, imported lazily).

Install the ``plot`` extra for these. Nothing here imports matplotlib at module import time, so
``import choicelfd.plotting`` is cheap and works without it until a function is called.
"""

from __future__ import annotations

from typing import TYPE_CHECKING, Any

import numpy as np

if TYPE_CHECKING:
    from matplotlib.axes import Axes

    from choicelfd.data.library import TrialLibrary

__all__ = ["ACTION_COLOURS", "plot_library"]

#: Colour of each action's points, by action name (colour-blind safe, Okabe-Ito).
ACTION_COLOURS: dict[str, str] = {"F": "#0072B2", "L": "#009E73", "R": "#D55E00"}

# Outline style of each multi-valid region, by its valid actions in F, L, R order.
_REGION_STYLE: dict[str, tuple[str, str]] = {
    "FLR": ("#444444", "-"),
    "LR": ("#CC79A7", "-"),
    "FL": (ACTION_COLOURS["L"], "--"),
    "FR": (ACTION_COLOURS["R"], "--"),
}


def _pyplot() -> Any:
    try:
        import matplotlib.pyplot as plt
    except ImportError as exc:  # pragma: no cover - only without the extra
        raise ImportError("plotting needs matplotlib: pip install 'choicelfd[plot]'") from exc
    return plt


def _hull(points: np.ndarray) -> np.ndarray | None:
    from scipy.spatial import ConvexHull, QhullError

    if len(points) < 3:
        return None
    try:
        hull = ConvexHull(points)
    except QhullError:  # all points on a line
        return None
    loop = points[hull.vertices]
    return np.vstack([loop, loop[:1]])


def plot_library(
    library: TrialLibrary,
    ax: Axes | None = None,
    *,
    true_states: bool = False,
    regions: bool = True,
    min_region_points: int = 4,
) -> Axes:
    """Plot every point of a trial library coloured by its action, like the paper's Fig. 5.

    The horizontal axis is the lateral offset ``y`` (left of the post on the left, as the robot
    sees it walking up the page), the vertical axis the distance ``x`` still ahead of the post,
    so trials run from the bottom to the post at the origin. Regions where the oracle accepts
    several actions (the equivalent choices the paper circles) are outlined by the convex hull of
    their points, one outline per set of valid actions (O-FLR, O-LR, O-FL, O-FR).

    Parameters
    ----------
    library : TrialLibrary
        The recorded trials (:func:`~choicelfd.teachers.record_library`).
    ax : matplotlib Axes, optional
        Where to draw; a new figure is made when omitted.
    true_states : bool, default False
        Plot the true positions instead of the robot's noisy estimates (the learner's inputs).
    regions : bool, default True
        Outline the multi-valid regions.
    min_region_points : int, default 4
        Regions with fewer points are not outlined (the paper's option classes need more than 3).

    Returns
    -------
    matplotlib Axes
    """
    from choicelfd.data.library import TrialLibrary
    from choicelfd.envs.domain import CLEARANCE, POST_RADIUS

    if not isinstance(library, TrialLibrary):
        raise TypeError(
            f"library must be a choicelfd.data.TrialLibrary, got {type(library).__name__}"
        )
    if isinstance(min_region_points, bool) or not isinstance(min_region_points, int):
        raise TypeError(f"min_region_points must be an int, got {min_region_points!r}")
    if min_region_points < 3:
        raise ValueError(f"min_region_points must be >= 3 (a hull), got {min_region_points}")
    plt = _pyplot()
    if ax is None:
        _, ax = plt.subplots(figsize=(7.0, 6.5), layout="constrained")
    assert ax is not None
    xy = library.true_states if true_states else library.states
    actions = library.actions
    masks = library.valid_masks
    names = "FLR"
    for value, name in enumerate(names):
        sel = actions == value
        ax.scatter(
            xy[sel, 1],
            xy[sel, 0],
            s=9,
            c=ACTION_COLOURS[name],
            label=f"{name} ({sel.sum()})",
            linewidths=0,
            alpha=0.8,
            zorder=2,
        )
    if regions:
        keys = np.array(["".join(n for n, b in zip(names, m, strict=True) if b) for m in masks])
        for key, (colour, style) in _REGION_STYLE.items():
            pts = xy[keys == key]
            if len(pts) < min_region_points:
                continue
            loop = _hull(pts[:, ::-1])
            if loop is None:
                continue
            ax.plot(
                loop[:, 0],
                loop[:, 1],
                color=colour,
                ls=style,
                lw=1.4,
                zorder=3,
                label=f"O-{key} ({len(pts)} pts)",
            )
    ax.add_patch(plt.Circle((0.0, 0.0), POST_RADIUS, color="#B22222", zorder=4, label="post"))
    for side in (-1, 1):
        ax.axvline(
            side * CLEARANCE,
            color="#B22222",
            lw=0.6,
            ls=":",
            zorder=1,
            label="contact clearance" if side > 0 else None,
        )
    half = max(float(np.abs(xy[:, 1]).max()) if len(xy) else 0.0, 400.0) * 1.1
    ax.set_xlim(half, -half)  # left (positive y) on the left
    ax.set_aspect("equal")
    ax.set_xlabel("y: lateral offset, mm (left of the post on the left)")
    ax.set_ylabel("x: distance ahead of the post, mm")
    kind = "true positions" if true_states else "noisy state estimates"
    ax.set_title(f"{len(library)} demonstration trials, {len(xy)} {kind}", fontsize=10)
    ax.legend(fontsize=8, loc="upper left", bbox_to_anchor=(1.02, 1.0), borderaxespad=0.0)
    return ax
