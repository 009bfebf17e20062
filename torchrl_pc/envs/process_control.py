"""A batched TorchRL environment over one discretised LTI plant or a nonlinear process.

``ProcessControlEnv(plant, batch_size=[N])`` steps N copies of the plant in one
tensor operation. Each copy tracks its own setpoint; episodes follow the
paper's rules (truncate at ``max_steps``, terminate after ``settle_steps``
consecutive in-band steps) and reset independently (``"_reset"`` mask), so a
collector can run the N plants continuously.

Time convention: after reset the plant is at rest at ``y_0``. ``step`` applies
``u_t`` (held constant over the sample, zero-order hold), advances the state,
and reports ``y_{t+1} = C x_{t+1} + D u_t`` and the reward of ``y_{t+1}``
against the setpoint the action aimed at.

Observation layout (float32, engineering units), in this order:

=====================  ==============  =======================================
block                  width           present when
=====================  ==============  =======================================
``y``                  ``n_y``         always (measured output ``y_t``)
``y_set``              ``n_y``         ``include_setpoint`` (default True)
``error``              ``n_y``         ``include_error`` (``y_t - y_set``)
``y_history``          ``d_y * n_y``   ``history_y = d_y > 0`` (``y_{t-1}..y_{t-d_y}``)
``u_history``          ``d_a * n_u``   ``history_u = d_a > 0`` (``u_{t-1}..u_{t-d_a}``)
=====================  ==============  =======================================

The input history holds the inputs the controller commanded (clipped to the
box), not the input noise the plant received. Before ``t = 0`` the plant rests
at ``y_0``: the output history holds rest samples, each measured with its own
noise, and the input history the rest input.

``env.observation_layout`` gives each block's slice, and
``env.observation_loc`` / ``env.observation_scale`` centre and scale each
entry from the bounds, for networks that normalise their input.
"""

from __future__ import annotations

import math
import warnings

import torch
from tensordict import TensorDict, TensorDictBase
from torchrl.envs import EnvBase

from torchrl_pc.envs.config import ENV_DEFAULTS, EnvConfig
from torchrl_pc.envs.disturbances import split_loads
from torchrl_pc.envs.dynamics import make_dynamics
from torchrl_pc.envs.interlock import Interlock
from torchrl_pc.envs.specs import env_specs
from torchrl_pc.envs.observation import (
    observation_layout,
    observation_loc_scale,
    observation_vector,
)
from torchrl_pc.envs.rewards import compute_reward
from torchrl_pc.envs.setpoints import (
    FiniteSetpoints,
    SetpointError,
    SetpointSampler,
    SetpointSchedule,
    UniformSetpoints,
    make_sampler,
)
from torchrl_pc.plants.family import PlantFamily
from torchrl_pc.plants.lti import Box, LTIPlant
from torchrl_pc.plants.nonlinear import NonlinearPlant
from torchrl_pc.validation import check_int, check_range
from torchrl_pc.validation import ValidationError

__all__ = ["ProcessControlEnv", "state_history"]

_F64 = torch.float64

#: What a reset tensordict may hold: the mask of the rows to reset, and given starts.
_RESET_ENTRIES = ("_reset", "y0", "y_set0", "x0", "u0")


def state_history(plant: LTIPlant, *, windows: int = 2) -> tuple[int, int]:
    """``(history_y, history_u)`` of ``env.observation=auto``: ``windows`` times the
    ``k - 1`` past outputs and ``k - 1`` past inputs that make ``[y, y_set, y_history,
    u_history]`` hold the plant's state, plus ``d`` past inputs for the largest input dead
    time (the inputs still in flight); ``k`` is the
    :attr:`~torchrl_pc.plants.LTIPlant.observability_index`.

    ``windows=1`` is that minimal window. The default repeats it once: measured on the
    catalogue (``docs/benchmarks/catalogue.md``), the doubled window learns better on the
    plants of order 2 and more and leaves first-order plants, dead time or not, as they
    were.

    Examples
    --------
    >>> import control
    >>> from torchrl_pc.plants import LTIPlant, paper_machine
    >>> state_history(paper_machine())  # first order: [y, y_set] is a state (the paper)
    (0, 0)
    >>> sopdt = LTIPlant.from_control(control.tf([1.0], [40.0, 14.0, 1.0]), dt=1.0)
    >>> state_history(sopdt.with_input_delay(2)), state_history(sopdt, windows=1)
    ((2, 4), (1, 1))
    """
    check_int("windows", windows, low=1)
    k = plant.observability_index
    return windows * (k - 1), windows * (k - 1) + max(plant.input_delay)


