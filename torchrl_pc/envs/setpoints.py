"""Setpoint (and initial-output) samplers, and piecewise-constant setpoint schedules.

A sampler draws ``[n, n_y]`` float64 targets from a ``torch.Generator``:

- :class:`FiniteSetpoints`: a finite set (the paper's integers 0..10);
- :class:`UniformSetpoints`: uniform in a box;
- :class:`ReachableSetpoints`: ``y = G(1) u`` for ``u`` uniform in the input box,
  kept when inside the output box and, optionally, when the outputs differ by
  at most ``max_spread`` (the journal's MIMO rule).
"""

from __future__ import annotations

import torch

from torchrl_pc.plants.lti import Box, LTIPlant
from torchrl_pc.validation import ValidationError

__all__ = [
    "SetpointSampler",
    "FiniteSetpoints",
    "UniformSetpoints",
    "ReachableSetpoints",
    "SetpointSchedule",
    "make_sampler",
    "SetpointError",
]


class SetpointError(ValueError):
    """A setpoint spec that cannot be used: ``spec`` as given, ``reason`` why."""

    def __init__(self, spec, reason: str):
        super().__init__(f"setpoints={spec!r}: {reason}")
        self.spec, self.reason = spec, reason


class SetpointSampler:
    """Base class: ``sample(n, generator) -> [n, n_y]`` float64."""

    n_y: int

    def sample(self, n: int, generator: torch.Generator) -> torch.Tensor:  # pragma: no cover
        raise NotImplementedError


class FiniteSetpoints(SetpointSampler):
    """Uniform draw from a finite set of setpoint vectors.

    Parameters
    ----------
    values : array_like ``[K]`` (SISO) or ``[K, n_y]``

    Examples
    --------
    >>> s = FiniteSetpoints(range(11))
    >>> g = torch.Generator().manual_seed(0)
    >>> s.sample(4, g).shape
    torch.Size([4, 1])
    """

    def __init__(self, values):
        v = torch.as_tensor(values, dtype=torch.float64)
        if v.ndim == 0:  # one setpoint of a one-output plant
            v = v.reshape(1, 1)
        if v.ndim == 1:
            v = v.unsqueeze(-1)
        if v.ndim != 2 or v.shape[0] == 0:
            raise ValidationError(
                f"setpoint values must be [K] or [K, n_y] with K > 0, got {tuple(v.shape)}"
            )
        if not torch.isfinite(v).all():
            raise ValidationError("setpoint values must be finite")
        self.values = v
        self.n_y = v.shape[1]

    def sample(self, n, generator):
        idx = torch.randint(self.values.shape[0], (n,), generator=generator)
        return self.values[idx]

    def __repr__(self):
        return f"FiniteSetpoints({self.values.squeeze(-1).tolist()})"


class UniformSetpoints(SetpointSampler):
    """Uniform draw in the box ``[low, high]`` (per output)."""

    def __init__(self, low, high, n_y: int = 1):
        self.box = Box(low, high, n_y, name="setpoint")
        self.n_y = n_y

    def sample(self, n, generator):
        r = torch.rand(n, self.n_y, generator=generator, dtype=torch.float64)
        return self.box.low + r * self.box.range

    def __repr__(self):
        return f"UniformSetpoints({self.box.low.tolist()}, {self.box.high.tolist()})"


class ReachableSetpoints(SetpointSampler):
    """Steady outputs reachable with the bounded inputs: ``y = G(1) u``, ``u`` in the box.

    Parameters
    ----------
    plant : LTIPlant
    u_bounds, y_bounds : Box
    max_spread : float, optional
        Keep only targets with ``max_i y_i - min_i y_i <= max_spread``.
    """

    def __init__(
        self, plant: LTIPlant, u_bounds: Box, y_bounds: Box, *, max_spread: float | None = None
    ):
        # the rest output of a constant input: y = G(1) u, or a nonlinear plant's rest point
        self.steady_output = getattr(plant, "steady_output", None) or (
            lambda u, g=plant.dc_gain: u @ g.T
        )
        self.u_bounds, self.y_bounds = u_bounds, y_bounds
        self.max_spread = max_spread
        self.n_y = plant.n_y
        if max_spread is not None and max_spread < 0:
            raise ValidationError(f"max_spread must be >= 0, got {max_spread}")

    def _accept(self, y):
        ok = self.y_bounds.contains(y)
        if self.max_spread is not None:
            ok &= (y.max(-1).values - y.min(-1).values) <= self.max_spread
        return ok

    def sample(self, n, generator):
        out = torch.empty(n, self.n_y, dtype=torch.float64)
        filled = 0
        for _ in range(1000):
            m = max(4 * (n - filled), 64)
            u = (
                self.u_bounds.low
                + torch.rand(m, self.u_bounds.n, generator=generator, dtype=torch.float64)
                * self.u_bounds.range
            )
            y = self.steady_output(u)
            y = y[self._accept(y)][: n - filled]
            out[filled : filled + y.shape[0]] = y
            filled += y.shape[0]
            if filled == n:
                return out
        raise ValidationError(
            "could not find reachable setpoints: no input in the box gives an output inside "
            f"{self.y_bounds} (max_spread={self.max_spread})"
        )

    def __repr__(self):
        return f"ReachableSetpoints(max_spread={self.max_spread})"


