"""The linear algebra behind :class:`~torchrl_pc.plants.LTIPlant`: a python-control system
discretised by zero-order hold, the shift register that makes input dead time exact, and the
rest points and slope gain of a plant with an integrator.
"""

from __future__ import annotations

import math

import control
import numpy as np
import scipy.linalg
import torch

from torchrl_pc.validation import ValidationError

__all__ = [
    "discrete_realization",
    "delay_register",
    "integrating_slope",
    "target_rest",
    "observability_index",
]


def discrete_realization(sys, dt: float | None):
    """``(A, B, C, D, dt)`` of a python-control ``TransferFunction`` or ``StateSpace``:
    a continuous system discretised by zero-order hold at ``dt``; a discrete one as it is,
    ``dt`` then only repeating its own (:meth:`LTIPlant.from_control
    <torchrl_pc.plants.LTIPlant.from_control>` documents the errors)."""
    if not isinstance(sys, (control.TransferFunction, control.StateSpace)):
        raise TypeError(
            f"expected a control.TransferFunction or control.StateSpace, got {type(sys).__name__}"
        )
    if dt is not None:
        dt = float(dt)
        if not math.isfinite(dt) or dt <= 0:
            raise ValidationError(f"dt must be a finite positive sample time, got {dt}")
    if isinstance(sys, control.TransferFunction):
        _check_transfer_function(sys)
    else:
        for nm in "ABCD":
            m = np.asarray(getattr(sys, nm), dtype=np.float64)
            if not np.isfinite(m).all():
                raise ValidationError(f"state-space matrix {nm} has non-finite entries")
    sys_dt = sys.dt
    if sys_dt is None or sys_dt == 0:  # continuous
        if dt is None:
            raise ValidationError(
                "a continuous-time system needs a sample time: pass dt > 0 to discretise it "
                "by zero-order hold"
            )
        ss = control.ss(sys) if isinstance(sys, control.TransferFunction) else sys
        sysd = control.c2d(ss, dt, method="zoh")
    else:  # discrete
        if sys_dt is True:  # discrete with unspecified sample time
            if dt is None:
                raise ValidationError(
                    "the discrete system has an unspecified sample time (dt=True): pass dt"
                )
        elif dt is not None and not math.isclose(dt, float(sys_dt), rel_tol=1e-12):
            raise ValidationError(
                f"dt={dt} contradicts the discrete system's own sample time {sys_dt}; "
                "omit dt for a discrete system or pass the same value"
            )
        else:
            dt = float(sys_dt)
        sysd = control.ss(sys) if isinstance(sys, control.TransferFunction) else sys
    return sysd.A, sysd.B, sysd.C, sysd.D, dt


def zoh(Ac, Bc, dt: float):
    """``(A, B)`` of the continuous ``dx/dt = Ac x + Bc u`` sampled with the input held over
    each sample ``dt`` (the matrix exponential of ``[[Ac, Bc], [0, 0]] dt``; numpy)."""
    n_x, n_u = Bc.shape
    block = np.zeros((n_x + n_u, n_x + n_u))
    block[:n_x, :n_x], block[:n_x, n_x:] = Ac, Bc
    e = scipy.linalg.expm(block * dt)
    return e[:n_x, :n_x], e[:n_x, n_x:]


def delay_register(A, B, C, D, delays: list[int]):
    """The matrices of the plant ``(A, B, C, D)`` (numpy) with input ``j`` delayed
    ``delays[j]`` samples: the last ``d_j`` inputs become states (a shift register after the
    plant's own states, in input order), so the delayed plant is exact."""
    n_x, n_u, n_y, n_r = A.shape[0], B.shape[1], C.shape[0], sum(delays)
    Ad = np.zeros((n_x + n_r, n_x + n_r))
    Bd = np.zeros((n_x + n_r, n_u))
    Cd = np.zeros((n_y, n_x + n_r))
    Dd = np.zeros((n_y, n_u))
    Ad[:n_x, :n_x], Cd[:, :n_x] = A, C
    i = n_x
    for j, dj in enumerate(delays):
        if dj == 0:
            Bd[:n_x, j], Dd[:, j] = B[:, j], D[:, j]
            continue
        # register i .. i+dj-1 holds u_j(t-1) .. u_j(t-dj)
        Bd[i, j] = 1.0
        for k in range(1, dj):
            Ad[i + k, i + k - 1] = 1.0
        last = i + dj - 1
        Ad[:n_x, last], Cd[:, last] = B[:, j], D[:, j]
        i += dj
    return Ad, Bd, Cd, Dd


