"""Nonlinear plants: continuous dynamics ``dx/dt = f(x, u)``, ``y = h(x)``, sampled.

A :class:`NonlinearPlant` holds a batched torch function of the process's balances
(float64, ``x [N, n_x]``, ``u [N, n_u]`` -> ``[N, n_x]``), integrated over each sample
time by the classic fourth-order Runge-Kutta method with a fixed number of substeps (by
default the fewest that pass a step-halving check), the input held constant over the
sample (zero-order hold). It offers what an environment and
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

from dataclasses import dataclass

import numpy as np
import torch

from torchrl_pc.plants.integration import compiled_rk4, fewest_substeps, halving_error, rk4
from torchrl_pc.plants.lti import Box, LTIPlant, _labels, rollout
from torchrl_pc.plants.realization import zoh
from torchrl_pc.plants.rest_points import RestPoints, jacobians, newton
from torchrl_pc.validation import ValidationError, check_int, check_range

__all__ = ["NonlinearPlant", "OperatingPoint"]

_F64 = torch.float64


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
    substeps : int or "auto"
        RK4 steps per sample, checked at build time by step halving
        (:meth:`check_substeps`); ``"auto"`` (default): the fewest of
        :data:`~torchrl_pc.plants.integration.AUTO_SUBSTEPS` that pass that check, so a
        step costs no more ``f`` calls than the stated accuracy needs.
    input_delay : int or list of int, optional
        Dead time in samples, one for every input or one per input (default none): input
        ``j`` enters the balances ``d_j`` samples after it is given.
    compile : bool
        Integrate :meth:`step` through ``torch.compile`` (default False): one fused kernel
        per sample instead of ``4 x substeps`` calls of ``f``, the same states to rounding
        (the RK4 step about 3x as fast at 4,096 copies, 6x at 64; the env's whole step:
        ``benchmarks/compare_pcgym.py``). The first step compiles (seconds; a C++ compiler
        is needed), a new batch size may compile again.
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

    # Over 60 lines: it checks the user's model (f, h, rest point, step size) in turn.
    def __init__(
        self,
        f,
        h,
        *,
        x_op,
        u_op,
        dt: float,
        substeps: int | str = "auto",
        compile: bool = False,
        input_delay=None,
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
            "compile": compile, "input_delay": input_delay, "u_bounds": u_bounds,
            "y_bounds": y_bounds,
            "x_scale": x_scale, "name": name, "time_unit": time_unit, "u_labels": u_labels,
            "y_labels": y_labels,
        }  # fmt: skip
        #: Where the plant came from, for a run directory to rebuild it (``{"factory",
        #: "kwargs"}``, set by :func:`~torchrl_pc.plants.registry.build_plant`), or None.
        self.source = None
        if not callable(f):
            raise TypeError(f"f must be callable (x, u) -> dx/dt, got {type(f).__name__}")
        if not callable(h):
            idx = [h] if isinstance(h, int) else list(h)
            if not idx or any(isinstance(i, bool) or not isinstance(i, int) for i in idx):
                raise ValidationError(
                    f"h={h!r}: give a callable x -> y or the indices of the measured states"
                )
            h = _Measured(idx)
        self.f, self.h = f, h
        x0, u0 = _vector(x_op, "x_op"), _vector(u_op, "u_op")
        self.n_x, self.n_u = x0.numel(), u0.numel()
        if isinstance(h, _Measured) and (bad := [i for i in h.idx if not 0 <= i < self.n_x]):
            raise ValidationError(f"h: state indices {bad} outside 0..{self.n_x - 1}")
        check_range("dt", dt, low=0.0, low_open=True)  # the sample time
        if substeps != "auto":
            check_int("substeps", substeps, low=1)
        if not isinstance(compile, bool):
            raise ValidationError(f"compile={compile!r}: must be true or false")
        self.compile, self._compiled = compile, None
        self.dt, self.substeps = float(dt), substeps
        self.name, self.time_unit = name, time_unit
        dx, y0 = _checked_model(f, h, x0.unsqueeze(0), u0.unsqueeze(0), name)
        y0 = y0[0]
        self.n_y = y0.numel()
        self.x_scale = _state_scale(x0, x_scale)
        residual = (dx[0] * self.dt / self.x_scale).abs()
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
        #: Input dead time in samples, per input: input ``j`` enters the balances ``d_j``
        #: samples after it is given (held by who steps the plant: the env, simulate).
        self.input_delay = _delays(input_delay, self.n_u)
        self.n_integrators = 0
        if substeps == "auto":
            self.substeps = fewest_substeps(self)
        else:
            self.check_substeps()
        self._linear = None
        #: The rest-point solver (its table of rest points is built at the first rest()).
        self.rest_points = RestPoints(self)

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
        x, miss = newton(
            lambda z: f(z, u.unsqueeze(0)),
            lambda z: jacobians(f, None, z, u.unsqueeze(0))[0],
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
        ``f``, ``u_bounds``, ``y_bounds``, ``name``, ``u_labels``, ``y_labels``,
        ``substeps``, ``compile``, ``time_unit``, ``x_scale``, ``input_delay``;
        :attr:`source` is kept. The operating point stays: a new ``f`` must rest there."""
        allowed = {"f", "u_bounds", "y_bounds", "name", "u_labels", "y_labels", "substeps",
                   "compile", "time_unit", "x_scale", "input_delay"}  # fmt: skip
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

    # ------------------------------------------------------------------ integration
    def _advance(self, x: torch.Tensor, u: torch.Tensor, substeps: int) -> torch.Tensor:
        return rk4(self.f, x, u, self.dt, substeps)

    def step(self, x: torch.Tensor, u: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor]:
        """One sample for a batch: ``(x[t+1], y[t])``, ``y[t] = h(x[t])``, ``u[t]`` held
        over the sample (as :meth:`LTIPlant.step <torchrl_pc.plants.lti.LTIPlant.step>`).

        Parameters
        ----------
        x : tensor ``[N, n_x]``
        u : tensor ``[N, n_u]``
        """
        if not self.compile:
            return self._advance(x, u, self.substeps), self.h(x)
        if self._compiled is None:
            self._compiled = compiled_rk4(self)
        return self._compiled(self.f, x, u, self.dt, self.substeps), self.h(x)

    def __getstate__(self) -> dict:
        state = dict(self.__dict__)
        state["_compiled"] = None  # a compiled function does not copy; rebuilt when used
        return state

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

        With :attr:`input_delay`, input ``j`` enters ``d_j`` samples late, the operating
        point's input before it.
        """
        u = _delayed(torch.as_tensor(u, dtype=_F64), self.input_delay, self.operating_point.u)
        return rollout(self.step, u, self.operating_point.x if x0 is None else x0)

    def check_substeps(self, *, samples: int = 20, tol: float = 1e-6) -> float:
        """Step halving (:func:`~torchrl_pc.plants.integration.halving_error`): the largest
        state difference, relative to ``x_scale``, between ``substeps`` and twice as many
        over ``samples`` samples under each corner of the input box; a ``ValueError``
        naming ``plant.substeps`` where it exceeds ``tol``."""
        return halving_error(self, samples=samples, tol=tol)

    # ------------------------------------------------------------------ rest points
    def steady_state(self, u, x_guess=None) -> tuple[torch.Tensor, torch.Tensor]:
        """The rest state ``x_ss [..., n_x]`` and output ``y_ss [..., n_y]`` under constant
        inputs ``u [..., n_u]``: ``f(x, u) = 0``, solved by Newton from ``x_guess [..., n_x]``
        (default: from the operating point's state, by continuation); a ``ValueError``
        naming the inputs where Newton finds no rest point."""
        return self.rest_points.steady_state(u, x_guess)

    def steady_output(self, u) -> torch.Tensor:
        """The rest output under constant inputs ``u [..., n_u]`` (see :meth:`steady_state`)."""
        return self.steady_state(u)[1]

    def rest(self, y) -> tuple[torch.Tensor, torch.Tensor]:
        """The rest point whose output is ``y``: state ``x`` and constant input ``u`` with
        ``f(x, u) = 0`` and ``h(x) = y``, by damped Newton (least squares where
        ``n_u != n_y``) on the branch of the operating point, from the nearest point of a
        table over the output box (:class:`~torchrl_pc.plants.rest_points.RestPoints`).
        Where no rest point has output ``y`` the result is the nearest found; check it with
        :meth:`rest_miss`.

        Parameters
        ----------
        y : tensor ``[..., n_y]``

        Returns
        -------
        x : tensor ``[..., n_x]``
        u : tensor ``[..., n_u]``
        """
        return self.rest_points.rest(y)

    def rest_miss(self, x: torch.Tensor, u: torch.Tensor, y: torch.Tensor) -> torch.Tensor:
        """``[K]``: how far ``(x, u)`` is from a rest point of output ``y`` (the largest of
        ``|h(x) - y|`` and ``|f(x, u)| dt / x_scale``, relative)."""
        return self.rest_points.miss(x, u, y)

    def input_for_output(self, y) -> torch.Tensor:
        """Constant input whose rest output is ``y``: :meth:`rest`'s ``u``."""
        return self.rest(y)[1]

    def rest_state(self, y) -> torch.Tensor:
        """State at rest whose output is ``y``: :meth:`rest`'s ``x``."""
        return self.rest(y)[0]

    def output_range(self, points: int = 41) -> tuple[float, float]:
        """A one-output plant's rest outputs over its input box: ``(lowest, highest)``,
        following the rest points by continuation from the operating input to each end."""
        return self.rest_points.output_range(points)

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
        exact = jacobians(self.f, self.h, x0.unsqueeze(0), u0.unsqueeze(0))
        fx, fu, hx = (j[0].numpy() for j in exact)
        A, B = zoh(fx, fu, self.dt)
        y0 = self.h(x0.unsqueeze(0))[0]
        shift = lambda box, c: ((box.low - c).tolist(), (box.high - c).tolist())  # noqa: E731
        lin = LTIPlant(
            A,
            B,
            hx,
            np.zeros((self.n_y, self.n_u)),
            dt=self.dt,
            u_bounds=shift(self.u_bounds, u0),
            y_bounds=shift(self.y_bounds, y0),
            name=f"{self.name} (linearised)",
            time_unit=self.time_unit,
            u_labels=self.u_labels,
            y_labels=self.y_labels,
        )
        if any(self.input_delay):  # the dead time as the LTI model's register
            lin = lin.with_input_delay(self.input_delay)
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

    integrating = False  # as LTIPlant.integrating: the balances integrate nothing by design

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
            f"dt={self.dt}, substeps={self.substeps}, input_delay={self.input_delay}, "
            f"x_op={op.x.tolist()}, "
            f"u_op={op.u.tolist()}, u_bounds={self.u_bounds}, y_bounds={self.y_bounds})"
        )


