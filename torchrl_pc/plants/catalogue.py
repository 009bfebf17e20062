"""Named plants, each with its default input and output bounds and its source.

The paper's two (the paper machine, the high-purity distillation column) and a
catalogue of textbook process loops: first and second order plus dead time,
lag- and delay-dominant loops, an inverse-response loop, an integrating level loop, an
open-loop unstable reactor, the Wood-Berry column and the quadruple tank at both of its
operating points.
"""

from __future__ import annotations

import control
import numpy as np

from torchrl_pc.plants.lti import LTIPlant
from torchrl_pc.validation import ValidationError

__all__ = [
    "paper_machine",
    "distillation_column",
    "fopdt",
    "sopdt",
    "lag_dominant",
    "delay_dominant",
    "inverse_response",
    "wood_berry",
    "quadruple_tank",
    "quadruple_tank_nmp",
    "integrating",
    "unstable",
    "LTI_PLANTS",
    "DISTILLATION_GAINS",
    "WOOD_BERRY",
    "QUADRUPLE_TANK",
    "EXOTHERMIC_CSTR",
]

#: Steady-state gains of the high-purity distillation column, eq (7) of the paper.
DISTILLATION_GAINS = np.array([[0.878, -0.864], [1.0819, -1.0958]])


def paper_machine() -> LTIPlant:
    """The SISO paper machine of eq (6), as corrected by the journal version.

    ``G(z) = 0.05 z^-1 / (1 - 0.6 z^-1)``, i.e. ``y[t+1] = 0.6 y[t] + 0.05 u[t]``,
    sample time 1 s, steam flow ``u`` in [0, 100], moisture ``y`` in [0, 10].
    DC gain 0.125.

    Examples
    --------
    >>> p = paper_machine()
    >>> float(p.dc_gain[0, 0])
    0.125
    """
    # The state is the output itself: the realisation the paper's difference
    # equation reads as (``LTIPlant.from_control`` of the same G(z) gives an
    # equivalent one with another state scaling).
    return LTIPlant(
        [[0.6]],
        [[0.05]],
        [[1.0]],
        [[0.0]],
        dt=1.0,
        u_bounds=(0.0, 100.0),
        y_bounds=(0.0, 10.0),
        name="paper_machine",
        u_labels=["steam flow [-]"],
        y_labels=["moisture [-]"],
    )


def distillation_column(tau: float = 75.0, dt: float = 10.0) -> LTIPlant:
    """The ill-conditioned high-purity distillation column of eq (7).

    Every element is ``g_ij / (tau s + 1)`` with the gains
    :data:`DISTILLATION_GAINS` (condition number about 142), discretised by
    zero-order hold. Inputs in [0, 50], outputs in [0, 5].

    Parameters
    ----------
    tau : float
        Time constant in minutes (Skogestad's column: 75).
    dt : float
        Sample time in minutes. The default, 10 min, makes a 200-step episode
        span 2000 min, about 27 tau.
    """
    if not np.isfinite(tau) or tau <= 0:
        raise ValidationError(f"tau must be a finite positive time constant, got {tau}")
    # All elements share the pole, so a 2-state realisation is exact and minimal:
    # x' = -x/tau + u/tau (one state per input), y = K x.
    a = -np.eye(2) / tau
    b = np.eye(2) / tau
    sys = control.ss(a, b, DISTILLATION_GAINS, np.zeros((2, 2)))
    return LTIPlant.from_control(
        sys,
        dt=dt,
        u_bounds=(0.0, 50.0),
        y_bounds=(0.0, 5.0),
        name="distillation_column",
        u_labels=["reflux L [-]", "boilup V [-]"],
        y_labels=["top composition y_D [-]", "bottom composition x_B [-]"],
        time_unit="min",
    )


def _siso(num, den, *, delay: int, name: str, u_high: float, y_high: float = 10.0) -> LTIPlant:
    """A continuous transfer function (minutes), ZOH at 1 min, with ``delay`` samples."""
    p = LTIPlant.from_control(
        control.tf(num, den),
        dt=1.0,
        u_bounds=(0.0, u_high),
        y_bounds=(0.0, y_high),
        name=name,
        time_unit="min",
    )
    return p.with_input_delay(delay) if delay else p


def fopdt() -> LTIPlant:
    """First order plus dead time: ``2 e^(-3s) / (10 s + 1)``, minutes, dt 1 min.

    The textbook loop of SIMC (Skogestad 2003); ``u`` in [0, 10] (twice the input
    that holds ``y = 10``), ``y`` in [0, 10].
    """
    return _siso([2.0], [10.0, 1.0], delay=3, name="fopdt", u_high=10.0)


