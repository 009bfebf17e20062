"""Tracking metrics of closed-loop trajectories.

A trajectory of ``T`` steps holds ``y [E, T+1, n_y]`` (true outputs, ``y[:, 0]``
the initial output), ``y_set [E, T+1, n_y]`` (the setpoint shown at each
step), and ``u [E, T, n_u]`` (the applied inputs). The error at output time
``t >= 1`` is ``e[t] = y[t] - y_set[t-1]``: the output against the setpoint the
action that produced it aimed at (``e[0] = y[0] - y_set[0]``).
"""

from __future__ import annotations

import torch
from torchrl_pc.validation import ValidationError

__all__ = ["tracking_error", "episode_metrics", "aggregate"]


def tracking_error(y: torch.Tensor, y_set: torch.Tensor) -> torch.Tensor:
    """``e [E, T+1, n_y]`` as defined in the module docstring."""
    if y.shape != y_set.shape:
        raise ValidationError(
            f"y and y_set must have the same shape, got {tuple(y.shape)} and {tuple(y_set.shape)}"
        )
    e = torch.empty_like(y)
    e[:, 0] = y[:, 0] - y_set[:, 0]
    e[:, 1:] = y[:, 1:] - y_set[:, :-1]
    return e


def episode_metrics(
    y: torch.Tensor,
    y_set: torch.Tensor,
    u: torch.Tensor,
    *,
    u_low: torch.Tensor,
    u_high: torch.Tensor,
    band: float = 0.1,
    final_window: int = 100,
) -> dict[str, torch.Tensor]:
    """Per-episode metrics, each a tensor ``[E]``.

    - ``iae``, ``ise``: sum over ``t = 1..T`` (and outputs) of ``|e|`` and ``e^2``;
    - ``iae_per_output`` ``[E, n_y]``;
    - ``settling_step``: first output time ``t`` after which every ``|e|`` stays
      within ``band`` (``T + 1`` when it never settles);
    - ``overshoot``: largest excursion past the setpoint, in the direction of the
      initial step (output units; 0 if the output never crosses);
    - ``final_error``: mean ``|e|`` over the last ``final_window`` steps;
    - ``input_tv``: total variation of ``u``, summed over inputs;
    - ``time_at_bounds``: fraction of steps with some input at a bound.

    Examples
    --------
    >>> y = torch.tensor([[[0.0], [0.5], [0.95], [1.0]]])
    >>> ys = torch.ones_like(y)
    >>> u = torch.tensor([[[10.0], [8.0], [8.0]]])
    >>> m = episode_metrics(y, ys, u, u_low=torch.zeros(1), u_high=torch.full((1,), 10.0),
    ...                     final_window=2)
    >>> round(m["iae"].item(), 6), int(m["settling_step"]), m["input_tv"].item()
    (0.55, 2, 2.0)
    """
    e = tracking_error(y, y_set)
    t_len = y.shape[1] - 1
    abs_e = e.abs()
    out_of_band = (abs_e > band).any(-1)  # [E, T+1]
    idx = torch.arange(t_len + 1, device=y.device).expand_as(out_of_band)
    last_out = torch.where(out_of_band, idx, torch.full_like(idx, -1)).max(-1).values
    settling = last_out + 1
    step_dir = torch.sign(y_set[:, 0] - y[:, 0])  # [E, n_y]
    excursion = ((y[:, 1:] - y_set[:, :-1]) * step_dir.unsqueeze(1)).amax(1).clamp_min(0)
    at_bound = (
        (u <= u_low + 1e-6 * (u_high - u_low)) | (u >= u_high - 1e-6 * (u_high - u_low))
    ).any(-1)
    w = min(final_window, t_len)
    return {
        "iae": abs_e[:, 1:].sum((1, 2)),
        "iae_per_output": abs_e[:, 1:].sum(1),
        "ise": (e[:, 1:] ** 2).sum((1, 2)),
        "settling_step": settling.to(torch.float64),
        "overshoot": excursion.amax(-1),
        "final_error": abs_e[:, t_len - w + 1 :].mean((1, 2)),
        "input_tv": (u[:, 1:] - u[:, :-1]).abs().sum((1, 2)),
        "time_at_bounds": at_bound.to(torch.float64).mean(-1),
    }


def aggregate(metrics: dict[str, torch.Tensor]) -> dict[str, float]:
    """Means over episodes (``mean_*``) and the worst settling step."""
    out = {}
    for k, v in metrics.items():
        if v.dtype == torch.bool:
            out[f"frac_{k}"] = float(v.double().mean())
        elif v.ndim == 1:
            out[f"mean_{k}"] = float(v.double().mean())
        else:
            for j in range(v.shape[1]):
                out[f"mean_{k}_{j}"] = float(v[:, j].double().mean())
    if "settling_step" in metrics:
        out["max_settling_step"] = float(metrics["settling_step"].max())
    return out
