"""Nonlinear processes with their sources, parameters, bounds and sample times.

- :func:`cstr`: the exothermic CSTR of pc-gym's ``cstr`` model (Seborg's first-order
  reaction ``A -> B`` with a cooling jacket), pc-gym's parameters, input box and sample
  time, so results compare with pc-gym's.
- :func:`four_tank`, :func:`four_tank_nmp`: Johansson's quadruple tank (IEEE TCST 8(3),
  2000), his nonlinear mass balances at the minimum-phase point P- and the
  non-minimum-phase point P+ (the linear :func:`~torchrl_pc.plants.quadruple_tank` is their
  linearisation).
"""

from __future__ import annotations

import torch

from torchrl_pc.plants.catalogue import EXOTHERMIC_CSTR, QUADRUPLE_TANK
from torchrl_pc.plants.nonlinear import NonlinearPlant

__all__ = [
    "cstr",
    "four_tank",
    "four_tank_nmp",
    "van_de_vusse",
    "VAN_DE_VUSSE",
    "NONLINEAR_PLANTS",
    "PCGYM_CSTR_TASK",
]

#: pc-gym's CSTR case study (its paper's ``cstr_train.py``): 60 samples over 26 minutes,
#: coolant temperature in [295, 302] K, a concentration setpoint of 0.85, 0.9, then 0.87
#: mol/L for 20 samples each, from ``x0 = [Ca, T] = [0.8, 330]``.
PCGYM_CSTR_TASK = {
    "tsim": 26.0,
    "N": 60,
    "u_bounds": (295.0, 302.0),
    "setpoints": (0.85, 0.9, 0.87),
    "x0": (0.8, 330.0),
}


def _cstr_rhs(p: dict):
    flow = p["q"] / p["V"]
    heat = p["mdelH"] / (p["rho"] * p["Cp"])
    cool = p["UA"] / (p["rho"] * p["Cp"] * p["V"])

    def f(x, u):
        ca, temp, tc = x[:, 0:1], x[:, 1:2], u[:, 0:1]
        rate = p["k0"] * torch.exp(-p["EoverR"] / temp) * ca
        return torch.cat(
            [
                flow * (p["Caf"] - ca) - rate,
                flow * (p["Tf"] - temp) + heat * rate + cool * (tc - temp),
            ],
            -1,
        )

    return f


def cstr(tc_op: float = 298.5, substeps: int | str = "auto") -> NonlinearPlant:
    """The exothermic CSTR of pc-gym's ``cstr`` (its parameters: :data:`EXOTHERMIC_CSTR`).

    States ``[Ca, T]`` (mol/L, K), input the coolant temperature ``Tc`` in [295, 302] K
    (pc-gym's action box), output ``Ca`` in [0.7, 1.0] mol/L (pc-gym's observation box),
    sample time 26/60 min (pc-gym's case study: 60 samples over 26 min). The operating
    point is the rest state on the low-conversion branch under ``tc_op`` (default the
    middle of the input box). Across the box the rest concentration runs from 0.93 to
    0.83 mol/L and the local gain ``dCa/dTc`` grows about fivefold toward the hot end (the
    branch folds at 303.2 K, where the reactor runs away to the hot branch).

    Examples
    --------
    >>> p = cstr()
    >>> [round(v, 3) for v in p.output_range()]
    [0.835, 0.927]
    """
    return NonlinearPlant.at_rest(
        _cstr_rhs(EXOTHERMIC_CSTR),
        [0],
        u_op=[tc_op],
        x_guess=[0.9, 320.0],
        dt=PCGYM_CSTR_TASK["tsim"] / PCGYM_CSTR_TASK["N"],
        substeps=substeps,
        u_bounds=PCGYM_CSTR_TASK["u_bounds"],
        y_bounds=(0.7, 1.0),
        name="cstr",
        time_unit="min",
        u_labels=["coolant temperature Tc [K]"],
        y_labels=["concentration Ca [mol/L]"],
    )


def _four_tank_rhs(point: str):
    q, op = QUADRUPLE_TANK, QUADRUPLE_TANK[point]
    area = torch.tensor(q["A"], dtype=torch.float64)
    outlet = torch.tensor(q["a"], dtype=torch.float64)
    (k1, k2), (g1, g2) = op["k"], op["gamma"]
    two_g = 2.0 * q["g"]
    # inflow per volt into tanks 1..4: pump 1 feeds tanks 1 and 4, pump 2 tanks 2 and 3
    feed = torch.tensor(
        [[g1 * k1, 0.0], [0.0, g2 * k2], [0.0, (1 - g2) * k2], [(1 - g1) * k1, 0.0]],
        dtype=torch.float64,
    )

    def f(x, u):
        out = outlet * torch.sqrt(two_g * x.clamp(min=0.0))  # cm^3/s through each outlet
        inflow = u @ feed.T
        from_above = torch.cat([out[:, 2:4], torch.zeros_like(out[:, 2:4])], -1)
        return (inflow + from_above - out) / area

    return f