def sopdt() -> LTIPlant:
    """Second order plus dead time: ``e^(-2s) / ((10 s + 1)(4 s + 1))``, dt 1 min.

    Skogestad (2003)'s half-rule example family; ``u`` in [0, 20], ``y`` in [0, 10].
    """
    return _siso([1.0], [40.0, 14.0, 1.0], delay=2, name="sopdt", u_high=20.0)


def lag_dominant() -> LTIPlant:
    """Lag-dominant loop: ``e^(-s) / (50 s + 1)``, dt 1 min (dead time 1/50 of the lag).

    Astrom & Hagglund (2000)'s ``e^(-s)/(1 + sT)`` batch at T = 50; ``u`` in [0, 20],
    ``y`` in [0, 10].
    """
    return _siso([1.0], [50.0, 1.0], delay=1, name="lag_dominant", u_high=20.0)


def delay_dominant() -> LTIPlant:
    """Delay-dominant loop: ``e^(-8s) / (2 s + 1)``, dt 1 min (dead time 4x the lag).

    Astrom & Hagglund (2000)'s ``e^(-s)/(1 + sT)`` batch at T = 0.25, time scaled by 8;
    ``u`` in [0, 20], ``y`` in [0, 10].
    """
    return _siso([1.0], [2.0, 1.0], delay=8, name="delay_dominant", u_high=20.0)


def inverse_response() -> LTIPlant:
    """Inverse response (non-minimum phase): ``(1 - 5 s) / (5 s + 1)^3``, dt 1 min.

    Astrom & Hagglund (2000)'s ``(1 - a s)/(s + 1)^3`` batch at a = 1, time scaled by 5:
    the output first moves the wrong way. ``u`` in [0, 20], ``y`` in [0, 10].
    """
    den = np.polymul(np.polymul([5.0, 1.0], [5.0, 1.0]), [5.0, 1.0])
    return _siso([-5.0, 1.0], den, delay=0, name="inverse_response", u_high=20.0)


def integrating() -> LTIPlant:
    """Integrating level loop: ``0.2 e^(-2s) / s``, minutes, dt 1 min.

    A liquid level with a pumped outflow (Seborg, Edgar & Mellichamp, *Process Dynamics
    and Control*, the tank whose outflow does not depend on its level): ``A dh/dt =
    q_in - q_out`` with area ``A = 5 m^2``, so the level rises ``1 / A = 0.2 m/min`` per
    ``m^3/min`` of inflow above the outflow; the inflow reaches the tank through a pipe
    with 2 min of transport delay. ``u``: inflow minus outflow in [-1, 1] m^3/min (its
    balancing value 0 holds any level), ``y``: level in [0, 10] m. At full inflow the
    level crosses its range in 50 min.

    Examples
    --------
    >>> p = integrating()
    >>> p.integrating, round(float(p.integrating_gain[0, 0]), 6), p.input_delay
    (True, 0.2, [2])
    """
    p = LTIPlant(
        [[1.0]],
        [[0.2]],
        [[1.0]],
        [[0.0]],
        dt=1.0,
        u_bounds=(-1.0, 1.0),
        y_bounds=(0.0, 10.0),
        name="integrating",
        u_labels=["net inflow [m^3/min]"],
        y_labels=["level [m]"],
        time_unit="min",
    )  # the ZOH of 0.2 / s at 1 min: h+ = h + 0.2 u
    return p.with_input_delay(2)


#: The exothermic CSTR (A -> B, cooling jacket) of Seborg, Edgar & Mellichamp, the
#: parameters pc-gym's ``cstr`` uses: flow ``q`` L/min, volume ``V`` L, density ``rho``
#: g/L, heat capacity ``Cp`` J/(g K), heat of reaction ``mdelH`` J/mol, activation
#: ``EoverR`` K, ``k0`` 1/min, ``UA`` J/(min K), feed ``Tf`` K and ``Caf`` mol/L, and
#: the middle (unstable) steady state ``Ca`` mol/L, ``T`` K at coolant ``Tc`` K.
EXOTHERMIC_CSTR = {
    "q": 100.0,
    "V": 100.0,
    "rho": 1000.0,
    "Cp": 0.239,
    "mdelH": 5e4,
    "EoverR": 8750.0,
    "k0": 7.2e10,
    "UA": 5e4,
    "Tf": 350.0,
    "Caf": 1.0,
    "Ca": 0.5,
    "T": 350.0,
    "Tc": 300.0,
}


def _cstr_jacobian(p: dict) -> tuple[np.ndarray, np.ndarray]:
    """``(A, B)`` of the CSTR's mass and energy balances, linearised at ``p``'s steady
    state: states ``[Ca, T]``, input ``Tc``, per minute."""
    k = p["k0"] * np.exp(-p["EoverR"] / p["T"])
    dk = k * p["EoverR"] / p["T"] ** 2  # dk/dT
    heat, cool, flow = (
        p["mdelH"] / (p["rho"] * p["Cp"]),
        p["UA"] / (p["V"] * p["rho"] * p["Cp"]),
        p["q"] / p["V"],
    )
    A = np.array(
        [
            [-flow - k, -dk * p["Ca"]],
            [heat * k, -flow + heat * dk * p["Ca"] - cool],
        ]
    )
    return A, np.array([[0.0], [cool]])


