"""Fixed-step integration of a :class:`~torchrl_pc.plants.nonlinear.NonlinearPlant`.

:func:`rk4` is the classic fourth-order Runge-Kutta method over one sample, the input held
(zero-order hold), in as few tensor operations as it takes: a step of N plant copies is
``4 x substeps`` calls of ``f`` on ``[N, n_x]`` tensors. :func:`halving_error` checks a
plant's ``substeps`` once, when it is built, by halving the step; :func:`fewest_substeps`
is ``substeps="auto"``, the first of :data:`AUTO_SUBSTEPS` that check passes, so a step
costs no more calls of ``f`` than the stated accuracy needs; :func:`compiled_rk4` is the
same step through ``torch.compile`` (``compile=True``).
"""

from __future__ import annotations

import numpy as np
import torch

from torchrl_pc.validation import ValidationError

__all__ = ["AUTO_SUBSTEPS", "rk4", "halving_error", "fewest_substeps", "compiled_rk4"]

_F64 = torch.float64
#: The substeps ``substeps="auto"`` tries, fewest first; the first that passes
#: :func:`halving_error` is the plant's.
AUTO_SUBSTEPS = (1, 2, 3, 4, 5, 6, 8, 10, 12, 16, 20, 25, 32, 40, 50, 64, 80, 100)


def rk4(f, x: torch.Tensor, u: torch.Tensor, dt: float, substeps: int) -> torch.Tensor:
    """The states ``[N, n_x]`` one sample ``dt`` after ``x`` under the inputs ``u [N, n_u]``
    held over it, by ``substeps`` classic RK4 steps of ``dx/dt = f(x, u)``.

    Examples
    --------
    >>> import math, torch
    >>> x = rk4(lambda x, u: -x, torch.ones(1, 1, dtype=torch.float64), None, 1.0, 10)
    >>> abs(float(x) - math.exp(-1.0)) < 1e-6
    True
    """
    h = dt / substeps
    for _ in range(substeps):
        k1 = f(x, u)
        k2 = f(torch.add(x, k1, alpha=0.5 * h), u)
        k3 = f(torch.add(x, k2, alpha=0.5 * h), u)
        k4 = f(torch.add(x, k3, alpha=h), u)
        x = torch.add(x, torch.add(k1, k2 + k3, alpha=2.0).add_(k4), alpha=h / 6.0)
    return x


def halving_error(plant, *, samples: int = 20, tol: float = 1e-6) -> float:
    """Step halving: simulate ``samples`` samples of ``plant`` from its operating point under
    each corner of the input box (and the operating input) with ``plant.substeps`` and with
    twice as many; the largest state difference, relative to ``x_scale``, must stay below
    ``tol``. Returns it; a ``ValueError`` naming ``plant.substeps`` otherwise (and where the
    simulation turns non-finite)."""
    corners = torch.tensor(list(np.ndindex(*([2] * plant.n_u))), dtype=_F64)  # [2^n_u, n_u]
    lo, hi = plant.u_bounds.low, plant.u_bounds.high
    u = torch.cat([lo + corners * (hi - lo), plant.operating_point.u.unsqueeze(0)])
    x_a = plant.operating_point.x.expand(u.shape[0], plant.n_x).clone()
    x_b = x_a.clone()
    worst = 0.0
    for t in range(samples):
        x_a = rk4(plant.f, x_a, u, plant.dt, plant.substeps)
        x_b = rk4(plant.f, x_b, u, plant.dt, 2 * plant.substeps)
        if not (torch.isfinite(x_a).all() and torch.isfinite(x_b).all()):
            raise ValidationError(
                f"plant {plant.name!r}: the simulation diverged to non-finite states within "
                f"{t + 1} samples of a constant input at a corner of {plant.u_bounds} "
                f"(plant.substeps={plant.substeps}); raise plant.substeps or check the "
                "dynamics f(x, u)"
            )
        worst = max(worst, float(((x_a - x_b).abs() / plant.x_scale).max()))
    if worst > tol:
        raise ValidationError(
            f"plant {plant.name!r}: plant.substeps={plant.substeps} is too coarse for the "
            f"dynamics: halving the RK4 step moves the states by {worst:.3g} (relative to "
            f"x_scale) within {samples} samples, more than {tol:g}; raise plant.substeps"
        )
    return worst


def fewest_substeps(plant) -> int:
    """``substeps="auto"``: the first of :data:`AUTO_SUBSTEPS` for which
    :func:`halving_error` passes (``plant.substeps`` is left at it); a ``ValueError``
    naming the key where none does."""
    for n in AUTO_SUBSTEPS:
        plant.substeps = n
        try:
            halving_error(plant)
        except ValidationError:
            continue
        return n
    raise ValidationError(
        f"plant {plant.name!r}: substeps='auto' found no RK4 step fine enough: with "
        f"{AUTO_SUBSTEPS[-1]} substeps a sample halving the step still moves the states "
        "more than 1e-6 of their scale (or the simulation diverges) at a corner of "
        f"{plant.u_bounds}; give plant.substeps explicitly, a shorter dt, or check the "
        "dynamics f(x, u)"
    )


def compiled_rk4(plant):
    """:func:`rk4` through ``torch.compile``, called once on two copies of ``plant`` at its
    operating point so that a missing compiler is an error naming ``compile`` here, not
    inside a training run."""
    compiled = torch.compile(rk4)
    op = plant.operating_point
    try:
        compiled(plant.f, op.x.expand(2, plant.n_x).clone(), op.u.expand(2, plant.n_u),
                 plant.dt, plant.substeps)  # fmt: skip
    except Exception as err:  # inductor's errors have no common base class
        raise ValidationError(
            f"plant {plant.name!r}: compile=True, and torch.compile of its RK4 step failed "
            f"({type(err).__name__}: {str(err).splitlines()[0][:200]}); it needs a working "
            "C++ compiler; build the plant with compile=False"
        ) from err
    return compiled
