"""Unmeasured load disturbances: steps, ramps and random walks at the plant input or output.

A :class:`LoadDisturbance` adds ``d(t)`` to what the plant receives (``where="input"``:
``x[t+1] = A x[t] + B (u[t] + d(t))``) or to what it puts out (``where="output"``:
``y[t] = C x[t] + d(t)``), from step ``at`` on: a step of ``size``, or with
``ramp_steps > 0`` a ramp reaching ``size`` after that many steps and holding it.
The controller never sees ``d``: the commanded input in the observation and in
``"u"`` excludes it; only its effect on the output shows. ``size`` is one vector for
every plant copy or one row per copy. A :class:`RandomWalkLoad` is process noise that
an estimator must track: ``d(t) = d(t - 1) + w(t)``, ``w ~ N(0, var)``, from ``at`` on,
drawn from its own seeded generator (the same path for every controller run on it).

Examples
--------
>>> import torch
>>> d = LoadDisturbance("input", size=[2.0], at=3, ramp_steps=2)
>>> d.value(torch.arange(7).unsqueeze(-1), n_envs=7).flatten().tolist()
[0.0, 0.0, 0.0, 1.0, 2.0, 2.0, 2.0]
"""

from __future__ import annotations

import torch
from torchrl_pc.validation import ValidationError

__all__ = ["LoadDisturbance", "RandomWalkLoad", "split_loads"]


def split_loads(disturbance, *, n_u: int, n_y: int, n: int) -> tuple[list, list]:
    """``(input loads, output loads)`` of an env's ``disturbance`` (None, one load or a
    sequence), each checked to fit ``n_u`` inputs or ``n_y`` outputs and ``n`` copies."""
    if disturbance is None:
        disturbance = ()
    elif isinstance(disturbance, LoadDisturbance):
        disturbance = (disturbance,)
    for d in disturbance:
        if not isinstance(d, LoadDisturbance):
            raise TypeError(f"disturbance must be LoadDisturbance, got {type(d).__name__}")
        want = n_u if d.where == "input" else n_y
        rows = d.size.shape[0] if d.size.ndim == 2 else n
        if d.width != want or rows != n:
            raise ValidationError(
                f"an {d.where} disturbance needs size [{want}] or [{n}, {want}], "
                f"got {list(d.size.shape)}"
            )
    return [d for d in disturbance if d.where == "input"], [
        d for d in disturbance if d.where == "output"
    ]


class LoadDisturbance:
    """A step or ramp load at the plant input or output (see the module docstring)."""

    def __init__(self, where: str, *, size, at: int, ramp_steps: int = 0):
        if where not in ("input", "output"):
            raise ValidationError(f"where={where!r}: choose 'input' or 'output'")
        if isinstance(at, bool) or not isinstance(at, int) or at < 1:
            raise ValidationError(f"at={at!r}: must be an integer step >= 1 (after the reset)")
        if isinstance(ramp_steps, bool) or not isinstance(ramp_steps, int) or ramp_steps < 0:
            raise ValidationError(f"ramp_steps={ramp_steps!r}: must be an integer >= 0")
        size = torch.as_tensor(size, dtype=torch.float64)
        if size.ndim not in (1, 2) or not torch.isfinite(size).all():
            raise ValidationError(
                f"size must be a finite [n] or [N, n] tensor, got {size.tolist()}"
            )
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


class RandomWalkLoad(LoadDisturbance):
    """A random-walk load ``d(t) = d(t - 1) + w(t)``, ``w ~ N(0, var)``, from step ``at`` on.

    Parameters
    ----------
    where : {"input", "output"}
        Where the load enters (as for :class:`LoadDisturbance`).

    Keyword Arguments
    -----------------
    var : sequence of float
        Variance of the per-step increment, one per input (or output); its length
        sets the width.
    seed : int
        Seeds the walk's own generator: episode ``i``'s path depends only on
        ``(seed, i, t)``, whatever controller runs on it.
    at : int
        First step with an increment (default 1).

    Examples
    --------
    >>> import torch
    >>> w = RandomWalkLoad("input", var=[0.25], seed=0)
    >>> d = w.value(torch.arange(5).unsqueeze(-1), n_envs=5)  # env i at its step i
    >>> d[0].item(), bool(torch.equal(d, w.value(torch.arange(5).unsqueeze(-1), n_envs=5)))
    (0.0, True)
    """

    def __init__(self, where: str, *, var, seed: int, at: int = 1):
        var = torch.as_tensor(var, dtype=torch.float64)
        if var.ndim != 1 or not torch.isfinite(var).all() or (var < 0).any():
            raise ValidationError(f"var must be a [n] vector of variances >= 0, got {var.tolist()}")
        super().__init__(where, size=var.sqrt(), at=at)
        self.var, self.seed = var, int(seed)
        self._path = torch.zeros(0, 0, self.width, dtype=torch.float64)

    def _grow(self, n_envs: int, steps: int) -> None:
        """Draw the paths of ``n_envs`` episodes for ``steps`` steps (episode by episode,
        so a path does not depend on how many episodes run beside it)."""
        steps = max(steps, 2 * self._path.shape[1], 64)
        rows = []
        for i in range(n_envs):
            g = torch.Generator().manual_seed(self.seed * 100_003 + i)
            w = torch.randn(steps, self.width, generator=g, dtype=torch.float64) * self.size
            w[: self.at] = 0.0  # no increment before ``at``: d(t) = 0 for t < at
            rows.append(w.cumsum(0))
        self._path = torch.stack(rows)

    def value(self, t: torch.Tensor, *, n_envs: int) -> torch.Tensor:
        """``d(t)`` ``[N, n]`` at the steps ``t`` ``[N, 1]`` (int, steps since reset)."""
        t = t.long().flatten().cpu()
        if self._path.shape[0] < n_envs or self._path.shape[1] <= int(t.max()):
            self._grow(max(n_envs, self._path.shape[0]), int(t.max()) + 1)
        d = self._path[torch.arange(n_envs), t]
        return d.to(self.size.device)

    def __repr__(self) -> str:
        return f"RandomWalkLoad({self.where}, var={self.var.tolist()}, from {self.at})"