def _samplers(plant, setpoints, initial_outputs, u_box: Box, y_box: Box):
    """The env's setpoint and initial-output samplers (the defaults of the class docstring
    where None; a nonlinear SISO plant starts inside the outputs a bounded input holds)."""
    if setpoints is None:
        setpoint = _default_sampler(plant, u_box, y_box)
    else:
        setpoint = _setpoint_sampler(setpoints, plant, u_box, y_box)
    if initial_outputs is None and isinstance(plant, NonlinearPlant) and plant.n_y == 1:
        low, high = _reachable_outputs(plant, u_box, y_box)  # at rest, held
        initial_outputs = {"kind": "range", "low": low, "high": high}
    elif initial_outputs is None:
        initial_outputs = "range" if plant.n_y == 1 else "reachable"
    initial = make_sampler(initial_outputs, plant, u_box, y_box)
    if initial.n_y != plant.n_y:
        raise ValidationError(
            f"initial_outputs sampler gives {initial.n_y} outputs, the plant has {plant.n_y}"
        )
    return setpoint, initial


def _default_sampler(plant: LTIPlant, u_bounds: Box, y_bounds: Box) -> SetpointSampler:
    """Integers inside the y box that a bounded input holds for SISO (the paper's 0..10),
    reachable targets for MIMO."""
    if plant.n_y == 1:
        lo, hi = math.ceil(float(y_bounds.low[0])), math.floor(float(y_bounds.high[0]))
        values = torch.arange(lo, hi + 1, dtype=_F64).unsqueeze(-1)
        values = values[~_unreachable(plant, u_bounds, values)] if len(values) else values
        if len(values) >= 2:  # the integers in the box that a bounded input holds
            return FiniteSetpoints(values)
        low, high = _reachable_outputs(plant, u_bounds, y_bounds)
        return make_sampler({"kind": "range", "low": low, "high": high}, plant, u_bounds, y_bounds)
    return make_sampler("reachable", plant, u_bounds, y_bounds)


def _reachable_outputs(plant: LTIPlant, u_bounds: Box, y_bounds: Box) -> tuple[float, float]:
    """The outputs of a one-output plant that a constant input in the box holds, inside the
    output box; a ``ValueError`` naming the plant where that is one point or none."""
    if plant.integrating:  # every output rests on the balancing input, if the box holds it
        ends = torch.stack([y_bounds.low, y_bounds.high])
        held = ~_unreachable(plant, u_bounds, ends)
        reach = [float(ends[0, 0]), float(ends[1, 0])] if held.all() else [0.0, 0.0]
    elif isinstance(plant, NonlinearPlant):  # its rest outputs over the input box
        reach = list(plant.output_range())
    else:
        g = plant.dc_gain[0]  # each input at whichever end lowers, then raises, the output
        reach = [
            float(torch.where(g > 0, u_bounds.low, u_bounds.high) @ g),
            float(torch.where(g > 0, u_bounds.high, u_bounds.low) @ g),
        ]
    low, high = max(reach[0], float(y_bounds.low[0])), min(reach[1], float(y_bounds.high[0]))
    if high - low <= 1e-9 * (1.0 + abs(high)):
        why = (
            f"its balancing input {plant.input_for_output(y_bounds.low).tolist()} lies outside "
            f"{u_bounds}"
            if plant.integrating
            else f"a constant input in {u_bounds} holds outputs in [{reach[0]:.4g}, {reach[1]:.4g}]"
        )
        raise ValidationError(
            f"plant {plant.name!r}: no two setpoints in the output box {y_bounds} can be held: "
            f"{why} ({plant.gain_text()}); check the gain's sign (plant.gain_scale, "
            "plant.tf) and the boxes (plant.u_bounds, plant.y_bounds)"
        )
    return low, high


