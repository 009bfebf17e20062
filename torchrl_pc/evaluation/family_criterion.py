"""The solved criterion of a plant family: settled on the nominal plant and its extremes.

A controller trained on a :class:`~torchrl_pc.plants.family.PlantFamily` is kept for
how it holds on the plants it will meet, not on the model alone. The criterion asks
of every member that it settles within the episode, offset-free and without a
sustained oscillation (:func:`~torchrl_pc.evaluation.model_error.judged_criterion`, the
model-error table's rule): robust stability and offset-free tracking, the spec of a
loop that must hold on all of them; how fast is the IAE's to say (a controller that
holds on the whole family is slower on the nominal plant than one tuned to it alone).
The members, in one batched env, are the variants of the model-error grid
(:func:`~torchrl_pc.evaluation.model_error.model_error_grid`) that the family's ranges
hold, at their ends:

- the nominal plant;
- the four corners of the gain and delay ranges, at the nominal time constants;
- each end of the gain range alone, at the nominal dead time;
- every dead time of the delay range (a few samples; on a MIMO plant the inputs' delays
  stepped together), at the nominal gain;
- the two ends of the time range, at the nominal gain and delay.

An unset range stays nominal (repeated members are dropped). The corners alone do not
hold the rest: on the paper machine a loop that settles every episode at gain x1.4 and
two samples more dead time limit-cycled at gain x1 and the same dead time.

Episodes a member's bounded input cannot hold are left out of its criterion.
*Solved*: every episode of every member settled.
"""

from __future__ import annotations

import torch

from torchrl_pc.envs.process_control import ProcessControlEnv
from torchrl_pc.evaluation.criterion import (
    SolvedCriterion,
    criterion_for,
    run_episodes,
    trajectory_metrics,
)
from torchrl_pc.evaluation.metrics import aggregate
from torchrl_pc.evaluation.model_error import judged_criterion
from torchrl_pc.plants.family import PlantFamily
from torchrl_pc.validation import ValidationError

__all__ = ["FamilyCriterion", "extreme_members"]


def extreme_members(family: PlantFamily) -> list[dict]:
    """The members of the module docstring as ``{"gain", "time", "delay"}`` lists (the
    member's own dead time), the nominal first, without repeats.

    Examples
    --------
    >>> from torchrl_pc.plants import fopdt
    >>> fam = PlantFamily(fopdt(), gain=(0.7, 1.4), time=(0.6, 1.6), delay=(-1, 2))
    >>> for m in extreme_members(fam):
    ...     print(m["gain"][0], m["time"], m["delay"][0])
    1.0 1.0 3
    1.4 1.0 5
    1.4 1.0 2
    0.7 1.0 5
    0.7 1.0 2
    1.4 1.0 3
    0.7 1.0 3
    1.0 1.0 2
    1.0 1.0 4
    1.0 1.0 5
    1.0 0.6 3
    1.0 1.6 3
    """
    n_u, d0 = family.n_u, family.nominal_delay
    gains = [(1.0, 1.0)] * n_u if family.gain is None else family.gain
    t_lo, t_hi = (1.0, 1.0) if family.time is None else family.time
    offs = [(0, 0)] * n_u if family.delay is None else family.delay
    nominal = {"gain": [1.0] * n_u, "time": 1.0, "delay": list(d0)}
    out = [nominal]
    for g_end in (1, 0):  # the higher gain first
        for d_end in (1, 0):
            out.append(
                {
                    "gain": [float(g[g_end]) for g in gains],
                    "time": 1.0,
                    "delay": [max(0, d + o[d_end]) for d, o in zip(d0, offs, strict=True)],
                }
            )
    for g_end in (1, 0):
        out.append({**nominal, "gain": [float(g[g_end]) for g in gains]})
    lo = [max(0, d + o[0]) for d, o in zip(d0, offs, strict=True)]
    hi = [max(0, d + o[1]) for d, o in zip(d0, offs, strict=True)]
    for k in range(max(h - lo_ for lo_, h in zip(lo, hi, strict=True)) + 1 if n_u else 0):
        out.append({**nominal, "delay": [min(a + k, b) for a, b in zip(lo, hi, strict=True)]})
    out += [{**nominal, "time": float(t)} for t in (t_lo, t_hi)]
    unique = []
    for m in out:
        if m not in unique:
            unique.append(m)
    return unique


