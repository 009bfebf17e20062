"""Discrete-time linear time-invariant plants, stepped in batch as tensors.

An :class:`LTIPlant` holds the matrices of

.. math::

    x_{t+1} = A x_t + B u_t, \\qquad y_t = C x_t + D u_t

with a sample time ``dt`` and, optionally, the box bounds of its inputs and
outputs. It is built directly from matrices or from any python-control system
with :meth:`LTIPlant.from_control` (continuous systems are discretised by
zero-order hold).
"""

from __future__ import annotations

import math

import control
import numpy as np
import torch
from torchrl_pc.plants.realization import (
    delay_register,
    discrete_realization,
    integrating_slope,
    observability_index,
    target_rest,
)
from torchrl_pc.validation import ValidationError

__all__ = ["LTIPlant", "Box"]

#: The constructor's arguments (what :meth:`LTIPlant.replace` may change).
_ARGUMENTS = (
    "A", "B", "C", "D", "dt", "u_bounds", "y_bounds", "name", "time_unit", "u_labels", "y_labels"
)  # fmt: skip


class Box:
    """Closed box ``[low, high]`` per channel, used for input and output bounds.

    Parameters
    ----------
    low, high : float or sequence of float
        Lower and upper bound per channel; scalars are broadcast to ``n``.
    n : int
        Number of channels.
    name : str
        Used in error messages (``"u"`` or ``"y"``).

    Raises
    ------
    ValueError
        If a bound is not finite, has the wrong length, or ``low >= high``.
    """

    def __init__(self, low, high, n: int, *, name: str = "bounds"):
        lo = (
            np.broadcast_to(np.asarray(low, dtype=np.float64), (n,)).copy()
            if np.ndim(low) == 0
            else np.asarray(low, dtype=np.float64).reshape(-1)
        )
        hi = (
            np.broadcast_to(np.asarray(high, dtype=np.float64), (n,)).copy()
            if np.ndim(high) == 0
            else np.asarray(high, dtype=np.float64).reshape(-1)
        )
        if lo.shape != (n,) or hi.shape != (n,):
            raise ValidationError(
                f"{name} bounds must have {n} entries (one per channel), got low={lo.tolist()} "
                f"and high={hi.tolist()}"
            )
        if not (np.isfinite(lo).all() and np.isfinite(hi).all()):
            raise ValidationError(
                f"{name} bounds must be finite, got low={lo.tolist()} high={hi.tolist()}"
            )
        if not (lo < hi).all():
            raise ValidationError(
                f"{name} bounds need low < high in every channel, got low={lo.tolist()} "
                f"high={hi.tolist()}"
            )
        self.low = torch.as_tensor(lo)
        self.high = torch.as_tensor(hi)
        self.name = name

    @property
    def n(self) -> int:
        return self.low.numel()

    @property
    def range(self) -> torch.Tensor:
        return self.high - self.low

    @property
    def center(self) -> torch.Tensor:
        return 0.5 * (self.high + self.low)

    def contains(self, value: torch.Tensor, *, atol: float = 1e-9) -> torch.Tensor:
        """Boolean mask over the leading dimensions: every channel inside the box."""
        v = torch.as_tensor(value, dtype=torch.float64)
        return ((v >= self.low - atol) & (v <= self.high + atol)).all(-1)

    def __repr__(self) -> str:
        return f"Box({self.name}: low={self.low.tolist()}, high={self.high.tolist()})"


#: A pole this close to z = 1 counts as an integrator.
_AT_ONE = 1e-9


def _as_matrix(m, name: str) -> np.ndarray:
    a = np.atleast_2d(np.asarray(m, dtype=np.float64))
    if a.ndim != 2:
        raise ValidationError(f"{name} must be a 2-D matrix, got an array of shape {a.shape}")
    if not np.isfinite(a).all():
        raise ValidationError(f"{name} has non-finite entries: {a.tolist()}")
    return a