class ProcessControlEnv(EnvBase):
    """Setpoint tracking on ``N`` copies of a plant, LTI or nonlinear, as one batched TorchRL env.

    Parameters
    ----------
    plant : LTIPlant or NonlinearPlant
        The discrete-time plant (see :func:`torchrl_pc.plants.paper_machine`).

    Keyword Arguments
    -----------------
    reward, reward_c, epsilon, reward_units, reward_precision, reward_on, move_penalty, \
max_steps, settle_steps, setpoints, include_setpoint, include_error, history_y, history_u, \
output_noise_var, input_noise_var, trip
        The recipe's ``env`` options with its defaults, each documented once on
        :class:`~torchrl_pc.envs.config.EnvConfig` (the rewards in
        :mod:`torchrl_pc.envs.rewards`, the interlock ``trip`` in
        :mod:`torchrl_pc.envs.interlock`, the observation in :mod:`torchrl_pc.envs.observation`).
    batch_size : int or sequence of one int
        Number of plant copies ``N`` (default 1).
    u_bounds, y_bounds : (low, high), optional
        Input and output boxes (default: the plant's). Actions outside the input box are
        clipped, flagged per step and plant in ``"clipped"``; setpoints lie in the y box.
    initial_outputs : sampler spec, optional
        Where reset draws ``y_0``, the plant at rest there
        (:func:`torchrl_pc.envs.setpoints.make_sampler`; default uniform in the y box, SISO,
        the outputs a bounded input holds, nonlinear, or reachable outputs, MIMO).
    schedule : SetpointSchedule, optional
        Piecewise-constant setpoint changes within each episode.
    disturbance : LoadDisturbance or sequence of them, optional
        Unmeasured loads at the plant input or output
        (:class:`~torchrl_pc.envs.disturbances.LoadDisturbance`), timed from each reset.
    family : PlantFamily, optional
        Model error: each copy a member of this :class:`~torchrl_pc.plants.family.PlantFamily`
        of ``plant``, drawn anew at each of its resets, all stepped in one batched operation
        (:mod:`torchrl_pc.envs.dynamics`). The draws are the entries ``plant_gain [N, n_u]``,
        ``plant_time [N, 1]``, ``plant_delay [N, n_u]``, never observed. Default: ``plant``.
    members : dict of tensors, optional
        With ``family``: fixed members, ``{"gain" [N, n_u], "time" [N, 1], "delay" [N, n_u]}``.
    trip_discount : float in (0, 1]
        The interlock penalty's discount (default 1; the recipe passes ``loss.gamma``).
    seed : int, optional
        Seeds the env's own generator (initial outputs, setpoints, noise, members).
    device : str or torch.device
        ``cpu`` or a CUDA device (a nonlinear plant: ``cpu``); default ``cpu``.

    Examples
    --------
    >>> from torchrl_pc.plants import paper_machine
    >>> env = ProcessControlEnv(paper_machine(), batch_size=[8], seed=0)
    >>> td = env.rollout(10)
    >>> td["next", "reward"].shape
    torch.Size([8, 10, 1])
    """

    batch_locked = True

    # Over 60 lines: an explicit signature of its 28 options (defaults read from EnvConfig).
    def __init__(
        self,
        plant: LTIPlant,
        *,
        batch_size=1,
        u_bounds=None,
        y_bounds=None,
        reward: str = ENV_DEFAULTS.reward,
        reward_c: float = ENV_DEFAULTS.reward_c,
        epsilon: float = ENV_DEFAULTS.epsilon,
        reward_units: str = ENV_DEFAULTS.reward_units,
        reward_precision: float = ENV_DEFAULTS.reward_precision,
        reward_on: str = ENV_DEFAULTS.reward_on,
        max_steps: int = ENV_DEFAULTS.max_steps,
        settle_steps: int = ENV_DEFAULTS.settle_steps,
        setpoints=ENV_DEFAULTS.setpoints,
        initial_outputs=None,
        schedule: SetpointSchedule | None = None,
        include_setpoint: bool = ENV_DEFAULTS.include_setpoint,
        include_error: bool = ENV_DEFAULTS.include_error,
        history_y: int = ENV_DEFAULTS.history_y,
        history_u: int = ENV_DEFAULTS.history_u,
        output_noise_var: float = ENV_DEFAULTS.output_noise_var,
        input_noise_var: float = ENV_DEFAULTS.input_noise_var,
        move_penalty: float = ENV_DEFAULTS.move_penalty,
        disturbance=None,
        family: PlantFamily | None = None,
        members: dict | None = None,
        trip=ENV_DEFAULTS.trip,
        trip_discount: float = 1.0,
        seed: int | None = None,
        device="cpu",
    ):
        if not isinstance(plant, (LTIPlant, NonlinearPlant)):
            raise TypeError(
                f"plant must be an LTIPlant or a NonlinearPlant, got {type(plant).__name__}"
            )
        if isinstance(batch_size, int):
            batch_size = [batch_size]
        batch_size = torch.Size(batch_size)
        if len(batch_size) != 1 or batch_size[0] < 1:
            raise ValidationError(f"batch_size must be [N] with N >= 1, got {list(batch_size)}")
        # The options the recipe's env section shares: its checks, written once there.
        EnvConfig(
            num_envs=batch_size[0], reward=reward, reward_c=reward_c, epsilon=epsilon,
            reward_units=reward_units, reward_precision=reward_precision, reward_on=reward_on,
            move_penalty=move_penalty, max_steps=max_steps, settle_steps=settle_steps,
            history_y=history_y, history_u=history_u, output_noise_var=output_noise_var,
            input_noise_var=input_noise_var, trip=trip,
        )  # fmt: skip
        super().__init__(device=device, batch_size=batch_size)

        self.plant = plant
        self.u_box = _resolve_box(u_bounds, plant.u_bounds, plant.n_u, "u")
        self.y_box = _resolve_box(y_bounds, plant.y_bounds, plant.n_y, "y")
        self.reward_name, self.reward_c, self.epsilon = reward, float(reward_c), float(epsilon)
        self.reward_precision = float(reward_precision)
        self.reward_on = reward_on
        self.move_penalty = float(move_penalty)
        self.max_steps, self.settle_steps = int(max_steps), int(settle_steps)
        if isinstance(trip, str) and trip == "auto":  # checked above: auto, None or > 0
            trip = 1.0 if plant.unstable or isinstance(plant, NonlinearPlant) else None
        self.trip = None if trip is None else float(trip)
        check_range("trip_discount", trip_discount, low=0.0, high=1.0, low_open=True)
        self.trip_discount = float(trip_discount)
        self.include_setpoint, self.include_error = include_setpoint, include_error
        self.history_y, self.history_u = int(history_y), int(history_u)
        self._layout = observation_layout(
            plant.n_y, plant.n_u, include_setpoint=include_setpoint, include_error=include_error,
            history_y=self.history_y, history_u=self.history_u,
        )  # fmt: skip
        self.output_noise_std = math.sqrt(output_noise_var)
        self.input_noise_std = math.sqrt(input_noise_var)
        self.setpoint_sampler, self.initial_sampler = _samplers(
            plant, setpoints, initial_outputs, self.u_box, self.y_box
        )
        if schedule is not None and schedule.n_y != plant.n_y:
            raise ValidationError(f"schedule has {schedule.n_y} outputs, the plant has {plant.n_y}")
        self.schedule = schedule
        self._dist_in, self._dist_out = split_loads(
            disturbance, n_u=plant.n_u, n_y=plant.n_y, n=batch_size[0]
        )

        dev = self.device
        self._nonlinear = isinstance(plant, NonlinearPlant)
        self._u_low, self._u_high = self.u_box.low.to(dev), self.u_box.high.to(dev)
        self._u_span = self._u_high - self._u_low
        self._y_low, self._y_high = self.y_box.low.to(dev), self.y_box.high.to(dev)
        self.reward_units = reward_units
        scale = 10.0 / (self._y_high - self._y_low)  # eq (1) on a 10-wide box per output
        self._error_scale = None if reward_units == "output" or bool((scale == 1).all()) else scale
        self._interlock = None if self.trip is None else Interlock(
            self.trip, self._y_low, self._y_high, discount=trip_discount, clamp=self._nonlinear
        )  # fmt: skip
        self._gen = torch.Generator(device=dev)
        self._gen.manual_seed(0 if seed is None else int(seed))

        n = batch_size[0]
        self.n_envs = n
        self.family, members = _family(family, members, plant, n, self.setpoint_sampler, self.u_box)
        self._dyn = make_dynamics(plant, n=n, device=dev, family=self.family, members=members)
        self._s = _PlantState(n, plant, self.history_y, self.history_u, dev, n_x=self._dyn.n_x)
        specs = env_specs(
            n, plant.n_y, plant.n_u, self.obs_dim, self.u_box, family=self.family is not None,
            device=dev,
        )  # fmt: skip
        for name, spec in specs.items():  # action_spec, observation_spec, reward_spec, done_spec
            setattr(self, name, spec)

    # ------------------------------------------------------------------ specs
    @property
    def observation_layout(self) -> dict[str, slice]:
        """Name -> slice of each block of the observation vector
        (:func:`~torchrl_pc.envs.observation.observation_layout`)."""
        return dict(self._layout)

    @property
    def observation_options(self) -> dict:
        """The settings that define what a policy sees and how it is scored.

        Observation blocks and reward: an env built on any plant with these keyword
        arguments gives a policy trained here the same inputs (the evaluation env,
        ``summary.json``'s ``eval_env``, the report).
        """
        return {
            "include_setpoint": self.include_setpoint,
            "include_error": self.include_error,
            "history_y": self.history_y,
            "history_u": self.history_u,
            "reward": self.reward_name,
            "reward_c": self.reward_c,
            "epsilon": self.epsilon,
            "reward_units": self.reward_units,
            "reward_precision": self.reward_precision,
        }

    @property
    def obs_dim(self) -> int:
        return max(s.stop for s in self.observation_layout.values())

    @property
    def observation_loc(self) -> torch.Tensor:
        """``[obs_dim]`` float32 centre of each observation entry (from the bounds)."""
        return observation_loc_scale(self.observation_layout, self.y_box, self.u_box)[0]

    @property
    def observation_scale(self) -> torch.Tensor:
        """``[obs_dim]`` float32 half-range of each observation entry (from the bounds)."""
        return observation_loc_scale(self.observation_layout, self.y_box, self.u_box)[1]

    # ------------------------------------------------------------------ seeding
    def _set_seed(self, seed: int | None) -> None:
        self._gen.manual_seed(int(torch.randint(0, 2**31 - 1, (1,)) if seed is None else seed))

    def get_rng_state(self) -> torch.Tensor:
        """State of the env's generator (for checkpoints)."""
        return self._gen.get_state()

    def set_rng_state(self, state: torch.Tensor) -> None:
        self._gen.set_state(state)

    def state_tensors(self) -> dict[str, torch.Tensor]:
        """Everything that defines the env's current state (for exact resume)."""
        return self._s.tensors() | self._dyn.state_tensors() | {"rng": self._gen.get_state()}

    def load_state_tensors(self, state: dict[str, torch.Tensor]) -> None:
        self._s.load(state, self.device)
        self._dyn.load_state_tensors(state)
        self._gen.set_state(state["rng"])

    # ------------------------------------------------------------------ helpers
    def _randn(self, *shape) -> torch.Tensor:
        return torch.randn(*shape, generator=self._gen, dtype=_F64, device=self.device)

    def _measure(self, y: torch.Tensor) -> torch.Tensor:
        if self.output_noise_std > 0:
            return y + self.output_noise_std * self._randn(*y.shape)
        return y

    def _pack(self, reward=None, terminated=None, truncated=None, clipped=None, is_init=None):
        """The step's (or, without ``reward``, the reset's) tensordict of every copy."""
        n, dev = self.n_envs, self.device
        false = lambda: torch.zeros(n, 1, dtype=torch.bool, device=dev)  # noqa: E731
        if reward is None:  # reset: nothing done, nothing clipped
            terminated, truncated, clipped = false(), false(), false()
        else:
            is_init = false()
        st = self._s
        src = {
            "observation": observation_vector(
                self._layout, st.y_meas, st.y_set, st.y_hist, st.u_hist
            ).to(torch.float32),
            "y": st.y,
            "y_measured": st.y_meas,
            "y_set": st.y_set,
            "u": st.u,
            "step_count": st.t,
            **self._dyn.params(),
            "done": terminated | truncated,
            "terminated": terminated,
            "truncated": truncated,
            "clipped": clipped,
            "is_init": is_init,
        }
        if reward is not None:
            src["reward"] = reward
        return TensorDict._new_unsafe(src, batch_size=self.batch_size, device=dev)

    # ------------------------------------------------------------------ reset / step
    def reset_to(self, y0=None, y_set=None, *, x0=None, u0=None) -> TensorDictBase:
        """Reset every plant copy to given initial outputs and/or setpoints.

        Parameters
        ----------
        y0, y_set : tensor ``[N, n_y]`` (or broadcastable), optional
            Initial outputs (the plant starts at rest there) and setpoints;
            whichever is omitted is drawn from the env's samplers.
        x0 : tensor ``[N, n_x]`` (or broadcastable), optional
            A nonlinear plant's initial state, at rest or not (instead of ``y0``): a
            task that starts off its rest points, as pc-gym's CSTR task does.
        u0 : tensor ``[N, n_u]`` (or broadcastable), optional
            With ``x0``: the input held before ``t = 0`` (what the input history holds);
            default the operating point's input.
        """
        src = _reset_entries(self, y0=y0, y_set=y_set, x0=x0, u0=u0)
        return self.reset(TensorDict(src, batch_size=self.batch_size, device=self.device))

    def _reset(self, tensordict: TensorDictBase | None = None, **kwargs) -> TensorDictBase:
        """Reset the copies flagged by ``"_reset"`` (all when absent).

        Explicit initial outputs and setpoints may be passed as ``"y0"`` and
        ``"y_set0"`` entries ``[N, n_y]`` of the reset tensordict, a nonlinear plant's
        state off rest as ``"x0"`` with its held input ``"u0"`` (see :meth:`reset_to`);
        rows not being reset are ignored.
        """
        n = self.n_envs
        td = {} if tensordict is None else tensordict
        mask, y0, y_set, x_start, held = (td.get(k, None) for k in _RESET_ENTRIES)
        idx = (
            torch.arange(n, device=self.device)
            if mask is None
            else mask.reshape(n).nonzero().squeeze(-1)
        )
        m = idx.numel()
        # State tensors are never mutated in place (outputs alias them): copy, then write rows.
        self._s = self._s.clone()
        if m:
            new_y0 = (
                self.initial_sampler.sample(m, self._gen).to(self.device)
                if y0 is None
                else _targets(y0, "y0", self, check_box=False)[idx]
            )
            new_ys = (
                self.setpoint_sampler.sample(m, self._gen).to(self.device)
                if y_set is None
                else _targets(y_set, "y_set0", self, check_box=True)[idx]
            )
            if self._nonlinear and x_start is not None:  # a given state, off rest
                x0, u_rest, y_true = self._dyn.off_rest(
                    x_start[idx], None if held is None else held[idx]
                )
            else:  # at rest at y0 (a family's rows: new members, each at its own rest)
                x0, u_rest, y_true = self._dyn.at_rest(new_y0, idx, self._gen)
            self._s.start(idx, x0, y_true, self._measure(y_true), u_rest, new_ys)
            if self.schedule is not None:
                self._s.y_set[idx] = self.schedule.at(self._s.t.squeeze(-1), self._s.y_set)[idx]
            if self.history_y:  # at rest before t = 0: past samples, each with its own noise
                self._s.y_hist[idx] = self._measure(
                    y_true.unsqueeze(1).expand(m, self.history_y, -1)
                )
            if self.history_u:
                self._s.u_hist[idx] = (
                    u_rest.clamp(self._u_low, self._u_high)
                    .unsqueeze(1)
                    .expand(m, self.history_u, -1)
                )
        is_init = torch.zeros(n, 1, dtype=torch.bool, device=self.device)
        is_init[idx] = True
        return self._pack(is_init=is_init)

    def step_plants(self, action: torch.Tensor) -> TensorDictBase:
        """``step``'s ``"next"`` entries under ``action [N, n_u]``, without TorchRL's per-step
        bookkeeping: for a loop that never resets (:func:`~torchrl_pc.evaluation.run_episodes`)."""
        return self._step(TensorDict._new_unsafe({"action": action}, batch_size=self.batch_size))

    def _step(self, tensordict: TensorDictBase) -> TensorDictBase:
        st, n, n_u = self._s, self.n_envs, self.plant.n_u
        u = _action(tensordict.get("action"), n, n_u)
        u_c = torch.clamp(u, self._u_low, self._u_high)
        clipped = u_c != u
        if n_u > 1:
            clipped = clipped.any(-1, keepdim=True)
        if self.history_y:
            st.y_hist = torch.cat([st.y_meas.unsqueeze(1), st.y_hist[:, :-1]], 1)
        if self.history_u:  # the input the controller commanded (it cannot see input noise)
            st.u_hist = torch.cat([u_c.unsqueeze(1), st.u_hist[:, :-1]], 1)
        if self.input_noise_std > 0:
            u_c = u_c + self.input_noise_std * self._randn(n, n_u)
        prev_err = st.y_meas - st.y_set if self.reward_name == "polar" else None
        u_p = u_c  # what the plant receives: the input plus any unmeasured input load
        for d in self._dist_in:
            u_p = u_p + d.value(st.t, n_envs=n)
        x_prev = st.x
        st.x, y, diverged = self._dyn.step(st.x, u_p, None if self.trip is None else st.tripped)
        for d in self._dist_out:
            y = y + d.value(st.t + 1, n_envs=n)
        if self._interlock is not None:  # a tripped copy holds still; one out of the box trips
            st.x, y, trips, st.tripped = self._interlock.check(
                st.x, y, x_prev, st.y, st.tripped, diverged
            )
        u_prev = st.u
        st.y, st.u = y, u_c
        st.y_meas = self._measure(y)
        err = (st.y_meas if self.reward_on == "measured" else y) - st.y_set
        if self._error_scale is not None:  # env.reward_units=box off a 10-wide box
            err = err * self._error_scale
            prev_err = None if prev_err is None else prev_err * self._error_scale
        reward, band = compute_reward(
            self.reward_name,
            err,
            prev_err,
            c=self.reward_c,
            epsilon=self.epsilon,
            precision=self.reward_precision,
            return_band=True,
        )
        if self.move_penalty:
            moves = ((u_c - u_prev).abs() / self._u_span).sum(-1, keepdim=True)
            reward = reward - self.move_penalty * moves
        if self._interlock is not None:  # what staying at this error would earn to the end
            reward = self._interlock.penalty(reward, err, trips, st.t, self.max_steps)
        st.settle = (st.settle + 1) * band
        st.t = st.t + 1
        if self.settle_steps > 0:
            terminated = st.settle >= self.settle_steps
        else:
            terminated = torch.zeros(n, 1, dtype=torch.bool, device=self.device)
        if self.trip is not None:
            terminated = terminated | st.tripped
        truncated = st.t >= self.max_steps
        if self.schedule is not None:
            st.y_set = self.schedule.at(st.t.squeeze(-1), st.y_set)
        return self._pack(reward.to(torch.float32), terminated, truncated, clipped)


