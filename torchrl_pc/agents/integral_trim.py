"""Offset-free deployment of a learned policy: an integrating trim on the setpoint it sees.

A feedforward policy ``u = pi(y, y_set, ...)`` has no integrator: whatever
steady error its training left stays. On the distillation column that error
is a droop along the plant's weak output direction (the learned steady input
reaches about 90 % of what the weak direction needs), and it is most of the
policy's IAE. The classical remedy is an outer integrating loop that shifts
the setpoint handed to the inner controller until the measured error is gone:

.. math::

    \\tilde y_{set,t} = y_{set,t} + z_t, \\qquad
    z_{t+1} = z_t + k \\, e_t \\, [\\,|e_t| \\le w\\,], \\qquad e_t = y_{set,t} - y_t

per output, with conditional integration (only while ``|e| <= w``, so the
transients of a setpoint change do not wind the trim up) and anti-windup at the
input bounds: given them, an increment that would push an input already at its
bound further out is not integrated (its direction read through ``G(1)^+``, how the
inputs follow the setpoint at rest), and the shifted setpoint may leave the output
box by up to one range, so a plant weaker than its model still gets the input it
needs. Without input bounds the shifted setpoint stays in the output box. The
policy is used as trained, and in steady state the error is zero whenever the
closed loop of policy and plant settles. The MPC it is compared with gets its
offset-free tracking the same way, from an integrating disturbance model.

The training loop can judge and select the actor inside the trim
(``eval.trim_gain``) and collect with it (``collector.trim``, through
:class:`TrimmedActor`): the critic still learns the bare actor's value
off-policy, but the replay buffer then holds offset-free steady states; what the
three together do on the column is measured in ``docs/benchmarks/baselines.md``.

Against unmeasured loads the window is the wrong gate: a load moves the output
further than the window, and the trim never starts. With ``hold`` set the gate is
time instead: the trim integrates once the setpoint has been constant for ``hold``
samples (an episode that starts more than ``window`` from its setpoint counts as a
setpoint step), so a setpoint transient is left to the policy and any later
deviation, a load's included, is integrated away. The training loop sets it for any
plant other than the paper's two (``eval.trim_gain`` and ``eval.trim_hold`` ``auto``,
:func:`auto_trim`): the hold is the plant-scaled criterion's band start (where a
bounded-input MPC has settled) and the gain ``dt / (2 theta)`` from the plant's FOPDT
fit, capped at 0.1: SIMC's integral-only rule (``tau_c = theta``) for a loop of unit
gain whose delay is the plant's effective delay, which is what the closed loop of the
policy and the plant looks like from the shifted setpoint.

It integrates the measured output, so measurement noise enters the trim: on
the paper machine under output noise 0.1 it raises the learned policy's IAE
(2.66 -> 9.5 with ``k = 0.2``); use it where the offset, not the noise,
dominates.
"""

from __future__ import annotations

import math
from collections.abc import Callable

import torch
from torch import nn
from torchrl_pc.validation import ValidationError

__all__ = ["IntegralTrim", "TrimmedActor", "trim_settings", "auto_trim"]

#: Largest gain per sample :func:`auto_trim` sets.
AUTO_GAIN_CAP = 0.1


def trim_settings(trim: dict, y_box=None, *, plant=None) -> dict:
    """Keyword arguments of :class:`IntegralTrim` from a recorded ``{"gain", "window",
    "hold"}`` (``summary.json``'s ``trim``; ``hold`` may be absent) and an output box
    (anything with ``low``/``high``).

    With ``plant`` (the model, with input bounds) the anti-windup is at the input bounds:
    ``u_low``/``u_high`` and the direction ``G(1)^+`` from the model, and the shifted
    setpoint's box widened by one output range on each side.
    """
    out = {"gain": trim["gain"], "window": trim["window"], "hold": trim.get("hold")}
    if y_box is not None:
        lo, hi = torch.as_tensor(y_box.low), torch.as_tensor(y_box.high)
        if plant is not None:
            lo, hi = lo - (hi - lo), hi + (hi - lo)
        out.update(y_low=lo, y_high=hi)
    if plant is not None:
        out.update(
            u_low=plant.u_bounds.low,
            u_high=plant.u_bounds.high,
            direction=torch.linalg.pinv(plant.loop_gain),
        )
    return out


