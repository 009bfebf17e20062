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
=========================  ==========================================================

Noise scenarios run each episode under several noise seeds (``noise_seeds``) and
report means over all of them, with the spread of the per-seed means.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass, field

import torch

from torchrl_pc.envs.process_control import ProcessControlEnv
from torchrl_pc.envs.setpoints import SetpointSchedule
from torchrl_pc.evaluation.criterion import criterion_for, run_episodes, trajectory_metrics
from torchrl_pc.evaluation.metrics import aggregate
from torchrl_pc.plants.lti import LTIPlant

__all__ = ["Scenario", "scenarios_for", "run_scenario", "SISO_SCENARIOS", "MIMO_SCENARIOS"]

SISO_SCENARIOS = (
    "nominal",
    "output_noise_0.1",
    "output_noise_0.3",
    "input_noise_0.1",
    "setpoint_change_out",
    "setpoint_change_inout",
    "unseen_setpoints",
)
MIMO_SCENARIOS = ("nominal", "mimo_output_noise")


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

    @property
    def noisy(self) -> bool:
        return self.output_noise_var > 0 or self.input_noise_var > 0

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
            **kw,
        )


def _siso(plant: LTIPlant) -> dict[str, Scenario]:
    base = criterion_for(plant)
    lo, hi = float(plant.y_bounds.low[0]), float(plant.y_bounds.high[0])
    seeds = [0, 1, 2, 3, 4]
    out = {
        "nominal": Scenario(
            "nominal",
            base.y0,
            base.y_set,
            description="step responses, the solved-criterion episodes",
        )
    }
    for var in (0.1, 0.3):
        out[f"output_noise_{var}"] = Scenario(
            f"output_noise_{var}",
            base.y0,
            base.y_set,
            output_noise_var=var,
            noise_seeds=seeds,
            description=f"measurement noise of variance {var}",
        )
    out["input_noise_0.1"] = Scenario(
        "input_noise_0.1",
        base.y0,
        base.y_set,
        input_noise_var=0.1,
        noise_seeds=seeds,
        description="input noise variance 0.1",
    )
    span = hi - lo
    plans = torch.tensor([[0.2, 0.8, 0.5], [0.8, 0.3, 0.6], [0.5, 0.9, 0.1]], dtype=torch.float64)
    starts = torch.tensor([lo, (lo + hi) / 2, hi], dtype=torch.float64)
    y0 = starts.repeat_interleave(plans.shape[0]).unsqueeze(-1)
    vals = (lo + span * plans).repeat(starts.numel(), 1)  # [E, K]
    sched_vals = vals.T.unsqueeze(-1).contiguous()  # [K, E, 1]
    for name, ov, iv in (("setpoint_change_out", 0.1, 0.0), ("setpoint_change_inout", 0.1, 0.1)):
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
    g = torch.Generator().manual_seed(6)
    halves = torch.arange(lo + 0.5, hi, 1.0, dtype=torch.float64)
    rand = lo + span * torch.rand(10, generator=g, dtype=torch.float64)
    sets = torch.cat([halves, rand])
    out["unseen_setpoints"] = Scenario(
        "unseen_setpoints",
        starts.repeat_interleave(sets.numel()).unsqueeze(-1),
        sets.repeat(starts.numel()).unsqueeze(-1),
        description="setpoints never shown in training: half-integers and 10 random values",
    )
    return out


def _mimo(plant: LTIPlant) -> dict[str, Scenario]:
    base = criterion_for(plant)
    return {
        "nominal": Scenario(
            "nominal", base.y0, base.y_set, description="the MIMO criterion episodes, no noise"
        ),
        "mimo_output_noise": Scenario(
            "mimo_output_noise",
            base.y0,
            base.y_set,
            output_noise_var=0.01,
            noise_seeds=[0, 1, 2],
            description="output noise variance 0.01 (Fig 7)",
        ),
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