class SetpointSchedule:
    """Piecewise-constant setpoint changes within an episode.

    From step ``steps[k]`` on (``t`` counts the actions taken since reset), the
    setpoint is ``values[k]``; before ``steps[0]`` the reset setpoint holds.

    Parameters
    ----------
    steps : sequence of int, strictly increasing, ``>= 0``
    values : array_like ``[K]``, ``[K, n_y]`` or per environment ``[K, N, n_y]``

    Examples
    --------
    >>> s = SetpointSchedule([0, 50], [[2.0], [6.0]])
    >>> s.at(torch.tensor([0, 49, 50, 120]), torch.zeros(4, 1)).flatten().tolist()
    [2.0, 2.0, 6.0, 6.0]
    """

    def __init__(self, steps, values):
        st = torch.as_tensor(steps, dtype=torch.int64).reshape(-1)
        v = torch.as_tensor(values, dtype=torch.float64)
        if v.ndim == 0:  # one setpoint of a one-output plant
            v = v.reshape(1, 1)
        if v.ndim == 1:
            v = v.unsqueeze(-1)
        if st.numel() == 0 or v.shape[0] != st.numel():
            raise ValidationError(
                f"a schedule needs one value per change step: got {st.numel()} steps and "
                f"values of shape {tuple(v.shape)}"
            )
        if (st < 0).any() or (st.numel() > 1 and not (st[1:] > st[:-1]).all()):
            raise ValidationError(
                f"schedule steps must be >= 0 and strictly increasing, got {st.tolist()}"
            )
        if not torch.isfinite(v).all():
            raise ValidationError("schedule values must be finite")
        self.steps, self.values = st, v
        self.n_y = v.shape[-1]

    def at(self, t: torch.Tensor, current: torch.Tensor) -> torch.Tensor:
        """Setpoints ``[N, n_y]`` at step counts ``t [N]``; ``current`` before the first change."""
        k = torch.searchsorted(self.steps, t.reshape(-1), right=True) - 1  # [N]
        active = k >= 0
        kc = k.clamp_min(0)
        if self.values.ndim == 3:
            vals = self.values[kc, torch.arange(t.numel())]
        else:
            vals = self.values[kc]
        return torch.where(active.unsqueeze(-1), vals.to(current.dtype), current)


def make_sampler(spec, plant: LTIPlant, u_bounds: Box, y_bounds: Box) -> SetpointSampler:
    """Build a sampler from a short spec.

    ``spec`` may be a :class:`SetpointSampler`; a sequence of values
    (:class:`FiniteSetpoints`); ``"range"`` (uniform over the y bounds);
    ``"reachable"``; or a dict ``{"kind": "finite"|"range"|"reachable", ...}``
    with ``values`` / ``low``, ``high`` / ``max_spread``.
    """
    if isinstance(spec, SetpointSampler):
        return spec
    if isinstance(spec, str):
        spec = {"kind": spec}
    if isinstance(spec, dict):
        kind = spec.get("kind")
        if kind == "finite":
            return FiniteSetpoints(spec["values"])
        if kind == "range":
            low = spec.get("low", y_bounds.low.tolist())
            high = spec.get("high", y_bounds.high.tolist())
            return UniformSetpoints(low, high, plant.n_y)
        if kind == "reachable":
            return ReachableSetpoints(plant, u_bounds, y_bounds, max_spread=spec.get("max_spread"))
        raise ValidationError(
            f"unknown setpoint sampler kind {kind!r}; use finite, range or reachable"
        )
    return FiniteSetpoints(spec)