def auto_trim(plant, *, band_from: int, family=None) -> dict:
    """The load-rejecting trim of ``plant``: ``{"gain", "hold"}`` (the window, the start
    test, is the config's ``eval.trim_window``).

    ``gain = min(0.1, dt / (2 theta))`` with ``theta`` the largest effective delay of
    the plant's loop fits (:func:`~torchrl_pc.baselines.pi.loop_fits`, at least ``dt``),
    ``hold = band_from`` (the solved
    criterion's band start).

    With a ``family`` (:class:`~torchrl_pc.plants.family.PlantFamily`, a controller for
    the plant as it may really be) the integrator is tuned for the family's worst member
    and starts sooner, so that the offsets a gain error leaves go early: ``theta`` grows by
    the largest dead-time offset, the gain is divided by the largest gain scale, and
    ``hold = ceil(band_from / 4)``: the nominal rule's later, stronger trim leaves a gain
    error's offset standing for the whole hold and cycles on the family's corners (the
    measurements are in docs/model_error.md).

    Examples
    --------
    >>> from torchrl_pc.plants import delay_dominant, fopdt
    >>> from torchrl_pc.plants.family import PlantFamily
    >>> auto_trim(delay_dominant(), band_from=22)
    {'gain': 0.0619, 'hold': 22}
    >>> fam = PlantFamily(fopdt(), gain=(0.7, 1.4), delay=(-1, 2))
    >>> auto_trim(fopdt(), band_from=60, family=fam)  # theta 3 + 2 samples, gain x1.4
    {'gain': 0.0713, 'hold': 15}
    """
    from torchrl_pc.baselines.pi import loop_fits

    theta = max(max(m["theta"] for m in loop_fits(plant)), plant.dt)
    scale, hold = 1.0, int(band_from)
    if family is not None:
        if family.delay is not None:
            theta += plant.dt * max(0, max(hi for _, hi in family.delay))
        if family.gain is not None:
            scale = max(hi for _, hi in family.gain)
        hold = math.ceil(band_from / 4)
    gain = min(AUTO_GAIN_CAP, plant.dt / (2.0 * theta * scale))
    return {"gain": round(gain, 4), "hold": hold}