def unstable(dt: float = 0.05) -> LTIPlant:
    """Open-loop unstable reactor temperature: ``k e^(-theta s) / (tau s - 1)``, minutes.

    The exothermic CSTR of :data:`EXOTHERMIC_CSTR` at its middle steady state (``Ca =
    0.5 mol/L``, ``T = 350 K``, coolant ``Tc = 300 K``), where heat generation outruns
    removal: linearised, its poles are ``+2.83`` and ``-0.454`` per minute. The
    first-order unstable reduction of the coolant-to-temperature loop keeps the unstable
    pole and the unstable mode's residue ``r``: ``tau = 1 / 2.83 = 0.353 min``, ``k =
    r tau = 1.09`` K/K; the thermocouple adds one sample of dead time. ``u``: coolant
    temperature minus 300 K in [-10, 10], ``y``: reactor temperature minus 350 K in
    [-5, 5], ``dt = 0.05 min`` (3 s, a sixth of ``tau``). Left alone at rest the
    temperature doubles its deviation every 0.25 min.

    Examples
    --------
    >>> p = unstable()
    >>> p.unstable, round(float(p.dc_gain[0, 0]), 2), p.input_delay
    (True, -1.09, [1])
    """
    A, B = _cstr_jacobian(EXOTHERMIC_CSTR)
    w, v = np.linalg.eig(A)
    i = int(np.argmax(w.real))
    left = np.linalg.inv(v)[i]  # left eigenvector, scaled so that left @ v[:, i] = 1
    residue = float((np.array([0.0, 1.0]) @ v[:, i]) * (left @ B[:, 0]))  # C v w' B
    tau = 1.0 / float(w[i].real)
    p = LTIPlant.from_control(
        control.tf([residue * tau], [tau, -1.0]),
        dt=dt,
        u_bounds=(-10.0, 10.0),
        y_bounds=(-5.0, 5.0),
        name="unstable",
        u_labels=["coolant temperature - 300 K [K]"],
        y_labels=["reactor temperature - 350 K [K]"],
        time_unit="min",
    )
    return p.with_input_delay(1)


#: Wood & Berry (1973) column: gains, time constants (min) and dead times (min).
WOOD_BERRY = {
    "gain": [[12.8, -18.9], [6.6, -19.4]],
    "tau": [[16.7, 21.0], [10.9, 14.4]],
    "dead_time": [[1, 3], [7, 3]],
}


def wood_berry() -> LTIPlant:
    """The Wood-Berry binary distillation column (Wood & Berry, 1973), dt 1 min.

    ``G_ij = k_ij e^(-theta_ij s) / (tau_ij s + 1)`` (:data:`WOOD_BERRY`), each element
    discretised by zero-order hold with its own dead time (1 to 7 samples), realised
    minimally. Deviation variables around the operating point: reflux and steam
    ``u`` in [-0.5, 0.5] lb/min, top and bottom compositions ``y`` in [-2, 2] mol %.
    """
    dt = 1.0
    num, den = [], []
    for i in range(2):
        num.append([]), den.append([])
        for j in range(2):
            k, tau = WOOD_BERRY["gain"][i][j], WOOD_BERRY["tau"][i][j]
            a = float(np.exp(-dt / tau))
            d = WOOD_BERRY["dead_time"][i][j]
            num[i].append([k * (1 - a)])
            den[i].append([1.0, -a] + [0.0] * d)  # k(1-a) z^-(d+1) / (1 - a z^-1)
    sys = control.minreal(control.ss(control.tf(num, den, dt=dt)), verbose=False)
    return LTIPlant.from_control(
        sys,
        u_bounds=(-0.5, 0.5),
        y_bounds=(-2.0, 2.0),
        name="wood_berry",
        u_labels=["reflux R [lb/min]", "steam S [lb/min]"],
        y_labels=["top composition x_D [mol %]", "bottom composition x_B [mol %]"],
        time_unit="min",
    )


