"""Figures in the style of the paper's: outputs with their setpoints, inputs with their bounds."""

from __future__ import annotations

import textwrap

import matplotlib as mpl
import torch
from matplotlib.figure import Figure
from matplotlib.lines import Line2D

__all__ = ["plot_responses", "new_figure"]


def new_figure(nrows: int, ncols: int, *, figsize) -> tuple[Figure, object]:
    """A figure and its axes grid, outside pyplot: no backend is chosen or changed.

    The figure saves with ``fig.savefig`` and is freed with its last reference, so a
    notebook's backend and its open figures are left alone.
    """
    fig = Figure(figsize=figsize)
    return fig, fig.subplots(nrows, ncols, squeeze=False)


def plot_responses(
    trajs: dict[str, dict[str, torch.Tensor]],
    *,
    episodes=None,
    title: str = "",
    dt: float = 1.0,
    time_unit: str = "s",
    max_episodes: int = 6,
    steps: int | None = None,
    u_bounds=None,
):
    """One column per output and per input; one line colour per episode, one style per controller.

    The setpoint is a wide grey line under the outputs; the input bounds (``u_bounds``, a
    :class:`~torchrl_pc.plants.lti.Box`) are drawn on the inputs; the legend, below the
    panels, names each controller by its line style and the setpoint.

    Parameters
    ----------
    trajs : mapping controller name -> trajectory (``y``, ``y_set``, ``u``, as from
        :func:`torchrl_pc.evaluation.run_episodes`)
    episodes : sequence of int, optional
        Which episodes to draw (default: up to ``max_episodes``, spread from the largest
        downward to the largest upward initial step).
    steps : int, optional
        Draw only the first ``steps`` steps (to see a fast transient).
    """
    if steps is not None:
        trajs = {
            n: {
                "y": t["y"][:, : steps + 1],
                "y_set": t["y_set"][:, : steps + 1],
                "u": t["u"][:, :steps],
            }
            for n, t in trajs.items()
        }
    first = next(iter(trajs.values()))
    n_ep, t1, n_y = first["y"].shape
    n_u = first["u"].shape[-1]
    if episodes is None:  # spread over the signed size of the initial step, skipping no-step ones
        step = (first["y_set"][:, 0, 0] - first["y"][:, 0, 0]).double()
        order = [int(i) for i in torch.argsort(step) if abs(float(step[i])) > 1e-9] or list(
            range(n_ep)
        )
        k = min(max_episodes, len(order))
        picks = torch.linspace(0, len(order) - 1, k).round().long().unique().tolist()
        episodes = [order[i] for i in picks]
    fig, axes = new_figure(2, max(n_y, n_u), figsize=(5.5 * max(n_y, n_u), 7.0))
    styles = ["-", "--", ":", "-."]
    colors = mpl.rcParams["axes.prop_cycle"].by_key()["color"]
    t = torch.arange(t1) * dt
    setpoint = dict(color="0.5", lw=3.0, alpha=0.35, drawstyle="steps-post", zorder=1)
    for ci, tr in enumerate(trajs.values()):
        ls = styles[ci % len(styles)]
        for j, ep in enumerate(episodes):
            col = colors[j % len(colors)]
            for i in range(n_y):
                if ci == 0:
                    axes[0, i].plot(t, tr["y_set"][ep, :, i], **setpoint)
                axes[0, i].plot(t, tr["y"][ep, :, i], ls, color=col, lw=1.2, zorder=2)
            for i in range(n_u):
                axes[1, i].step(t[:-1], tr["u"][ep, :, i], ls, color=col, lw=1.0, where="post")
    for i in range(n_y):
        axes[0, i].set(xlabel=f"time [{time_unit}]", ylabel=f"y{i + 1}", title=f"output y{i + 1}")
    for i in range(n_u):
        axes[1, i].set(xlabel=f"time [{time_unit}]", ylabel=f"u{i + 1}", title=f"input u{i + 1}")
        if u_bounds is not None:
            for v in (u_bounds.low[i], u_bounds.high[i]):
                axes[1, i].axhline(float(v), color="0.3", lw=0.8, ls=(0, (1, 3)), zorder=0)
    for ax in axes.flat:
        ax.grid(alpha=0.3)
    handles = [Line2D([], [], color="k", ls=styles[ci % len(styles)], lw=1.2, label=name)
               for ci, name in enumerate(trajs)]  # fmt: skip
    handles.append(Line2D([], [], label="setpoint", **{**setpoint, "drawstyle": "default"}))
    if u_bounds is not None:
        handles.append(Line2D([], [], color="0.3", lw=0.8, ls=(0, (1, 3)), label="input bounds"))
    handles.append(Line2D([], [], color="none", label="colour: episode"))
    ncol = min(len(handles), 3 * max(n_y, n_u))
    fig.legend(handles=handles, loc="lower center", ncol=ncol, fontsize=8, frameon=False)
    rows = -(-len(handles) // ncol)
    top = 1.0
    if title:
        wrapped = textwrap.fill(title, width=int(70 * max(n_y, n_u)))
        fig.suptitle(wrapped, fontsize=9)
        top = 0.99 - 0.022 * (wrapped.count("\n") + 1)
    fig.tight_layout(rect=(0, 0.035 * rows + 0.01, 1, top))
    return fig
