"""Members of a nonlinear plant's family: the process as it really is, off its model.

A :class:`~torchrl_pc.plants.family.PlantFamily` of a
:class:`~torchrl_pc.plants.nonlinear.NonlinearPlant` varies the balances the way it varies
an LTI plant, in the terms a nonlinear model keeps:

========== ========================================================================
``gain``   input ``j`` acts as ``u_op_j + g_j (u_j - u_op_j)``: the actuator's gain around
           the operating point off by ``g_j`` (a valve characteristic or a heat-transfer
           coefficient the model has wrong); the operating point stays a rest point, the
           local gain of input ``j`` there scales by ``g_j``, and every other rest point
           needs a different input
``time``   ``dx/dt = f(x, u) / k``: every time constant of the process times ``k`` (a
           slower or faster process), its rest points unchanged
``delay``  input ``j`` enters the balances ``d_j`` samples after it is given
           (:attr:`~torchrl_pc.plants.NonlinearPlant.input_delay`: a transport lag the
           model left out)
========== ========================================================================

Each keeps the member a :class:`NonlinearPlant` of its own (:func:`member_plant`), so
everything that runs on the model runs on a member: rest points, linearisation, the
NMPC oracle given the true plant.

Examples
--------
>>> import torch
>>> from torchrl_pc.plants import cstr
>>> plant = cstr()
>>> true = member_plant(plant, gain=[1.2], time=0.6)
>>> bool(torch.equal(true.operating_point.x, plant.operating_point.x))  # the same rest point
True
>>> ratio = true.linear.dc_gain / plant.linear.dc_gain  # the local gain there, times 1.2
>>> round(float(ratio), 6)
1.2
"""

from __future__ import annotations

import torch

from torchrl_pc.validation import ValidationError

__all__ = ["ScaledModel", "member_plant"]

_F64 = torch.float64


class ScaledModel:
    """``f`` of a member: ``f(x, u_op + gain (u - u_op)) / time``.

    ``gain`` ``[n_u]`` (one member) or ``[N, n_u]`` (a row each), ``time`` a number or
    ``[N, 1]``. A class, not a closure, so a member plant pickles like its model.
    """

    def __init__(self, f, u_op: torch.Tensor, gain, time):
        self.f, self.u_op = f, u_op
        self.gain = torch.as_tensor(gain, dtype=_F64)
        self.time = torch.as_tensor(time, dtype=_F64)

    def __repr__(self) -> str:  # what tells a member from the model (criterion cache)
        return f"ScaledModel({self.f!r}, gain={self.gain.tolist()}, time={self.time.tolist()})"

    def __call__(self, x: torch.Tensor, u: torch.Tensor) -> torch.Tensor:
        return self.f(x, torch.addcmul(self.u_op, self.gain, u - self.u_op)) / self.time


def member_plant(plant, *, gain, time: float = 1.0, delay=None):
    """The member of ``plant``'s family with input gain scales ``gain`` ``[n_u]``, time
    scale ``time`` and dead time ``delay`` (samples per input; default the model's): a
    :class:`~torchrl_pc.plants.nonlinear.NonlinearPlant` with the same operating point,
    bounds, name and labels, its own ``substeps`` (``"auto"``: a faster member integrates
    with more) and no :attr:`source` (a run rebuilds the model, not a member)."""
    g = torch.as_tensor(gain, dtype=_F64).reshape(plant.n_u)
    delay = plant.input_delay if delay is None else [int(d) for d in delay]
    if bool((g == 1).all()) and float(time) == 1.0:  # the model's balances, delayed
        out = plant.replace(input_delay=delay)
        out.source = None
        return out
    f = ScaledModel(plant.f, plant.operating_point.u, g, float(time))
    try:
        out = plant.replace(f=f, substeps="auto", input_delay=delay)
    except ValidationError as err:
        raise ValidationError(
            f"the member of plant {plant.name!r} with input gain x{g.tolist()} and time "
            f"constants x{float(time):g}: {err}"
        ) from err
    out.source = None
    return out