#: Johansson (2000), "The quadruple-tank process", IEEE Trans. Control Syst. Technol. 8(3),
#: Tables I and II: tank areas and outlet areas (cm^2), the level sensors' gain (V/cm), g
#: (cm/s^2), and per operating point the levels (cm), pump gains (cm^3/(V s)) and valve
#: splits gamma at the pump voltages ``v0`` (V).
QUADRUPLE_TANK = {
    "A": (28.0, 32.0, 28.0, 32.0),
    "a": (0.071, 0.057, 0.071, 0.057),
    "kc": 0.5,
    "g": 981.0,
    "minimum_phase": {
        "h0": (12.4, 12.7, 1.8, 1.4),
        "k": (3.33, 3.35),
        "gamma": (0.70, 0.60),
        "v0": (3.00, 3.00),
    },
    "non_minimum_phase": {
        "h0": (12.6, 13.0, 4.8, 4.9),
        "k": (3.14, 3.29),
        "gamma": (0.43, 0.34),
        "v0": (3.15, 3.15),
    },
}


def _quadruple_tank(point: str, name: str, dt: float) -> LTIPlant:
    """The linearised quadruple tank of Johansson (2000) at one operating point: his mass
    balances linearised (the upper tank of each side fed by the other side's pump, so
    ``G_12`` carries pump 2's gain, where the paper's eq 3 writes ``c_1``)."""
    q, op = QUADRUPLE_TANK, QUADRUPLE_TANK[point]
    A, a, h0 = q["A"], q["a"], op["h0"]
    T = [A[i] / a[i] * float(np.sqrt(2.0 * h0[i] / q["g"])) for i in range(4)]  # s
    (k1, k2), (g1, g2) = op["k"], op["gamma"]
    Ac = np.array(
        [
            [-1 / T[0], 0.0, A[2] / (A[0] * T[2]), 0.0],
            [0.0, -1 / T[1], 0.0, A[3] / (A[1] * T[3])],
            [0.0, 0.0, -1 / T[2], 0.0],
            [0.0, 0.0, 0.0, -1 / T[3]],
        ]
    )
    Bc = np.array(
        [
            [g1 * k1 / A[0], 0.0],
            [0.0, g2 * k2 / A[1]],
            [0.0, (1 - g2) * k2 / A[2]],
            [(1 - g1) * k1 / A[3], 0.0],
        ]
    )
    Cc = np.array([[q["kc"], 0.0, 0.0, 0.0], [0.0, q["kc"], 0.0, 0.0]])
    return LTIPlant.from_control(
        control.ss(Ac, Bc, Cc, np.zeros((2, 2))),
        dt=dt,
        u_bounds=(-3.0, 3.0),
        y_bounds=(-2.0, 2.0),
        name=name,
        u_labels=["pump 1 voltage [V]", "pump 2 voltage [V]"],
        y_labels=["level 1 sensor [V]", "level 2 sensor [V]"],
    )


def quadruple_tank(dt: float = 10.0) -> LTIPlant:
    """Johansson's quadruple tank (2000) at its minimum-phase operating point P-, 2x2.

    Deviation variables around the operating point of :data:`QUADRUPLE_TANK`: the two pump
    voltages ``u`` in [-3, 3] V around 3 V, the two lower levels' sensor voltages ``y`` in
    [-2, 2] V (0.5 V/cm, so +-4 cm around 12.4 and 12.7 cm). The nonlinear mass balances
    linearised at the point (time constants 62, 90, 23 and 30 s), discretised by
    zero-order hold at ``dt`` seconds. Valve splits gamma 0.70 and 0.60: each pump feeds
    mostly its own lower tank, the transmission zero is in the left half plane.

    Examples
    --------
    >>> p = quadruple_tank()
    >>> [[round(float(v), 2) for v in row] for row in p.dc_gain]
    [[2.61, 1.5], [1.41, 2.84]]
    """
    return _quadruple_tank("minimum_phase", "quadruple_tank", dt)


def quadruple_tank_nmp(dt: float = 10.0) -> LTIPlant:
    """The quadruple tank at its non-minimum-phase operating point P+ (Johansson 2000).

    As :func:`quadruple_tank`, at levels 12.6 and 13.0 cm (time constants 63, 91, 39 and
    56 s) with valve splits 0.43 and 0.34: most of each pump's flow goes to the upper tank
    on the other side, so a transmission zero lies in the right half plane (the hard
    point: the diagonal pairing's RGA is negative).

    Examples
    --------
    >>> float(quadruple_tank_nmp().dc_gain.det()) < 0
    True
    """
    return _quadruple_tank("non_minimum_phase", "quadruple_tank_nmp", dt)


#: The LTI catalogue: name -> factory (:data:`torchrl_pc.plants.registry.PLANTS` adds the
#: nonlinear processes).
LTI_PLANTS = {
    "paper_machine": paper_machine,
    "distillation_column": distillation_column,
    "fopdt": fopdt,
    "sopdt": sopdt,
    "lag_dominant": lag_dominant,
    "delay_dominant": delay_dominant,
    "inverse_response": inverse_response,
    "integrating": integrating,
    "unstable": unstable,
    "wood_berry": wood_berry,
    "quadruple_tank": quadruple_tank,
    "quadruple_tank_nmp": quadruple_tank_nmp,
}
