"""Closed-loop episodes in one batched env, and the solved criteria.

**SISO (paper machine)**, the project's acceptance test: nominal plant, deterministic
policy, no early termination, 200 steps, the 33 episodes ``y0 in {0, 5, 10} x
y_set in {0, ..., 10}``. An episode is *settled* when ``|e| <= 0.1`` at every
output time ``t >= 20`` and the mean ``|e|`` over the last 100 steps is at most
0.02. *Solved*: every episode settled.

**MIMO (distillation column)**: 12 reachable setpoint pairs (``|y1 - y2| <= 0.5``)
and 3 initial steady states, drawn with seed 2017; 200 steps; settled when every
output stays within 0.1 of its setpoint over the last 50 steps; solved: all 36.

**One-output nonlinear plants** (:func:`wide_range_criterion`): the SISO episodes laid
over the outputs a bounded input holds at rest (11 setpoints from 5 % to 95 % of that
range, from its bottom, middle and top), the band and final tolerance 1 % and 0.2 % of the
output box (the paper's 0.1 and 0.02 of its box of 10), so every episode crosses the
operating range where the local gain changes.
"""

from __future__ import annotations

import math
from collections.abc import Callable
from dataclasses import dataclass

import torch

from torchrl_pc.envs.process_control import ProcessControlEnv
from torchrl_pc.envs.setpoints import ReachableSetpoints
from torchrl_pc.evaluation.metrics import aggregate, episode_metrics, tracking_error
from torchrl_pc.plants.lti import LTIPlant
from torchrl_pc.plants.nonlinear import NonlinearPlant
from torchrl_pc.validation import ValidationError

__all__ = [
    "run_episodes",
    "trajectory_metrics",
    "SolvedCriterion",
    "siso_criterion",
    "mimo_criterion",
    "wide_range_criterion",
    "criterion_for",
    "scaled_criterion",
    "mpc_horizon_for",
    "PAPER_PLANTS",
]

Policy = Callable[[torch.Tensor], torch.Tensor]


@torch.no_grad()
def run_episodes(
    policy: Policy, env: ProcessControlEnv, *, y0: torch.Tensor, y_set: torch.Tensor, steps: int
) -> dict[str, torch.Tensor]:
    """Run ``policy`` (``obs [E, obs_dim] -> action [E, n_u]``) from given starts.

    A stateful controller's ``reset(n_envs)`` is called first, if it has one.

    Returns ``y``, ``y_measured``, ``y_set`` ``[E, steps+1, n_y]``, ``u`` (applied
    inputs) and ``action`` (the policy's own output) ``[E, steps, n_u]``, and
    ``reward`` ``[E, steps]``. The env is not reset between steps: set
    ``settle_steps=0`` and ``max_steps >= steps`` on it.
    """
    if env.settle_steps != 0 or env.max_steps < steps:
        raise ValidationError("evaluation needs an env with settle_steps=0 and max_steps >= steps")
    if hasattr(policy, "reset"):
        policy.reset(env.n_envs)
    td = env.reset_to(y0, y_set)
    ys, yms, sps, us, acts, rews = [td["y"]], [td["y_measured"]], [td["y_set"]], [], [], []
    for _ in range(steps):
        a = torch.as_tensor(policy(td["observation"]), dtype=torch.float32)
        a = a.reshape(env.n_envs, -1).detach()
        td = env.step_plants(a)
        ys.append(td["y"]), yms.append(td["y_measured"]), sps.append(td["y_set"])
        us.append(td["u"]), acts.append(a), rews.append(td["reward"].squeeze(-1))
    return {
        "y": torch.stack(ys, 1),
        "y_measured": torch.stack(yms, 1),
        "y_set": torch.stack(sps, 1),
        "u": torch.stack(us, 1),
        "action": torch.stack(acts, 1),
        "reward": torch.stack(rews, 1),
    }


def trajectory_metrics(
    traj: dict[str, torch.Tensor], env: ProcessControlEnv, *, band: float, final_window: int = 100
) -> dict[str, torch.Tensor]:
    """:func:`episode_metrics` of a :func:`run_episodes` trajectory, with the env's input bounds."""
    return episode_metrics(
        traj["y"],
        traj["y_set"],
        traj["u"],
        u_low=env.u_box.low,
        u_high=env.u_box.high,
        band=band,
        final_window=final_window,
    )


