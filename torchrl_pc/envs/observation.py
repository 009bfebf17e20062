"""What a policy sees: the observation's blocks, their order and their scale, in one place
for the env (:class:`~torchrl_pc.envs.ProcessControlEnv`) and the deployed controller
(:class:`~torchrl_pc.agents.deployed.DeployedController`), which build the same vector.

=====================  ==============  =======================================
block                  width           present when
=====================  ==============  =======================================
``y``                  ``n_y``         always (measured output ``y_t``)
``y_set``              ``n_y``         ``include_setpoint``
``error``              ``n_y``         ``include_error`` (``y_t - y_set``)
``y_history``          ``d_y * n_y``   ``history_y = d_y > 0`` (``y_{t-1}..y_{t-d_y}``)
``u_history``          ``d_a * n_u``   ``history_u = d_a > 0`` (``u_{t-1}..u_{t-d_a}``)
=====================  ==============  =======================================

Examples
--------
>>> layout = observation_layout(1, 1, include_setpoint=True, include_error=False,
...                             history_y=2, history_u=1)
>>> {k: (v.start, v.stop) for k, v in layout.items()}
{'y': (0, 1), 'y_set': (1, 2), 'y_history': (2, 4), 'u_history': (4, 5)}
"""

from __future__ import annotations

import torch

__all__ = ["observation_layout", "observation_vector", "observation_loc_scale"]


def observation_layout(
    n_y: int,
    n_u: int,
    *,
    include_setpoint: bool,
    include_error: bool,
    history_y: int,
    history_u: int,
) -> dict[str, slice]:
    """Name -> slice of each block of the observation vector, in order."""
    blocks = [("y", n_y)]
    if include_setpoint:
        blocks.append(("y_set", n_y))
    if include_error:
        blocks.append(("error", n_y))
    if history_y:
        blocks.append(("y_history", history_y * n_y))
    if history_u:
        blocks.append(("u_history", history_u * n_u))
    out, i = {}, 0
    for name, w in blocks:
        out[name] = slice(i, i + w)
        i += w
    return out


def observation_vector(layout: dict, y, y_set, y_hist=None, u_hist=None) -> torch.Tensor:
    """The observation ``[B, dim]`` of ``layout`` from the measured output and the setpoint
    ``[B, n_y]`` and the histories ``[B, d_y, n_y]`` / ``[B, d_a, n_u]`` (newest first)."""
    parts = [y]
    if "y_set" in layout:
        parts.append(y_set)
    if "error" in layout:
        parts.append(y - y_set)
    if "y_history" in layout:
        parts.append(y_hist.flatten(1))
    if "u_history" in layout:
        parts.append(u_hist.flatten(1))
    return torch.cat(parts, -1)


def observation_loc_scale(layout: dict, y_box, u_box) -> tuple[torch.Tensor, torch.Tensor]:
    """``[dim]`` float32 centre and half-range of each entry of ``layout``'s observation,
    from the output and input boxes (the error: centre 0, the output's half-range)."""
    yc, yh = y_box.center, y_box.range / 2
    uc, uh = u_box.center, u_box.range / 2
    n_y, n_u = yc.numel(), uc.numel()
    loc, scale = [], []
    for name, s in layout.items():
        k = (s.stop - s.start) // (n_u if name == "u_history" else n_y)
        c, h = (uc, uh) if name == "u_history" else (yc, yh)
        loc.append(torch.zeros_like(c) if name == "error" else c.repeat(k))
        scale.append(h.repeat(k))
    return torch.cat(loc).float(), torch.cat(scale).float()
