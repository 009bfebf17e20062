"""The paper's evaluation scenarios (Fig 4-7), each a fixed, seeded set of episodes.

=========================  ==========================================================
scenario                   episodes
=========================  ==========================================================
``nominal``                the solved-criterion episodes, no noise (Fig 4-5, Fig 7)
``output_noise_0.1``       same, measurement noise variance 0.1 (Fig 6a/d)
``output_noise_0.3``       same, variance 0.3 (Fig 6b/e)
``input_noise_0.1``        same, noise of variance 0.1 on the applied input (Fig 6c/f)
``setpoint_change_out``    setpoint schedules within each episode, output noise 0.1 (6g/j)
``setpoint_change_inout``  the schedules with input and output noise 0.1 (Fig 6h/k)
``unseen_setpoints``       half-integers and a seeded random continuous set (Fig 6i/l)
``mimo_output_noise``      MIMO criterion episodes, output noise variance 0.01 (Fig 7)
``disturbance_step_input``   at rest at each setpoint, an unmeasured input load step
``disturbance_step_output``  the same at the output (both: every plant)
``disturbance_step_input_noisy``  the input load step under output noise (every plant)
``process_noise_walk``       a random-walk load at the input (process noise) under output
                             noise (every plant): estimation is not free
=========================  ==========================================================

On a one-output nonlinear plant the same scenarios are laid over the outputs a bounded
input holds (the wide-range criterion's), and each noise variance is scaled from the
paper machine's output box of 10 to the plant's, ``var x (range / 10)^2`` (input noise by
the input box), so the names keep their meaning: ``output_noise_0.1`` is noise of the same
size relative to the box.

The last two are where an estimator must trade tracking against noise; the
noise-tuned estimator baselines of :mod:`torchrl_pc.evaluation.estimators` read each
scenario's stated variances (``output_noise_var``, ``input_noise_var``,
``load_walk_var``).

Noise scenarios run each episode under several noise seeds (``noise_seeds``) and
report means over all of them, with the spread of the per-seed means.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass, field, replace

import torch

from torchrl_pc.envs.process_control import ProcessControlEnv
from torchrl_pc.envs.setpoints import SetpointSchedule
from torchrl_pc.evaluation.criterion import criterion_for, run_episodes, trajectory_metrics
from torchrl_pc.envs.disturbances import LoadDisturbance, RandomWalkLoad
from torchrl_pc.evaluation.metrics import aggregate, tracking_error
from torchrl_pc.plants.lti import LTIPlant
from torchrl_pc.plants.nonlinear import NonlinearPlant

__all__ = ["Scenario", "scenarios_for", "run_scenario", "SISO_SCENARIOS", "MIMO_SCENARIOS"]

SISO_SCENARIOS = (
    "nominal",
    "output_noise_0.1",
    "output_noise_0.3",
    "input_noise_0.1",
    "setpoint_change_out",
    "setpoint_change_inout",
    "disturbance_step_input",
    "disturbance_step_output",
    "disturbance_step_input_noisy",
    "process_noise_walk",
    "unseen_setpoints",
)
MIMO_SCENARIOS = (
    "nominal",
    "mimo_output_noise",
    "disturbance_step_input",
    "disturbance_step_output",
    "disturbance_step_input_noisy",
    "process_noise_walk",
)
#: Output noise variance of the noisy load scenarios, SISO and MIMO (the MIMO noise
#: scenario's 0.01, Fig 7).
LOAD_NOISE_VAR = {"siso": 0.1, "mimo": 0.01}
#: Per-sample standard deviation of the random-walk load, a fraction of each input's
#: range (SISO 0.5 % of the paper machine's 100; the column's strong direction amplifies
#: its inputs, so 0.1 %).
WALK_STD = {"siso": 0.005, "mimo": 0.001}


@dataclass
class Scenario:
    """Episodes ``y0``/``y_set`` ``[E, n_y]``, optional per-episode schedule, noise, seeds."""

    name: str
    y0: torch.Tensor
    y_set: torch.Tensor
    steps: int = 200
    output_noise_var: float = 0.0
    input_noise_var: float = 0.0
    schedule_steps: list[int] | None = None
    schedule_values: torch.Tensor | None = None  # [K, E, n_y]
    noise_seeds: list[int] = field(default_factory=lambda: [0])
    description: str = ""
    disturbance: LoadDisturbance | None = None  # an unmeasured load, per episode
    load_walk_var: list[float] | None = None  # random-walk input load, variance per input

    def __post_init__(self):
        if self.load_walk_var is not None:
            self.load_walk_var = [float(v) for v in self.load_walk_var]

    @property
    def noisy(self) -> bool:
        return self.output_noise_var > 0 or self.input_noise_var > 0 or bool(self.load_walk_var)

    def disturbances(self, seed: int) -> list[LoadDisturbance]:
        """The loads of one run under noise seed ``seed`` (the walk's path follows it)."""
        out = [] if self.disturbance is None else [self.disturbance]
        if self.load_walk_var is not None:
            out.append(RandomWalkLoad("input", var=self.load_walk_var, seed=seed))
        return out

    def make_env(self, plant: LTIPlant, seed: int, **env_kwargs) -> ProcessControlEnv:
        sched = None
        if self.schedule_steps is not None:
            sched = SetpointSchedule(self.schedule_steps, self.schedule_values)
        kw = {"settle_steps": 0, "max_steps": self.steps, **env_kwargs}
        return ProcessControlEnv(
            plant,
            batch_size=[self.y0.shape[0]],
            seed=seed,
            output_noise_var=self.output_noise_var,
            input_noise_var=self.input_noise_var,
            schedule=sched,
            disturbance=self.disturbances(seed),
            **kw,
        )


def _noise_scales(plant) -> tuple[float, float]:
    """Output and input noise variance factors: 1 on an LTI plant (the paper's absolute
    variances), ``(box range / 10)^2`` on a nonlinear one."""
    if not isinstance(plant, NonlinearPlant):
        return 1.0, 1.0
    return (float(plant.y_bounds.range[0]) / 10) ** 2, (float(plant.u_bounds.range[0]) / 10) ** 2


def _scaled(var: float, scale: float) -> float:
    """``var * scale`` to three significant figures (a variance a description states)."""
    return float(f"{var * scale:.3g}")


def _siso(plant: LTIPlant) -> dict[str, Scenario]:
    base = criterion_for(plant)
    if isinstance(plant, NonlinearPlant):  # the outputs a bounded input holds
        lo, hi = float(base.y_set.min()), float(base.y_set.max())
    else:
        lo, hi = float(plant.y_bounds.low[0]), float(plant.y_bounds.high[0])
    ys, us = _noise_scales(plant)
    seeds = [0, 1, 2, 3, 4]
    out = {
        "nominal": Scenario(
            "nominal",
            base.y0,
            base.y_set,
            steps=base.steps,
            description="step responses, the solved-criterion episodes",
        )
    }
    out.update(_noise_scenarios(base, ys, us, seeds))
    starts = torch.tensor([lo, (lo + hi) / 2, hi], dtype=torch.float64)
    out.update(_setpoint_change_scenarios(lo, hi, starts, ys, us, seeds))
    g = torch.Generator().manual_seed(6)
    if isinstance(plant, NonlinearPlant):  # between the criterion's setpoints
        levels = torch.unique(base.y_set)
        halves, what = 0.5 * (levels[1:] + levels[:-1]), "levels half-way between"
    else:
        halves, what = torch.arange(lo + 0.5, hi, 1.0, dtype=torch.float64), "half-integers"
    rand = lo + (hi - lo) * torch.rand(10, generator=g, dtype=torch.float64)
    sets = torch.cat([halves, rand])
    out.update(_disturbance_scenarios(plant, base))
    out["unseen_setpoints"] = Scenario(
        "unseen_setpoints",
        starts.repeat_interleave(sets.numel()).unsqueeze(-1),
        sets.repeat(starts.numel()).unsqueeze(-1),
        description=f"setpoints never shown in training: {what} and 10 random values",
    )
    return out


def _noise_scenarios(base, ys: float, us: float, seeds: list[int]) -> dict[str, Scenario]:
    """The criterion's episodes under measurement noise (variance 0.1 and 0.3) and input
    noise (0.1), scaled to the plant's ranges (``ys``, ``us``; see :func:`_scaled`)."""
    out = {}
    for var in (0.1, 0.3):
        out[f"output_noise_{var}"] = Scenario(
            f"output_noise_{var}",
            base.y0,
            base.y_set,
            steps=base.steps,
            output_noise_var=_scaled(var, ys),
            noise_seeds=seeds,
            description=f"measurement noise of variance {_scaled(var, ys)}",
        )
    out["input_noise_0.1"] = Scenario(
        "input_noise_0.1",
        base.y0,
        base.y_set,
        steps=base.steps,
        input_noise_var=_scaled(0.1, us),
        noise_seeds=seeds,
        description=f"input noise variance {_scaled(0.1, us)}",
    )
    return out


def _setpoint_change_scenarios(lo, hi, starts, ys, us, seeds) -> dict[str, Scenario]:
    """Three setpoints per episode (steps 0, 67, 134) from each of ``starts``, at fractions
    of the range ``[lo, hi]``, under output noise and under output and input noise."""
    plans = torch.tensor([[0.2, 0.8, 0.5], [0.8, 0.3, 0.6], [0.5, 0.9, 0.1]], dtype=torch.float64)
    y0 = starts.repeat_interleave(plans.shape[0]).unsqueeze(-1)
    vals = (lo + (hi - lo) * plans).repeat(starts.numel(), 1)  # [E, K]
    sched_vals = vals.T.unsqueeze(-1).contiguous()  # [K, E, 1]
    out = {}
    for name, ov, iv in (("setpoint_change_out", 0.1, 0.0), ("setpoint_change_inout", 0.1, 0.1)):
        ov, iv = _scaled(ov, ys), _scaled(iv, us)
        out[name] = Scenario(
            name,
            y0,
            vals[:, :1],
            output_noise_var=ov,
            input_noise_var=iv,
            schedule_steps=[0, 67, 134],
            schedule_values=sched_vals,
            noise_seeds=seeds,
            description=f"setpoint changes at steps 67 and 134, output noise "
            f"{ov}, input noise {iv}",
        )
    return out


def _mimo(plant: LTIPlant) -> dict[str, Scenario]:
    base = criterion_for(plant)
    return {
        "nominal": Scenario(
            "nominal",
            base.y0,
            base.y_set,
            steps=base.steps,
            description="the MIMO criterion episodes, no noise",
        ),
        "mimo_output_noise": Scenario(
            "mimo_output_noise",
            base.y0,
            base.y_set,
            steps=base.steps,
            output_noise_var=0.01,
            noise_seeds=[0, 1, 2],
            description="output noise variance 0.01 (Fig 7)",
        ),
        **_disturbance_scenarios(plant, base),
    }


#: When the load steps in, in samples after the start at rest at the setpoint.
DISTURBANCE_AT = 10


def _disturbance_scenarios(plant: LTIPlant, base) -> dict[str, Scenario]:
    """Load rejection: start at rest at each setpoint; at step 10 an unmeasured step of 10 %
    of the range hits the (first) input or output, in the direction the bounded input can
    still counter (towards the side of the range the operating point has room on)."""
    y_set = torch.unique(base.y_set, dim=0)
    n = y_set.shape[0]
    u_rest = plant.input_for_output(y_set)
    ub, yb = plant.u_bounds, plant.y_bounds
    size_u = torch.zeros(n, plant.n_u, dtype=torch.float64)
    size_u[:, 0] = 0.1 * ub.range[0] * torch.where(u_rest[:, 0] > ub.center[0], 1.0, -1.0)
    size_y = torch.zeros(n, plant.n_y, dtype=torch.float64)
    # towards the side with room: of the box, or of the held outputs on a nonlinear plant
    mid = (
        0.5 * (y_set[:, 0].min() + y_set[:, 0].max())
        if isinstance(plant, NonlinearPlant)
        else yb.center[0]
    )
    size_y[:, 0] = 0.1 * yb.range[0] * torch.where(y_set[:, 0] > mid, 1.0, -1.0)
    family = "siso" if plant.n_y == 1 else "mimo"
    noise, seeds = _scaled(LOAD_NOISE_VAR[family], _noise_scales(plant)[0]), [0, 1, 2]
    out = {}
    for where, size in (("input", size_u), ("output", size_y)):
        name = f"disturbance_step_{where}"
        out[name] = Scenario(
            name,
            y_set.clone(),
            y_set.clone(),
            steps=base.steps,
            disturbance=LoadDisturbance(where, size=size, at=DISTURBANCE_AT),
            description=f"at rest at the setpoint, an unmeasured {where} load step of 10 % "
            f"of the {'input' if where == 'input' else 'output'} range at step "
            f"{DISTURBANCE_AT}: IAE after it, peak deviation, recovery steps",
        )
    out["disturbance_step_input_noisy"] = replace(
        out["disturbance_step_input"],
        name="disturbance_step_input_noisy",
        output_noise_var=noise,
        noise_seeds=seeds,
        description=f"the input load step under output noise of variance {noise}",
    )
    walk = [(WALK_STD[family] * float(r)) ** 2 for r in ub.range]
    out["process_noise_walk"] = Scenario(
        "process_noise_walk",
        y_set.clone(),
        y_set.clone(),
        steps=base.steps,
        output_noise_var=noise,
        load_walk_var=walk,
        noise_seeds=seeds,
        description=f"at rest at the setpoint, a random-walk load at the input (increment "
        f"variance {', '.join(f'{w:.3g}' for w in walk)} per sample) under output noise "
        f"{noise}",
    )
    return out


def _rejection_metrics(traj: dict, at: int, band: float) -> dict[str, torch.Tensor]:
    """Per episode, from the load's step on: ``dist_iae`` (sum of ``|e|``), ``dist_peak``
    (largest ``|e|``) and ``dist_recovery`` (steps until ``|e| <= band`` for good)."""
    e = tracking_error(traj["y"], traj["y_set"]).abs().amax(-1)[:, at:]  # [E, T - at]
    outside = (e > band).to(torch.float64)
    idx = torch.arange(1, e.shape[1] + 1, dtype=torch.float64)
    return {
        "dist_iae": tracking_error(traj["y"], traj["y_set"]).abs()[:, at:].sum((1, 2)),
        "dist_peak": e.amax(-1),
        "dist_recovery": (outside * idx).amax(-1),
    }


def scenarios_for(plant: LTIPlant) -> dict[str, Scenario]:
    """The scenarios that fit ``plant``: the SISO set or the MIMO set."""
    return _siso(plant) if plant.n_y == 1 else _mimo(plant)


def run_scenario(
    scenario: Scenario,
    policy: Callable,
    plant: LTIPlant,
    *,
    criterion_band: float = 0.1,
    **env_kwargs,
) -> dict:
    """Run a scenario for one controller over all its noise seeds.

    Returns ``summary`` (means over every episode and seed, plus ``*_seed_min`` /
    ``*_seed_max`` of the per-seed means for IAE, and ``frac_settled``: the share of
    episodes the plant's solved criterion calls settled), ``episodes`` (per-episode
    metrics of all seeds, concatenated), and ``traj`` (the first seed's
    trajectories, for figures).
    """
    rule = criterion_for(plant)  # "settled" as the plant's solved criterion defines it
    per_seed, all_eps, first_traj = [], [], None
    for seed in scenario.noise_seeds:
        env = scenario.make_env(plant, seed, **env_kwargs)
        traj = run_episodes(policy, env, y0=scenario.y0, y_set=scenario.y_set, steps=scenario.steps)
        m = trajectory_metrics(traj, env, band=criterion_band)
        m["settled"] = rule.settled(traj)
        if scenario.disturbance is not None:
            m.update(_rejection_metrics(traj, scenario.disturbance.at, criterion_band))
        per_seed.append(aggregate(m))
        all_eps.append(m)
        first_traj = first_traj or traj
    eps = {k: torch.cat([m[k] for m in all_eps]) for k in all_eps[0]}
    summary = aggregate(eps)
    iaes = [s["mean_iae"] for s in per_seed]
    summary["iae_seed_min"], summary["iae_seed_max"] = min(iaes), max(iaes)
    summary["n_episodes"] = int(scenario.y0.shape[0])
    summary["n_seeds"] = len(scenario.noise_seeds)
    return {"summary": summary, "episodes": eps, "traj": first_traj}