class IntegralTrim:
    """Wrap ``policy(obs) -> action`` with an integrating setpoint trim (see the module).

    Parameters
    ----------
    policy : callable
        ``obs [E, obs_dim] -> action [E, n_u]``.
    layout : dict of str to slice
        The env's ``observation_layout``; needs ``y`` and ``y_set`` blocks
        (an ``error`` block, if present, is recomputed from the shifted setpoint).

    Keyword Arguments
    -----------------
    gain : float
        Integral gain ``k`` per sample, in ``(0, 1]``.
    window : float
        Integrate an output's error only while ``|e| <= window`` (> 0); with ``hold``,
        only the start test (see below).
    hold : int, optional
        Gate the integration by time instead: integrate every output once the setpoint
        has been constant for ``hold`` samples; an episode start more than ``window``
        from the setpoint counts as a setpoint step (one at rest integrates at once).
    y_low, y_high : tensor ``[n_y]``, optional
        Box the shifted setpoint is clamped to.
    u_low, u_high : tensor ``[n_u]``, optional
        Input bounds: anti-windup there (needs ``direction``). An input counts as at
        its bound within 0.1 % of its range.
    direction : tensor ``[n_u, n_y]``, optional
        How the inputs move with the setpoint at rest, ``G(1)^+`` of the model: an
        increment ``dz`` of the trim moves them by about ``direction @ dz``.

    Call :meth:`reset` (``run_episodes`` does) before each batch of episodes.

    Examples
    --------
    >>> layout = {"y": slice(0, 1), "y_set": slice(1, 2)}
    >>> droop = lambda obs: 0.9 * obs[:, 1:2]  # reaches 90 % of the setpoint
    >>> ctrl = IntegralTrim(droop, layout, gain=0.5, window=1.0)
    >>> ctrl.reset(1)
    >>> y = torch.zeros(1, 1)
    >>> for _ in range(50):
    ...     y = ctrl(torch.cat([y, torch.ones(1, 1)], -1))  # a plant y = u
    >>> round(float(y), 4)
    1.0
    """

    def __init__(
        self,
        policy: Callable[[torch.Tensor], torch.Tensor],
        layout: dict[str, slice],
        *,
        gain: float = 0.2,
        window: float = 0.1,
        y_low: torch.Tensor | None = None,
        y_high: torch.Tensor | None = None,
        hold: int | None = None,
        u_low: torch.Tensor | None = None,
        u_high: torch.Tensor | None = None,
        direction: torch.Tensor | None = None,
    ):
        for block in ("y", "y_set"):
            if block not in layout:
                raise ValidationError(
                    f"the trim needs the {block!r} block in the observation, have {list(layout)}"
                )
        if not 0.0 < gain <= 1.0:  # also False for NaN
            raise ValidationError(f"gain must be in (0, 1] per sample, got {gain}")
        if not window > 0.0:
            raise ValidationError(f"window must be > 0, got {window}")
        if hold is not None and (isinstance(hold, bool) or int(hold) != hold or hold < 0):
            raise ValidationError(f"hold must be an integer >= 0 (samples) or None, got {hold!r}")
        self.policy, self.gain, self.window = policy, float(gain), float(window)
        self.hold = None if hold is None else int(hold)
        self.y, self.y_set = layout["y"], layout["y_set"]
        self.error = layout.get("error")
        self.y_low, self.y_high = y_low, y_high
        if (u_low is None) != (u_high is None) or (u_low is not None) != (direction is not None):
            raise ValidationError("anti-windup at the input needs u_low, u_high and direction")
        self.u_low = None if u_low is None else torch.as_tensor(u_low, dtype=torch.float64)
        self.u_high = None if u_high is None else torch.as_tensor(u_high, dtype=torch.float64)
        self.direction = (
            None if direction is None else torch.as_tensor(direction, dtype=torch.float64)
        )
        self.z: torch.Tensor | None = None
        self.prev: torch.Tensor | None = None  # last setpoint seen (hold only)
        self.age: torch.Tensor | None = None  # samples since the last setpoint step, [E, 1]

    def reset(self, n_envs: int) -> None:
        """Zero the trim of ``n_envs`` plant copies (and reset a stateful policy's loops)."""
        self.z = self.prev = self.age = None
        if hasattr(self.policy, "reset"):
            self.policy.reset(n_envs)

    def __call__(self, obs: torch.Tensor, start: torch.Tensor | None = None) -> torch.Tensor:
        """The policy's action on ``obs`` with the shifted setpoint; ``start`` (``[E, 1]``
        bool, optional) marks copies beginning a new episode (the first call after
        :meth:`reset` starts all)."""
        y_set = obs[:, self.y_set]
        if self.z is None:
            self.z = torch.zeros_like(y_set)
            self.prev, self.age = y_set.clone(), torch.zeros_like(y_set[:, :1])
            start = torch.ones_like(y_set[:, :1], dtype=torch.bool)
        action, self.z, self.prev, self.age = self.step(
            self.policy, obs, self.z, self.prev, self.age, start
        )
        return action

    def step(self, policy, obs, z, prev, age, start=None):
        """One step as a function of the state: ``(action, z, prev, age)`` after ``obs``
        (the trim ``z``, the last setpoint ``prev`` and its age ``age [E, 1]``; ``start``
        as in :meth:`__call__`). :meth:`__call__` keeps the state; the exported controller
        (:class:`~torchrl_pc.agents.deployed.DeployedController`) passes it in and out."""
        y, y_set = obs[:, self.y], obs[:, self.y_set]
        if start is not None:
            z = torch.where(start, torch.zeros_like(z), z)
            prev = torch.where(start, y_set, prev)
        e = y_set - y
        if self.hold is not None:
            stepped = (y_set != prev).any(-1, keepdim=True)
            age = torch.where(stepped, torch.zeros_like(age), age + 1)
            if start is not None:
                away = (e.abs() > self.window).any(-1, keepdim=True)
                age = torch.where(start, torch.where(away, 0.0, float(self.hold)), age)
            age, prev = age.clamp(max=float(self.hold)), y_set
        fed = self._clamp(y_set + z)
        obs = obs.clone()
        obs[:, self.y_set] = fed
        if self.error is not None:
            obs[:, self.error] = y - fed
        action = policy(obs)
        on = e.abs() <= self.window if self.hold is None else age >= self.hold
        inc = self.gain * torch.where(on, e, torch.zeros_like(e))
        if self.direction is not None:  # anti-windup: no push on an input at its bound
            u = action.to(torch.float64).reshape(inc.shape[0], -1)
            du = inc.to(torch.float64) @ self.direction.T
            tol = 1e-3 * (self.u_high - self.u_low)
            pushed = ((u >= self.u_high - tol) & (du > 0)) | ((u <= self.u_low + tol) & (du < 0))
            inc = torch.where(pushed.any(-1, keepdim=True), torch.zeros_like(inc), inc)
        # The shifted setpoint stays in its box.
        z = self._clamp(y_set + z + inc) - y_set
        return action, z, prev, age

    def _clamp(self, v: torch.Tensor) -> torch.Tensor:
        if self.y_low is None and self.y_high is None:
            return v
        lo = None if self.y_low is None else torch.as_tensor(self.y_low, dtype=v.dtype)
        hi = None if self.y_high is None else torch.as_tensor(self.y_high, dtype=v.dtype)
        return torch.clamp(v, lo, hi)