def _four_tank(point: str, name: str, dt: float, substeps: int | str) -> NonlinearPlant:
    kc, op = QUADRUPLE_TANK["kc"], QUADRUPLE_TANK[point]
    return NonlinearPlant.at_rest(
        _four_tank_rhs(point),
        lambda x: kc * x[:, 0:2],
        u_op=list(op["v0"]),
        x_guess=list(op["h0"]),
        dt=dt,
        substeps=substeps,
        u_bounds=(1.0, 5.0),
        y_bounds=(2.0, 10.0),
        name=name,
        time_unit="s",
        u_labels=["pump 1 [V]", "pump 2 [V]"],
        y_labels=["level 1 [V]", "level 2 [V]"],
    )


def four_tank(dt: float = 10.0, substeps: int | str = "auto") -> NonlinearPlant:
    """Johansson's quadruple tank, nonlinear, at its minimum-phase point P- (2x2).

    States: the four levels ``h1..h4`` [cm]; inputs: the pump voltages in [1, 5] V (3 V
    at the point); outputs: the lower levels' sensors ``0.5 h1``, ``0.5 h2`` in [2, 10] V
    (4-20 cm). Mass balances with Torricelli outflows ``a_i sqrt(2 g h_i)``, parameters
    :data:`~torchrl_pc.plants.catalogue.QUADRUPLE_TANK`; a level's outflow, and so its
    local gain and time constant, scale with ``sqrt(h)``.

    Examples
    --------
    >>> p = four_tank()
    >>> [round(v, 2) for v in p.operating_point.x.tolist()]
    [12.26, 12.78, 1.63, 1.41]
    """
    return _four_tank("minimum_phase", "four_tank", dt, substeps)


def four_tank_nmp(dt: float = 10.0, substeps: int | str = "auto") -> NonlinearPlant:
    """The nonlinear quadruple tank at its non-minimum-phase point P+ (Johansson 2000):
    valve splits 0.43 and 0.34, 3.15 V on each pump; as :func:`four_tank` otherwise."""
    return _four_tank("non_minimum_phase", "four_tank_nmp", dt, substeps)


#: The isothermal van de Vusse reactor (A -> B -> C, 2 A -> D; van de Vusse 1964) with the
#: rate constants of Kantor (1989) and Sistu & Bequette (1995), as in Bequette, *Process
#: Control: Modeling, Design and Simulation* (2003): ``k1`` and ``k2`` [1/min], ``k3``
#: [L/(mol min)], feed concentration ``Caf`` [mol/L], operating dilution rate ``D_op``
#: (F/V) [1/min], where Ca = 3 and Cb = 1.117 mol/L.
VAN_DE_VUSSE = {"k1": 5.0 / 6.0, "k2": 5.0 / 3.0, "k3": 1.0 / 6.0, "Caf": 10.0, "D_op": 4.0 / 7.0}


def _van_de_vusse_rhs(p: dict):
    k1, k2, k3, caf = p["k1"], p["k2"], p["k3"], p["Caf"]

    def f(x, u):
        ca, cb, dil = x[:, 0:1], x[:, 1:2], u[:, 0:1]
        return torch.cat(
            [dil * (caf - ca) - k1 * ca - k3 * ca * ca, -dil * cb + k1 * ca - k2 * cb], -1
        )

    return f


def van_de_vusse(dt: float = 0.1, substeps: int | str = "auto") -> NonlinearPlant:
    """The isothermal van de Vusse reactor (parameters :data:`VAN_DE_VUSSE`): the product
    concentration Cb controlled by the dilution rate, a plant with input multiplicity.

    States ``[Ca, Cb]`` (mol/L), input the dilution rate ``D = F/V`` in [0.1, 1.0] 1/min,
    output ``Cb`` in [0.3, 1.3] mol/L, sample time 0.1 min; operating point ``D = 4/7``
    (Cb = 1.117). The rest concentration ``Cb`` rises with ``D`` to a peak of 1.266 mol/L
    at ``D = 1.29`` and falls beyond it (two dilution rates give each Cb between 1.10 and
    1.266: input multiplicity); the box keeps to the rising side, where the local gain
    still falls twentyfold, from 2.6 at its bottom to 0.12 at its top (0.58 at the
    operating point), and the linearisation has a right-half-plane zero (at +2.8 1/min at
    the operating point): inverse response.

    Examples
    --------
    >>> p = van_de_vusse()
    >>> [round(v, 3) for v in p.operating_point.x.tolist()]
    [3.0, 1.117]
    """
    vdv = VAN_DE_VUSSE
    return NonlinearPlant.at_rest(
        _van_de_vusse_rhs(vdv),
        [1],
        u_op=[vdv["D_op"]],
        x_guess=[3.0, 1.1],
        dt=dt,
        substeps=substeps,
        u_bounds=(0.1, 1.0),
        y_bounds=(0.3, 1.3),
        name="van_de_vusse",
        time_unit="min",
        u_labels=["dilution rate F/V [1/min]"],
        y_labels=["concentration Cb [mol/L]"],
    )


#: Nonlinear catalogue: name -> factory.
NONLINEAR_PLANTS = {
    "cstr": cstr,
    "four_tank": four_tank,
    "four_tank_nmp": four_tank_nmp,
    "van_de_vusse": van_de_vusse,
}
