"""Discrete PI control with anti-windup, tuned by IMC (lambda) rules from the plant model.

Tuning (documented once, here). Each loop is approximated as first order plus
dead time (FOPDT): ``K`` is the DC gain, ``tau`` the time at which the unit step
response of the (decoupled) discrete plant reaches 63.2 % of ``K``, and
``theta = dt / 2`` the delay a zero-order hold adds in closed loop. The IMC-PI
rules (Rivera, Morari & Skogestad, 1986) with closed-loop time constant
``lambda`` give::

    Kc = (tau + theta / 2) / (K (lambda + theta / 2)),   Ti = tau + theta / 2

The law is the velocity form ``u_k = sat(u_{k-1} + Kc[(e_k - e_{k-1}) + dt/Ti e_k])``
(``e = y_set - y``), so the integral never winds up past the input bounds.

MIMO: decentralised PI on a static decoupler, ``u = sat(G(1)^-1 v)``; each loop
``v_i -> y_i`` then has unit gain. After saturation ``v`` is recomputed from the
applied ``u`` (back-calculation), which keeps the loops consistent with the
bounds.
"""

from __future__ import annotations

import math

import torch

from torchrl_pc.plants.lti import LTIPlant

__all__ = ["PIController", "imc_pi_tuning"]


def _fopdt(plant: LTIPlant, decoupler: torch.Tensor | None):
    """(K, tau, theta) per loop of the plant (after the decoupler, if any)."""
    g0 = plant.dc_gain
    n = plant.n_y
    steps = 20_000
    taus, gains = [], []
    for i in range(n):
        u = torch.zeros(plant.n_u, dtype=torch.float64)
        if decoupler is None:
            u[i] = 1.0
        else:
            u = decoupler[:, i].clone()
        k = float((g0 @ u)[i])
        x = torch.zeros(1, plant.n_x, dtype=torch.float64)
        y_prev, t63 = 0.0, None
        for t in range(1, steps):
            x, _ = plant.step(x, u.unsqueeze(0))
            y = float((x @ plant.C.T + u @ plant.D.T)[0, i])
            if abs(y) >= 0.632 * abs(k):
                frac = (0.632 * abs(k) - abs(y_prev)) / max(abs(y) - abs(y_prev), 1e-12)
                t63 = (t - 1 + frac) * plant.dt
                break
            y_prev = y
        if t63 is None:
            raise ValueError(f"loop {i}: the step response never reaches 63 % of its gain")
        taus.append(max(t63, 1e-9))
        gains.append(k)
    return gains, taus, plant.dt / 2


def imc_pi_tuning(plant: LTIPlant, lam: float, *, decouple: bool | None = None):
    """IMC-PI gains ``(Kc, Ti)`` per loop (lists) for closed-loop time constant ``lam``."""
    if not math.isfinite(lam) or lam <= 0:
        raise ValueError(f"lambda must be a positive time, got {lam}")
    decouple = plant.n_y > 1 if decouple is None else decouple
    dec = torch.linalg.inv(plant.dc_gain) if decouple else None
    gains, taus, theta = _fopdt(plant, dec)
    kc = [(tau + theta / 2) / (k * (lam + theta / 2)) for k, tau in zip(gains, taus, strict=True)]
    ti = [tau + theta / 2 for tau in taus]
    return kc, ti


class PIController:
    """Velocity-form discrete PI (decentralised on a static decoupler for MIMO).

    Acts on observations in the env's default layout ``[y, y_set, ...]``. Call
    :meth:`reset` at the start of each batch of episodes (``run_episodes`` does).

    Parameters
    ----------
    plant : LTIPlant
        Square plant (``n_u == n_y``) with bounds.
    lam : float
        IMC closed-loop time constant, in the plant's time unit.
    """

    def __init__(self, plant: LTIPlant, lam: float = 1.0):
        if plant.n_u != plant.n_y:
            raise ValueError(
                f"PI control here needs a square plant, got n_u={plant.n_u}, n_y={plant.n_y}"
            )
        self.plant, self.lam, self.dt = plant, lam, plant.dt
        self.n = plant.n_y
        kc, ti = imc_pi_tuning(plant, lam, decouple=True)  # loops v -> y of unit gain
        self.kc = torch.tensor(kc, dtype=torch.float64)
        self.ti = torch.tensor(ti, dtype=torch.float64)
        self.g0 = plant.dc_gain
        self.dec = torch.linalg.inv(self.g0)
        self.low, self.high = plant.u_bounds.low, plant.u_bounds.high
        self.reset()

    def reset(self, n_envs: int | None = None) -> None:
        self._v = self._e = None

    def __call__(self, obs: torch.Tensor) -> torch.Tensor:
        n = self.n
        y, y_set = obs[:, :n].double(), obs[:, n : 2 * n].double()
        e = y_set - y
        if self._v is None:  # bumpless start from rest: the input that holds y
            self._v = y.clone()
            self._e = torch.zeros_like(e)  # the setpoint steps at t = 0 from the rest output
        dv = self.kc * ((e - self._e) + self.dt / self.ti * e)
        v = self._v + dv
        u = (v @ self.dec.T).clamp(self.low, self.high)
        self._v = u @ self.g0.T  # back-calculation through the saturation
        self._e = e
        return u