class _Measured:
    """``h`` given as the indices of the measured states: ``x -> x[..., idx]``."""

    def __init__(self, idx: list[int]):
        self.idx = idx

    def __call__(self, x: torch.Tensor) -> torch.Tensor:
        return x[..., self.idx]


def _delays(delay, n_u: int) -> list[int]:
    """``input_delay`` as one integer >= 0 per input (None: no dead time)."""
    d = [0] * n_u if delay is None else [delay] * n_u if isinstance(delay, int) else list(delay)
    if len(d) != n_u or any(isinstance(k, bool) or not isinstance(k, int) or k < 0 for k in d):
        raise ValidationError(
            f"input_delay={delay!r}: give one integer >= 0 (samples) or one per input ({n_u})"
        )
    return d


def _delayed(u: torch.Tensor, delay: list[int], u_before: torch.Tensor) -> torch.Tensor:
    """Inputs ``u [..., T, n_u]`` as they enter the balances: input ``j`` ``delay[j]``
    samples late, ``u_before`` until then."""
    if not any(delay):
        return u
    cols = []
    for j, d in enumerate(delay):
        col = u[..., j]
        pad = u_before[j].expand(*col.shape[:-1], min(d, col.shape[-1]))
        cols.append(torch.cat([pad, col[..., : col.shape[-1] - d]], -1) if d else col)
    return torch.stack(cols, -1)