class FamilyCriterion:
    """The criterion of the module docstring, with :class:`SolvedCriterion`'s interface
    (``make_env``, ``evaluate``, ``band_from``, ``name``) for the training loop.

    ``band_from`` is the nominal plant's own solved criterion's (the trim's hold reads it);
    the episodes run the longest of the members' steps.
    """

    def __init__(self, family: PlantFamily):
        self.family = family
        self.members = extreme_members(family)
        self.criteria: list[SolvedCriterion] = []
        for m in self.members:
            truth = family.member(gain=m["gain"], time=m["time"], delay=m["delay"])
            crit = judged_criterion(family.nominal, truth)
            if not crit.y0.shape[0]:
                raise ValidationError(
                    f"plant.family: the member {m} holds none of the criterion's setpoints "
                    f"with the inputs in {truth.u_bounds}; narrow the family"
                )
            self.criteria.append(crit)
        nominal = self.criteria[0]
        self.band_from, self.band = criterion_for(family.nominal).band_from, nominal.band
        self.steps = max(c.steps for c in self.criteria)
        self.name = f"{nominal.name}_family"
        self.sizes = [c.y0.shape[0] for c in self.criteria]
        self.y0 = torch.cat([c.y0 for c in self.criteria])
        self.y_set = torch.cat([c.y_set for c in self.criteria])

    def member_params(self) -> dict[str, torch.Tensor]:
        """Each episode's member, ``{"gain", "time", "delay"}`` rows."""
        rows = [(m, n) for m, n in zip(self.members, self.sizes, strict=True)]
        return {
            "gain": torch.tensor([m["gain"] for m, n in rows for _ in range(n)]),
            "time": torch.tensor([[m["time"]] for m, n in rows for _ in range(n)]),
            "delay": torch.tensor([m["delay"] for m, n in rows for _ in range(n)]),
        }

    def make_env(self, plant, **env_kwargs) -> ProcessControlEnv:
        if plant is not self.family.nominal:
            raise ValidationError("a family criterion runs on its family's nominal plant")
        kw = {"settle_steps": 0, "max_steps": self.steps, **env_kwargs}
        return ProcessControlEnv(
            plant,
            batch_size=[self.y0.shape[0]],
            family=self.family,
            members=self.member_params(),
            **kw,
        )

    def evaluate(self, policy, plant, *, env: ProcessControlEnv | None = None, **env_kwargs):
        """As :meth:`SolvedCriterion.evaluate`; ``summary`` adds each member's settled
        fraction (``settled_member_<i>``), ``traj`` is the nominal member's."""
        env = env or self.make_env(plant, **env_kwargs)
        traj = run_episodes(policy, env, y0=self.y0, y_set=self.y_set, steps=self.steps)
        settled, per_ep, fracs, i = [], [], {}, 0
        for k, (crit, n) in enumerate(zip(self.criteria, self.sizes, strict=True)):
            part = {
                key: v[i : i + n, : crit.steps + (1 if key in ("y", "y_measured", "y_set") else 0)]
                for key, v in traj.items()
            }
            ok = crit.settled(part)
            settled.append(ok)
            per_ep.append(
                trajectory_metrics(
                    part, env, band=crit.band, final_window=min(crit.final_window, crit.steps)
                )
            )
            fracs[f"settled_member_{k}"] = float(ok.double().mean())
            i += n
        settled = torch.cat(settled)
        episodes = {k: torch.cat([m[k] for m in per_ep]) for k in per_ep[0]}
        summary = aggregate(episodes)
        summary["settled_fraction"] = float(settled.double().mean())
        summary["solved"] = bool(settled.all())
        summary.update(fracs)
        n0 = self.sizes[0]
        return {
            "solved": summary["solved"],
            "settled": settled,
            "episodes": episodes,
            "summary": summary,
            "traj": {k: v[:n0] for k, v in traj.items()},
        }