def integrating_slope(plant) -> torch.Tensor:
    """``C P B`` (``[n_y, n_u]``), ``P`` the spectral projector on the poles at ``z = 1`` of an
    integrating plant: its output's change per sample per unit input once a step's transients
    have passed. A ``ValueError`` for a double integrator (a pole at 1 with one eigenvector)."""
    eye = torch.eye(plant.n_x, dtype=plant.A.dtype)
    rank = int(torch.linalg.matrix_rank(eye - plant.A, atol=1e-9))
    if rank != plant.n_x - plant.n_integrators:
        raise ValidationError(
            f"plant {plant.name!r} integrates twice (a pole at z = 1 of multiplicity "
            f"{plant.n_integrators} with one eigenvector): a constant input holds no rest "
            "point and a ramp no slope; only single integrators are supported"
        )
    k = plant.n_integrators  # right and left null vectors of I - A span the poles at 1
    right = torch.linalg.svd(eye - plant.A).Vh[-k:].T  # [n_x, k]
    left = torch.linalg.svd((eye - plant.A).T).Vh[-k:].T
    proj = right @ torch.linalg.solve(left.T @ right, left.T)
    return plant.C @ proj @ plant.B


def target_rest(A, B, C, D, y) -> tuple[torch.Tensor, torch.Tensor]:
    """The minimum-norm least-squares solution ``(x, u)`` of the target equations
    ``[I - A, -B; C, D] [x; u] = [0; y]`` for outputs ``y [..., n_y]``: the rest point of a
    plant with an integrator (or the nearest one in least squares)."""
    n_x = A.shape[0]
    eye = torch.eye(n_x, dtype=A.dtype)
    target = torch.cat([torch.cat([eye - A, -B], 1), torch.cat([C, D], 1)], 0)
    rhs = torch.cat([torch.zeros(*y.shape[:-1], n_x, dtype=y.dtype), y], -1)
    xu = (torch.linalg.pinv(target) @ rhs.unsqueeze(-1)).squeeze(-1)
    return xu[..., :n_x], xu[..., n_x:]


def observability_index(A, C) -> int:
    """Smallest ``k`` with ``[C; CA; ...; CA^(k-1)]`` of full rank (1 for no states; for an
    unobservable pair, at most ``n_x``)."""
    nb = A.shape[0]
    if nb == 0:
        return 1
    rows, block = [], C
    for k in range(1, nb + 1):
        rows.append(block)
        if torch.linalg.matrix_rank(torch.cat(rows)) == nb:
            return k
        block = block @ A
    return nb  # not observable: the index of its observable part is at most n_x


def _check_transfer_function(sys: control.TransferFunction) -> None:
    """Reject improper or non-finite transfer functions, element by element."""
    for i in range(sys.noutputs):
        for j in range(sys.ninputs):
            num = np.trim_zeros(np.atleast_1d(np.asarray(sys.num[i][j], dtype=np.float64)), "f")
            den = np.trim_zeros(np.atleast_1d(np.asarray(sys.den[i][j], dtype=np.float64)), "f")
            if not (np.isfinite(num).all() and np.isfinite(den).all()):
                raise ValidationError(
                    f"transfer function element ({i}, {j}) has non-finite coefficients: "
                    f"num={num.tolist()} den={den.tolist()}"
                )
            if den.size == 0:
                raise ValidationError(
                    f"transfer function element ({i}, {j}) has a zero denominator"
                )
            if num.size > den.size:
                raise ValidationError(
                    f"transfer function element ({i}, {j}) is improper (numerator degree "
                    f"{num.size - 1} > denominator degree {den.size - 1}): it cannot be realised "
                    "in state space; only proper transfer functions are allowed"
                )
