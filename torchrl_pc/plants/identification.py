"""System identification from a plant's own transitions: a least-squares ARX model.

A policy trained with ``env.observation: auto`` observes a state of its plant: the
output ``y_t``, and as many past outputs ``y_{t-1}..`` and commanded inputs
``u_{t-1}..`` as the plant's order and dead time need. Those are exactly the
regressors of an ARX model of the same order,

    y_{t+1} = a_0 y_t + ... + a_{p} y_{t-p} + b_0 u_t + ... + b_{q} u_{t-q},

so every transition an agent collects (``observation``, ``action``, next
``observation``) is one row of a least-squares problem, and the fitted model is a
discrete transfer function, a ``plant.tf`` config any recipe trains on. Online
re-learning (:mod:`torchrl_pc.training.relearn`) fits one from the few plant seconds
after a change and trains on it.

One output (SISO) only: a MIMO ARX model is a matrix polynomial, not a transfer
function per channel.

Examples
--------
>>> import torch
>>> layout = {"y": slice(0, 1), "y_set": slice(1, 2)}
>>> y = torch.zeros(40, 1); u = torch.linspace(0.0, 4.0, 40)[:, None] % 1.3
>>> for t in range(39):
...     y[t + 1] = 0.8 * y[t] + 0.5 * u[t]
>>> obs = torch.cat([y[:-1], torch.ones(39, 1)], -1)
>>> nxt = torch.cat([y[1:], torch.ones(39, 1)], -1)
>>> fit = fit_arx(obs, u[:-1], nxt, layout, dt=1.0)
>>> [round(c, 6) for c in fit["num"]], [round(c, 6) for c in fit["den"]], fit["dt"]
([0.5], [1.0, -0.8], 1.0)
"""

from __future__ import annotations

import numpy as np
import torch
from torchrl_pc.validation import ValidationError

__all__ = ["fit_arx"]


def fit_arx(
    observation: torch.Tensor,
    action: torch.Tensor,
    next_observation: torch.Tensor,
    layout: dict[str, slice],
    *,
    dt: float,
) -> dict:
    """Least-squares ARX model of a one-output plant from transitions.

    Parameters
    ----------
    observation, action, next_observation : Tensor
        ``[T, obs_dim]``, ``[T, 1]``, ``[T, obs_dim]``: transitions of the plant (any
        order, from any episodes: each row is one equation).
    layout : dict
        The env's ``observation_layout`` (``y``, and ``y_history`` / ``u_history`` when
        observed; setpoint and error blocks are not regressors).
    dt : float
        The sample time, kept in the model.

    Returns
    -------
    dict
        ``num``, ``den``, ``dt`` (a ``plant.tf`` config: descending powers of ``z``),
        ``rms_residual`` (one-step prediction error on the data) and ``rows``.

    Raises
    ------
    ValueError
        More than one output or input, or data that do not excite the regressors.
    """
    obs = observation.detach().double().reshape(-1, observation.shape[-1])
    nxt = next_observation.detach().double().reshape(-1, next_observation.shape[-1])
    u = action.detach().double().reshape(obs.shape[0], -1)
    y_block = layout["y"]
    if y_block.stop - y_block.start != 1 or u.shape[1] != 1:
        raise ValidationError(
            f"fit_arx: identifies one-output, one-input plants; the data have "
            f"{y_block.stop - y_block.start} outputs and {u.shape[1]} inputs"
        )
    phi, n_a = _regressors(obs, u, layout)
    target = nxt[:, y_block].numpy()[:, 0]
    n_par = phi.shape[1]
    if phi.shape[0] < n_par or np.linalg.matrix_rank(phi) < n_par:
        raise ValidationError(
            f"fit_arx: {phi.shape[0]} transitions do not excite the {n_par} regressors "
            "(collect more, with exploration)"
        )
    theta, *_ = np.linalg.lstsq(phi, target, rcond=None)
    n = max(n_a, len(theta) - n_a)  # both polynomials of the same degree
    a, b = np.pad(theta[:n_a], (0, n - n_a)), np.pad(theta[n_a:], (0, n - len(theta) + n_a))
    residual = target - phi @ theta
    return {
        "num": [float(c) for c in b],
        "den": [1.0, *(-float(c) for c in a)],
        "dt": float(dt),
        "rms_residual": float(np.sqrt(np.mean(residual**2))),
        "rows": int(phi.shape[0]),
    }


def _regressors(obs: torch.Tensor, u: torch.Tensor, layout: dict):
    """The regression matrix ``[y[t], y[t-1].., u[t], u[t-1]..]`` (numpy; the histories
    where the observation has them) and how many of its columns are outputs."""
    block = lambda name: [obs[:, layout[name]]] if name in layout else []  # noqa: E731
    y_reg = torch.cat([obs[:, layout["y"]], *block("y_history")], -1)
    u_reg = torch.cat([u, *block("u_history")], -1)
    return torch.cat([y_reg, u_reg], -1).numpy(), y_reg.shape[1]