def _checked_model(f, h, x, u, name: str):
    """``(f(x, u), h(x))`` at the operating point, checked: shapes ``[N, n_x]`` and
    ``[N, n_y]``, float tensors, finite; else a ``ValueError`` naming the plant."""
    where = "at the operating point"
    dx = f(x, u)
    if not isinstance(dx, torch.Tensor) or tuple(dx.shape) != tuple(x.shape):
        shape = tuple(dx.shape) if isinstance(dx, torch.Tensor) else type(dx).__name__
        raise ValidationError(
            f"plant {name!r}: f(x, u) must return dx/dt of shape [N, n_x] = "
            f"{list(x.shape)} (a float64 tensor), got {shape} {where}"
        )
    if not torch.isfinite(dx).all():
        raise ValidationError(
            f"plant {name!r}: f(x, u) has non-finite derivatives {where}: "
            f"x={x[~torch.isfinite(dx).all(-1)][:3].tolist()}"
        )
    y = h(x)
    if not isinstance(y, torch.Tensor) or y.ndim != 2 or y.shape[0] != x.shape[0]:
        shape = tuple(y.shape) if isinstance(y, torch.Tensor) else type(y).__name__
        raise ValidationError(
            f"plant {name!r}: h(x) must return y of shape [N, n_y] for x of shape "
            f"{list(x.shape)}, got {shape} {where}"
        )
    if not torch.isfinite(y).all():
        raise ValidationError(f"plant {name!r}: h(x) is not finite {where}")
    return dx, y
