"""Named plants of the paper, each with its default input and output bounds."""

from __future__ import annotations

import control
import numpy as np

from torchrl_pc.plants.lti import LTIPlant

__all__ = ["paper_machine", "distillation_column", "make_plant", "PLANTS", "DISTILLATION_GAINS"]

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
        raise ValueError(f"tau must be a finite positive time constant, got {tau}")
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
        time_unit="min",
    )


#: Catalogue of named plants: name -> factory.
PLANTS = {"paper_machine": paper_machine, "distillation_column": distillation_column}


def make_plant(name: str, **kwargs) -> LTIPlant:
    """Build a catalogue plant by name (see :data:`PLANTS`)."""
    try:
        factory = PLANTS[name]
    except KeyError:
        raise ValueError(f"unknown plant {name!r}; the catalogue has {sorted(PLANTS)}") from None
    return factory(**kwargs)
