"""Unmeasured load disturbances: steps and ramps at the plant input or output.

A :class:`LoadDisturbance` adds ``d(t)`` to what the plant receives (``where="input"``:
``x[t+1] = A x[t] + B (u[t] + d(t))``) or to what it puts out (``where="output"``:
``y[t] = C x[t] + d(t)``), from step ``at`` on: a step of ``size``, or with
``ramp_steps > 0`` a ramp reaching ``size`` after that many steps and holding it.
The controller never sees ``d``: the commanded input in the observation and in
``"u"`` excludes it; only its effect on the output shows. ``size`` is one vector for
every plant copy or one row per copy.

Examples
--------
>>> import torch
>>> d = LoadDisturbance("input", size=[2.0], at=3, ramp_steps=2)
>>> d.value(torch.arange(7).unsqueeze(-1), n_envs=7).flatten().tolist()
[0.0, 0.0, 0.0, 1.0, 2.0, 2.0, 2.0]
"""

from __future__ import annotations

import torch

__all__ = ["LoadDisturbance"]


class LoadDisturbance:
    """A step or ramp load at the plant input or output (see the module docstring)."""

    def __init__(self, where: str, *, size, at: int, ramp_steps: int = 0):
        if where not in ("input", "output"):
            raise ValueError(f"where={where!r}: choose 'input' or 'output'")
        if isinstance(at, bool) or not isinstance(at, int) or at < 1:
            raise ValueError(f"at={at!r}: must be an integer step >= 1 (after the reset)")
        if isinstance(ramp_steps, bool) or not isinstance(ramp_steps, int) or ramp_steps < 0:
            raise ValueError(f"ramp_steps={ramp_steps!r}: must be an integer >= 0")
        size = torch.as_tensor(size, dtype=torch.float64)
        if size.ndim not in (1, 2) or not torch.isfinite(size).all():
            raise ValueError(f"size must be a finite [n] or [N, n] tensor, got {size.tolist()}")
        self.where, self.size, self.at, self.ramp_steps = where, size, at, ramp_steps

    @property
    def width(self) -> int:
        return self.size.shape[-1]

    def value(self, t: torch.Tensor, *, n_envs: int) -> torch.Tensor:
        """``d(t)`` ``[N, n]`` at the steps ``t`` ``[N, 1]`` (int, steps since reset)."""
        since = (t.to(torch.float64) - self.at + 1).clamp(min=0.0)
        frac = (since > 0).to(torch.float64)
        if self.ramp_steps:
            frac = (since / self.ramp_steps).clamp(max=1.0)
        return frac * self.size.to(t.device).expand(n_envs, self.width)

    def __repr__(self) -> str:
        kind = f"ramp over {self.ramp_steps} steps" if self.ramp_steps else "step"
        return f"LoadDisturbance({self.where} {kind} at {self.at})"