def _reset_entries(env: ProcessControlEnv, *, y0, y_set, x0, u0) -> dict:
    """The entries of :meth:`ProcessControlEnv.reset_to`'s reset tensordict, each
    ``[N, width]``, checked (a wrong width or combination is refused by name)."""
    if x0 is not None and not isinstance(env.plant, NonlinearPlant):
        raise ValidationError(
            "reset_to(x0=...): a start off rest is for a NonlinearPlant; an LTI plant "
            "starts at rest at y0"
        )
    if x0 is not None and y0 is not None:
        raise ValidationError("reset_to: give y0 (a rest point) or x0 (a state), not both")
    if u0 is not None and x0 is None:
        raise ValidationError("reset_to(u0=...) goes with x0 (at rest u0 follows from y0)")
    src = {}
    sizes = {"y0": env.plant.n_y, "y_set0": env.plant.n_y}
    if x0 is not None:  # u0's default, the operating point's input, is _reset's
        sizes.update(x0=env.plant.n_x, u0=env.plant.n_u)
    for key, v in (("y0", y0), ("y_set0", y_set), ("x0", x0), ("u0", u0)):
        if v is not None:
            v = torch.as_tensor(v, dtype=_F64, device=env.device)
            if v.shape[-1] != sizes[key]:
                raise ValidationError(
                    f"reset_to: {key.removesuffix('0') if key == 'y_set0' else key} must "
                    f"end in {sizes[key]} entries, got shape {tuple(v.shape)}"
                )
            src[key] = (
                v.expand(env.n_envs, sizes[key]).clone() if v.ndim < 2 or v.shape[0] == 1 else v
            )
    return src


