"""Nonlinear plants: continuous dynamics ``dx/dt = f(x, u)``, ``y = h(x)``, sampled.

A :class:`NonlinearPlant` holds a batched torch function of the process's balances
(float64, ``x [N, n_x]``, ``u [N, n_u]`` -> ``[N, n_x]``), integrated over each sample
time by the classic fourth-order Runge-Kutta method with a fixed number of substeps, the
input held constant over the sample (zero-order hold). It offers what an environment and
the baselines use of an :class:`~torchrl_pc.plants.lti.LTIPlant`: ``step``, ``simulate``,
rest points for a wanted output, steady states for a constant input, bounds and labels;
and :meth:`NonlinearPlant.linearize`, the discrete LTI model at an operating point that
an engineer would design a linear controller on.

Why fixed-step RK4: every plant copy of a batch takes the same steps, so a step of N
plants is 4 x ``substeps`` calls of ``f`` on ``[N, n_x]`` tensors, with no per-copy step
control, no solver state and nothing to synchronise; its error is checked once, when the
plant is built, by halving the step (:meth:`NonlinearPlant.check_substeps`).
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
import scipy.linalg
import torch

from torchrl_pc.plants.lti import Box, LTIPlant, _labels, rollout
from torchrl_pc.validation import ValidationError

__all__ = ["NonlinearPlant", "OperatingPoint"]

_F64 = torch.float64
#: Rest points far from the operating point are found by continuation: Newton solves at
#: this many evenly spaced inputs (or outputs) on the way out, each from the last.
_CONTINUATION = 4
#: The continuation's intermediate solves stop at this squared scaled residual (only the
#: last needs full precision: each is the next one's starting guess).
_ON_THE_WAY = 1e-10
#: Rest points tabulated over the output box, the starting guesses of :meth:`NonlinearPlant.rest`.
_TABLE_POINTS = 64
#: Newton's finite-difference step, relative to the state and input scales.
_FD_STEP = 1e-6


@dataclass(frozen=True)
class OperatingPoint:
    """A rest point of a nonlinear plant: state ``x``, input ``u`` and output ``y``
    (1-D float64 tensors), with ``f(x, u) = 0`` and ``y = h(x)``."""

    x: torch.Tensor
    u: torch.Tensor
    y: torch.Tensor


def _vector(v, name: str, n: int | None = None) -> torch.Tensor:
    t = torch.as_tensor(np.asarray(v, dtype=np.float64)).reshape(-1)
    if n is not None and t.numel() != n:
        raise ValidationError(f"{name} must have {n} entries, got {t.tolist()}")
    if not torch.isfinite(t).all():
        raise ValidationError(f"{name} has non-finite entries: {t.tolist()}")
    return t


def _state_scale(x: torch.Tensor, given=None) -> torch.Tensor:
    """A typical size of each state: ``given`` (checked > 0), or ``|x|`` (1 where 0)."""
    if given is None:
        return torch.where(x.abs() > 0, x.abs(), torch.ones_like(x))
    scale = _vector(given, "x_scale", x.numel())
    if not (scale > 0).all():
        raise ValidationError(f"x_scale must be > 0, got {scale.tolist()}")
    return scale


class NonlinearPlant:
    """A sampled nonlinear process ``dx/dt = f(x, u)``, ``y = h(x)``.

    Parameters
    ----------
    f : callable
        The balances: ``f(x [N, n_x], u [N, n_u]) -> dx/dt [N, n_x]``, float64 torch
        operations on the batch (no in-place writes into ``x`` or ``u``; ``torch.func``
        differentiates it for :meth:`linearize`).
    h : callable or sequence of int
        The measured outputs: ``h(x [N, n_x]) -> y [N, n_y]``, or the indices of the
        states that are measured.

    Keyword Arguments
    -----------------
    x_op, u_op : array_like
        The nominal operating point: a rest point (``f(x_op, u_op) = 0``, checked) where
        episodes are centred and the linear baselines are designed.
    dt : float
        Sample time, in the plant's time unit.
    substeps : int
        RK4 steps per sample (default 10); checked at build time by step halving.
    u_bounds, y_bounds : (low, high)
        Input and output boxes (required: the controller's range and the setpoints').
    x_scale : array_like, optional
        A typical size of each state, for the tolerances of the rest-point solver and the
        step-halving check (default ``|x_op|``, 1 where that is 0).
    name, time_unit, u_labels, y_labels
        As in :class:`~torchrl_pc.plants.lti.LTIPlant`.

    Raises
    ------
    ValueError
        When ``f`` or ``h`` returns the wrong shape or non-finite values at the operating
        point, the operating point is not a rest point (naming the residual), or
        ``substeps`` is too coarse for the dynamics.

    Examples
    --------
    A tank draining through a valve, ``A dh/dt = q_in - a sqrt(2 g h)``:

    >>> import torch
    >>> def tank(x, u):
    ...     return (u - 0.5 * torch.sqrt(x.clamp(min=0.0))) / 2.0
    >>> p = NonlinearPlant(tank, [0], x_op=[1.0], u_op=[0.5], dt=1.0,
    ...                    u_bounds=(0.25, 1.0), y_bounds=(0.0, 5.0), name="tank")
    >>> x, u = p.rest(torch.tensor([[2.25]], dtype=torch.float64))  # level 2.25: inflow 0.75
    >>> round(float(u), 6)
    0.75
    >>> round(float(p.linear.dc_gain[0, 0]), 6)  # local gain at level 1: dh/dq = 4 sqrt(h)
    4.0
    """

    def __init__(
        self,
        f,
        h,
        *,
        x_op,
        u_op,
        dt: float,
        substeps: int = 10,
        u_bounds,
        y_bounds,
        x_scale=None,
        name: str = "plant",
        time_unit: str = "s",
        u_labels=None,
        y_labels=None,
    ):
        self._args = {
            "f": f, "h": h, "x_op": x_op, "u_op": u_op, "dt": dt, "substeps": substeps,
            "u_bounds": u_bounds, "y_bounds": y_bounds, "x_scale": x_scale, "name": name,
            "time_unit": time_unit, "u_labels": u_labels, "y_labels": y_labels,
        }  # fmt: skip
        #: Where the plant came from, for a run directory to rebuild it (``{"factory",
        #: "kwargs"}``, set by :func:`~torchrl_pc.plants.registry.build_plant`), or None.
        self.source = None
        self._table = None  # rest points over the output box, built at the first rest()
        if not callable(f):
            raise TypeError(f"f must be callable (x, u) -> dx/dt, got {type(f).__name__}")
        if not callable(h):
            idx = [h] if isinstance(h, int) else list(h)
            if not idx or any(isinstance(i, bool) or not isinstance(i, int) for i in idx):
                raise ValidationError(
                    f"h={h!r}: give a callable x -> y or the indices of the measured states"
                )
            self._out_idx = idx
            h = self._select
        self.f, self.h = f, h
        x0, u0 = _vector(x_op, "x_op"), _vector(u_op, "u_op")
        self.n_x, self.n_u = x0.numel(), u0.numel()
        if hasattr(self, "_out_idx"):
            bad = [i for i in self._out_idx if not 0 <= i < self.n_x]
            if bad:
                raise ValidationError(f"h: state indices {bad} outside 0..{self.n_x - 1}")
        dt = float(dt)
        if not math.isfinite(dt) or dt <= 0:
            raise ValidationError(f"dt must be a finite positive sample time, got {dt}")
        if isinstance(substeps, bool) or not isinstance(substeps, int) or substeps < 1:
            raise ValidationError(f"substeps={substeps!r}: must be an integer >= 1")
        self.dt, self.substeps = dt, substeps
        self.name, self.time_unit = name, time_unit
        dx = self._call_f(x0.unsqueeze(0), u0.unsqueeze(0), "at the operating point")
        y0 = self._call_h(x0.unsqueeze(0), "at the operating point")[0]
        self.n_y = y0.numel()
        self.x_scale = _state_scale(x0, x_scale)
        residual = (dx[0] * dt / self.x_scale).abs()
        if float(residual.max()) > 1e-6:
            raise ValidationError(
                f"plant {name!r}: x_op={x0.tolist()}, u_op={u0.tolist()} is not a rest point: "
                f"f(x_op, u_op) = {dx[0].tolist()} (per {time_unit}; relative change per "
                f"sample {residual.max():.3g} > 1e-6); give a steady state "
                "(NonlinearPlant.steady_state solves for one)"
            )
        self.u_bounds = Box(*u_bounds, self.n_u, name="u")
        self.y_bounds = Box(*y_bounds, self.n_y, name="y")
        self.u_labels = _labels("u_labels", u_labels, self.n_u, "u")
        self.y_labels = _labels("y_labels", y_labels, self.n_y, "y")
        self.operating_point = OperatingPoint(x0, u0, y0)
        #: Input dead time in samples, per input (none: the balances carry their own lags).
        self.input_delay = [0] * self.n_u
        self.n_integrators = 0
        self.check_substeps()
        self._linear = None
        self._ranges: dict[int, tuple[float, float]] = {}

    @classmethod
    def at_rest(cls, f, h, *, u_op, x_guess, **kwargs) -> "NonlinearPlant":
        """The plant with its operating point at the rest state under ``u_op`` that Newton
        finds from ``x_guess`` (``kwargs`` as the constructor's).

        Examples
        --------
        >>> import torch
        >>> p = NonlinearPlant.at_rest(lambda x, u: u - x**3, [0], u_op=[8.0], x_guess=[1.0],
        ...                            dt=0.05, u_bounds=(1, 27), y_bounds=(0, 4))
        >>> round(float(p.operating_point.x[0]), 9)
        2.0
        """
        guess = _vector(x_guess, "x_guess")
        u = _vector(u_op, "u_op")
        scale = _state_scale(guess, kwargs.get("x_scale"))
        dt = float(kwargs.get("dt", 1.0))
        x, miss = _newton(
            lambda z: f(z, u.unsqueeze(0)),
            lambda z: _jacobians(f, None, z, u.unsqueeze(0))[0],
            guess.unsqueeze(0),
            scale / dt,
        )
        if float(miss.max()) > 1e-9:
            raise ValidationError(
                f"no rest point found under u_op={u.tolist()} from x_guess={guess.tolist()} "
                f"(Newton stopped at {x[0].tolist()}); give a closer guess"
            )
        return cls(f, h, x_op=x[0], u_op=u, **kwargs)

    def replace(self, **changes) -> "NonlinearPlant":
        """A copy with some constructor arguments changed (validated like a new plant):
        ``u_bounds``, ``y_bounds``, ``name``, ``u_labels``, ``y_labels``, ``substeps``,
        ``time_unit``, ``x_scale``; :attr:`source` is kept."""
        allowed = {"u_bounds", "y_bounds", "name", "u_labels", "y_labels", "substeps",
                   "time_unit", "x_scale"}  # fmt: skip
        unknown = set(changes) - allowed
        if unknown:
            raise ValidationError(
                f"NonlinearPlant.replace: unknown {sorted(unknown)}; allowed: {sorted(allowed)}"
            )
        args = {**self._args, **changes}
        op = self.operating_point
        args["x_op"], args["u_op"] = op.x, op.u
        out = NonlinearPlant(args.pop("f"), args.pop("h"), **args)
        out.source = self.source
        return out

    # ------------------------------------------------------------------ model calls
    def _select(self, x: torch.Tensor) -> torch.Tensor:
        return x[..., self._out_idx]

    def _call_f(self, x, u, where: str) -> torch.Tensor:
        dx = self.f(x, u)
        if not isinstance(dx, torch.Tensor) or tuple(dx.shape) != tuple(x.shape):
            shape = tuple(dx.shape) if isinstance(dx, torch.Tensor) else type(dx).__name__
            raise ValidationError(
                f"plant {self.name!r}: f(x, u) must return dx/dt of shape [N, n_x] = "
                f"{list(x.shape)} (a float64 tensor), got {shape} {where}"
            )
        if not torch.isfinite(dx).all():
            raise ValidationError(
                f"plant {self.name!r}: f(x, u) has non-finite derivatives {where}: "
                f"x={x[~torch.isfinite(dx).all(-1)][:3].tolist()}"
            )
        return dx

    def _call_h(self, x, where: str) -> torch.Tensor:
        y = self.h(x)
        if not isinstance(y, torch.Tensor) or y.ndim != 2 or y.shape[0] != x.shape[0]:
            shape = tuple(y.shape) if isinstance(y, torch.Tensor) else type(y).__name__
            raise ValidationError(
                f"plant {self.name!r}: h(x) must return y of shape [N, n_y] for x of shape "
                f"{list(x.shape)}, got {shape} {where}"
            )
        if not torch.isfinite(y).all():
            raise ValidationError(f"plant {self.name!r}: h(x) is not finite {where}")
        return y

    # ------------------------------------------------------------------ integration
    def _advance(self, x: torch.Tensor, u: torch.Tensor, substeps: int) -> torch.Tensor:
        h = self.dt / substeps
        f = self.f
        for _ in range(substeps):
            k1 = f(x, u)
            k2 = f(x + (0.5 * h) * k1, u)
            k3 = f(x + (0.5 * h) * k2, u)
            k4 = f(x + h * k3, u)
            x = x + (h / 6.0) * (k1 + 2.0 * k2 + 2.0 * k3 + k4)
        return x

    def step(self, x: torch.Tensor, u: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor]:
        """One sample for a batch: ``(x[t+1], y[t])``, ``y[t] = h(x[t])``, ``u[t]`` held
        over the sample (as :meth:`LTIPlant.step <torchrl_pc.plants.lti.LTIPlant.step>`).

        Parameters
        ----------
        x : tensor ``[N, n_x]``
        u : tensor ``[N, n_u]``
        """
        return self._advance(x, u, self.substeps), self.h(x)

    def output(self, x: torch.Tensor) -> torch.Tensor:
        """The measured outputs ``h(x)`` ``[N, n_y]`` of states ``[N, n_x]``."""
        return self.h(x)

    def simulate(
        self, u: torch.Tensor, x0: torch.Tensor | None = None
    ) -> tuple[torch.Tensor, torch.Tensor]:
        """Simulate an input sequence from ``x0`` (default the operating point's state).

        Parameters
        ----------
        u : tensor ``[T, n_u]`` or ``[N, T, n_u]``
        x0 : tensor ``[n_x]`` or ``[N, n_x]``, optional

        Returns
        -------
        x : tensor ``[..., T, n_x]`` (the state at each sample, before its input)
        y : tensor ``[..., T, n_y]``
        """
        return rollout(self.step, u, self.operating_point.x if x0 is None else x0)

    def check_substeps(self, *, samples: int = 20, tol: float = 1e-6) -> float:
        """Step halving: simulate ``samples`` samples from the operating point under each
        corner of the input box (and the operating input) with ``substeps`` and with twice
        as many; the largest state difference, relative to ``x_scale``, must stay below
        ``tol``. Returns it; a ``ValueError`` naming ``plant.substeps`` otherwise."""
        corners = torch.tensor(
            list(np.ndindex(*([2] * self.n_u))), dtype=_F64
        )  # [2^n_u, n_u] of 0/1
        lo, hi = self.u_bounds.low, self.u_bounds.high
        u = torch.cat([lo + corners * (hi - lo), self.operating_point.u.unsqueeze(0)])
        x_a = self.operating_point.x.expand(u.shape[0], self.n_x).clone()
        x_b = x_a.clone()
        worst = 0.0
        for t in range(samples):
            x_a = self._advance(x_a, u, self.substeps)
            x_b = self._advance(x_b, u, 2 * self.substeps)
            if not (torch.isfinite(x_a).all() and torch.isfinite(x_b).all()):
                raise ValidationError(
                    f"plant {self.name!r}: the simulation diverged to non-finite states within "
                    f"{t + 1} samples of a constant input at a corner of {self.u_bounds} "
                    f"(plant.substeps={self.substeps}); raise plant.substeps or check f"
                )
            worst = max(worst, float(((x_a - x_b).abs() / self.x_scale).max()))
        if worst > tol:
            raise ValidationError(
                f"plant {self.name!r}: plant.substeps={self.substeps} is too coarse for the "
                f"dynamics: halving the RK4 step moves the states by {worst:.3g} (relative to "
                f"x_scale) within {samples} samples, more than {tol:g}; raise plant.substeps"
            )
        return worst

    # ------------------------------------------------------------------ rest points
    def _jacobians(self, x: torch.Tensor, u: torch.Tensor):
        """Newton's Jacobians: central differences, steps 1e-6 of the state and input scales."""
        steps = (_FD_STEP * self.x_scale, _FD_STEP * self.u_bounds.range)
        return _jacobians(self.f, self.h, x, u, steps)

    def steady_state(self, u, x_guess=None) -> tuple[torch.Tensor, torch.Tensor]:
        """The rest state under a constant input: ``f(x, u) = 0``, solved by Newton from
        ``x_guess`` (default the operating point's state).

        Parameters
        ----------
        u : tensor ``[..., n_u]``
        x_guess : tensor ``[..., n_x]``, optional

        Returns
        -------
        x_ss : tensor ``[..., n_x]``
        y_ss : tensor ``[..., n_y]``

        Raises
        ------
        ValueError
            Where Newton finds no rest point (naming the inputs).
        """
        u = torch.as_tensor(u, dtype=_F64)
        shape = u.shape[:-1]
        u2 = u.reshape(-1, self.n_u)
        x = (
            self.operating_point.x.expand(u2.shape[0], self.n_x).clone()
            if x_guess is None
            else torch.as_tensor(x_guess, dtype=_F64).reshape(-1, self.n_x).clone()
        )
        scale = self.x_scale / self.dt
        if x_guess is None:  # from the operating point out, by continuation
            u_op = self.operating_point.u
            steps = [u_op + (k / _CONTINUATION) * (u2 - u_op) for k in range(1, _CONTINUATION + 1)]
        else:
            steps = [u2]
        for i, u_k in enumerate(steps, 1):
            x, miss = _newton(
                lambda z, v=u_k: self.f(z, v),
                lambda z, v=u_k: self._jacobians(z, v)[0],
                x,
                scale,
                tol=1e-24 if i == len(steps) else _ON_THE_WAY,
            )
        bad = miss > 1e-8
        if bad.any():
            raise ValidationError(
                f"plant {self.name!r}: no rest point found for the constant inputs "
                f"{u2[bad][:3].tolist()} (the states ran to {x[bad][:3].tolist()})"
            )
        return x.reshape(*shape, self.n_x), self.h(x).reshape(*shape, self.n_y)

    def steady_output(self, u) -> torch.Tensor:
        """The rest output under constant inputs ``u [..., n_u]`` (see :meth:`steady_state`)."""
        return self.steady_state(u)[1]

    def rest(self, y) -> tuple[torch.Tensor, torch.Tensor]:
        """The rest point whose output is ``y``: state ``x`` and constant input ``u`` with
        ``f(x, u) = 0`` and ``h(x) = y``, by damped Newton (least squares where
        ``n_u != n_y``) on the branch of the operating point. Where no rest point has output
        ``y`` the result is the nearest found; check it with :meth:`rest_miss`.

        Each row starts from the nearest point of a table of rest points over the output
        box (built at the first call, each point by continuation from the operating
        point), so that one Newton solve of a few iterations suffices: an env resetting a
        few of its copies every step calls this each step.

        Parameters
        ----------
        y : tensor ``[..., n_y]``

        Returns
        -------
        x : tensor ``[..., n_x]``
        u : tensor ``[..., n_u]``
        """
        y = torch.as_tensor(y, dtype=_F64)
        if y.shape[-1] != self.n_y:
            raise ValidationError(
                f"y must end in n_y = {self.n_y} entries, got shape {tuple(y.shape)}"
            )
        shape = y.shape[:-1]
        y2 = y.reshape(-1, self.n_y)
        table = self._rest_table()
        if table is None:
            z = self._rest_by_continuation(y2)
        else:
            y_grid, z_grid = table
            span = self.y_bounds.range
            nearest = torch.cdist(y2 / span, y_grid / span).argmin(-1)
            z = self._rest_newton(y2, z_grid[nearest].clone())
        n_x = self.n_x
        return z[:, :n_x].reshape(*shape, n_x), z[:, n_x:].reshape(*shape, self.n_u)

    def _rest_newton(self, y: torch.Tensor, z: torch.Tensor, tol: float = 1e-24) -> torch.Tensor:
        """Newton on ``[f(x, u), h(x) - y] = 0`` from ``z = [x, u]`` ``[m, n_x + n_u]``."""
        m, n_x = y.shape[0], self.n_x
        scale = torch.cat([self.x_scale / self.dt, self.y_bounds.range])

        def residual(z):
            x, u = z[:, :n_x], z[:, n_x:]
            return torch.cat([self.f(x, u), self.h(x) - y], -1)

        def jacobian(z):
            fx, fu, hx = self._jacobians(z[:, :n_x], z[:, n_x:])
            zeros = torch.zeros(m, self.n_y, self.n_u, dtype=_F64)
            return torch.cat([torch.cat([fx, fu], -1), torch.cat([hx, zeros], -1)], -2)

        return _newton(residual, jacobian, z, scale, tol=tol)[0]

    def _rest_by_continuation(self, y: torch.Tensor) -> torch.Tensor:
        """``[x, u]`` at rest at ``y [m, n_y]``, the outputs approached from the operating
        point in :data:`_CONTINUATION` steps, each solve starting from the last."""
        op = self.operating_point
        z = torch.cat([op.x, op.u]).expand(y.shape[0], self.n_x + self.n_u).clone()
        for k in range(1, _CONTINUATION + 1):
            y_k = op.y + (k / _CONTINUATION) * (y - op.y)
            z = self._rest_newton(y_k, z, tol=1e-24 if k == _CONTINUATION else _ON_THE_WAY)
        return z

    def _rest_table(self):
        """``(y [G, n_y], [x, u] [G, n_x + n_u])``: rest points on a grid over the output
        box (:data:`_TABLE_POINTS` in all), those with no rest point left out; ``None``
        for more than three outputs or where no grid point has one. Built once."""
        if self.n_y > 3:
            return None
        if self._table is None:
            per_axis = round(_TABLE_POINTS ** (1.0 / self.n_y))
            axes = [
                torch.linspace(float(lo), float(hi), per_axis, dtype=_F64)
                for lo, hi in zip(self.y_bounds.low, self.y_bounds.high, strict=True)
            ]
            y = torch.cartesian_prod(*axes).reshape(-1, self.n_y)
            z = self._rest_by_continuation(y)
            ok = self.rest_miss(z[:, : self.n_x], z[:, self.n_x :], y) < 1e-8
            ok &= torch.isfinite(z).all(-1)
            self._table = (y[ok], z[ok]) if bool(ok.any()) else ()
        return self._table or None

    def rest_miss(self, x: torch.Tensor, u: torch.Tensor, y: torch.Tensor) -> torch.Tensor:
        """``[K]``: how far ``(x, u)`` is from a rest point of output ``y`` (the largest of
        ``|h(x) - y|`` and ``|f(x, u)| dt / x_scale``, relative)."""
        dx = self.f(x, u) * self.dt / self.x_scale
        dy = (self.h(x) - y) / self.y_bounds.range
        return torch.cat([dx, dy], -1).abs().max(-1).values

    def input_for_output(self, y) -> torch.Tensor:
        """Constant input whose rest output is ``y``: :meth:`rest`'s ``u``."""
        return self.rest(y)[1]

    def rest_state(self, y) -> torch.Tensor:
        """State at rest whose output is ``y``: :meth:`rest`'s ``x``."""
        return self.rest(y)[0]

    def output_range(self, points: int = 41) -> tuple[float, float]:
        """A one-output plant's rest outputs over its input box: ``(lowest, highest)``,
        following the rest points by continuation from the operating input to each end."""
        if self.n_u != 1 or self.n_y != 1:
            raise ValidationError(
                f"plant {self.name!r}: output_range is for a one-input, one-output plant, it "
                f"has n_u={self.n_u}, n_y={self.n_y}"
            )
        if points in self._ranges:
            return self._ranges[points]
        lo, hi = float(self.u_bounds.low[0]), float(self.u_bounds.high[0])
        u_op = float(self.operating_point.u[0])
        ys = [float(self.operating_point.y[0])]
        for end in (lo, hi):
            x = self.operating_point.x.unsqueeze(0)
            for v in np.linspace(u_op, end, points // 2 + 1)[1:]:
                x, y = self.steady_state(torch.tensor([[v]], dtype=_F64), x)
                ys.append(float(y[0, 0]))
        self._ranges[points] = (min(ys), max(ys))
        return self._ranges[points]

    # ------------------------------------------------------------------ linear model
    def linearize(self, x_op=None, u_op=None) -> LTIPlant:
        """The discrete LTI model at a rest point, in deviation variables.

        ``A_c = df/dx``, ``B_c = df/du``, ``C = dh/dx`` by ``torch.func.jacfwd`` at
        ``(x_op, u_op)`` (default the nominal operating point), then the zero-order hold at
        ``dt`` (the matrix exponential of ``[[A_c, B_c], [0, 0]] dt``). The model's signals
        are deviations from the point: its bounds are the plant's boxes shifted by ``u_op``
        and ``y_op``, its :attr:`operating_point` attribute the point itself.

        Raises
        ------
        ValueError
            When ``(x_op, u_op)`` is not a rest point (naming the residual).

        Examples
        --------
        >>> from torchrl_pc.plants import cstr
        >>> lin = cstr().linearize()
        >>> lin.n_x, lin.n_u, lin.n_y, lin.u_bounds.low.tolist()[0] < 0
        (2, 1, 1, True)
        """
        op = self.operating_point
        x0 = op.x if x_op is None else _vector(x_op, "x_op", self.n_x)
        u0 = op.u if u_op is None else _vector(u_op, "u_op", self.n_u)
        dx = self.f(x0.unsqueeze(0), u0.unsqueeze(0))[0]
        residual = (dx * self.dt / self.x_scale).abs()
        if float(residual.max()) > 1e-6:
            raise ValidationError(
                f"plant {self.name!r}: cannot linearise at x_op={x0.tolist()}, "
                f"u_op={u0.tolist()}: it is not a rest point (f = {dx.tolist()}, relative "
                f"change per sample {residual.max():.3g} > 1e-6)"
            )
        exact = _jacobians(self.f, self.h, x0.unsqueeze(0), u0.unsqueeze(0))
        fx, fu, hx = (j[0].numpy() for j in exact)
        n_x, n_u = self.n_x, self.n_u
        block = np.zeros((n_x + n_u, n_x + n_u))
        block[:n_x, :n_x], block[:n_x, n_x:] = fx, fu
        e = scipy.linalg.expm(block * self.dt)
        y0 = self.h(x0.unsqueeze(0))[0]
        shift = lambda box, c: (  # noqa: E731
            (box.low - c).tolist(),
            (box.high - c).tolist(),
        )
        lin = LTIPlant(
            e[:n_x, :n_x],
            e[:n_x, n_x:],
            hx,
            np.zeros((self.n_y, n_u)),
            dt=self.dt,
            u_bounds=shift(self.u_bounds, u0),
            y_bounds=shift(self.y_bounds, y0),
            name=f"{self.name} (linearised)",
            time_unit=self.time_unit,
            u_labels=self.u_labels,
            y_labels=self.y_labels,
        )
        lin.operating_point = OperatingPoint(x0.clone(), u0.clone(), y0.clone())
        return lin

    @property
    def linear(self) -> LTIPlant:
        """:meth:`linearize` at the nominal operating point (computed once)."""
        if self._linear is None:
            self._linear = self.linearize()
        return self._linear

    # ------------------------------------------------------------------ what LTI code asks
    @property
    def dc_gain(self) -> torch.Tensor:
        """The local steady-state gain at the operating point (the linear model's)."""
        return self.linear.dc_gain

    @property
    def loop_gain(self) -> torch.Tensor:
        return self.dc_gain

    @property
    def integrating(self) -> bool:
        return False

    @property
    def unstable(self) -> bool:
        """Whether the operating point is open-loop unstable (its linear model is)."""
        return self.linear.unstable

    @property
    def observability_index(self) -> int:
        return self.linear.observability_index

    def gain_text(self) -> str:
        return f"local dc gain {self.dc_gain.tolist()} at the operating point"

    def __repr__(self) -> str:
        op = self.operating_point
        return (
            f"NonlinearPlant({self.name!r}, n_x={self.n_x}, n_u={self.n_u}, n_y={self.n_y}, "
            f"dt={self.dt}, substeps={self.substeps}, x_op={op.x.tolist()}, "
            f"u_op={op.u.tolist()}, u_bounds={self.u_bounds}, y_bounds={self.y_bounds})"
        )


def _jacobians(f, h, x: torch.Tensor, u: torch.Tensor, steps=None):
    """Per row: ``df/dx [N, n_x, n_x]``, ``df/du [N, n_x, n_u]`` and (``h`` given)
    ``dh/dx [N, n_y, n_x]``: exact by ``torch.func.jacfwd`` under ``vmap`` (the
    linearisation), or, with ``steps = (x_step [n_x], u_step [n_u])``, by central
    differences in one batched call of ``f`` (and of ``h``) on ``2 (n_x + n_u) N`` rows.
    Newton's rest points take the differences: the exact Jacobian costs about 3 ms a call
    whatever the batch (functorch's per-operation overhead), the differences about 0.1 ms,
    and Newton's fixed point does not depend on the Jacobian it steps with."""
    if steps is None:
        fx = lambda xi, ui: f(xi.unsqueeze(0), ui.unsqueeze(0))[0]  # noqa: E731
        jf = torch.func.vmap(torch.func.jacfwd(fx, argnums=(0, 1)))(x, u.expand(x.shape[0], -1))
        if h is None:
            return jf[0], jf[1], None
        hx = lambda xi: h(xi.unsqueeze(0))[0]  # noqa: E731
        return jf[0], jf[1], torch.func.vmap(torch.func.jacfwd(hx))(x)
    n, n_x = x.shape
    u = u.expand(n, -1)
    step = torch.cat(steps)  # [k]
    k = step.numel()
    delta = torch.diag(step).repeat_interleave(n, 0)  # [k n, k]: row block j moves entry j
    z = torch.cat([x, u], -1).repeat(k, 1)
    zz = torch.cat([z + delta, z - delta])  # [2 k n, k]
    df = f(zz[:, :n_x], zz[:, n_x:]).reshape(2, k, n, n_x)
    jac = ((df[0] - df[1]) / (2 * step[:, None, None])).permute(1, 2, 0)  # [n, n_x, k]
    if h is None:
        return jac[..., :n_x], jac[..., n_x:], None
    dh = h(zz[:, :n_x]).reshape(2, k, n, -1)[:, :n_x]
    hx = ((dh[0] - dh[1]) / (2 * step[:n_x, None, None])).permute(1, 2, 0)
    return jac[..., :n_x], jac[..., n_x:], hx


def _newton(residual, jacobian, z, scale, iters: int = 60, tol: float = 1e-24):
    """Damped Newton (least squares where not square) on ``residual(z) = 0`` per row,
    ``scale`` dividing the residual's entries; each row's step is halved until it lowers
    that row's residual; done when every row's squared scaled residual is below ``tol``.
    Returns ``z`` and each row's largest scaled residual."""
    r = residual(z) / scale
    norm = r.square().sum(-1)
    for _ in range(iters):
        if float(norm.max()) < tol:
            break
        jac = jacobian(z) / scale.unsqueeze(-1)
        ok = torch.isfinite(jac).flatten(1).all(-1)  # a row with an infinite slope stays put
        jac = torch.where(ok[:, None, None], jac, torch.zeros_like(jac))
        dz = -(torch.linalg.pinv(jac) @ r.unsqueeze(-1)).squeeze(-1)
        alpha = torch.ones_like(norm)
        done = torch.zeros_like(norm, dtype=torch.bool)
        best_z, best_r, best_n = z, r, norm
        for _ in range(12):
            z_try = z + alpha.unsqueeze(-1) * dz
            r_try = residual(z_try) / scale
            n_try = torch.where(torch.isfinite(r_try).all(-1), r_try.square().sum(-1), torch.inf)
            better = ~done & (n_try < norm)
            best_z = torch.where(better.unsqueeze(-1), z_try, best_z)
            best_r = torch.where(better.unsqueeze(-1), r_try, best_r)
            best_n = torch.where(better, n_try, best_n)
            done = done | better
            if bool(done.all()):
                break
            alpha = torch.where(done, alpha, 0.5 * alpha)
        if torch.equal(best_n, norm):
            break
        z, r, norm = best_z, best_r, best_n
    return z, r.abs().max(-1).values
