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
from torchrl.data import Bounded, Categorical, Composite, Unbounded
from torchrl.envs import EnvBase

from torchrl_pc.envs.config import ENV_DEFAULTS, EnvConfig
from torchrl_pc.envs.disturbances import LoadDisturbance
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
from torchrl_pc.validation import check_int
from torchrl_pc.validation import ValidationError

__all__ = ["ProcessControlEnv", "state_history"]

_F64 = torch.float64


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
    """Setpoint tracking on ``N`` copies of an LTI plant, as one batched TorchRL env.

    Parameters
    ----------
    plant : LTIPlant
        The discrete-time plant (see :func:`torchrl_pc.plants.paper_machine`).

    Keyword Arguments
    -----------------
    The options the recipe's ``env`` section also sets take that section's defaults
    (:class:`~torchrl_pc.envs.config.EnvConfig`, given once there).

    batch_size : int or sequence of one int
        Number of plant copies ``N`` (default 1).
    u_bounds, y_bounds : (low, high), optional
        Input and output boxes; default to the plant's own. Actions outside the
        input box are clipped to it and flagged, per step and plant, in the
        ``"clipped"`` entry (collected data can count them); setpoints must lie in the output box.
    reward : {"paper", "l1", "polar"}
        ``paper`` is eq (1) of the paper.
    reward_c, epsilon : float
        In-band reward ``c`` and band half-width ``epsilon`` (the journal's band by
        default).
    reward_precision : float in [0, 1]
        Slope of the in-band reward of ``paper`` (0: eq (1) exactly);
        see :func:`torchrl_pc.envs.rewards.compute_reward`.
    reward_on : {"measured", "noise_free"}
        Whether the reward sees the noisy measurement (as a real plant would)
        or the noise-free output.
    move_penalty : float
        Move suppression, an MPC's input-rate weight in reward form: subtracts
        ``move_penalty * sum_j |u_j[t] - u_j[t-1]| / (u_high_j - u_low_j)`` from the
        reward, ``u`` the input the plant receives (the clipped command, plus any
        input noise; at a reset, the input holding the plant at rest); 0: the reward
        alone.
    max_steps : int
        Episode truncation.
    settle_steps : int
        Terminate after this many consecutive in-band steps (0 disables).
    setpoints, initial_outputs : sampler spec, optional
        Where reset draws ``y_set`` and ``y_0`` (see
        :func:`torchrl_pc.envs.setpoints.make_sampler`). Defaults: integers in
        the y box (SISO) or reachable targets (MIMO) for setpoints; uniform in
        the y box (SISO) or reachable outputs (MIMO) for initial outputs. The
        plant starts at rest at ``y_0``.
    schedule : SetpointSchedule, optional
        Piecewise-constant setpoint changes within each episode.
    include_setpoint, include_error : bool
        Observation blocks (see the module docstring).
    history_y, history_u : int
        Numbers of past outputs and past inputs in the observation.
    output_noise_var, input_noise_var : float
        Variances of the Gaussian measurement noise on the observed outputs and
        of the process noise added to the applied (clipped) input.
    disturbance : LoadDisturbance or sequence of them, optional
        Unmeasured loads at the plant input or output
        (:class:`~torchrl_pc.envs.disturbances.LoadDisturbance`), timed from each reset.
    family : PlantFamily, optional
        Model error: each of the N copies is a member of this family of ``plant``
        (:class:`~torchrl_pc.plants.family.PlantFamily`), drawn again at each of its
        resets from the env's generator; the copies still step in one (batched matrix)
        operation. The drawn parameters are the entries ``plant_gain [N, n_u]``,
        ``plant_time [N, 1]`` and ``plant_delay [N, n_u]`` (never in the observation).
        Default: every copy is ``plant``.
    members : dict of tensors, optional
        With ``family``: fixed members instead of draws, ``{"gain" [N, n_u], "time"
        [N, 1], "delay" [N, n_u]}`` (copy ``i`` is always member ``i``; evaluation on
        chosen plants of the family).
    trip : float, None or "auto"
        An interlock for a plant that can run away: a copy whose (noise-free) output
        leaves the output box widened by ``trip`` times its range on each side trips.
        That step terminates its episode with what staying at that error to the end
        would have earned, ``-sum_i |e_i| (1 + g + ... + g^(n - 1))`` over the ``n`` steps
        left (this one included) with ``g = trip_discount``, so running away never pays;
        the tripped copy's plant then holds still until its reset, so an evaluation
        episode that runs on stays finite. ``"auto"`` (default): 1.0 on an open-loop
        unstable plant (:attr:`LTIPlant.unstable`) and on a nonlinear one (a reactor can
        ignite away from its operating point, whatever its stability there), no
        interlock (None) on any other. On a nonlinear plant a copy whose integration
        turns non-finite (a runaway faster than the fixed RK4 step follows, as the CSTR's
        ignition) trips too, held at its last finite state.
    trip_discount : float in (0, 1]
        The discount of that penalty: the learner's own (the recipe passes ``loss.gamma``)
        keeps it on the scale of the values the critic learns; default 1 (the plain sum).
    seed : int, optional
        Seeds the env's own generator (initial outputs, setpoints, noise).
    device : str or torch.device
        Only ``cpu`` and CUDA devices are meaningful; default ``cpu``.

    Examples
    --------
    >>> from torchrl_pc.plants import paper_machine
    >>> env = ProcessControlEnv(paper_machine(), batch_size=[8], seed=0)
    >>> td = env.rollout(10)
    >>> td["next", "reward"].shape
    torch.Size([8, 10, 1])
    """

    batch_locked = True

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
            reward_precision=reward_precision, reward_on=reward_on, move_penalty=move_penalty,
            max_steps=max_steps, settle_steps=settle_steps, history_y=history_y,
            history_u=history_u, output_noise_var=output_noise_var,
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
        if not (isinstance(trip_discount, (int, float)) and 0 < trip_discount <= 1):
            raise ValidationError(f"trip_discount={trip_discount!r}: must be in (0, 1]")
        self.trip_discount = float(trip_discount)
        self.include_setpoint, self.include_error = include_setpoint, include_error
        self.history_y, self.history_u = int(history_y), int(history_u)
        self.output_noise_std = math.sqrt(output_noise_var)
        self.input_noise_std = math.sqrt(input_noise_var)
        if setpoints is None:
            self.setpoint_sampler = _default_sampler(plant, self.u_box, self.y_box)
        else:
            self.setpoint_sampler = _setpoint_sampler(setpoints, plant, self.u_box, self.y_box)
        if initial_outputs is None and isinstance(plant, NonlinearPlant) and plant.n_y == 1:
            low, high = _reachable_outputs(plant, self.u_box, self.y_box)  # at rest, held
            initial_outputs = {"kind": "range", "low": low, "high": high}
        elif initial_outputs is None:
            initial_outputs = "range" if plant.n_y == 1 else "reachable"
        self.initial_sampler = make_sampler(initial_outputs, plant, self.u_box, self.y_box)
        if self.initial_sampler.n_y != plant.n_y:
            raise ValidationError(
                f"initial_outputs sampler gives {self.initial_sampler.n_y} outputs, the plant "
                f"has {plant.n_y}"
            )
        if schedule is not None and schedule.n_y != plant.n_y:
            raise ValidationError(f"schedule has {schedule.n_y} outputs, the plant has {plant.n_y}")
        self.schedule = schedule
        if disturbance is None:
            disturbance = ()
        elif isinstance(disturbance, LoadDisturbance):
            disturbance = (disturbance,)
        for d in disturbance:
            if not isinstance(d, LoadDisturbance):
                raise TypeError(f"disturbance must be LoadDisturbance, got {type(d).__name__}")
            want = plant.n_u if d.where == "input" else plant.n_y
            rows = d.size.shape[0] if d.size.ndim == 2 else batch_size[0]
            if d.width != want or rows != batch_size[0]:
                raise ValidationError(
                    f"an {d.where} disturbance needs size [{want}] or [{batch_size[0]}, {want}], "
                    f"got {list(d.size.shape)}"
                )
        self._dist_in = [d for d in disturbance if d.where == "input"]
        self._dist_out = [d for d in disturbance if d.where == "output"]

        dev = self.device
        self._nonlinear = isinstance(plant, NonlinearPlant)
        if self._nonlinear:  # stepped by its integrator, rest points by Newton at each reset
            if str(dev) != "cpu":
                raise ValidationError(
                    f"device={dev}: a nonlinear plant's env runs on the CPU (its model and "
                    "rest-point solver are plain torch functions on CPU tensors)"
                )
        else:
            self._A_T = plant.A.T.contiguous().to(dev)
            self._B_T = plant.B.T.contiguous().to(dev)
            self._C_T = plant.C.T.contiguous().to(dev)
            self._D_T = plant.D.T.contiguous().to(dev)
            self._has_d = bool((plant.D != 0).any())
            # Rest state and input for a wanted output (LTIPlant.rest, linear in y),
            # precomputed once for fast resets: row i holds the rest point of y = e_i.
            y_to_x, y_to_u = plant.rest(torch.eye(plant.n_y, dtype=_F64))
            self._y_to_x, self._y_to_u = y_to_x.to(dev), y_to_u.to(dev)  # [n_y, n_x], [n_y, n_u]
        self._u_low, self._u_high = self.u_box.low.to(dev), self.u_box.high.to(dev)
        self._u_span = self._u_high - self._u_low
        self._y_low, self._y_high = self.y_box.low.to(dev), self.y_box.high.to(dev)
        if self.trip is not None:  # the interlock's box
            wide = self.trip * (self._y_high - self._y_low)
            self._trip_low, self._trip_high = self._y_low - wide, self._y_high + wide
        self._gen = torch.Generator(device=dev)
        self._gen.manual_seed(0 if seed is None else int(seed))

        n = batch_size[0]
        self.n_envs = n
        if family is not None and self._nonlinear:
            raise ValidationError(
                f"plant.family: plant {plant.name!r} is nonlinear; families (model error) are "
                "built for LTI plants only so far: train on the plant alone, or on its "
                "linearisation (plant.linearize()) with a family"
            )
        if family is not None:
            if not isinstance(family, PlantFamily):
                raise TypeError(f"family must be a PlantFamily, got {type(family).__name__}")
            nom = family.nominal
            same = nom is plant or (
                nom.input_delay == plant.input_delay
                and all(
                    torch.equal(getattr(nom, k), getattr(plant, k)) for k in ("A", "B", "C", "D")
                )
            )
            if not same:
                raise ValidationError(
                    "family must be a PlantFamily of this env's plant (its nominal)"
                )
            if members is not None:
                members = family.check_params(members["gain"], members["time"], members["delay"])
                if members["gain"].shape[0] != n:
                    raise ValidationError(
                        f"members gives {members['gain'].shape[0]} plants, the env has {n}"
                    )
            elif family.is_nominal:
                family = None
            else:
                _check_family_reach(family, self.setpoint_sampler, self.u_box)
        elif members is not None:
            raise ValidationError("members needs a family (the plants they are members of)")
        self.family = family
        n_x = plant.n_x if family is None else family.n_x
        self._s = _PlantState(n, plant, self.history_y, self.history_u, dev, n_x=n_x)
        self._m = None if family is None else _Members(family, n, dev, fixed=members)
        self._make_specs()

    # ------------------------------------------------------------------ specs
    @property
    def observation_layout(self) -> dict[str, slice]:
        """Name -> slice of each block of the observation vector."""
        n_y, n_u = self.plant.n_y, self.plant.n_u
        blocks = [("y", n_y)]
        if self.include_setpoint:
            blocks.append(("y_set", n_y))
        if self.include_error:
            blocks.append(("error", n_y))
        if self.history_y:
            blocks.append(("y_history", self.history_y * n_y))
        if self.history_u:
            blocks.append(("u_history", self.history_u * n_u))
        out, i = {}, 0
        for name, w in blocks:
            out[name] = slice(i, i + w)
            i += w
        return out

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
            "reward_precision": self.reward_precision,
        }

    @property
    def obs_dim(self) -> int:
        return max(s.stop for s in self.observation_layout.values())

    def _loc_scale(self):
        yc, yh = self.y_box.center, self.y_box.range / 2
        uc, uh = self.u_box.center, self.u_box.range / 2
        loc, scale = [yc], [yh]
        if self.include_setpoint:
            loc.append(yc), scale.append(yh)
        if self.include_error:
            loc.append(torch.zeros_like(yc)), scale.append(yh)
        if self.history_y:
            loc.append(yc.repeat(self.history_y)), scale.append(yh.repeat(self.history_y))
        if self.history_u:
            loc.append(uc.repeat(self.history_u)), scale.append(uh.repeat(self.history_u))
        return torch.cat(loc).float(), torch.cat(scale).float()

    @property
    def observation_loc(self) -> torch.Tensor:
        """``[obs_dim]`` float32 centre of each observation entry (from the bounds)."""
        return self._loc_scale()[0]

    @property
    def observation_scale(self) -> torch.Tensor:
        """``[obs_dim]`` float32 half-range of each observation entry (from the bounds)."""
        return self._loc_scale()[1]

    def _make_specs(self):
        n, n_y, n_u = self.n_envs, self.plant.n_y, self.plant.n_u
        dev = self.device
        self.action_spec = Bounded(
            low=self.u_box.low.float().expand(n, n_u),
            high=self.u_box.high.float().expand(n, n_u),
            shape=(n, n_u),
            dtype=torch.float32,
            device=dev,
        )
        f64 = lambda w: Unbounded(shape=(n, w), dtype=_F64, device=dev)  # noqa: E731
        self.observation_spec = Composite(
            observation=Unbounded(shape=(n, self.obs_dim), dtype=torch.float32, device=dev),
            y=f64(n_y),
            y_measured=f64(n_y),
            y_set=f64(n_y),
            u=f64(n_u),
            clipped=Categorical(2, shape=(n, 1), dtype=torch.bool, device=dev),
            step_count=Unbounded(shape=(n, 1), dtype=torch.int64, device=dev),
            is_init=Categorical(2, shape=(n, 1), dtype=torch.bool, device=dev),
            shape=(n,),
            device=dev,
        )
        if self.family is not None:
            self.observation_spec["plant_gain"] = f64(n_u)
            self.observation_spec["plant_time"] = f64(1)
            self.observation_spec["plant_delay"] = Unbounded(
                shape=(n, n_u), dtype=torch.int64, device=dev
            )
        self.reward_spec = Unbounded(shape=(n, 1), dtype=torch.float32, device=dev)
        self.done_spec = Composite(
            done=Categorical(2, shape=(n, 1), dtype=torch.bool, device=dev),
            terminated=Categorical(2, shape=(n, 1), dtype=torch.bool, device=dev),
            truncated=Categorical(2, shape=(n, 1), dtype=torch.bool, device=dev),
            shape=(n,),
            device=dev,
        )

    # ------------------------------------------------------------------ seeding
    def _set_seed(self, seed: int | None) -> None:
        if seed is None:
            seed = int(torch.randint(0, 2**31 - 1, (1,)).item())
        self._gen.manual_seed(int(seed))

    def get_rng_state(self) -> torch.Tensor:
        """State of the env's generator (for checkpoints)."""
        return self._gen.get_state()

    def set_rng_state(self, state: torch.Tensor) -> None:
        self._gen.set_state(state)

    def state_tensors(self) -> dict[str, torch.Tensor]:
        """Everything that defines the env's current state (for exact resume)."""
        out = {k: getattr(self._s, k).clone() for k in _PlantState.__slots__}
        if self._m is not None:
            out.update({f"member_{k}": getattr(self._m, k).clone() for k in _Members.KEYS})
        out["rng"] = self._gen.get_state()
        return out

    def load_state_tensors(self, state: dict[str, torch.Tensor]) -> None:
        for k in _PlantState.__slots__:
            if k == "tripped" and k not in state:  # a checkpoint from before the interlock
                state = {**state, k: torch.zeros_like(state["t"], dtype=torch.bool)}
            setattr(self._s, k, state[k].clone().to(self.device))
        if self._m is not None:
            for k in _Members.KEYS:
                setattr(self._m, k, state[f"member_{k}"].clone().to(self.device))
        self._gen.set_state(state["rng"])

    # ------------------------------------------------------------------ helpers
    def _randn(self, *shape) -> torch.Tensor:
        return torch.randn(*shape, generator=self._gen, dtype=_F64, device=self.device)

    def _measure(self, y: torch.Tensor) -> torch.Tensor:
        if self.output_noise_std > 0:
            return y + self.output_noise_std * self._randn(*y.shape)
        return y

    def _observation(self) -> torch.Tensor:
        parts = [self._s.y_meas]
        if self.include_setpoint:
            parts.append(self._s.y_set)
        if self.include_error:
            parts.append(self._s.y_meas - self._s.y_set)
        if self.history_y:
            parts.append(self._s.y_hist.flatten(1))
        if self.history_u:
            parts.append(self._s.u_hist.flatten(1))
        return torch.cat(parts, -1).to(torch.float32)

    def _pack(self, reward=None, terminated=None, truncated=None, clipped=None, is_init=None):
        n = self.n_envs
        src = {
            "observation": self._observation(),
            "y": self._s.y,
            "y_measured": self._s.y_meas,
            "y_set": self._s.y_set,
            "u": self._s.u,
            "step_count": self._s.t,
        }
        if self._m is not None:
            src.update(plant_gain=self._m.gain, plant_time=self._m.time, plant_delay=self._m.delay)
        if reward is None:  # reset
            false = torch.zeros(n, 1, dtype=torch.bool, device=self.device)
            src.update(
                done=false,
                terminated=false.clone(),
                truncated=false.clone(),
                clipped=false.clone(),
                is_init=is_init,
            )
        else:
            src.update(
                reward=reward,
                done=terminated | truncated,
                terminated=terminated,
                truncated=truncated,
                clipped=clipped,
                is_init=torch.zeros(n, 1, dtype=torch.bool, device=self.device),
            )
        return TensorDict._new_unsafe(src, batch_size=self.batch_size, device=self.device)

    def _check_targets(self, value: torch.Tensor, name: str, check_box: bool) -> torch.Tensor:
        v = torch.as_tensor(value, dtype=_F64, device=self.device)
        if v.shape != (self.n_envs, self.plant.n_y):
            raise ValidationError(
                f"{name} must have shape [N, n_y] = [{self.n_envs}, {self.plant.n_y}], "
                f"got {list(v.shape)}"
            )
        if not torch.isfinite(v).all():
            raise ValidationError(f"{name} must be finite, got {v.tolist()}")
        if check_box:
            bad = ~self.y_box.contains(v)
            if bad.any():
                raise ValidationError(
                    f"{name} outside the output bounds {self.y_box}: {v[bad].tolist()}"
                )
        return v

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
        if x0 is not None and not self._nonlinear:
            raise ValidationError(
                "reset_to(x0=...): a start off rest is for a NonlinearPlant; an LTI plant "
                "starts at rest at y0"
            )
        if x0 is not None and y0 is not None:
            raise ValidationError("reset_to: give y0 (a rest point) or x0 (a state), not both")
        if u0 is not None and x0 is None:
            raise ValidationError("reset_to(u0=...) goes with x0 (at rest u0 follows from y0)")
        src = {}
        sizes = {"y0": self.plant.n_y, "y_set0": self.plant.n_y}
        if x0 is not None:  # u0's default, the operating point's input, is _reset's
            sizes.update(x0=self.plant.n_x, u0=self.plant.n_u)
        for key, v in (("y0", y0), ("y_set0", y_set), ("x0", x0), ("u0", u0)):
            if v is not None:
                v = torch.as_tensor(v, dtype=_F64, device=self.device)
                if v.shape[-1] != sizes[key]:
                    raise ValidationError(
                        f"reset_to: {key.removesuffix('0') if key == 'y_set0' else key} must "
                        f"end in {sizes[key]} entries, got shape {tuple(v.shape)}"
                    )
                src[key] = (
                    v.expand(self.n_envs, sizes[key]).clone()
                    if v.ndim < 2 or v.shape[0] == 1
                    else v
                )
        return self.reset(TensorDict(src, batch_size=self.batch_size, device=self.device))

    def _reset(self, tensordict: TensorDictBase | None = None, **kwargs) -> TensorDictBase:
        """Reset the copies flagged by ``"_reset"`` (all when absent).

        Explicit initial outputs and setpoints may be passed as ``"y0"`` and
        ``"y_set0"`` entries ``[N, n_y]`` of the reset tensordict, a nonlinear plant's
        state off rest as ``"x0"`` with its held input ``"u0"`` (see :meth:`reset_to`);
        rows not being reset are ignored.
        """
        n = self.n_envs
        mask = y0 = y_set = x_start = None
        if tensordict is not None:
            mask = tensordict.get("_reset", None)
            y0 = tensordict.get("y0", None)
            y_set = tensordict.get("y_set0", None)
            x_start = tensordict.get("x0", None)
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
                else self._check_targets(y0, "y0", check_box=False)[idx]
            )
            new_ys = (
                self.setpoint_sampler.sample(m, self._gen).to(self.device)
                if y_set is None
                else self._check_targets(y_set, "y_set0", check_box=True)[idx]
            )
            if self._nonlinear and x_start is not None:  # a given state, off rest
                held = tensordict.get("u0", None)
                u_rest = (
                    self.plant.operating_point.u.expand(m, self.plant.n_u)
                    if held is None
                    else held[idx]
                )
                x0 = x_start[idx]
                y_true = self.plant.output(x0)
            elif self._nonlinear:
                x0, u_rest = self.plant.rest(new_y0)
                y_true = self.plant.output(x0)
            elif self._m is None:
                u_rest = new_y0 @ self._y_to_u
                x0 = new_y0 @ self._y_to_x
                y_true = x0 @ self._C_T + u_rest @ self._D_T
            else:  # new members for the rows reset, each at rest at its own y0
                self._m.redraw(idx, self._gen)
                u_rest = _rowmul(new_y0, self._m.y_to_u[idx])
                x0 = _rowmul(new_y0, self._m.y_to_x[idx])
                y_true = _rowmul(x0[:, : self._m.c], self._m.Cc_T[idx])
                if self._m.has_d:  # at rest every register holds u_rest
                    y_true = y_true + _rowmul(u_rest, self._m.Dc_T[idx])
            y_meas = self._measure(y_true)
            self._s.x[idx], self._s.y[idx], self._s.y_meas[idx], self._s.u[idx] = (
                x0,
                y_true,
                y_meas,
                u_rest,
            )
            self._s.t[idx] = 0
            self._s.settle[idx] = 0
            self._s.tripped[idx] = False
            self._s.y_set[idx] = new_ys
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

    def _step(self, tensordict: TensorDictBase) -> TensorDictBase:
        u = tensordict.get("action")
        st, n, n_u = self._s, self.n_envs, self.plant.n_u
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
        diverged = None
        if self._nonlinear:
            st.x = self.plant.step(st.x, u_p)[0]
            if not bool(torch.isfinite(st.x).all()):  # a runaway the fixed step cannot follow
                diverged = ~torch.isfinite(st.x).all(-1, keepdim=True) & ~st.tripped
                if self.trip is None and bool(diverged.any()):
                    raise ValidationError(
                        f"plant {self.plant.name!r}: the integrator diverged (non-finite "
                        f"states) from {x_prev[diverged.squeeze(-1)][:2].tolist()} under the "
                        f"inputs {u_p[diverged.squeeze(-1)][:2].tolist()}: the plant ran "
                        f"away faster than plant.substeps={self.plant.substeps} can follow; "
                        "keep env.trip on (the interlock stops such a copy) or raise "
                        "plant.substeps"
                    )
                st.x = torch.where(diverged | st.tripped, x_prev, st.x)
            y = self.plant.output(st.x)
        elif self._m is None:
            st.x = torch.addmm(u_p @ self._B_T, st.x, self._A_T)
            y = st.x @ self._C_T
            if self._has_d:
                y = y + u_p @ self._D_T
        else:  # one member per row
            st.x, y = self._m.step(st.x, u_p)
        for d in self._dist_out:
            y = y + d.value(st.t + 1, n_envs=n)
        if self.trip is not None:  # a tripped copy holds still; a copy out of the box trips
            st.x = torch.where(st.tripped, x_prev, st.x)
            y = torch.where(st.tripped, st.y, y)
            out = ((y < self._trip_low) | (y > self._trip_high)).any(-1, keepdim=True)
            if diverged is not None:  # held at its last state, and stopped by the interlock
                out = out | diverged
            if self._nonlinear:  # a runaway stops where it crossed the interlock's box
                new = out & ~st.tripped
                st.x = torch.where(new, x_prev, st.x)
                y = torch.where(new, torch.minimum(torch.maximum(y, self._trip_low),
                                                   self._trip_high), y)  # fmt: skip
            trips, st.tripped = out & ~st.tripped, st.tripped | out
        u_prev = st.u
        st.y, st.u = y, u_c
        st.y_meas = self._measure(y)
        err = (st.y_meas if self.reward_on == "measured" else y) - st.y_set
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
        if self.trip is not None:  # what staying at this error would earn to the end
            left = (self.max_steps - st.t).clamp(min=1).to(reward.dtype)
            g = self.trip_discount
            steps = left if g == 1.0 else (1.0 - g**left) / (1.0 - g)
            reward = torch.where(trips, -err.abs().sum(-1, keepdim=True) * steps, reward)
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

    def clone(self) -> "_PlantState":
        out = _PlantState()
        for k in self.__slots__:
            setattr(out, k, getattr(self, k).clone())
        return out


