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

Measurement filter (``filter_tau = T_f > 0``): the loop acts on
``y_f[k] = a y_f[k-1] + (1 - a) y[k]``, ``a = exp(-dt / T_f)``, the first-order filter
every industrial PI has on a noisy transmitter; SIMC then counts ``T_f`` in the
effective delay (the half rule's treatment of a small lag), so the loop is retuned
for the lag it adds.

MIMO: decentralised PI on a static decoupler, ``u = sat(G(1)^-1 v)``; each loop
``v_i -> y_i`` then has unit gain. After saturation ``v`` is recomputed from the
applied ``u`` (back-calculation), which keeps the loops consistent with the
bounds.

Integrating and open-loop unstable loops (one input, one output) have no FOPDT fit:
:func:`loop_fits` gives them an integrating-plus-dead-time or a first-order unstable
model, and :func:`simc_pi_tuning` SIMC's integrating rule; the IMC rule is refused there.
"""

from __future__ import annotations

import math

import torch

from torchrl_pc.plants.lti import LTIPlant
from torchrl_pc.validation import ValidationError

__all__ = [
    "PIController",
    "imc_pi_tuning",
    "simc_pi_tuning",
    "fopdt_fit",
    "integrating_fit",
    "unstable_fit",
    "loop_fits",
    "diagonal_pairing_ok",
]


def _step_times(plant: LTIPlant, decoupler: torch.Tensor | None, fractions=(0.283, 0.632)):
    """Per loop: the DC gain and the times the unit step response reaches ``fractions``
    of it (linear interpolation between samples), after the decoupler if any."""
    g0 = plant.dc_gain
    steps = 20_000
    gains, times = [], []
    for i in range(plant.n_y):
        u = torch.zeros(plant.n_u, dtype=torch.float64)
        if decoupler is None:
            u[i] = 1.0
        else:
            u = decoupler[:, i].clone()
        k = float((g0 @ u)[i])
        x = torch.zeros(1, plant.n_x, dtype=torch.float64)
        y_prev, found = 0.0, []
        for t in range(1, steps):
            x, _ = plant.step(x, u.unsqueeze(0))
            y = float((x @ plant.C.T + u @ plant.D.T)[0, i]) * (1.0 if k >= 0 else -1.0)
            while len(found) < len(fractions) and y >= fractions[len(found)] * abs(k):
                level = fractions[len(found)] * abs(k)
                frac = (level - y_prev) / max(y - y_prev, 1e-12)
                found.append((t - 1 + min(max(frac, 0.0), 1.0)) * plant.dt)
            if len(found) == len(fractions):
                break
            y_prev = y
        if len(found) < len(fractions):
            raise ValidationError(f"loop {i}: the step response never reaches 63 % of its gain")
        gains.append(k)
        times.append(found)
    return gains, times


def _fopdt(plant: LTIPlant, decoupler: torch.Tensor | None):
    """(K, tau, theta) per loop for the IMC rule: tau from the 63 % time, theta = dt / 2."""
    gains, times = _step_times(plant, decoupler, fractions=(0.632,))
    return gains, [max(t[0], 1e-9) for t in times], plant.dt / 2


def fopdt_fit(plant: LTIPlant, *, decouple: bool | None = None) -> list[dict]:
    """First-order-plus-dead-time model ``k e^(-theta s) / (tau s + 1)`` of each loop.

    Smith's two-point method on the plant's own step response (after the static
    decoupler for MIMO): with ``t1`` and ``t2`` the times of 28.3 % and 63.2 % of the
    gain, ``tau = 1.5 (t2 - t1)`` and ``theta = t2 - tau`` (at least 0). Higher-order
    lags, dead time and inverse response all show up as effective delay, as the half
    rule intends. Returns ``{"k", "tau", "theta"}`` per loop (time in the plant's unit).

    Examples
    --------
    >>> import control
    >>> p = LTIPlant.from_control(control.tf([2.0], [10.0, 1.0]), dt=1.0).with_input_delay(3)
    >>> m = fopdt_fit(p)[0]
    >>> round(m["k"], 3), round(m["tau"], 1), round(m["theta"], 1)
    (2.0, 10.0, 3.0)
    """
    if plant.integrating or plant.unstable:
        kind = "integrating" if plant.integrating else "open-loop unstable"
        raise ValidationError(
            f"plant {plant.name!r} is {kind}: its step response has no first-order fit; "
            "use loop_fits (integrating_fit, unstable_fit)"
        )
    decouple = plant.n_y > 1 if decouple is None else decouple
    dec = torch.linalg.inv(plant.dc_gain) if decouple else None
    gains, times = _step_times(plant, dec)
    out = []
    for k, (t1, t2) in zip(gains, times, strict=True):
        tau = max(1.5 * (t2 - t1), 1e-9)
        out.append({"k": k, "tau": tau, "theta": max(t2 - tau, 0.0)})
    return out


def _one_loop(plant: LTIPlant, what: str) -> None:
    if plant.n_y != 1 or plant.n_u != 1:
        raise ValidationError(
            f"plant {plant.name!r} is {what} with {plant.n_u} inputs and {plant.n_y} outputs: "
            f"the {what} fits (and the PI and trim tuned from them) take one input and one "
            "output"
        )


def _unit_step(plant: LTIPlant, done, steps: int = 20_000) -> tuple[float, float]:
    """Simulate the unit step until ``done(t, y, y_prev)``; returns ``(t * dt, y)``."""
    u = torch.ones(1, 1, dtype=torch.float64)
    x = torch.zeros(1, plant.n_x, dtype=torch.float64)
    y_prev = 0.0
    for t in range(1, steps):
        x, _ = plant.step(x, u)
        y = float((x @ plant.C.T + u @ plant.D.T)[0, 0])
        if done(t, y, y_prev):
            return t * plant.dt, y
        y_prev = y
    raise ValidationError(f"plant {plant.name!r}: the step response does not settle into its fit")


def integrating_fit(plant: LTIPlant) -> list[dict]:
    """Integrating-plus-dead-time model ``k' e^(-theta s) / s`` of a one-loop integrating
    plant (a pole at ``z = 1``).

    ``k'`` is the slope gain (:attr:`~torchrl_pc.plants.LTIPlant.integrating_gain`);
    ``theta`` is where the unit step's asymptote ``k' (t - theta)`` meets zero, read once
    the slope has converged: dead time and every lag after the integrator count as
    delay (a lag in full, where the half rule would take half: the safe side). Returns
    ``[{"kind": "integrating", "k": k', "theta"}]``.

    Examples
    --------
    >>> import control
    >>> p = LTIPlant.from_control(control.tf([0.1], [5.0, 1.0, 0.0]), dt=1.0)
    >>> m = integrating_fit(p.with_input_delay(2))[0]  # 0.1 e^(-2s) / (s (5 s + 1))
    >>> round(m["k"], 4), round(m["theta"], 3)
    (0.1, 7.0)
    """
    _one_loop(plant, "integrating")
    kv = float(plant.integrating_gain[0, 0])
    lag = max(plant.input_delay)

    def converged(t, y, y_prev):
        return t > lag + 1 and abs((y - y_prev) / plant.dt - kv) <= 1e-9 * abs(kv)

    t, y = _unit_step(plant, converged)
    return [{"kind": "integrating", "k": kv, "theta": max(t - y / kv, 0.0)}]


def unstable_fit(plant: LTIPlant) -> list[dict]:
    """First-order unstable model ``k e^(-theta s) / (tau s - 1)`` of a one-loop plant
    with one real unstable pole ``z_u > 1``.

    ``tau = dt / ln z_u``, ``k = -G(1)`` (the model's steady-state gain is ``-k``), and
    ``theta`` from the unit step once the unstable mode dominates (``|y| >= 1e4 |k|``):
    ``y = k (e^((t - theta) / tau) - 1)`` solved for ``theta``, so dead time and the
    stable lags count as delay. Returns ``[{"kind": "unstable", "k", "tau", "theta"}]``.

    Examples
    --------
    >>> import control
    >>> p = LTIPlant.from_control(control.tf([1.0], [10.0, -1.0]), dt=1.0).with_input_delay(1)
    >>> m = unstable_fit(p)[0]
    >>> round(m["k"], 6), round(m["tau"], 6), round(m["theta"], 6)
    (1.0, 10.0, 1.0)
    """
    _one_loop(plant, "unstable")
    out = plant.unstable_poles
    if len(out) != 1 or abs(float(out[0].imag)) > 1e-12 or float(out[0].real) <= 0:
        raise ValidationError(
            f"plant {plant.name!r} has the unstable poles {[complex(v) for v in out.tolist()]}: "
            "the unstable fit (and the PI tuned from it) takes one real unstable pole z > 1, "
            "a first-order unstable process as an exothermic reactor"
        )
    tau = plant.dt / math.log(float(out[0].real))
    k = -float(plant.dc_gain[0, 0])
    t, y = _unit_step(plant, lambda t, y, _: abs(y) >= 1e4 * abs(k))
    return [
        {"kind": "unstable", "k": k, "tau": tau, "theta": max(t - tau * math.log1p(y / k), 0.0)}
    ]


def loop_fits(plant: LTIPlant, *, decouple: bool | None = None) -> list[dict]:
    """The low-order model of each loop an engineer tunes from: :func:`fopdt_fit` for a
    stable plant (``kind`` ``"fopdt"``), :func:`integrating_fit` for an integrating one,
    :func:`unstable_fit` for an open-loop unstable one. Every dict has ``kind``, ``k``
    and ``theta``; ``tau`` where the model has a time constant. A nonlinear plant's loops
    are fitted on its linearisation at the operating point."""
    from torchrl_pc.baselines.operating_point import design_model

    plant = design_model(plant)
    if plant.integrating:
        return integrating_fit(plant)
    if plant.unstable:
        return unstable_fit(plant)
    return [{"kind": "fopdt", **m} for m in fopdt_fit(plant, decouple=decouple)]


def simc_pi_tuning(
    plant: LTIPlant,
    *,
    tau_c: float | None = None,
    decouple: bool | None = None,
    filter_tau: float = 0.0,
):
    """SIMC-PI gains ``(Kc, Ti)`` per loop (lists), Skogestad (2003).

    Each loop's FOPDT model comes from :func:`fopdt_fit`; the digital controller's
    zero-order hold adds half a sample to the effective delay (the half rule's
    ``h / 2``): ``theta_e = theta + dt / 2``. Then ``Kc = tau / (k (tau_c + theta_e))``,
    ``Ti = min(tau, 4 (tau_c + theta_e))``, with ``tau_c = theta_e`` (the rule's
    choice for tight, robust control) unless ``tau_c`` is given. A measurement filter's
    time constant ``filter_tau`` adds to ``theta_e``.

    An integrating loop (:func:`integrating_fit`, slope ``k'``) gets SIMC's integrating
    rule ``Kc = 1 / (k' (tau_c + theta_e))``, ``Ti = 4 (tau_c + theta_e)``; a first-order
    unstable one (:func:`unstable_fit`) the same with ``k' = k / tau``, the rule for a
    lag-dominant process (Skogestad 2003), which needs ``tau_c + theta_e < tau``.

    Examples
    --------
    >>> import control
    >>> p = LTIPlant.from_control(control.tf([2.0], [10.0, 1.0]), dt=1.0).with_input_delay(3)
    >>> kc, ti = simc_pi_tuning(p)  # theta_e = 3 + 0.5: Kc = 10 / (2 * 7), Ti = min(10, 28)
    >>> round(kc[0], 2), round(ti[0], 1)
    (0.71, 10.0)
    >>> kc, ti = simc_pi_tuning(p, filter_tau=1.5)  # theta_e = 5: Kc = 10 / (2 * 10)
    >>> round(kc[0], 2)
    0.5
    """
    if tau_c is not None and (not math.isfinite(tau_c) or tau_c <= 0):
        raise ValidationError(f"tau_c must be a positive time, got {tau_c}")
    _check_filter_tau(filter_tau)
    kc, ti = [], []
    for m in loop_fits(plant, decouple=decouple):
        theta = m["theta"] + plant.dt / 2 + filter_tau
        tc = theta if tau_c is None else tau_c
        if m["kind"] == "fopdt":
            kc.append(m["tau"] / (m["k"] * (tc + theta)))
            ti.append(min(m["tau"], 4 * (tc + theta)))
            continue
        slope = m["k"] if m["kind"] == "integrating" else m["k"] / m["tau"]
        if m["kind"] == "unstable" and tc + theta >= m["tau"]:
            raise ValidationError(
                f"plant {plant.name!r}: its unstable pole (tau {m['tau']:.4g} "
                f"{plant.time_unit}) is too fast for its delay (theta {theta:.4g}): SIMC's "
                f"integrating rule needs tau_c + theta < tau (here {tc + theta:.4g}); PI "
                "cannot stabilise it robustly"
            )
        kc.append(1.0 / (slope * (tc + theta)))
        ti.append(4 * (tc + theta))
    return kc, ti


def _check_filter_tau(filter_tau: float) -> None:
    if not (math.isfinite(filter_tau) and filter_tau >= 0):
        raise ValidationError(f"filter_tau must be a time >= 0, got {filter_tau}")


def diagonal_pairing_ok(plant: LTIPlant) -> bool:
    """Whether decentralised PI on the diagonal pairing suits a square plant: every
    diagonal element of the steady-state relative gain array in [0.5, 4] (the textbook
    range; the paper's ill-conditioned column, lambda_11 = 35, needs a decoupler).

    Examples
    --------
    >>> from torchrl_pc.plants import distillation_column, wood_berry
    >>> diagonal_pairing_ok(wood_berry()), diagonal_pairing_ok(distillation_column())
    (True, False)
    """
    g = plant.dc_gain
    rga = torch.diagonal(g * torch.linalg.inv(g).T)
    return bool(((rga >= 0.5) & (rga <= 4.0)).all())


def imc_pi_tuning(plant: LTIPlant, lam: float, *, decouple: bool | None = None):
    """IMC-PI gains ``(Kc, Ti)`` per loop (lists) for closed-loop time constant ``lam``."""
    if not math.isfinite(lam) or lam <= 0:
        raise ValidationError(f"lambda must be a positive time, got {lam}")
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
        IMC closed-loop time constant, in the plant's time unit (``tuning="imc"``).

    Keyword Arguments
    -----------------
    tuning : {"imc", "simc"}
        ``imc``: the IMC rule with ``lam`` (the default, as reported so far);
        ``simc``: Skogestad's SIMC rule on a two-point FOPDT fit, ``tau_c = theta``
        (:func:`simc_pi_tuning`).
    tau_c : float, optional
        SIMC closed-loop time constant (default: the effective delay).
    decouple : bool
        MIMO: loops on a static decoupler ``G(1)^-1`` (default), or the diagonal pairing
        ``u_i -> y_i`` (decentralised PI as on the Wood-Berry column, no decoupler).
    filter_tau : float
        First-order measurement filter time constant ``T_f`` (default 0: none); with
        ``tuning="simc"`` the gains are retuned for it.

    Examples
    --------
    >>> from torchrl_pc.plants import paper_machine
    >>> pi = PIController(paper_machine(), tuning="simc")
    >>> [round(float(v), 2) for v in (pi.kc[0], pi.ti[0])]  # loop of unit gain: v -> y
    [1.63, 1.89]
    """

    def __init__(
        self,
        plant: LTIPlant,
        lam: float = 1.0,
        *,
        tuning: str = "imc",
        tau_c: float | None = None,
        decouple: bool = True,
        filter_tau: float = 0.0,
    ):
        if plant.n_u != plant.n_y:
            raise ValidationError(
                f"PI control here needs a square plant, got n_u={plant.n_u}, n_y={plant.n_y}"
            )
        if tuning not in ("imc", "simc"):
            raise ValidationError(f"tuning={tuning!r}: choose 'imc' or 'simc'")
        self.plant, self.lam, self.dt, self.tuning = plant, lam, plant.dt, tuning
        self.decoupled = bool(decouple)
        self.n = plant.n_y
        _check_filter_tau(filter_tau)
        if (plant.integrating or plant.unstable) and tuning == "imc":
            raise ValidationError(
                f"tuning='imc' tunes from a stable first-order fit; plant {plant.name!r} is "
                f"{'integrating' if plant.integrating else 'open-loop unstable'}: use "
                "tuning='simc' (SIMC's integrating rule)"
            )
        if tuning == "imc":
            kc, ti = imc_pi_tuning(plant, lam, decouple=decouple)
        else:
            kc, ti = simc_pi_tuning(plant, tau_c=tau_c, decouple=decouple, filter_tau=filter_tau)
        self.filter_tau = filter_tau
        self._a = math.exp(-plant.dt / filter_tau) if filter_tau > 0 else 0.0
        g0 = plant.loop_gain
        if plant.integrating or plant.unstable:  # one loop, tuned on u: v = g u, g its gain
            decouple, self.decoupled = False, False
        if decouple:  # static decoupler: loops v -> y of unit gain
            self.g0, self.dec = g0, torch.linalg.inv(g0)
            self.kc = torch.tensor(kc, dtype=torch.float64)
        else:  # diagonal pairing u_i -> y_i, scaled to unit gain: v_i = g_ii u_i
            gii = torch.diagonal(g0)
            self.g0, self.dec = torch.diag(gii), torch.diag(1.0 / gii)
            self.kc = torch.tensor(kc, dtype=torch.float64) * gii
        self.ti = torch.tensor(ti, dtype=torch.float64)
        self.low, self.high = plant.u_bounds.low, plant.u_bounds.high
        self.reset()

    def reset(self, n_envs: int | None = None) -> None:
        self._v = self._e = self._yf = None

    @property
    def filtered_output(self) -> torch.Tensor | None:
        """The measurement filter's output ``y_f`` ``[E, n_y]`` (None before the first
        step, or without a filter)."""
        return self._yf

    def __call__(self, obs: torch.Tensor) -> torch.Tensor:
        n = self.n
        y, y_set = obs[:, :n].double(), obs[:, n : 2 * n].double()
        if self._a > 0:  # first-order measurement filter, started at the first sample
            self._yf = y if self._yf is None else self._a * self._yf + (1 - self._a) * y
            y = self._yf
        e = y_set - y
        if self._v is None:  # bumpless start from rest: the input that holds y
            if self.plant.integrating:  # at rest on the balancing input
                self._v = self.plant.input_for_output(y) @ self.g0.T
            else:
                self._v = (y @ torch.linalg.inv(self.plant.dc_gain).T) @ self.g0.T
            self._e = torch.zeros_like(e)  # the setpoint steps at t = 0 from the rest output
        dv = self.kc * ((e - self._e) + self.dt / self.ti * e)
        v = self._v + dv
        u = (v @ self.dec.T).clamp(self.low, self.high)
        self._v = u @ self.g0.T  # back-calculation through the saturation
        self._e = e
        return u
