"""The interlock of a plant that can run away (``ProcessControlEnv(trip=...)``).

A copy whose (noise-free) output leaves the output box widened by ``trip`` times its range
on each side trips. That step terminates its episode with what staying at that error to the
end would have earned, ``-sum_i |e_i| (1 + g + ... + g^(n - 1))`` over the ``n`` steps left
(this one included) with ``g`` the discount, so running away never pays; the tripped copy's
plant then holds still until its reset, so an evaluation episode that runs on stays finite.
A nonlinear plant's copy stops where it crossed the interlock's box, and one whose
integration turned non-finite (``diverged``) trips too, held at its last finite state.
"""

from __future__ import annotations

import torch

__all__ = ["Interlock"]


class Interlock:
    """Trips copies whose output leaves ``[y_low - trip r, y_high + trip r]`` (``r`` the
    output range); ``discount`` in (0, 1] discounts the penalty (the learner's ``gamma``
    keeps it on the scale of the critic's values). ``clamp``: a copy stops at the box it
    crossed (a nonlinear plant) instead of where its step took it. The env checks the
    arguments."""

    def __init__(self, trip: float, y_low, y_high, *, discount: float = 1.0, clamp: bool = False):
        wide = float(trip) * (y_high - y_low)
        self.low, self.high = y_low - wide, y_high + wide
        self.discount, self.clamp = float(discount), clamp

    def check(self, x, y, x_prev, y_prev, tripped, diverged=None):
        """The step's ``(x, y, trips, tripped)``: tripped copies held still, copies out of the
        box (or ``diverged``) tripping now (``trips``), and every copy tripped so far."""
        x = torch.where(tripped, x_prev, x)
        y = torch.where(tripped, y_prev, y)
        out = ((y < self.low) | (y > self.high)).any(-1, keepdim=True)
        if diverged is not None:  # held at its last state, and stopped by the interlock
            out = out | diverged
        if self.clamp:  # a runaway stops where it crossed the interlock's box
            new = out & ~tripped
            x = torch.where(new, x_prev, x)
            y = torch.where(new, torch.minimum(torch.maximum(y, self.low), self.high), y)
        return x, y, out & ~tripped, tripped | out

    def penalty(self, reward, err, trips, t, max_steps: int):
        """``reward`` with the tripping copies' replaced by the reward of staying at their
        error ``err`` for the ``max_steps - t`` steps left (at least this one)."""
        left = (max_steps - t).clamp(min=1).to(reward.dtype)
        g = self.discount
        steps = left if g == 1.0 else (1.0 - g**left) / (1.0 - g)
        return torch.where(trips, -err.abs().sum(-1, keepdim=True) * steps, reward)
