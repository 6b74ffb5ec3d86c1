"""Figures: a learned reward beside the true one, and EVD against demonstrations. No ROS.

Plain matplotlib Figure objects on an Agg canvas: no pyplot, so no global backend switch, no
display, safe in worker threads and headless CI. Inputs are numpy arrays, any World (cells
drawn on its grid, an objectworld's objects on top) and lists of (states, proficiency) pairs,
so the session, the bench and replay tools can all use them.
"""

from __future__ import annotations

from collections.abc import Sequence
from pathlib import Path

import numpy as np
from matplotlib.axes import Axes
from matplotlib.backends.backend_agg import FigureCanvasAgg
from matplotlib.colors import to_rgba
from matplotlib.figure import Figure
from matplotlib.lines import Line2D

from lirl_ros.core import ObjectWorld, World
from lirl_ros.core.worlds.objectworld import object_colour

__all__ = ["demonstration_color", "plot_evd_bands", "plot_evd_curve", "plot_reward_comparison",
           "save"]

POSITIVE, NEGATIVE, NEUTRAL = "#1f4fff", "#e0201b", "#777777"
#: Blocked cells (walls, obstacles) are drawn over the reward in this flat colour.
BLOCKED = "#8c9bb0"
#: Requested start cells of an active session.
REQUESTED = "#ffb000"
DemonstrationList = Sequence[tuple[np.ndarray, float]]


def demonstration_color(proficiency: float) -> str:
    """Blue for positive proficiency, red for negative, grey for random (0)."""
    if proficiency > 0:
        return POSITIVE
    if proficiency < 0:
        return NEGATIVE
    return NEUTRAL


def _object_color(colour: int) -> str:
    return object_colour(colour)


def _draw_grid(
    ax: Axes, reward: np.ndarray, width: int, height: int, title: str,
    blocked: np.ndarray | None = None,
) -> object:
    extent = (-0.5, width - 0.5, -0.5, height - 0.5)
    values = np.asarray(reward, dtype=np.float64).reshape(height, width)  # row y, column x
    if blocked is not None:  # the colour scale spans the free cells only
        values = np.ma.masked_array(values, np.asarray(blocked, bool).reshape(height, width))
    image = ax.imshow(values, origin="lower", cmap="gray", interpolation="nearest",
                      extent=extent)
    if blocked is not None:
        overlay = np.zeros((height, width, 4))
        overlay[np.asarray(blocked, bool).reshape(height, width)] = to_rgba(BLOCKED)
        ax.imshow(overlay, origin="lower", interpolation="nearest", extent=extent, zorder=2)
    ax.set_title(title)
    ax.set_xlim(-0.5, width - 0.5)
    ax.set_ylim(-0.5, height - 0.5)
    ax.set_xticks([])
    ax.set_yticks([])
    return image


def _draw_objects(ax: Axes, world: ObjectWorld) -> None:
    """Each object as a disc: fill = inner colour, thick ring = outer colour."""
    for x, y, inner, outer in world.objects:
        ax.scatter([x], [y], s=90, c=_object_color(inner), edgecolors=_object_color(outer),
                   linewidths=2.5, zorder=4)


def _draw_demonstrations(
    ax: Axes, width: int, demonstrations: DemonstrationList, limit: int, alpha: float
) -> None:
    """Paths through cell centres with an arrow on each move; stays appear as dots."""
    rng = np.random.default_rng(0)  # small fixed jitter so overlapping paths stay visible
    for states, proficiency in list(demonstrations)[-limit:]:
        states = np.asarray(states, dtype=np.int64)
        if states.size == 0:
            continue
        color = demonstration_color(float(proficiency))
        jitter = rng.uniform(-0.18, 0.18, size=2)
        x = states % width + jitter[0]
        y = states // width + jitter[1]
        ax.plot(x, y, color=color, alpha=alpha, linewidth=1.2, zorder=3)
        ax.plot(x[:1], y[:1], marker="o", markersize=3, color=color, alpha=alpha, zorder=3)
        for t in range(len(states) - 1):
            if states[t] != states[t + 1]:
                ax.annotate(
                    "", xy=(x[t + 1], y[t + 1]), xytext=(x[t], y[t]), zorder=3,
                    arrowprops={"arrowstyle": "->", "color": color, "alpha": alpha, "lw": 1.0},
                )


def plot_reward_comparison(
    learned: np.ndarray,
    true_reward: np.ndarray,
    world: World,
    demonstrations: DemonstrationList = (),
    title: str | None = None,
    learned_title: str = "learned reward",
    max_demonstrations: int = 120,
    alpha: float = 0.55,
    requested: Sequence[int] | np.ndarray | None = None,
) -> Figure:
    """Two panels, learned | true, demonstrations on the learned one (an objectworld's
    objects on both).

    demonstrations: (states, proficiency) pairs; the last `max_demonstrations` are drawn.
    requested: start cells a learner asked for (an active session), drawn as stars on both.
    """
    width, height = world.geometry.width, world.geometry.height
    figure = Figure(figsize=(11, 5.4), layout="constrained")
    FigureCanvasAgg(figure)
    left, right = figure.subplots(1, 2)
    blocked = world.blocked
    learned_image = _draw_grid(left, learned, width, height, learned_title, blocked)
    true_image = _draw_grid(right, true_reward, width, height, "true reward", blocked)
    figure.colorbar(learned_image, ax=left, shrink=0.8)
    figure.colorbar(true_image, ax=right, shrink=0.8)
    _draw_demonstrations(left, width, demonstrations, max_demonstrations, alpha)
    handles = [
        Line2D([], [], color=POSITIVE, label="positive demonstration"),
        Line2D([], [], color=NEGATIVE, label="negative demonstration"),
    ]
    if blocked is not None:
        handles.append(Line2D([], [], marker="s", linestyle="", markersize=8,
                              markerfacecolor=BLOCKED, markeredgecolor=BLOCKED, label="blocked"))
    if isinstance(world, ObjectWorld):
        for ax in (left, right):
            _draw_objects(ax, world)
        handles += [
            Line2D([], [], marker="o", linestyle="", markerfacecolor="white", markersize=8,
                   markeredgewidth=2.5, markeredgecolor=_object_color(c),
                   label=f"outer colour {c}")
            for c in range(1, world.n_colors + 1)
        ]
    if requested is not None and len(requested):
        cells = np.asarray(requested, dtype=np.int64)
        for ax in (left, right):
            ax.scatter(cells % width, cells // width, marker="*", s=110, c=REQUESTED,
                       edgecolors="black", linewidths=0.6, zorder=5)
        handles.append(Line2D([], [], marker="*", linestyle="", markersize=10,
                              markerfacecolor=REQUESTED, markeredgecolor="black",
                              label="requested start"))
    figure.legend(handles=handles, loc="outside lower center", ncols=len(handles), fontsize=8)
    if title:
        figure.suptitle(title)
    return figure


