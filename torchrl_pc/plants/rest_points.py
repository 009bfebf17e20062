"""Rest points of a :class:`~torchrl_pc.plants.nonlinear.NonlinearPlant`: the states and
inputs at which its balances hold still, for a wanted output or a constant input.

:class:`RestPoints` solves ``f(x, u) = 0, h(x) = y`` by damped Newton (:func:`newton`, least
squares where ``n_u != n_y``) on the branch of the operating point: far points by
continuation from it, and, once a table of rest points over the output box is built (at the
first :meth:`RestPoints.rest`), each row from the nearest point of the table in a few
iterations, so an env resetting a few of its copies every step can call it every step.
Newton's Jacobians are central differences (:func:`jacobians`; the linearisation takes
them exact).
"""

from __future__ import annotations

import numpy as np
import torch

from torchrl_pc.plants.lti import _ends_in
from torchrl_pc.validation import ValidationError

__all__ = ["RestPoints", "jacobians", "newton"]

_F64 = torch.float64
#: Rest points far from the operating point are found by continuation: Newton solves at
#: this many evenly spaced inputs (or outputs) on the way out, each from the last.
_CONTINUATION = 4
#: The continuation's intermediate solves stop at this squared scaled residual (only the
#: last needs full precision: each is the next one's starting guess).
_ON_THE_WAY = 1e-10
#: Rest points tabulated over the output box, the starting guesses of :meth:`RestPoints.rest`.
_TABLE_POINTS = 64
#: Newton's finite-difference step, relative to the state and input scales.
_FD_STEP = 1e-6