def _labels(key: str, labels, n: int, symbol: str) -> list[str]:
    """``n`` axis labels: the given ones (strings, one per channel) or ``u1 [-]``, ..."""
    if labels is None:
        return [f"{symbol}{i + 1} [-]" for i in range(n)]
    labels = [labels] if isinstance(labels, str) else list(labels)
    if len(labels) != n or not all(isinstance(x, str) and x for x in labels):
        raise ValidationError(f"{key}={labels!r}: give {n} non-empty strings, one per channel")
    return labels


def _channels(args: dict, key: str) -> int:
    """Inputs (``u_labels``) or outputs (``y_labels``) of the matrices in ``args``."""
    if key == "u_labels":
        return int(np.atleast_2d(np.asarray(args["B"])).shape[1])
    return int(np.atleast_2d(np.asarray(args["C"])).shape[0])


class LTIPlant:
    """A discrete-time state-space plant ``x+ = A x + B u, y = C x + D u``.

    Parameters
    ----------
    A, B, C, D : array_like
        State-space matrices of shapes ``[n_x, n_x]``, ``[n_x, n_u]``,
        ``[n_y, n_x]`` and ``[n_y, n_u]``.
    dt : float
        Sample time in seconds (or the plant's time unit), ``> 0``.
    u_bounds, y_bounds : tuple of (low, high), optional
        Default input and output boxes; environments built on the plant use them
        unless told otherwise.
    name : str, optional
        A label for logs and reports.
    time_unit : str, optional
        Unit of ``dt`` for figures and reports (default ``"s"``).
    u_labels, y_labels : list of str, optional
        One axis label per input and per output, with its unit, for figures and reports
        (``["level [m]"]``); default ``u1 [-]``, ``y1 [-]``, ...

    Raises
    ------
    ValueError
        On non-finite entries, mismatched dimensions, ``dt <= 0``, bad bounds or labels.

    Examples
    --------
    >>> import torch
    >>> p = LTIPlant([[0.6]], [[0.05]], [[1.0]], [[0.0]], dt=1.0)
    >>> x = torch.zeros(3, 1, dtype=torch.float64)
    >>> x, y = p.step(x, torch.full((3, 1), 10.0, dtype=torch.float64))
    >>> y.flatten().tolist(), x.flatten().tolist()  # y[0] = C x[0], then x[1] = 0.5
    ([0.0, 0.0, 0.0], [0.5, 0.5, 0.5])
    """

    def __init__(
        self,
        A,
        B,
        C,
        D=None,
        *,
        dt: float,
        u_bounds=None,
        y_bounds=None,
        name: str = "plant",
        time_unit: str = "s",
        u_labels=None,
        y_labels=None,
    ):
        A, B, C, D = _matrices(A, B, C, D)
        n_x, n_u, n_y = A.shape[0], B.shape[1], C.shape[0]
        dt = float(dt)
        if not math.isfinite(dt) or dt <= 0:
            raise ValidationError(f"dt must be a finite positive sample time, got {dt}")
        self.A = torch.as_tensor(A)
        self.B = torch.as_tensor(B)
        self.C = torch.as_tensor(C)
        self.D = torch.as_tensor(D)
        self.dt = dt
        self.name = name
        self.time_unit = time_unit
        self.u_bounds = None if u_bounds is None else Box(*u_bounds, n_u, name="u")
        self.y_bounds = None if y_bounds is None else Box(*y_bounds, n_y, name="y")
        #: Axis label (quantity and unit) of each input and output.
        self.u_labels = _labels("u_labels", u_labels, n_u, "u")
        self.y_labels = _labels("y_labels", y_labels, n_y, "y")
        eig = np.linalg.eigvals(A) if n_x else np.zeros(0)
        rho = float(max(abs(eig))) if n_x else 0.0
        #: Number of poles at z = 1 (integrators), counted with multiplicity; see
        #: :attr:`integrating` and :attr:`unstable`.
        self.n_integrators = int((abs(eig - 1.0) <= _AT_ONE).sum())
        self._unstable_poles = torch.as_tensor(
            eig[abs(eig) > 1.0 + _AT_ONE], dtype=torch.complex128
        )
        self._spectral_radius = rho
        #: Input dead time in samples, per input (set by :meth:`with_input_delay`).
        self.input_delay = [0] * n_u

    # ------------------------------------------------------------------ construction
    def replace(self, **changes) -> "LTIPlant":
        """A copy with some constructor arguments changed (validated like a new plant).

        ``changes`` takes the constructor's names: ``A``, ``B``, ``C``, ``D``, ``dt``,
        ``u_bounds``, ``y_bounds`` (as ``(low, high)``), ``name``, ``time_unit``,
        ``u_labels``, ``y_labels``.
        :attr:`input_delay` is kept (scaling ``B`` and ``D`` of a delayed plant scales
        its gain and keeps its dead time).

        Examples
        --------
        >>> p = LTIPlant([[0.6]], [[0.05]], [[1.0]], dt=1.0, u_bounds=(0, 100), y_bounds=(0, 10))
        >>> q = p.replace(B=p.B * 2, name="doubled")
        >>> float(q.dc_gain[0, 0]), q.u_bounds.high.tolist()
        (0.25, [100.0])
        """
        args = {k: getattr(self, k) for k in _ARGUMENTS}
        for k in ("u_bounds", "y_bounds"):
            args[k] = None if args[k] is None else (args[k].low.tolist(), args[k].high.tolist())
        unknown = set(changes) - set(args)
        if unknown:
            raise ValidationError(
                f"LTIPlant.replace: unknown {sorted(unknown)}; allowed: {sorted(args)}"
            )
        args.update(changes)
        for key, n in (("u_labels", self.n_u), ("y_labels", self.n_y)):  # new channels: defaults
            if key not in changes and _channels(args, key) != n:
                args[key] = None
        out = LTIPlant(args.pop("A"), args.pop("B"), args.pop("C"), args.pop("D"), **args)
        if out.n_u == self.n_u:
            out.input_delay = list(self.input_delay)
        return out

    def with_input_delay(self, delay) -> "LTIPlant":
        """The plant with its inputs delayed by ``delay`` samples (dead time), exactly.

        Input ``j`` reaches the plant ``d_j`` samples after it is applied: the delayed
        plant carries the last ``d_j`` inputs as extra states (a shift register), so
        simulation, steady states and an MPC built on it are exact. ``delay`` is one
        integer for every input or one per input; :attr:`input_delay` records it (a
        delay added to a delayed plant adds up).

        Examples
        --------
        >>> import torch
        >>> p = LTIPlant([[0.5]], [[1.0]], [[1.0]], dt=1.0).with_input_delay(2)
        >>> p.n_x, p.input_delay
        (3, [2])
        >>> x = torch.zeros(1, 3, dtype=torch.float64)
        >>> ys = []
        >>> for u in (1.0, 0.0, 0.0, 0.0):
        ...     x, y = p.step(x, torch.tensor([[u]], dtype=torch.float64))
        ...     ys.append(float(y))
        >>> ys  # y[t] = C x[t]: the impulse at t = 0 shows at t = 3 (t = 1 without the delay)
        [0.0, 0.0, 0.0, 1.0]
        """
        d = [delay] * self.n_u if isinstance(delay, int) else list(delay)
        if len(d) != self.n_u or any(
            isinstance(k, bool) or not isinstance(k, int) or k < 0 for k in d
        ):
            raise ValidationError(
                f"delay={delay!r}: give one integer >= 0 (samples) or one per input ({self.n_u})"
            )
        A, B, C, D = delay_register(
            self.A.numpy(), self.B.numpy(), self.C.numpy(), self.D.numpy(), d
        )
        out = self.replace(A=A, B=B, C=C, D=D)
        out.input_delay = [a + b for a, b in zip(self.input_delay, d, strict=True)]
        return out

    @property
    def observability_index(self) -> int:
        """Smallest ``k`` with ``[C; CA; ...; CA^(k-1)]`` of full rank, for the plant's own
        dynamics (the delay register of :meth:`with_input_delay` excluded): ``k`` outputs
        and ``k - 1`` inputs (plus the dead time's) determine its state."""
        nb = self.n_x - sum(self.input_delay)
        return observability_index(self.A[:nb, :nb], self.C[:, :nb])

    @classmethod
    def from_control(
        cls,
        sys,
        dt: float | None = None,
        *,
        u_bounds=None,
        y_bounds=None,
        name: str | None = None,
        time_unit: str = "s",
        u_labels=None,
        y_labels=None,
    ) -> "LTIPlant":
        """Build a plant from a python-control ``TransferFunction`` or ``StateSpace``.

        Parameters
        ----------
        sys : control.TransferFunction or control.StateSpace
            SISO or MIMO. Continuous systems are discretised by zero-order hold
            with sample time ``dt``; discrete systems keep their own sample time.
        dt : float, optional
            Sample time. Required for continuous systems; for a discrete system it
            may only repeat the system's own ``dt``.
        u_bounds, y_bounds, name, time_unit, u_labels, y_labels
            As in :class:`LTIPlant`.

        Raises
        ------
        ValueError
            For an improper transfer function, non-finite coefficients, a
            continuous system without ``dt``, ``dt <= 0``, or a ``dt`` that
            contradicts a discrete system.

        Examples
        --------
        >>> import control
        >>> p = LTIPlant.from_control(control.tf([1.0], [10.0, 1.0]), dt=1.0)
        >>> round(float(p.dc_gain[0, 0]), 6)
        1.0
        """
        A, B, C, D, dt = discrete_realization(sys, dt)
        return cls(
            A,
            B,
            C,
            D,
            dt=dt,
            u_bounds=u_bounds,
            y_bounds=y_bounds,
            name=name or "plant",
            time_unit=time_unit,
            u_labels=u_labels,
            y_labels=y_labels,
        )

    # ------------------------------------------------------------------ sizes
    @property
    def n_x(self) -> int:
        return self.A.shape[0]

    @property
    def n_u(self) -> int:
        return self.B.shape[1]

    @property
    def n_y(self) -> int:
        return self.C.shape[0]

    @property
    def spectral_radius(self) -> float:
        return self._spectral_radius

    @property
    def integrating(self) -> bool:
        """Whether the plant has a pole at ``z = 1`` (an integrator, as a level loop)."""
        return self.n_integrators > 0

    @property
    def unstable(self) -> bool:
        """Whether the plant has a pole outside the unit circle (open-loop unstable)."""
        return len(self._unstable_poles) > 0

    @property
    def unstable_poles(self) -> torch.Tensor:
        """The poles outside the unit circle (complex; empty on a stable or integrating plant),
        the ones :attr:`unstable` counts."""
        return self._unstable_poles.clone()

    # ------------------------------------------------------------------ steady state
    def _rest_solve(self) -> torch.Tensor:
        eye = torch.eye(self.n_x, dtype=self.A.dtype)
        if self.integrating:
            raise ValidationError(
                f"plant {self.name!r} has a pole at z = 1 (integrator): it has no steady-state "
                "gain; its rest points hold the balancing input (LTIPlant.rest, "
                ".integrating_gain for the slope)"
            )
        return eye - self.A

    @property
    def dc_gain(self) -> torch.Tensor:
        """Steady-state gain ``G(1) = C (I - A)^-1 B + D``, shape ``[n_y, n_u]``; a
        ``ValueError`` for an integrating plant (see :attr:`integrating_gain`)."""
        m = self._rest_solve()
        return self.C @ torch.linalg.solve(m, self.B) + self.D

    @property
    def integrating_gain(self) -> torch.Tensor:
        """An integrating plant's slope gain ``k' = lim_{z->1} (z - 1) G(z) / dt``, shape
        ``[n_y, n_u]``: the output's rate of change per unit input, per time unit, once a
        step's transients have passed (``C P B / dt``, ``P`` the spectral projector on
        the poles at ``z = 1``). A ``ValueError`` for a plant without an integrator, or
        with a double one (a pole at 1 of two Jordan blocks' length, ``1/s^2``).

        Examples
        --------
        >>> import control
        >>> p = LTIPlant.from_control(control.tf([0.1], [1.0, 0.0]), dt=2.0).with_input_delay(3)
        >>> round(float(p.integrating_gain[0, 0]), 6)
        0.1
        """
        if not self.integrating:
            raise ValidationError(
                f"plant {self.name!r} has no pole at z = 1: its gain is dc_gain, a steady state"
            )
        return integrating_slope(self) / self.dt

    @property
    def loop_gain(self) -> torch.Tensor:
        """The gain a loop is tuned and checked on, ``[n_y, n_u]``: :attr:`dc_gain`, or
        :attr:`integrating_gain` (per time unit) for an integrating plant."""
        return self.integrating_gain if self.integrating else self.dc_gain

    def steady_state(self, u) -> tuple[torch.Tensor, torch.Tensor]:
        """State and output at rest under a constant input (a plant without an
        integrator; see :meth:`rest` for the rest point of a wanted output).

        Parameters
        ----------
        u : tensor ``[..., n_u]``

        Returns
        -------
        x_ss : tensor ``[..., n_x]``
        y_ss : tensor ``[..., n_y]``
        """
        u = _ends_in(u, self.n_u, "u", self.A.dtype)
        m = self._rest_solve()
        x = torch.linalg.solve(m, self.B @ u.unsqueeze(-1)).squeeze(-1)
        y = x @ self.C.T + u @ self.D.T
        return x, y

    def rest(self, y) -> tuple[torch.Tensor, torch.Tensor]:
        """The rest point whose output is ``y``: state ``x`` and constant input ``u`` with
        ``x = A x + B u`` and ``y = C x + D u``.

        Without an integrator ``u = G(1)^+ y`` and ``x = (I - A)^-1 B u``. With one the
        input is the balancing input (zero for a pure integrator: a level holds still
        when inflow meets outflow) and the state solves the target equations
        ``[I - A, -B; C, D] [x; u] = [0; y]`` (least squares, minimum norm). Where no
        rest point has output ``y`` the result is the nearest in least squares; check
        ``C x + D u`` against ``y``.

        Parameters
        ----------
        y : tensor ``[..., n_y]``

        Returns
        -------
        x : tensor ``[..., n_x]``
        u : tensor ``[..., n_u]``

        Examples
        --------
        >>> p = LTIPlant([[1.0]], [[0.1]], [[1.0]], dt=1.0).with_input_delay(2)  # a level
        >>> x, u = p.rest(torch.tensor([4.0], dtype=torch.float64))
        >>> x.tolist(), u.tolist()  # the level at 4, no flow in the dead-time register
        ([4.0, 0.0, 0.0], [0.0])
        """
        y = _ends_in(y, self.n_y, "y", self.A.dtype)
        if not self.integrating:
            u = (torch.linalg.pinv(self.dc_gain) @ y.unsqueeze(-1)).squeeze(-1)
            return self.steady_state(u)[0], u
        return target_rest(self.A, self.B, self.C, self.D, y)

    def input_for_output(self, y) -> torch.Tensor:
        """Constant input whose rest output is ``y`` (least squares if not square; the
        balancing input for an integrating plant): :meth:`rest`'s ``u``."""
        return self.rest(y)[1]

    def rest_state(self, y) -> torch.Tensor:
        """State at rest whose output is ``y``: :meth:`rest`'s ``x``."""
        return self.rest(y)[0]

    def gain_text(self) -> str:
        """The plant's gain for a message: ``dc gain [[...]]`` or, for an integrating
        plant, ``integrating gain [[...]] per <time unit>``."""
        if self.integrating:
            return f"integrating gain {self.loop_gain.tolist()} per {self.time_unit}"
        return f"dc gain {self.loop_gain.tolist()}"

    # ------------------------------------------------------------------ simulation
    def step(self, x: torch.Tensor, u: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor]:
        """One step for a batch: returns ``(x[t+1], y[t])`` with ``y[t] = C x[t] + D u[t]``.

        Parameters
        ----------
        x : tensor ``[N, n_x]``
        u : tensor ``[N, n_u]``
        """
        y = x @ self.C.T + u @ self.D.T
        return x @ self.A.T + u @ self.B.T, y

    def simulate(
        self, u: torch.Tensor, x0: torch.Tensor | None = None
    ) -> tuple[torch.Tensor, torch.Tensor]:
        """Simulate an input sequence, as ``control.forced_response`` does.

        Parameters
        ----------
        u : tensor ``[T, n_u]`` or ``[N, T, n_u]``
        x0 : tensor ``[n_x]`` or ``[N, n_x]``, optional (default zero)

        Returns
        -------
        x : tensor ``[..., T, n_x]`` (state at each sample)
        y : tensor ``[..., T, n_y]``
        """
        start = torch.zeros(self.n_x, dtype=self.A.dtype) if x0 is None else x0
        return rollout(self.step, u, start)

    def to_control(self) -> control.StateSpace:
        """The plant as a discrete python-control ``StateSpace``."""
        return control.ss(self.A.numpy(), self.B.numpy(), self.C.numpy(), self.D.numpy(), self.dt)

    def __repr__(self) -> str:
        return (
            f"LTIPlant({self.name!r}, n_x={self.n_x}, n_u={self.n_u}, n_y={self.n_y}, "
            f"dt={self.dt}, u_bounds={self.u_bounds}, y_bounds={self.y_bounds})"
        )