def _targets(value, name: str, env: ProcessControlEnv, *, check_box: bool) -> torch.Tensor:
    """``value`` as the env's ``[N, n_y]`` float64 outputs, finite (and inside its output
    box with ``check_box``), else a ``ValueError`` naming ``name``."""
    v = torch.as_tensor(value, dtype=_F64, device=env.device)
    if v.shape != (env.n_envs, env.plant.n_y):
        raise ValidationError(
            f"{name} must have shape [N, n_y] = [{env.n_envs}, {env.plant.n_y}], "
            f"got {list(v.shape)}"
        )
    if not torch.isfinite(v).all():
        raise ValidationError(f"{name} must be finite, got {v.tolist()}")
    if check_box:
        bad = ~env.y_box.contains(v)
        if bad.any():
            raise ValidationError(
                f"{name} outside the output bounds {env.y_box}: {v[bad].tolist()}"
            )
    return v


def _action(u: torch.Tensor, n: int, n_u: int) -> torch.Tensor:
    """The action ``[N, n_u]`` as float64, checked: its shape, a float dtype, finite."""
    if u.shape != (n, n_u):
        raise ValidationError(
            f"action must have shape [N, n_u] = [{n}, {n_u}], got {list(u.shape)}"
        )
    if not u.is_floating_point():
        raise ValidationError(f"action must be a floating-point tensor, got dtype {u.dtype}")
    u = u.to(_F64)
    if not math.isfinite(u.sum().item()):  # one reduction: NaN and inf both propagate
        bad = u[~torch.isfinite(u)]
        raise ValidationError(f"action has non-finite entries (NaN or inf): {bad.tolist()}")
    return u