@dataclass
class SolvedCriterion:
    """A fixed set of nominal episodes and the rule that calls them settled.

    Parameters
    ----------
    y0, y_set : tensor ``[E, n_y]``
        Initial outputs and setpoints of the episodes.
    steps : int
    band : float
        Tolerance on ``|e|``.
    band_from : int
        ``|e| <= band`` is required at every output time ``t >= band_from``.
    final_window, final_tol : int, float or None
        Mean ``|e|`` over the last ``final_window`` steps must be ``<= final_tol``
        (skipped when ``final_tol`` is None).
    """

    y0: torch.Tensor
    y_set: torch.Tensor
    steps: int = 200
    band: float = 0.1
    band_from: int = 20
    final_window: int = 100
    final_tol: float | None = 0.02
    name: str = "criterion"

    def make_env(self, plant: LTIPlant, **env_kwargs) -> ProcessControlEnv:
        kw = {"settle_steps": 0, "max_steps": self.steps, **env_kwargs}
        return ProcessControlEnv(plant, batch_size=[self.y0.shape[0]], **kw)

    def settled(self, traj: dict[str, torch.Tensor]) -> torch.Tensor:
        e = tracking_error(traj["y"], traj["y_set"]).abs()
        ok = (e[:, self.band_from :] <= self.band).all(-1).all(-1)
        if self.final_tol is not None:
            ok &= e[:, -self.final_window :].mean((1, 2)) <= self.final_tol
        return ok

    def evaluate(
        self, policy: Policy, plant: LTIPlant, *, env: ProcessControlEnv | None = None, **env_kwargs
    ) -> dict:
        """Run the episodes; returns ``solved``, per-episode ``settled`` and metrics,
        their aggregate under ``summary``, and the trajectories under ``traj``."""
        env = env or self.make_env(plant, **env_kwargs)
        traj = run_episodes(policy, env, y0=self.y0, y_set=self.y_set, steps=self.steps)
        settled = self.settled(traj)
        per_ep = trajectory_metrics(
            traj, env, band=self.band, final_window=min(self.final_window, self.steps)
        )
        summary = aggregate(per_ep)
        summary["settled_fraction"] = float(settled.double().mean())
        summary["solved"] = bool(settled.all())
        return {
            "solved": bool(settled.all()),
            "settled": settled,
            "episodes": per_ep,
            "summary": summary,
            "traj": traj,
        }


def siso_criterion(y_bounds=(0.0, 10.0)) -> SolvedCriterion:
    """The paper machine's 33 episodes (see the module docstring)."""
    lo, hi = float(y_bounds[0]), float(y_bounds[1])
    starts = torch.tensor([lo, (lo + hi) / 2, hi], dtype=torch.float64)
    sets = torch.arange(int(lo), int(hi) + 1, dtype=torch.float64)
    y0 = starts.repeat_interleave(sets.numel()).unsqueeze(-1)
    ys = sets.repeat(starts.numel()).unsqueeze(-1)
    return SolvedCriterion(
        y0, ys, steps=200, band=0.1, band_from=20, final_window=100, final_tol=0.02, name="siso"
    )


def wide_range_criterion(plant: NonlinearPlant) -> SolvedCriterion:
    """A one-output nonlinear plant's episodes (see the module docstring)."""
    lo, hi = plant.output_range()
    span = hi - lo
    box = float(plant.y_bounds.range[0])
    sets = torch.linspace(lo + 0.05 * span, hi - 0.05 * span, 11, dtype=torch.float64)
    starts = sets[[0, 5, 10]]
    y0 = starts.repeat_interleave(sets.numel()).unsqueeze(-1)
    ys = sets.repeat(starts.numel()).unsqueeze(-1)
    return SolvedCriterion(
        y0,
        ys,
        steps=200,
        band=0.01 * box,
        band_from=20,
        final_window=100,
        final_tol=0.002 * box,
        name="wide_range",
    )


def mimo_criterion(
    plant: LTIPlant,
    *,
    n_setpoints: int = 12,
    n_starts: int = 3,
    max_spread: float = 0.5,
    seed: int = 2017,
) -> SolvedCriterion:
    """The distillation column's 36 episodes (see the module docstring)."""
    g = torch.Generator().manual_seed(seed)
    sampler = ReachableSetpoints(plant, plant.u_bounds, plant.y_bounds, max_spread=max_spread)
    sets = sampler.sample(n_setpoints, g)
    starts = sampler.sample(n_starts, g)
    y0 = starts.repeat_interleave(n_setpoints, 0)
    ys = sets.repeat(n_starts, 1)
    return SolvedCriterion(
        y0, ys, steps=200, band=0.1, band_from=150, final_window=50, final_tol=None, name="mimo"
    )


#: The paper's plants keep the paper's criteria exactly (their MPC settles well inside).
PAPER_PLANTS = ("paper_machine", "distillation_column")

_SCALED: dict[bytes, SolvedCriterion] = {}