def plot_evd_bands(
    curves: dict[str, dict[int, tuple[float, float, int]]],
    title: str = "EVD against demonstrations",
    xlabel: str = "demonstrations",
) -> Figure:
    """Mean EVD per named curve (name -> demonstrations -> (mean, 95% half-width, runs))
    with its band shaded."""
    figure = Figure(figsize=(6.4, 4.2), layout="constrained")
    FigureCanvasAgg(figure)
    ax = figure.subplots()
    for name, curve in curves.items():
        xs = np.array(sorted(curve), dtype=np.float64)
        mean = np.array([curve[int(x)][0] for x in xs])
        half = np.nan_to_num(np.array([curve[int(x)][1] for x in xs]))
        ax.plot(xs, mean, marker="o", markersize=3, label=name)
        ax.fill_between(xs, np.maximum(mean - half, 0.0), mean + half, alpha=0.2)
    ax.set_yscale("log")
    ax.set_xlabel(xlabel)
    ax.set_ylabel("expected value difference (mean, 95% band)")
    ax.set_title(title)
    ax.grid(True, alpha=0.3)
    ax.legend()
    return figure


def plot_evd_curve(
    n_demonstrations: Sequence[int] | np.ndarray,
    evd: Sequence[float] | np.ndarray,
    zero_reward_evd: float | None = None,
    label: str = "learned reward",
    title: str = "EVD against demonstrations",
    series: dict[str, tuple[Sequence[int], Sequence[float]]] | None = None,
    xlabel: str = "demonstrations",
) -> Figure:
    """EVD (log scale when positive) against the number of demonstrations fitted.

    series: more named curves to draw alongside (e.g. other algorithms); xlabel: what was
    counted (a map session counts drives).
    """
    figure = Figure(figsize=(6.4, 4.2), layout="constrained")
    FigureCanvasAgg(figure)
    ax = figure.subplots()
    curves = {label: (n_demonstrations, evd), **(series or {})}
    positive = []
    for name, (xs, ys) in curves.items():
        xs, ys = np.asarray(xs, dtype=np.float64), np.asarray(ys, dtype=np.float64)
        keep = np.isfinite(ys)
        ax.plot(xs[keep], ys[keep], marker="o", markersize=4, label=name)
        positive.extend(ys[keep & (ys > 0)])
    if zero_reward_evd is not None and np.isfinite(zero_reward_evd):
        ax.axhline(zero_reward_evd, color=NEUTRAL, linestyle="--", label="zero reward")
        positive.append(zero_reward_evd)
    if positive:
        ax.set_yscale("symlog", linthresh=max(min(positive), 1e-3))
    ax.set_xlabel(xlabel)
    ax.set_ylabel("expected value difference")
    ax.set_title(title)
    ax.grid(True, alpha=0.3)
    ax.legend()
    return figure


#: The colour of routes a planner took on a learned cost map.
PLANNED = "#f28e00"


def plot_holdout(cost: np.ndarray, world: World, driven: Sequence[np.ndarray],
                 planned: Sequence[np.ndarray], title: str, limit: int = 60) -> Figure:
    """Held-out drives (blue) beside the routes a planner took between their ends (orange)
    over the learned cost map (dark: costly); the first `limit` of each."""
    width, height = world.geometry.width, world.geometry.height
    figure = Figure(figsize=(7.5, 6.2), layout="constrained")
    FigureCanvasAgg(figure)
    ax = figure.subplots()
    image = _draw_grid(ax, -np.asarray(cost, dtype=np.float64), width, height, title,
                       world.blocked)
    figure.colorbar(image, ax=ax, shrink=0.8, label="- cost")
    for cells, colour, style in ((driven, POSITIVE, "-"), (planned, PLANNED, "--")):
        for route in list(cells)[:limit]:
            route = np.asarray(route)
            ax.plot(route % width, route // width, style, color=colour, lw=1.4, alpha=0.8,
                    zorder=3)
    ax.legend(handles=[Line2D([], [], color=POSITIVE, label="held-out drive"),
                       Line2D([], [], color=PLANNED, ls="--", label="planned on the cost map")],
              loc="lower center", bbox_to_anchor=(0.5, -0.12), ncol=2, frameon=False)
    return figure


def save(figure: Figure, path: str | Path, dpi: int = 110) -> Path:
    """Write a figure (format from the suffix) and return the path."""
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    figure.savefig(path, dpi=dpi)
    return path
