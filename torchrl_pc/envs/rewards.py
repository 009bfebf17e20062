"""Tracking rewards: the paper's eq (1), and the journal's l1 and polar rewards.

Every reward maps the tracking error ``e = y - y_set`` of shape ``[N, n_y]``
(and the previous error, for ``polar``) to a reward of shape ``[N, 1]``.
"""

from __future__ import annotations

import torch
from torchrl_pc.validation import ValidationError

__all__ = ["REWARDS", "compute_reward", "in_band"]

REWARDS = ("paper", "l1", "polar")


def in_band(error: torch.Tensor, epsilon: float) -> torch.Tensor:
    """``[N, 1]`` bool: every output within ``epsilon`` of its setpoint."""
    return (error.abs() <= epsilon).all(-1, keepdim=True)


def compute_reward(
    name: str,
    error: torch.Tensor,
    prev_error: torch.Tensor | None,
    *,
    c: float,
    epsilon: float,
    precision: float = 0.0,
    return_band: bool = False,
):
    """Reward ``[N, 1]`` for the errors after a step.

    Parameters
    ----------
    name : {"paper", "l1", "polar"}
        ``paper`` is eq (1): ``c`` if ``|e_i| <= epsilon`` for every output,
        else ``-sum_i |e_i|``. ``l1`` is ``-sum_i |e_i|`` always. ``polar``
        (our reading of the journal's sign-based reward) rewards moving towards
        the setpoint: ``c`` in band, ``0`` when every ``|e_i|`` shrank this
        step, ``-1`` otherwise.
    error, prev_error : tensor ``[N, n_y]``
        Error after and before the step (``prev_error`` is used by ``polar`` only).
    c, epsilon : float
        Band reward and band half-width.
    precision : float in [0, 1]
        ``paper`` only. Eq (1) is flat inside the band, so nothing rewards an
        offset smaller than ``epsilon``; with ``precision = p`` the in-band
        reward falls linearly from ``c`` at ``e = 0`` to ``c (1 - p)`` at the
        band's edge: ``c (1 - p mean_i |e_i| / epsilon)``. ``p = 0`` (default)
        is eq (1) exactly.
    return_band : bool
        Also return the ``[N, 1]`` in-band mask.

    Examples
    --------
    >>> e = torch.tensor([[0.005], [0.5]])
    >>> compute_reward("paper", e, e, c=5.0, epsilon=0.01).flatten().tolist()
    [5.0, -0.5]
    >>> compute_reward("paper", e, e, c=5.0, epsilon=0.01, precision=0.5).flatten().tolist()
    [3.75, -0.5]
    """
    abs_e = error.abs()
    siso = abs_e.shape[-1] == 1  # skip the reductions over one output
    band = abs_e <= epsilon if siso else (abs_e <= epsilon).all(-1, keepdim=True)
    l1 = abs_e if siso else abs_e.sum(-1, keepdim=True)
    if name == "paper":
        if precision:
            n_y = abs_e.shape[-1]
            r = torch.where(band, c * (1.0 - (precision / (epsilon * n_y)) * l1), -l1)
        else:
            r = torch.where(band, c, -l1)
    elif name == "l1":
        r = -l1
    elif name == "polar":
        closer = (abs_e < prev_error.abs()).all(-1, keepdim=True)
        r = torch.where(band, c, torch.where(closer, 0.0, -1.0).to(abs_e.dtype))
    else:
        raise ValidationError(f"unknown reward {name!r}; choose one of {REWARDS}")
    return (r, band) if return_band else r
