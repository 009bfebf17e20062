"""Baselines as industry runs them on a noisy loop, tuned to a scenario's stated noise.

The plain baselines of :func:`~torchrl_pc.evaluation.report.controllers_for` act on the
measurement as it comes (the MPC's Kalman filter has fixed covariances, the PI none).
On a noisy loop an engineer would not run them so: the transmitter's noise variance is
on its datasheet, and the estimator and the filter are set from it. This module builds,
for one scenario, from what the scenario *states* (never from its realised noise):

``MPC + KF (input d)`` / ``MPC + KF (output d)``
    The same constrained MPC on the offset-free augmented model with the disturbance
    state at the input (an unmeasured load) or at the output, its steady-state Kalman
    filter set from the stated covariances: ``V`` = the output noise variance, ``W_x``
    from the input noise variance through ``B``, ``W_d`` = the stated random-walk load
    variance. Where the scenario states no load variance, ``W_d`` is the design knob
    of offset-free MPC (how fast the estimate follows an unmodelled load): picked from
    ``LOAD_DRIFTS`` (the load's per-sample standard deviation as a fraction of the input,
    or output, range) by the lowest mean IAE under the tuning seeds, as below.
    Noise-free scenarios use ``V = (MEAS_FLOOR x y range)^2``.
``PI (SIMC) + filter``
    SIMC PI retuned for a first-order measurement filter ``T_f`` (the filter lag counts
    in the effective delay), ``T_f`` picked from ``FILTER_TAUS`` (in samples) by the
    lowest mean IAE on the scenario's own episodes under *tuning* noise seeds
    (``TUNING_SEEDS``), disjoint from the seeds it is evaluated on; ``T_f = 0`` (no
    filter) on a noise-free scenario.

Examples
--------
>>> from torchrl_pc.evaluation.scenarios import scenarios_for
>>> from torchrl_pc.plants import paper_machine
>>> plant = paper_machine()
>>> sorted(estimator_baselines(plant, scenarios_for(plant)["nominal"], horizon=10))
['MPC + KF (input d)', 'MPC + KF (output d)', 'PI (SIMC) + filter']
>>> walk = scenarios_for(plant)["process_noise_walk"]
>>> mpc = estimator_baselines(plant, walk, horizon=10)["MPC + KF (input d)"]
>>> mpc.disturbance_var == walk.load_walk_var[0], mpc.meas_noise_var == walk.output_noise_var
(True, True)
"""

from __future__ import annotations

import dataclasses

from torchrl_pc.baselines import MPCController, PIController
from torchrl_pc.baselines.operating_point import linear_mpc, linear_pi, unwrap
from torchrl_pc.plants.lti import LTIPlant

__all__ = [
    "estimator_baselines",
    "stated_noise",
    "tune_pi_filter",
    "describe_tuning",
    "LOAD_DRIFTS",
    "MEAS_FLOOR",
    "FILTER_TAUS",
    "TUNING_SEEDS",
]

#: Candidate per-sample standard deviations of the load the estimator assumes where the
#: scenario states none, as fractions of the input (or output) range.
LOAD_DRIFTS = (1e-5, 1e-4, 1e-3, 1e-2)
#: Measurement noise standard deviation assumed on a noise-free scenario, as a fraction
#: of the output range (the Kalman filter needs ``V > 0``).
MEAS_FLOOR = 1e-3
#: Candidate measurement filter time constants, in samples (0: no filter).
FILTER_TAUS = (0.0, 0.5, 1.0, 2.0, 4.0, 8.0)
#: Noise seeds the PI filter is tuned on (the scenarios evaluate on 0-4).
TUNING_SEEDS = (100, 101)


def stated_noise(scenario) -> dict:
    """What a scenario states about its noise: ``output_noise_var``, ``input_noise_var``
    and ``load_walk_var`` (per input, or ``None``)."""
    return {
        "output_noise_var": scenario.output_noise_var,
        "input_noise_var": scenario.input_noise_var,
        "load_walk_var": scenario.load_walk_var,
    }


def _lowest_iae(plant: LTIPlant, scenario, candidates: dict):
    """The candidate controller (name -> controller) with the lowest mean IAE on
    ``scenario``'s episodes under the tuning seeds (its own episodes when noise-free)."""
    from torchrl_pc.evaluation.scenarios import run_scenario

    if scenario.noisy:
        scenario = dataclasses.replace(scenario, noise_seeds=list(TUNING_SEEDS))
    iae = {
        k: run_scenario(scenario, c, plant)["summary"]["mean_iae"] for k, c in candidates.items()
    }
    best = min(iae, key=iae.get)
    return best, candidates[best]


def _mpc(plant: LTIPlant, scenario, where: str, horizon: int) -> MPCController:
    noise = stated_noise(scenario)
    y_range = float(plant.y_bounds.range.max())
    kw = {
        "horizon": horizon,
        "disturbance_model": where,
        "meas_noise_var": noise["output_noise_var"] or (MEAS_FLOOR * y_range) ** 2,
        "input_noise_var": noise["input_noise_var"],
    }
    if where == "input" and noise["load_walk_var"] is not None:
        return linear_mpc(plant, disturbance_var=max(noise["load_walk_var"]), **kw)
    rng = float((plant.u_bounds if where == "input" else plant.y_bounds).range.max())
    cands = {f: linear_mpc(plant, disturbance_var=(f * rng) ** 2, **kw) for f in LOAD_DRIFTS}
    return _lowest_iae(plant, scenario, cands)[1]


def tune_pi_filter(plant: LTIPlant, scenario, *, taus=FILTER_TAUS) -> float:
    """The filter time constant (plant time) of the SIMC PI with the lowest mean IAE on
    ``scenario``'s episodes under the :data:`TUNING_SEEDS`; 0 on a noise-free scenario. On
    an unstable plant only the filters SIMC's rule can still stabilise it with compete."""
    if not scenario.noisy:
        return 0.0
    cands = {}
    for k in taus:
        try:
            cands[k * plant.dt] = _pi(plant, k * plant.dt)
        except ValueError:  # a filter too slow for SIMC to stabilise an unstable loop
            if not plant.unstable or not cands:
                raise
    return _lowest_iae(plant, scenario, cands)[0]


def _pi(plant: LTIPlant, filter_tau: float) -> PIController:
    return linear_pi(plant, filter_tau=filter_tau)


def estimator_baselines(plant: LTIPlant, scenario, *, horizon: int) -> dict:
    """The estimator baselines of this module for ``scenario`` (name -> controller)."""
    out = {}
    if plant.n_u == plant.n_y:
        out["MPC + KF (input d)"] = _mpc(plant, scenario, "input", horizon)
    if not plant.integrating:  # there the output disturbance is not detectable
        out["MPC + KF (output d)"] = _mpc(plant, scenario, "output", horizon)
    out["PI (SIMC) + filter"] = _pi(plant, tune_pi_filter(plant, scenario))
    return out


def describe_tuning(controllers: dict) -> str:
    """One line stating what the estimator baselines in ``controllers`` were tuned to."""
    parts = []
    for name, c in controllers.items():
        c = unwrap(c)
        if isinstance(c, MPCController) and name.startswith("MPC + KF"):
            parts.append(f"{name}: V = {c.meas_noise_var:.3g}, W_d = {c.disturbance_var:.3g}")
        elif isinstance(c, PIController) and name == "PI (SIMC) + filter":
            parts.append(f"{name}: T_f = {c.filter_tau:g} {c.plant.time_unit}")
    return "; ".join(parts)