class _PlantState:
    """The mutable state of the N plant copies (a plain holder: no ``nn.Module`` overhead).

    ``x [N, n_x]``, ``y``/``y_meas``/``y_set [N, n_y]``, ``u [N, n_u]`` (last applied
    input), ``y_hist [N, d_y, n_y]``, ``u_hist [N, d_a, n_u]``, ``t``/``settle [N, 1]``
    int64 (steps since reset, consecutive in-band steps), ``tripped [N, 1]`` bool (the
    interlock has stopped the copy, see ``trip``).
    """

    __slots__ = ("x", "y", "y_meas", "y_set", "u", "y_hist", "u_hist", "t", "settle", "tripped")

    def __init__(self, n=None, plant=None, d_y=0, d_a=0, device="cpu", n_x=None):
        if n is None:
            return
        z = lambda *s: torch.zeros(n, *s, dtype=_F64, device=device)  # noqa: E731
        n_x = plant.n_x if n_x is None else n_x
        self.x, self.y, self.y_meas = z(n_x), z(plant.n_y), z(plant.n_y)
        self.y_set, self.u = z(plant.n_y), z(plant.n_u)
        self.y_hist, self.u_hist = z(d_y, plant.n_y), z(d_a, plant.n_u)
        self.t = torch.zeros(n, 1, dtype=torch.int64, device=device)
        self.settle = torch.zeros(n, 1, dtype=torch.int64, device=device)
        self.tripped = torch.zeros(n, 1, dtype=torch.bool, device=device)

    def start(self, idx, x, y, y_meas, u, y_set) -> None:
        """Rows ``idx`` start an episode in state ``x`` (output ``y``, measured ``y_meas``,
        input ``u`` held) tracking ``y_set``."""
        self.x[idx], self.y[idx], self.y_meas[idx], self.u[idx] = x, y, y_meas, u
        self.t[idx] = 0
        self.settle[idx] = 0
        self.tripped[idx] = False
        self.y_set[idx] = y_set

    def tensors(self) -> dict[str, torch.Tensor]:
        return {k: getattr(self, k).clone() for k in self.__slots__}

    def load(self, state: dict, device) -> None:
        for k in self.__slots__:
            if k == "tripped" and k not in state:  # a checkpoint from before the interlock
                state = {**state, k: torch.zeros_like(state["t"], dtype=torch.bool)}
            setattr(self, k, state[k].clone().to(device))

    def clone(self) -> "_PlantState":
        out = _PlantState()
        for k in self.__slots__:
            setattr(out, k, getattr(self, k).clone())
        return out