def _rowmul(v: torch.Tensor, m: torch.Tensor) -> torch.Tensor:
    """Row ``i`` of ``v [N, a]`` times its own matrix ``m[i] [a, b]``: ``[N, b]``."""
    return torch.bmm(v.unsqueeze(1), m).squeeze(1)


class _Members:
    """The N copies' own plants of a family env, one row each.

    The state is the family's padded one: the plant's own states, then per input a
    dead-time register as long as the family's largest delay. A step moves the
    registers and reads each copy's input where its own delay ends (a gather), and
    only the plant's own dynamics are per-copy matrices: ``Ac_T [N, c, c]``, ``Bc_T
    [N, n_u, c]``, ``Cc_T [N, c, n_y]``, ``Dc_T [N, n_u, n_y]`` (transposed). The same
    step as :meth:`~torchrl_pc.plants.family.PlantFamily.matrices` gives, in far fewer
    operations. ``y_to_u [N, n_y, n_u]`` / ``y_to_x [N, n_y, n_x]`` are the rest maps
    (row ``i``: the input and state holding the copy at ``y = e_i``).
    """

    #: The tensors a checkpoint keeps (``state_tensors``).
    KEYS = ("gain", "time", "delay", "Ac_T", "Bc_T", "Cc_T", "Dc_T", "y_to_u", "y_to_x")
    #: The ones the env's outputs alias (replaced, never written in place).
    PARAMS = ("gain", "time", "delay")

    def __init__(self, family: PlantFamily, n: int, device="cpu", fixed=None):
        self.family, self.device, self.fixed = family, device, fixed
        for k, v in self._build(family.nominal_params(n) if fixed is None else fixed).items():
            setattr(self, k, v.contiguous())
        self.has_d = family.has_feedthrough
        self.c = family.n_core
        self.blocks, base = [], self.c
        for dmax in family.max_delay:
            self.blocks.append((base, dmax))
            base += dmax

    def _build(self, params) -> dict[str, torch.Tensor]:
        fam, dev = self.family, self.device
        Ac, Bc, Cc, Dc = (t.to(dev) for t in fam.core_matrices(params["gain"], params["time"]))
        eye = torch.eye(Ac.shape[-1], dtype=_F64, device=dev)
        if fam.nominal.integrating:  # each member's target equations (LTIPlant.rest)
            c = Ac.shape[-1]
            target = torch.cat([torch.cat([eye - Ac, -Bc], 2), torch.cat([Cc, Dc], 2)], 1)
            xu = torch.linalg.pinv(target)[:, :, c:]  # [m, c + n_u, n_y]: rest per unit y
            xc_per_y, u_per_y = xu[:, :c], xu[:, c:]
        else:
            xc_per_u = torch.linalg.solve(eye - Ac, Bc)  # [m, c, n_u]
            u_per_y = torch.linalg.pinv(Cc @ xc_per_u + Dc)  # [m, n_u, n_y]: each G(1)^+
            xc_per_y = xc_per_u @ u_per_y
        # At rest every dead-time register holds the rest input.
        regs = [u_per_y[:, j : j + 1].expand(-1, dmax, -1) for j, dmax in enumerate(fam.max_delay)]
        x_per_y = torch.cat([xc_per_y, *regs], 1)  # [m, n_x, n_y]
        return {
            "gain": params["gain"].to(dev),
            "time": params["time"].to(dev),
            "delay": params["delay"].to(dev),
            "Ac_T": Ac.transpose(1, 2),
            "Bc_T": Bc.transpose(1, 2),
            "Cc_T": Cc.transpose(1, 2),
            "Dc_T": Dc.transpose(1, 2),
            "y_to_u": u_per_y.transpose(1, 2),
            "y_to_x": x_per_y.transpose(1, 2),
        }

    def redraw(self, idx: torch.Tensor, generator: torch.Generator) -> None:
        """New members for rows ``idx`` (the parameters replaced, the matrices written)."""
        if self.fixed is not None:
            params = {k: v[idx.cpu()] for k, v in self.fixed.items()}
        else:
            params = self.family.sample(idx.numel(), generator)
        new = self._build(params)
        for k in self.KEYS:
            t = getattr(self, k)
            if k in self.PARAMS:
                t = t.clone()
                setattr(self, k, t)
            t[idx] = new[k]

    def step(self, x: torch.Tensor, u: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor]:
        """``(x[t+1], y[t+1])`` of every copy under the input ``u [N, n_u]`` it receives
        (``y[t+1] = C x[t+1] + D u[t]``, as the env reports it)."""
        c, d = self.c, self.delay
        xc, regs, now, nxt = x[:, :c], [], [], []
        for j, (base, dmax) in enumerate(self.blocks):
            full = torch.cat([u[:, j : j + 1], x[:, base : base + dmax]], 1)  # u(t), u(t-1)..
            now.append(full.gather(1, d[:, j : j + 1]))  # u_j(t - d_j): enters the dynamics
            regs.append(full[:, :dmax])
        u_in = torch.cat(now, 1)
        xc = _rowmul(xc, self.Ac_T) + _rowmul(u_in, self.Bc_T)
        y = _rowmul(xc, self.Cc_T)
        if self.has_d:  # the output's own feedthrough of u_j(t + 1 - d_j)
            for j in range(len(self.blocks)):
                full = torch.cat([u[:, j : j + 1], regs[j]], 1)
                nxt.append(full.gather(1, d[:, j : j + 1]))
            y = y + _rowmul(torch.cat(nxt, 1), self.Dc_T)
        return torch.cat([xc, *regs], 1), y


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
