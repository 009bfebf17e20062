"""Nonlinear MPC with the true model: the oracle a learned controller of a nonlinear plant
is measured against.

Single shooting over ``horizon`` samples of the plant's own integrator (the model is the
plant: nothing is linearised), the inputs bounded by the box, solved by L-BFGS-B (scipy)
with gradients from torch's autograd through the RK4 steps. The copies of a batch are
solved together: their costs are independent terms of one sum, so the joint problem's
optimum is each copy's own. The state is the model's prediction from the rest point the
episode starts at, corrected by an output disturbance ``d = y - h(x_hat)`` (offset-free
under loads, zero on the nominal plant): with the true model and no noise the prediction is
the plant's state. On a plant with dead time (``input_delay``) the inputs already given
and not yet entered are known: the prediction enters them first, then the plan.
"""

from __future__ import annotations

import numpy as np
import scipy.optimize
import torch

from torchrl_pc.plants.nonlinear import NonlinearPlant
from torchrl_pc.validation import ValidationError, check_int

__all__ = ["NMPCController"]


class NMPCController:
    """Nonlinear MPC on the plant's own model (see the module docstring).

    Parameters
    ----------
    plant : NonlinearPlant
        The model, which is the plant: the oracle knows it exactly.

    Keyword Arguments
    -----------------
    horizon : int
        Prediction and control horizon in samples (default 10).
    output_weight, move_penalty : float
        Weights of the squared output error and input move, each relative to its box's
        range squared (as the linear MPC's ``scaled=True``); defaults 1 and 1e-3.
    max_iter : int
        L-BFGS-B iterations per sample (default 60).

    Examples
    --------
    >>> import torch
    >>> from torchrl_pc.plants import cstr
    >>> plant = cstr()
    >>> nmpc = NMPCController(plant, horizon=5)
    >>> op = plant.operating_point
    >>> obs = torch.cat([op.y, op.y]).unsqueeze(0)  # at rest, setpoint there: hold still
    >>> abs(float(nmpc(obs)) - float(op.u)) < 1e-3
    True
    """

    def __init__(
        self,
        plant: NonlinearPlant,
        *,
        horizon: int = 10,
        output_weight: float = 1.0,
        move_penalty: float = 1e-3,
        max_iter: int = 60,
    ):
        if not isinstance(plant, NonlinearPlant):
            raise ValidationError(
                f"NMPCController needs a NonlinearPlant, got {type(plant).__name__} (the "
                "linear MPC, MPCController, is exact on an LTI plant)"
            )
        check_int("horizon", horizon, low=1)
        check_int("max_iter", max_iter, low=1)
        if not (output_weight > 0 and move_penalty >= 0):
            raise ValidationError("need output_weight > 0 and move_penalty >= 0")
        self.plant, self.N, self.max_iter = plant, int(horizon), int(max_iter)
        self.q = output_weight / plant.y_bounds.range**2  # [n_y]
        self.r = move_penalty / plant.u_bounds.range**2  # [n_u]
        self.reset()

    def reset(self, n_envs: int | None = None, *, x0=None, u0=None) -> None:
        """A new episode: by default at rest at the first measured output; ``x0`` ``[n_x]``
        or ``[N, n_x]`` starts the prediction at a given state instead (a task off rest),
        ``u0`` the input held before it (default the operating point's)."""
        self._x = self._u_prev = self._plan = self._pipe = self._u_in = None
        if x0 is not None:  # the first call expands both to its batch
            p = self.plant
            self._x = torch.as_tensor(x0, dtype=torch.float64).reshape(-1, p.n_x).clone()
            u0 = p.operating_point.u if u0 is None else u0
            self._u_prev = self._in_box(torch.as_tensor(u0, dtype=torch.float64).reshape(-1, p.n_u))
        self._predict = False  # the first call uses the start as it is

    def _in_box(self, u: torch.Tensor) -> torch.Tensor:
        return torch.minimum(torch.maximum(u, self.plant.u_bounds.low), self.plant.u_bounds.high)

    def _entering(self, u: torch.Tensor) -> torch.Tensor:
        """The inputs ``[n, N, n_u]`` entering the balances over the horizon under the plan
        ``u``: input ``j``'s ``d_j`` already given (the pipe), then the plan's."""
        if not any(self.plant.input_delay):
            return u
        cols = [torch.cat([pipe, u[:, :, j]], 1)[:, : self.N] for j, pipe in enumerate(self._pipe)]
        return torch.stack(cols, -1)

    def _cost(self, u_flat: torch.Tensor, x0, d, y_set, u_prev) -> torch.Tensor:
        n, p = x0.shape[0], self.plant
        u = u_flat.reshape(n, self.N, p.n_u)
        u_in = self._entering(u)
        x, cost, last = x0, 0.0, u_prev
        for k in range(self.N):
            x = p._advance(x, u_in[:, k], p.substeps)
            e = p.h(x) + d - y_set
            cost = cost + (self.q * e**2).sum() + (self.r * (u[:, k] - last) ** 2).sum()
            last = u[:, k]
        return cost

    def __call__(self, obs: torch.Tensor) -> torch.Tensor:
        p, n_y, n_u = self.plant, self.plant.n_y, self.plant.n_u
        y = obs[:, :n_y].double()
        y_set = obs[:, n_y : 2 * n_y].double()
        n = y.shape[0]
        if self._x is None:  # the episode starts at rest at the measured output
            self._x, u_rest = p.rest(y)
            self._u_prev = self._in_box(u_rest)
        elif self._predict:  # predict with the input that entered the balances
            self._x = p.step(self._x, self._u_in)[0]
        if self._plan is None:
            self._x = self._x.expand(n, p.n_x).clone()
            self._u_prev = self._u_prev.expand(n, n_u).clone()
            self._plan = self._u_prev.unsqueeze(1).expand(n, self.N, n_u).reshape(-1).clone()
            self._pipe = [self._u_prev[:, j : j + 1].expand(n, dj).clone()
                          for j, dj in enumerate(p.input_delay)]  # fmt: skip
        self._predict = True
        d = y - p.h(self._x)
        x0, u_prev = self._x.detach(), self._u_prev

        def fun(v):
            with torch.enable_grad():  # evaluation runs under no_grad
                u = torch.as_tensor(v, dtype=torch.float64).requires_grad_(True)
                cost = self._cost(u, x0, d, y_set, u_prev)
                (grad,) = torch.autograd.grad(cost, u)
            return float(cost), grad.numpy()

        lo = p.u_bounds.low.repeat(n * self.N).numpy()
        hi = p.u_bounds.high.repeat(n * self.N).numpy()
        res = scipy.optimize.minimize(
            fun,
            self._plan.numpy(),
            jac=True,
            method="L-BFGS-B",
            bounds=list(zip(lo, hi, strict=True)),
            options={"maxiter": self.max_iter, "ftol": 1e-14, "gtol": 1e-10},
        )
        plan = torch.as_tensor(np.clip(res.x, lo, hi)).reshape(n, self.N, n_u)
        self._u_in = self._entering(plan)[:, 0].clone()
        self._pipe = [torch.cat([q[:, 1:], plan[:, 0, j : j + 1]], 1) if q.shape[1] else q
                      for j, q in enumerate(self._pipe)]  # fmt: skip
        self._u_prev = plan[:, 0].clone()
        self._plan = torch.cat([plan[:, 1:], plan[:, -1:]], 1).reshape(-1)  # warm start
        return self._u_prev.clone()
