"""The bounded deadbeat law: the time-optimal reference for first-order SISO plants."""

from __future__ import annotations

import torch

from torchrl_pc.plants.lti import LTIPlant
from torchrl_pc.validation import ValidationError

__all__ = ["DeadbeatController"]


class DeadbeatController:
    """``u = clip((y_set - a y) / b, u_low, u_high)`` for ``y[t+1] = a y[t] + b u[t]``.

    Reaches the setpoint in one step when the bounds allow, otherwise moves as
    fast as they do. Works on observations in the env's default layout
    ``[y, y_set, ...]`` (measured output first, then setpoint).

    Parameters
    ----------
    plant : LTIPlant
        First-order SISO (``n_x = n_u = n_y = 1``, ``D = 0``).
    """

    def __init__(self, plant: LTIPlant):
        if (plant.n_x, plant.n_u, plant.n_y) != (1, 1, 1) or float(plant.D.abs().sum()) != 0:
            raise ValidationError(
                "the deadbeat law here is for first-order SISO plants without feedthrough, got "
                f"n_x={plant.n_x}, n_u={plant.n_u}, n_y={plant.n_y}"
            )
        c = float(plant.C[0, 0])
        self.a = float(plant.A[0, 0])
        self.b = float(plant.B[0, 0]) * c  # output equation: y+ = a y + (c b) u
        self.low, self.high = float(plant.u_bounds.low[0]), float(plant.u_bounds.high[0])

    def __call__(self, obs: torch.Tensor) -> torch.Tensor:
        y, y_set = obs[:, :1].double(), obs[:, 1:2].double()
        return ((y_set - self.a * y) / self.b).clamp(self.low, self.high)
