"""Figures in the style of the paper's: outputs with dashed setpoints, and inputs."""

from __future__ import annotations

import matplotlib as mpl
import torch
from matplotlib.figure import Figure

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
):
    """One column per output and per input; one line colour per episode, one style per controller.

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
    fig, axes = new_figure(2, max(n_y, n_u), figsize=(5.5 * max(n_y, n_u), 6.5))
    styles = ["-", "--", ":", "-."]
    colors = mpl.rcParams["axes.prop_cycle"].by_key()["color"]
    t = torch.arange(t1) * dt
    for ci, (name, tr) in enumerate(trajs.items()):
        ls = styles[ci % len(styles)]
        for j, ep in enumerate(episodes):
            col = colors[j % len(colors)]
            for i in range(n_y):
                axes[0, i].plot(
                    t, tr["y"][ep, :, i], ls, color=col, lw=1.2, label=name if j == 0 else None
                )
                if ci == 0:
                    axes[0, i].plot(t, tr["y_set"][ep, :, i], "k--", lw=0.8, alpha=0.6)
            for i in range(n_u):
                axes[1, i].step(t[:-1], tr["u"][ep, :, i], ls, color=col, lw=1.0, where="post")
    for i in range(n_y):
        axes[0, i].set(xlabel=f"time [{time_unit}]", ylabel=f"y{i + 1}", title=f"output y{i + 1}")
    for i in range(n_u):
        axes[1, i].set(xlabel=f"time [{time_unit}]", ylabel=f"u{i + 1}", title=f"input u{i + 1}")
    for ax in axes.flat:
        ax.grid(alpha=0.3)
    axes[0, 0].legend(loc="best", fontsize=8)
    if title:
        fig.suptitle(title, fontsize=9)
    fig.tight_layout()
    return fig
