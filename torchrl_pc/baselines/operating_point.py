"""Linear controllers on a nonlinear plant, as an engineer deploys them.

A linear controller (SIMC PI, MPC + Kalman filter) is designed on the plant's linear model
at one operating point (:meth:`~torchrl_pc.plants.nonlinear.NonlinearPlant.linearize`),
whose signals are deviations from that point. :class:`AtOperatingPoint` runs it on the
plant's own signals: it subtracts the point's output from the measured output and the
setpoint, and adds the point's input to the controller's move. For an LTI plant the model
is the plant and nothing is shifted.
"""

from __future__ import annotations

import torch

from torchrl_pc.baselines.pi import PIController, diagonal_pairing_ok
from torchrl_pc.plants.lti import LTIPlant
from torchrl_pc.plants.nonlinear import NonlinearPlant

__all__ = ["AtOperatingPoint", "design_model", "on_plant", "unwrap", "linear_mpc", "linear_pi"]


def design_model(plant) -> LTIPlant:
    """The LTI model a linear controller of ``plant`` is designed on: the plant itself, or
    a nonlinear plant's linearisation at its nominal operating point."""
    return plant.linear if isinstance(plant, NonlinearPlant) else plant


class AtOperatingPoint:
    """A controller designed in deviation variables, run on absolute signals.

    Parameters
    ----------
    controller : callable
        ``obs -> u`` in the linear model's variables, observation layout ``[y, y_set, ...]``
        (as :class:`~torchrl_pc.baselines.pi.PIController` and
        :class:`~torchrl_pc.baselines.mpc.MPCController` read it), with ``reset``.
    y_op, u_op : tensor
        The operating point's output ``[n_y]`` and input ``[n_u]``.

    Examples
    --------
    >>> from torchrl_pc.baselines import PIController
    >>> from torchrl_pc.plants import cstr
    >>> plant = cstr()
    >>> pi = on_plant(lambda model: PIController(model, tuning="simc"), plant)
    >>> op = plant.operating_point
    >>> obs = torch.cat([op.y, op.y]).unsqueeze(0)  # at rest at the point, setpoint there
    >>> round(float(pi(obs)), 6) == round(float(op.u), 6)
    True
    """

    def __init__(self, controller, y_op: torch.Tensor, u_op: torch.Tensor):
        self.controller = controller
        self.y_op = torch.as_tensor(y_op, dtype=torch.float64)
        self.u_op = torch.as_tensor(u_op, dtype=torch.float64)

    def reset(self, n_envs: int | None = None) -> None:
        self.controller.reset(n_envs)

    def __call__(self, obs: torch.Tensor) -> torch.Tensor:
        n = self.y_op.numel()
        shifted = obs.double().clone()
        shifted[:, :n] -= self.y_op
        shifted[:, n : 2 * n] -= self.y_op
        return torch.as_tensor(self.controller(shifted), dtype=torch.float64) + self.u_op

    def __getattr__(self, name):  # the wrapped controller's tuning (kc, ti, N, ...)
        if name == "controller":
            raise AttributeError(name)
        return getattr(self.controller, name)


def on_plant(factory, plant):
    """``factory(model)`` (a controller built on an LTI model) for ``plant``: on an LTI plant
    the controller itself, on a nonlinear one designed on its linearisation and wrapped in
    :class:`AtOperatingPoint`."""
    if not isinstance(plant, NonlinearPlant):
        return factory(plant)
    model = plant.linear
    op = model.operating_point
    return AtOperatingPoint(factory(model), op.y, op.u)


def unwrap(controller):
    """The controller inside an :class:`AtOperatingPoint` (itself otherwise): what its
    tuning is read from."""
    return controller.controller if isinstance(controller, AtOperatingPoint) else controller


def linear_mpc(plant, **kwargs):
    """The MPC + Kalman filter of ``plant`` (``kwargs`` as
    :class:`~torchrl_pc.baselines.mpc.MPCController`'s): on a nonlinear plant designed on
    its linearisation, with weights relative to the boxes (``scaled=True``: a reactor's
    kelvins and mol/L differ by orders), and run at the operating point."""
    from torchrl_pc.baselines.mpc import MPCController

    scaled = isinstance(plant, NonlinearPlant)
    return on_plant(lambda model: MPCController(model, scaled=scaled, **kwargs), plant)


def linear_pi(plant, **kwargs):
    """The SIMC PI of ``plant`` as an engineer deploys it (``kwargs`` as
    :class:`~torchrl_pc.baselines.pi.PIController`'s, ``tuning="simc"``): on a square
    MIMO plant decentralised on the diagonal pairing where the steady-state RGA allows it
    (:func:`~torchrl_pc.baselines.pi.diagonal_pairing_ok`), else on the static decoupler
    ``G(1)^-1``, unless ``decouple`` is given; on a nonlinear plant designed on its
    linearisation and run at the operating point.

    A static decoupler does not decouple the transients: on the quadruple tank (RGA 1.4 on
    the diagonal) the decoupled SIMC loops chatter between the pump limits on the
    criterion's wide steps, where the diagonal pairing settles them.

    Examples
    --------
    >>> from torchrl_pc.plants import quadruple_tank, quadruple_tank_nmp
    >>> linear_pi(quadruple_tank()).decoupled, linear_pi(quadruple_tank_nmp()).decoupled
    (False, True)
    """
    if "decouple" not in kwargs:
        kwargs["decouple"] = plant.n_y == 1 or not diagonal_pairing_ok(design_model(plant))
    return on_plant(lambda model: PIController(model, tuning="simc", **kwargs), plant)
