"""Figures in the style of the paper's: outputs with their setpoints, inputs with their bounds,
one colour per controller and one column per episode."""

from __future__ import annotations

import textwrap

import matplotlib as mpl
import torch
from matplotlib.figure import Figure
from matplotlib.lines import Line2D

__all__ = ["plot_responses", "new_figure"]


def new_figure(nrows: int, ncols: int, *, figsize, **subplots) -> tuple[Figure, object]:
    """A figure and its axes grid, outside pyplot: no backend is chosen or changed.

    The figure saves with ``fig.savefig`` and is freed with its last reference, so a
    notebook's backend and its open figures are left alone. ``subplots`` goes to
    ``Figure.subplots`` (``sharex``, ``sharey``).
    """
    fig = Figure(figsize=figsize)
    return fig, fig.subplots(nrows, ncols, squeeze=False, **subplots)


#: How a setpoint (a wide grey step) and an input bound (dotted) are drawn.
_SETPOINT_STYLE = dict(color="0.5", lw=3.0, alpha=0.35, drawstyle="steps-post", zorder=1)
_BOUND_STYLE = dict(color="0.3", lw=0.8, ls=(0, (1, 3)), zorder=0)


def plot_responses(
    trajs: dict[str, dict[str, torch.Tensor]],
    *,
    plant=None,
    episodes=None,
    title: str = "",
    max_episodes: int = 3,
    steps: int | None = None,
):
    """Step responses: one column per episode, one row per output then per input, one
    colour per controller; the setpoint a wide grey step, the input bounds dotted, each row's
    y axis shared across the episodes so that the columns compare, the legend below.

    Parameters
    ----------
    trajs : mapping controller name -> trajectory (``y``, ``y_set``, ``u``, as from
        :func:`torchrl_pc.evaluation.run_episodes`)
    plant : LTIPlant, optional
        Its sample time and time unit (the time axis), input bounds and channel labels
        (:attr:`~torchrl_pc.plants.lti.LTIPlant.y_labels`); without it, time in samples and
        ``y1 [-]``, ``u1 [-]``, ...
    episodes : sequence of int, optional
        Which episodes to draw (default: up to ``max_episodes``, spread from the largest
        downward to the largest upward initial step).
    steps : int, optional
        Draw only the first ``steps`` steps (to see a fast transient).
    """
    if steps is not None:  # the first steps only
        cut = {"y": steps + 1, "y_set": steps + 1, "u": steps}
        trajs = {n: {k: t[k][:, :m] for k, m in cut.items()} for n, t in trajs.items()}
    first = next(iter(trajs.values()))
    n_ep, t1, n_y = first["y"].shape
    n_u = first["u"].shape[-1]
    dt, time_unit, u_bounds = (1.0, "samples", None) if plant is None else (
        plant.dt, plant.time_unit, plant.u_bounds)  # fmt: skip
    y_labels = [f"y{i + 1} [-]" for i in range(n_y)] if plant is None else plant.y_labels
    u_labels = [f"u{i + 1} [-]" for i in range(n_u)] if plant is None else plant.u_labels
    if episodes is None:
        episodes = _spread_episodes(first, max_episodes)
    rows, cols = n_y + n_u, len(episodes)
    width = max(3.3 * cols + 0.9, 6.0)
    fig, axes = new_figure(rows, cols, figsize=(width, 1.9 * rows + 1.6), sharex=True, sharey="row")
    colors = mpl.rcParams["axes.prop_cycle"].by_key()["color"]
    t = torch.arange(t1) * dt
    setpoint, bound = _SETPOINT_STYLE, _BOUND_STYLE
    for c, ep in enumerate(episodes):
        _draw_episode(axes[:, c], ep, t, trajs, colors, setpoint=setpoint)
        if u_bounds is not None:
            for i in range(n_u):
                for v in (u_bounds.low[i], u_bounds.high[i]):
                    axes[n_y + i, c].axhline(float(v), **bound)
        axes[-1, c].set_xlabel(f"time [{time_unit}]")
    for i, label in enumerate([*y_labels, *u_labels]):
        axes[i, 0].set_ylabel(textwrap.fill(label, 22), fontsize=9)
    for ax in axes.flat:
        ax.grid(alpha=0.3)
    _legend_and_title(fig, list(trajs), colors, u_bounds is not None, width, title)
    return fig


def _draw_episode(axes, ep: int, t, trajs: dict, colors, *, setpoint: dict) -> None:
    """Episode ``ep`` in one column of panels (outputs, then inputs): the setpoint, each
    controller's outputs and inputs in its colour, and the step in the column's title."""
    first = next(iter(trajs.values()))
    n_y = first["y"].shape[-1]
    for i in range(n_y):
        axes[i].plot(t, first["y_set"][ep, :, i], **setpoint)
    for ci, tr in enumerate(trajs.values()):
        col = colors[ci % len(colors)]
        for i in range(n_y):
            axes[i].plot(t, tr["y"][ep, :, i], color=col, lw=1.2, zorder=2)
        for i in range(tr["u"].shape[-1]):
            axes[n_y + i].step(t[:-1], tr["u"][ep, :, i], color=col, lw=1.0, where="post")
    y0 = ", ".join(f"{float(v):.3g}" for v in first["y"][ep, 0])
    ys = ", ".join(f"{float(v):.3g}" for v in first["y_set"][ep, 0])
    axes[0].set_title(f"episode {ep}: y {y0} to setpoint {ys}", fontsize=9)


def _spread_episodes(traj: dict, max_episodes: int) -> list[int]:
    """Up to ``max_episodes`` episodes spread over the signed size of the initial step, from
    the largest downward to the largest upward (episodes with no step skipped)."""
    step = (traj["y_set"][:, 0, 0] - traj["y"][:, 0, 0]).double()
    order = [int(i) for i in torch.argsort(step) if abs(float(step[i])) > 1e-9]
    order = order or list(range(traj["y"].shape[0]))
    k = min(max_episodes, len(order))
    picks = torch.linspace(0, len(order) - 1, k).round().long().unique().tolist()
    return [order[i] for i in picks]


def _legend_and_title(fig, names, colors, bounds: bool, width: float, title: str) -> None:
    """The legend (each controller by its colour, the setpoint and the bounds) in rows below
    the panels, the wrapped title above, and the panels fitted between them."""
    handles = [Line2D([], [], color=colors[i % len(colors)], lw=1.6, label=name)
               for i, name in enumerate(names)]  # fmt: skip
    handles.append(Line2D([], [], label="setpoint", **{**_SETPOINT_STYLE, "drawstyle": "default"}))
    handles += [Line2D([], [], label="input bounds", **_BOUND_STYLE)] if bounds else []
    ncol = max(1, min(len(handles), int(width // 1.9)))
    fig.legend(handles=handles, loc="lower center", ncol=ncol, fontsize=8, frameon=False)
    legend_rows = -(-len(handles) // ncol)
    height = fig.get_figheight()
    bottom = (0.28 * legend_rows + 0.1) / height  # inches of legend, as a fraction
    top = 1.0
    if title:
        wrapped = textwrap.fill(title, width=int(width * 12))
        fig.suptitle(wrapped, fontsize=9)
        top = 1.0 - (0.19 * (wrapped.count("\n") + 1) + 0.08) / height
    fig.tight_layout(rect=(0, bottom, 1, top))