def _family(family, members, plant, n: int, sampler: SetpointSampler, u_box: Box):
    """The env's ``(family, members)``, checked: None for no family or a nominal one (every
    copy the plant itself); refused for another plant's family, and members of the wrong
    number or without a family."""
    if family is None:
        if members is not None:
            raise ValidationError("members needs a family (the plants they are members of)")
        return None, None
    if not isinstance(family, PlantFamily):
        raise TypeError(f"family must be a PlantFamily, got {type(family).__name__}")
    nom = family.nominal
    if isinstance(plant, NonlinearPlant):  # the same catalogue plant, built again
        same = nom is plant or repr(nom) == repr(plant)
    else:
        same = nom is plant or (
            isinstance(nom, LTIPlant)
            and nom.input_delay == plant.input_delay
            and all(torch.equal(getattr(nom, k), getattr(plant, k)) for k in ("A", "B", "C", "D"))
        )
    if not same:
        raise ValidationError("family must be a PlantFamily of this env's plant (its nominal)")
    if members is not None:
        members = family.check_params(members["gain"], members["time"], members["delay"])
        if members["gain"].shape[0] != n:
            raise ValidationError(
                f"members gives {members['gain'].shape[0]} plants, the env has {n}"
            )
        return family, members
    if family.is_nominal:
        return None, None
    _check_family_reach(family, sampler, u_box)
    return family, None