class TrimmedActor(nn.Module):
    """An :class:`IntegralTrim` with one trim per plant copy, for a collector.

    ``forward(observation [N, obs_dim], is_init [N, 1]) -> action [N, n_u]``: the trim
    of each copy restarts where ``is_init`` is set (a new episode), so the batched
    env's independent resets keep their own integrators. The actor is not a
    submodule (its weights stay the agent's); :attr:`state` is the trim state to
    checkpoint.

    Examples
    --------
    >>> layout = {"y": slice(0, 1), "y_set": slice(1, 2)}
    >>> act = TrimmedActor(lambda o: o[:, 1:2], layout, gain=0.5, window=1.0)
    >>> obs, init = torch.tensor([[0.9, 1.0], [0.0, 2.0]]), torch.tensor([[True], [True]])
    >>> act(obs, init).tolist(), act(obs, ~init).tolist()
    ([[1.0], [2.0]], [[1.0499999523162842], [2.0]])
    """

    def __init__(self, actor: Callable[[torch.Tensor], torch.Tensor], layout, **trim_kwargs):
        super().__init__()
        self.trim = IntegralTrim(actor, layout, **trim_kwargs)

    @property
    def state(self) -> dict | None:
        t = self.trim
        if t.z is None:
            return None
        return {"z": t.z.clone(), "prev": t.prev.clone(), "age": t.age.clone()}

    @state.setter
    def state(self, state: dict | None) -> None:
        t = self.trim
        if state is None:
            t.reset(0)
        else:
            t.z, t.prev, t.age = (state[k].clone() for k in ("z", "prev", "age"))

    def forward(self, observation: torch.Tensor, is_init: torch.Tensor) -> torch.Tensor:
        # The first call starts every copy; later ones restart those beginning an episode.
        return self.trim(observation, start=is_init.reshape(-1, 1))