def criterion_for(plant: LTIPlant, y_bounds=None) -> SolvedCriterion:
    """The solved criterion of a plant, scaled to its own time scale.

    One-output plants get the SISO episodes, others the MIMO ones. The paper's two
    plants keep the paper's criteria. Any other plant gets them *scaled*: its setpoints
    are the ones a bounded input holds, and the band starts where a bounded-input MPC
    with the plant's own model (:func:`mpc_horizon_for` steps) has settled every
    episode, with 20 % to spare (never before the paper's step), the episodes lengthened
    so the final window still follows. "Solved" then means as settled as a good
    model-based controller gets, on any plant. Cached per plant.
    """
    nonlinear = isinstance(plant, NonlinearPlant)
    if plant.n_y == 1 and nonlinear:
        base = wide_range_criterion(plant)
    elif plant.n_y == 1:
        yb = y_bounds or (float(plant.y_bounds.low[0]), float(plant.y_bounds.high[0]))
        base = siso_criterion(yb)
    else:
        base = mimo_criterion(plant)
    if plant.name in PAPER_PLANTS:
        return base
    key = (
        repr((repr(plant), repr(plant.f), y_bounds)).encode()  # f: a member's own model
        if nonlinear
        else (
            b"".join(
                t.numpy().tobytes()
                for t in (
                    plant.A,
                    plant.B,
                    plant.C,
                    plant.D,
                    plant.u_bounds.low,
                    plant.u_bounds.high,
                )
            )
            + repr(
                (plant.dt, y_bounds, plant.y_bounds.low.tolist(), plant.y_bounds.high.tolist())
            ).encode()
        )
    )
    if key not in _SCALED:
        _SCALED[key] = scaled_criterion(plant, base)
    return _SCALED[key]


def mpc_horizon_for(plant: LTIPlant) -> int:
    """An MPC horizon covering the plant's dead time and most of its lag (10 to 40 steps):
    ``ceil((theta + 3 tau) / dt)`` from each loop's FOPDT fit; for an integrating or
    unstable loop ``tau`` is the closed-loop time SIMC gives it, ``2 theta + dt``
    (``tau_c + theta_e`` with ``tau_c = theta_e = theta + dt / 2``)."""
    from torchrl_pc.baselines.pi import loop_fits

    def tau(m):
        return m["tau"] if m["kind"] == "fopdt" else 2 * m["theta"] + plant.dt

    need = max(math.ceil((m["theta"] + 3 * tau(m)) / plant.dt) for m in loop_fits(plant))
    return int(min(max(need, 10), 40))


def scaled_criterion(plant: LTIPlant, base: SolvedCriterion) -> SolvedCriterion:
    """``base`` scaled to ``plant``'s time scale (what :func:`criterion_for` caches): the
    reachable episodes, the band from 1.2x the worst settling step of a bounded-input MPC
    with the plant's model (never before ``base.band_from``), the episodes lengthened so
    the final window follows."""
    from torchrl_pc.baselines.operating_point import linear_mpc
    from torchrl_pc.envs.process_control import _unreachable

    keep = ~_unreachable(plant, plant.u_bounds, base.y_set)
    y0, y_set = base.y0[keep], base.y_set[keep]
    kept = torch.unique(y_set, dim=0)
    if len(kept) < 2:  # a tracking criterion needs two setpoints
        raise ValidationError(
            f"plant {plant.name!r}: the {base.name} criterion keeps {len(kept)} reachable "
            f"setpoint(s) {kept.tolist()} of {len(torch.unique(base.y_set, dim=0))}: "
            f"no constant input in {plant.u_bounds} holds the others inside {plant.y_bounds} "
            f"({plant.gain_text()}); check the gain's sign and the boxes "
            "(plant.gain_scale, plant.u_bounds, plant.y_bounds)"
        )
    steps = base.steps * 3  # room to settle a slow plant; trimmed below
    env = ProcessControlEnv(plant, batch_size=[y0.shape[0]], settle_steps=0, max_steps=steps)
    mpc = linear_mpc(plant, horizon=mpc_horizon_for(plant))
    traj = run_episodes(mpc, env, y0=y0, y_set=y_set, steps=steps)
    settle = int(trajectory_metrics(traj, env, band=base.band)["settling_step"].max())
    band_from = max(base.band_from, math.ceil(1.2 * settle))
    return SolvedCriterion(
        y0,
        y_set,
        steps=max(base.steps, band_from + base.final_window),
        band=base.band,
        band_from=band_from,
        final_window=base.final_window,
        final_tol=base.final_tol,
        name=f"{base.name}_scaled",
    )