def _check_family_reach(family: PlantFamily, sampler: SetpointSampler, u_box: Box) -> None:
    """Warn when the family's weakest members cannot hold some of the setpoints; refuse a
    family whose weakest member holds none (nothing left to learn to track)."""
    if not isinstance(sampler, FiniteSetpoints) or family.gain is None:
        return
    weakest = family.member(gain=[lo for lo, _ in family.gain])
    bad = _unreachable(weakest, u_box, sampler.values)
    if bad.all():
        raise ValidationError(
            f"{family.where}.gain={[list(p) for p in family.gain]}: the members of the lowest "
            f"gain hold none of the setpoints {sampler.values.flatten().tolist()} with the "
            f"inputs in {u_box}; narrow the gain range or widen the input bounds"
        )
    if bad.any():
        warnings.warn(
            f"{family.where}.gain: members of gain x{[lo for lo, _ in family.gain]} cannot hold "
            f"the setpoints {sampler.values[bad].flatten().tolist()} with the inputs in {u_box}; "
            "their episodes train with the input at its bound",
            stacklevel=3,
        )


def _resolve_box(given, default: Box | None, n: int, name: str) -> Box:
    if given is not None:
        return given if isinstance(given, Box) else Box(given[0], given[1], n, name=name)
    if default is None:
        raise ValidationError(f"the plant carries no {name} bounds: pass {name}_bounds=(low, high)")
    return default


def _unreachable(plant: LTIPlant, u_box: Box, values: torch.Tensor) -> torch.Tensor:
    """``[K]`` mask of setpoints no constant input in the box holds at steady state."""
    x, u = plant.rest(values)  # [K, n_x], [K, n_u]: least squares where no rest point holds
    if isinstance(plant, NonlinearPlant):
        held = plant.rest_miss(x, u, values) <= 1e-6
        return ~(held & u_box.contains(u, atol=1e-6 * float(u_box.range.max())))
    miss = torch.cat(
        [x @ plant.C.T + u @ plant.D.T - values, x - x @ plant.A.T - u @ plant.B.T], -1
    )
    held = miss.abs().max(-1).values <= 1e-6 * (1 + values.abs().max())
    return ~(held & u_box.contains(u, atol=1e-6 * float(u_box.range.max())))


def _setpoint_sampler(spec, plant: LTIPlant, u_box: Box, y_box: Box) -> SetpointSampler:
    """The sampler of a user's setpoint spec, checked against the plant; any fault is a
    :class:`~torchrl_pc.envs.setpoints.SetpointError` naming the spec."""
    try:
        sampler = make_sampler(spec, plant, u_box, y_box)
        if sampler.n_y != plant.n_y:
            raise ValidationError(
                f"the sampler gives {sampler.n_y} outputs, the plant has {plant.n_y}"
            )
        _check_sampler_in_box(sampler, y_box, plant, u_box)
    except SetpointError:
        raise
    except (ValueError, TypeError, RuntimeError, KeyError) as err:
        raise SetpointError(spec, str(err)) from None
    return sampler


def _check_sampler_in_box(sampler: SetpointSampler, box: Box, plant=None, u_box=None) -> None:
    """Setpoints a sampler can draw must lie in the output box (and, finite ones, be
    reachable by a constant input inside the input box)."""
    if isinstance(sampler, FiniteSetpoints):
        bad = ~box.contains(sampler.values)
        if bad.any():
            raise ValidationError(
                f"setpoints {sampler.values[bad].tolist()} lie outside the output bounds {box}"
            )
        if plant is not None:
            bad = _unreachable(plant, u_box, sampler.values)
            if bad.any():
                need = plant.input_for_output(sampler.values[bad])
                raise ValidationError(
                    f"setpoints {sampler.values[bad].tolist()} are not reachable: holding them "
                    f"needs the constant inputs {need.tolist()}, outside the input bounds {u_box} "
                    "(or no input holds them); give setpoints the bounded inputs reach"
                )
    elif isinstance(sampler, UniformSetpoints):
        if not (box.contains(sampler.box.low) and box.contains(sampler.box.high)):
            raise ValidationError(
                f"setpoint range {sampler.box} is not inside the output bounds {box}"
            )