def _matrices(A, B, C, D):
    """``A, B, C, D`` as finite float64 numpy matrices of matching shapes (``D`` zero if
    None), else a ``ValueError`` naming the matrix."""
    A, B, C = _as_matrix(A, "A"), _as_matrix(B, "B"), _as_matrix(C, "C")
    n_x = A.shape[0]
    if A.shape != (n_x, n_x):
        raise ValidationError(f"A must be square, got shape {A.shape}")
    if B.shape[0] != n_x:
        raise ValidationError(f"B must have {n_x} rows (n_x, from A), got shape {B.shape}")
    if C.shape[1] != n_x:
        raise ValidationError(f"C must have {n_x} columns (n_x, from A), got shape {C.shape}")
    n_u, n_y = B.shape[1], C.shape[0]
    D = np.zeros((n_y, n_u)) if D is None else _as_matrix(D, "D")
    if D.shape != (n_y, n_u):
        raise ValidationError(f"D must have shape (n_y, n_u) = {(n_y, n_u)}, got {D.shape}")
    return A, B, C, D


def _ends_in(value, n: int, name: str, dtype) -> torch.Tensor:
    """``value`` as a tensor whose last dimension is ``n``, else a ``ValueError``."""
    v = torch.as_tensor(value, dtype=dtype)
    if v.shape[-1] != n:
        raise ValidationError(
            f"{name} must end in n_{name} = {n} entries, got shape {tuple(v.shape)}"
        )
    return v


def rollout(step, u, x0) -> tuple[torch.Tensor, torch.Tensor]:
    """Run ``step(x, u_t) -> (x_next, y_t)`` over an input sequence ``u`` (``[T, n_u]`` or
    ``[N, T, n_u]``) from ``x0`` (``[n_x]`` or ``[N, n_x]``); returns the states at each
    sample (before its input) and the outputs, ``[..., T, n_x]`` and ``[..., T, n_y]``:
    what every plant's ``simulate`` does."""
    u = torch.as_tensor(u, dtype=torch.float64)
    squeeze = u.ndim == 2
    if squeeze:
        u = u.unsqueeze(0)
    n, t_len, _ = u.shape
    x0 = torch.as_tensor(x0, dtype=torch.float64)
    x = x0.expand(n, x0.shape[-1]).clone()
    xs, ys = [], []
    for t in range(t_len):
        xs.append(x)
        x, y = step(x, u[:, t])
        ys.append(y)
    xs, ys = torch.stack(xs, 1), torch.stack(ys, 1)
    return (xs[0], ys[0]) if squeeze else (xs, ys)