class RestPoints:
    """The rest-point solver of ``plant`` (a :class:`NonlinearPlant`; its methods
    ``steady_state``, ``rest``, ``rest_miss`` and ``output_range`` call this)."""

    def __init__(self, plant):
        self.plant = plant
        self._table = None  # rest points over the output box, built at the first rest()
        self._ranges: dict[int, tuple[float, float]] = {}

    def jacobians(self, x: torch.Tensor, u: torch.Tensor):
        """Newton's Jacobians: central differences, steps 1e-6 of the state and input scales."""
        steps = (_FD_STEP * self.plant.x_scale, _FD_STEP * self.plant.u_bounds.range)
        return jacobians(self.plant.f, self.plant.h, x, u, steps)

    def steady_state(self, u, x_guess=None) -> tuple[torch.Tensor, torch.Tensor]:
        """The rest state under constant inputs ``u`` (see
        :meth:`~torchrl_pc.plants.nonlinear.NonlinearPlant.steady_state`)."""
        u = torch.as_tensor(u, dtype=_F64)
        shape = u.shape[:-1]
        u2 = u.reshape(-1, self.plant.n_u)
        x = (
            self.plant.operating_point.x.expand(u2.shape[0], self.plant.n_x).clone()
            if x_guess is None
            else torch.as_tensor(x_guess, dtype=_F64).reshape(-1, self.plant.n_x).clone()
        )
        scale = self.plant.x_scale / self.plant.dt
        if x_guess is None:  # from the operating point out, by continuation
            u_op = self.plant.operating_point.u
            steps = [u_op + (k / _CONTINUATION) * (u2 - u_op) for k in range(1, _CONTINUATION + 1)]
        else:
            steps = [u2]
        for i, u_k in enumerate(steps, 1):
            x, miss = newton(
                lambda z, v=u_k: self.plant.f(z, v),
                lambda z, v=u_k: self.jacobians(z, v)[0],
                x,
                scale,
                tol=1e-24 if i == len(steps) else _ON_THE_WAY,
            )
        bad = miss > 1e-8
        if bad.any():
            raise ValidationError(
                f"plant {self.plant.name!r}: no rest point found for the constant inputs "
                f"{u2[bad][:3].tolist()} (the states ran to {x[bad][:3].tolist()})"
            )
        return x.reshape(*shape, self.plant.n_x), self.plant.h(x).reshape(*shape, self.plant.n_y)

    def rest(self, y) -> tuple[torch.Tensor, torch.Tensor]:
        """:meth:`~torchrl_pc.plants.nonlinear.NonlinearPlant.rest`, each
        row from the nearest point of :meth:`table` (one Newton solve of a few iterations:
        an env resetting a few of its copies every step calls this each step)."""
        y = _ends_in(y, self.plant.n_y, "y", _F64)
        shape = y.shape[:-1]
        y2 = y.reshape(-1, self.plant.n_y)
        table = self.table()
        if table is None:
            z = self.by_continuation(y2)
        else:
            z = self.newton(y2, self._guess(y2, *table))
        n_x = self.plant.n_x
        return z[:, :n_x].reshape(*shape, n_x), z[:, n_x:].reshape(*shape, self.plant.n_u)

    def _guess(self, y: torch.Tensor, y_grid: torch.Tensor, z_grid: torch.Tensor):
        """Newton's starting points for outputs ``y [m, n_y]`` from the table: with one output
        the table's rest points interpolated linearly at ``y`` (the outputs lie on a line, a
        guess within the square of the table's spacing: a Newton iteration fewer than from
        the nearest point), otherwise the nearest point."""
        if self.plant.n_y == 1 and y_grid.shape[0] >= 2:
            grid = y_grid[:, 0]  # increasing: the grid's order, rows with no rest point left out
            hi = torch.searchsorted(grid, y[:, 0].contiguous()).clamp(1, grid.numel() - 1)
            lo = hi - 1
            w = ((y[:, 0] - grid[lo]) / (grid[hi] - grid[lo])).clamp(0.0, 1.0).unsqueeze(-1)
            return torch.lerp(z_grid[lo], z_grid[hi], w)
        span = self.plant.y_bounds.range
        return z_grid[torch.cdist(y / span, y_grid / span).argmin(-1)].clone()

    def newton(self, y: torch.Tensor, z: torch.Tensor, tol: float = 1e-24) -> torch.Tensor:
        """Newton on ``[f(x, u), h(x) - y] = 0`` from ``z = [x, u]`` ``[m, n_x + n_u]``."""
        m, n_x = y.shape[0], self.plant.n_x
        scale = torch.cat([self.plant.x_scale / self.plant.dt, self.plant.y_bounds.range])

        def residual(z):
            x, u = z[:, :n_x], z[:, n_x:]
            return torch.cat([self.plant.f(x, u), self.plant.h(x) - y], -1)

        def jacobian(z):
            fx, fu, hx = self.jacobians(z[:, :n_x], z[:, n_x:])
            zeros = torch.zeros(m, self.plant.n_y, self.plant.n_u, dtype=_F64)
            return torch.cat([torch.cat([fx, fu], -1), torch.cat([hx, zeros], -1)], -2)

        return newton(residual, jacobian, z, scale, tol=tol)[0]

    def by_continuation(self, y: torch.Tensor) -> torch.Tensor:
        """``[x, u]`` at rest at ``y [m, n_y]``, the outputs approached from the operating
        point in :data:`_CONTINUATION` steps, each solve starting from the last."""
        op = self.plant.operating_point
        z = torch.cat([op.x, op.u]).expand(y.shape[0], self.plant.n_x + self.plant.n_u).clone()
        for k in range(1, _CONTINUATION + 1):
            y_k = op.y + (k / _CONTINUATION) * (y - op.y)
            z = self.newton(y_k, z, tol=1e-24 if k == _CONTINUATION else _ON_THE_WAY)
        return z

    def table(self):
        """``(y [G, n_y], [x, u] [G, n_x + n_u])``: rest points on a grid over the output
        box (:data:`_TABLE_POINTS` in all), those with no rest point left out; ``None``
        for more than three outputs or where no grid point has one. Built once."""
        if self.plant.n_y > 3:
            return None
        if self._table is None:
            per_axis = round(_TABLE_POINTS ** (1.0 / self.plant.n_y))
            axes = [
                torch.linspace(float(lo), float(hi), per_axis, dtype=_F64)
                for lo, hi in zip(self.plant.y_bounds.low, self.plant.y_bounds.high, strict=True)
            ]
            y = torch.cartesian_prod(*axes).reshape(-1, self.plant.n_y)
            z = self.by_continuation(y)
            ok = self.miss(z[:, : self.plant.n_x], z[:, self.plant.n_x :], y) < 1e-8
            ok &= torch.isfinite(z).all(-1)
            self._table = (y[ok], z[ok]) if bool(ok.any()) else ()
        return self._table or None

    def miss(self, x: torch.Tensor, u: torch.Tensor, y: torch.Tensor) -> torch.Tensor:
        """``[K]``: how far ``(x, u)`` is from a rest point of output ``y`` (the largest of
        ``|h(x) - y|`` and ``|f(x, u)| dt / x_scale``, relative)."""
        dx = self.plant.f(x, u) * self.plant.dt / self.plant.x_scale
        dy = (self.plant.h(x) - y) / self.plant.y_bounds.range
        return torch.cat([dx, dy], -1).abs().max(-1).values

    def output_range(self, points: int = 41) -> tuple[float, float]:
        """A one-output plant's rest outputs over its input box: ``(lowest, highest)``,
        following the rest points by continuation from the operating input to each end."""
        if self.plant.n_u != 1 or self.plant.n_y != 1:
            raise ValidationError(
                f"plant {self.plant.name!r}: output_range is for a one-input, one-output plant, it "
                f"has n_u={self.plant.n_u}, n_y={self.plant.n_y}"
            )
        if points in self._ranges:
            return self._ranges[points]
        lo, hi = float(self.plant.u_bounds.low[0]), float(self.plant.u_bounds.high[0])
        u_op = float(self.plant.operating_point.u[0])
        ys = [float(self.plant.operating_point.y[0])]
        for end in (lo, hi):
            x = self.plant.operating_point.x.unsqueeze(0)
            for v in np.linspace(u_op, end, points // 2 + 1)[1:]:
                x, y = self.steady_state(torch.tensor([[v]], dtype=_F64), x)
                ys.append(float(y[0, 0]))
        self._ranges[points] = (min(ys), max(ys))
        return self._ranges[points]


def jacobians(f, h, x: torch.Tensor, u: torch.Tensor, steps=None):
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


def _newton_step(jac: torch.Tensor, r: torch.Tensor) -> torch.Tensor:
    """``J^+ r`` per row: an LU solve where ``J`` is square and regular (a reset's Newton
    runs this a few times a step; the pseudo-inverse's SVD costs about 8 times as much on a
    few dozen rows, 28 times on 4,096), the pseudo-inverse (least squares) elsewhere and on
    singular rows."""
    if jac.shape[-1] == jac.shape[-2]:
        dz, info = torch.linalg.solve_ex(jac, r)
        bad = info != 0
        if not bool(bad.any()):
            return dz
        dz[bad] = (torch.linalg.pinv(jac[bad]) @ r[bad].unsqueeze(-1)).squeeze(-1)
        return dz
    return (torch.linalg.pinv(jac) @ r.unsqueeze(-1)).squeeze(-1)


def newton(residual, jacobian, z, scale, iters: int = 60, tol: float = 1e-24):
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
        dz = -_newton_step(jac, r)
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
