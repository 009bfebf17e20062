"""Evaluation under model error: controllers designed on the model, run on the true plant.

A loop is judged on the worst case of the plants it will meet, not on the model
alone. :func:`model_error_grid` gives the variants a robust-control study starts
from, each a member of the nominal plant's
:class:`~torchrl_pc.plants.family.PlantFamily`:

=================  ===================================================================
variant            true plant
=================  ===================================================================
``nominal``        the model itself
``gain x0.7/1.4``  every input's gain scaled
``time x0.6/1.6``  every time constant scaled (the dead time kept)
``delay -1/+2``    the dead time one sample shorter, two longer (``+1``/``+2`` on a
                   plant without dead time)
corners            gain x0.7 and x1.4 with each of the two delay offsets
=================  ===================================================================

On a nonlinear plant the grid is the same (:mod:`~torchrl_pc.plants.nonlinear_family`:
the gain is the actuator's around the operating point, the time scale the balances', the
dead time a delay of the inputs). A variant whose true plant the fixed-step integrator
cannot follow (a reactor that ignites under the stronger actuator) is not run; its rows
say why (``skipped``).

:func:`run_model_error` runs every controller on every variant through the same
scenario (the nominal episodes by default; those a bounded input cannot hold on
that variant are left out and counted) and reports, per variant and controller, the
median and worst IAE over the episodes, the settled fraction
(:func:`judged_criterion`), the largest steady offset and the episodes that limit-cycle
(:func:`limit_cycle`). A controller is a callable or a factory ``plant -> callable``
called with the true plant: the oracle MPC is ``lambda p: MPCController(p, ...)``.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass, replace

import torch

from torchrl_pc.envs.disturbances import LoadDisturbance
from torchrl_pc.envs.process_control import _unreachable
from torchrl_pc.evaluation.criterion import SolvedCriterion, criterion_for
from torchrl_pc.evaluation.metrics import tracking_error
from torchrl_pc.evaluation.scenarios import Scenario, run_scenario
from torchrl_pc.plants.family import PlantFamily
from torchrl_pc.plants.lti import LTIPlant
from torchrl_pc.plants.nonlinear import NonlinearPlant
from torchrl_pc.validation import ValidationError

__all__ = [
    "ModelVariant",
    "model_error_grid",
    "true_plant",
    "judged_criterion",
    "limit_cycle",
    "run_model_error",
    "on_true_plant",
    "MODEL_ERROR_METRICS",
]

#: Columns of the model-error table: (key, header).
MODEL_ERROR_METRICS = (
    ("median_iae", "median IAE"),
    ("worst_iae", "worst IAE"),
    ("frac_settled", "settled"),
    ("max_offset", "max offset"),
    ("limit_cycles", "limit cycles"),
)


@dataclass(frozen=True)
class ModelVariant:
    """A true plant relative to the model: gain and time scales, dead-time offset."""

    name: str
    gain: float = 1.0
    time: float = 1.0
    delay: int = 0


def model_error_grid(plant: LTIPlant) -> list[ModelVariant]:
    """The variants of the module docstring for ``plant``.

    Examples
    --------
    >>> from torchrl_pc.plants import fopdt, paper_machine
    >>> [v.name for v in model_error_grid(fopdt())][:7]
    ['nominal', 'gain x0.7', 'gain x1.4', 'time x0.6', 'time x1.6', 'delay -1', 'delay +2']
    >>> [v.name for v in model_error_grid(paper_machine())][5:7]  # no dead time to shorten
    ['delay +1', 'delay +2']
    >>> from torchrl_pc.plants import cstr
    >>> [v.name for v in model_error_grid(cstr())][-1]  # a nonlinear plant's: the same grid
    'gain x1.4, delay +2'
    """
    short = -1 if min(plant.input_delay) >= 1 else 1
    out = [
        ModelVariant("nominal"),
        ModelVariant("gain x0.7", gain=0.7),
        ModelVariant("gain x1.4", gain=1.4),
        ModelVariant("time x0.6", time=0.6),
        ModelVariant("time x1.6", time=1.6),
    ]
    out += [ModelVariant(f"delay {short:+d}", delay=short), ModelVariant("delay +2", delay=2)]
    for g in (0.7, 1.4):
        for d in (short, 2):
            out.append(ModelVariant(f"gain x{g:g}, delay {d:+d}", gain=g, delay=d))
    return out


def true_plant(plant: LTIPlant, variant: ModelVariant) -> LTIPlant:
    """The member of ``plant``'s family that ``variant`` describes (same name, bounds); a
    nonlinear plant's is a :class:`~torchrl_pc.plants.NonlinearPlant` (a
    ``ValueError`` where its integration cannot be made accurate)."""
    fam = PlantFamily(plant)
    delay = [max(0, d + variant.delay) for d in plant.input_delay]
    return fam.member(gain=[variant.gain] * plant.n_u, time=variant.time, delay=delay)


def judged_criterion(plant: LTIPlant, truth: LTIPlant) -> SolvedCriterion:
    """The rule that calls an episode on the true plant ``truth`` settled, for a controller
    designed on ``plant``: settled within the episode, with no offset and no sustained
    oscillation. The episodes are those of ``truth``'s own solved criterion that a
    bounded input holds there, long enough for an MPC given ``truth`` to settle and for
    the model's band start (:func:`~torchrl_pc.evaluation.criterion.criterion_for`), plus
    the final window; settled: ``|e| <= band`` over the whole final window and its mean
    ``|e|`` within the criterion's tolerance. How fast is the IAE's to say."""
    own, model = criterion_for(truth), criterion_for(plant)
    steps = max(own.steps, max(own.band_from, model.band_from) + own.final_window)
    keep = ~_unreachable(truth, truth.u_bounds, own.y_set)
    return SolvedCriterion(
        own.y0[keep],
        own.y_set[keep],
        steps=steps,
        band=own.band,
        band_from=steps - own.final_window,
        final_window=own.final_window,
        final_tol=own.final_tol,
        name=own.name,
    )


def limit_cycle(
    e: torch.Tensor, *, window: int = 100, amplitude: float = 0.01, crossings: int = 4
) -> torch.Tensor:
    """Per episode: does the error sustain an oscillation over the last ``window`` steps?

    ``e [E, T]`` (or ``[E, T, n_y]``, the largest output's verdict). Over the window the
    error less its mean must swing by more than ``amplitude`` (half its peak-to-peak),
    cross zero at least ``crossings`` times (with a hysteresis of a quarter of the
    swing, so noise on a settled loop does not count), and keep at least half of its
    swing from the window's first half into its second (a decaying transient does
    not count).

    Examples
    --------
    >>> t = torch.arange(200.0)
    >>> sine = 0.5 * torch.sin(2 * torch.pi * t / 20)
    >>> decaying = sine * torch.exp(-t / 15)
    >>> offset = torch.full_like(t, 0.8)
    >>> limit_cycle(torch.stack([sine, decaying, offset, 1e-3 * sine])).tolist()
    [True, False, False, False]
    """
    if e.ndim == 3:
        return torch.stack([limit_cycle(e[..., i], window=window, amplitude=amplitude,
                                        crossings=crossings) for i in range(e.shape[-1])],
                           -1).any(-1)  # fmt: skip
    w = e[:, -min(window, e.shape[1]) :].to(torch.float64)
    w = w - w.mean(1, keepdim=True)
    swing = (w.amax(1) - w.amin(1)) / 2
    half = w.shape[1] // 2
    first = (w[:, :half].amax(1) - w[:, :half].amin(1)) / 2
    second = (w[:, half:].amax(1) - w[:, half:].amin(1)) / 2
    sustained = second >= 0.5 * first
    h = 0.25 * swing.unsqueeze(1)
    state = torch.where(w > h, 1, torch.where(w < -h, -1, 0))
    counts = []
    for row in state:  # sign changes between the hysteresis levels
        s = row[row != 0]
        counts.append(int((s[1:] != s[:-1]).sum()) if s.numel() else 0)
    n_cross = torch.tensor(counts)
    return (swing > amplitude) & (n_cross >= crossings) & sustained


def _variant_scenario(scenario: Scenario, plant: LTIPlant) -> tuple[Scenario, int]:
    """The episodes of ``scenario`` whose setpoints a bounded input holds on ``plant``,
    and how many were left out."""
    keep = ~_unreachable(plant, plant.u_bounds, scenario.y_set)
    if bool(keep.all()):
        return scenario, 0
    sv = scenario.schedule_values
    dist = scenario.disturbance
    if dist is not None and dist.size.ndim == 2:  # one load per episode: keep their rows
        dist = LoadDisturbance(
            dist.where, size=dist.size[keep], at=dist.at, ramp_steps=dist.ramp_steps
        )
    return (
        replace(
            scenario,
            y0=scenario.y0[keep],
            y_set=scenario.y_set[keep],
            schedule_values=None if sv is None else sv[:, keep],
            disturbance=dist,
        ),
        int((~keep).sum()),
    )


def run_model_error(
    controllers: dict[str, Callable],
    plant: LTIPlant,
    *,
    variants: list[ModelVariant] | None = None,
    scenario: Scenario | None = None,
    window: int = 100,
    criterion_band: float = 0.1,
    progress: Callable[[str], None] | None = None,
    **env_kwargs,
) -> dict[str, dict[str, dict]]:
    """Every controller on every variant's true plant; ``{variant: {controller: row}}``.

    Parameters
    ----------
    controllers : dict of name to callable or factory
        A controller ``obs -> u`` (designed on the model: the same object runs on every
        variant, reset before each), or a factory marked by :func:`on_true_plant`
        called with each true plant (the oracle).
    plant : LTIPlant
        The model (nominal plant).

    Keyword Arguments
    -----------------
    variants : list of ModelVariant, optional
        Default :func:`model_error_grid`.
    scenario : Scenario, optional
        Default: the nominal episodes of ``plant``'s solved criterion.
    window : int
        The final window of the offset and the limit-cycle test.
    env_kwargs
        The observation and reward options of the run (``summary.json``'s ``eval_env``).

    Each row holds ``median_iae``, ``worst_iae``, ``frac_settled``, ``max_offset`` (the
    largest ``|mean e|`` over the final window), ``limit_cycles`` (episodes), ``n_episodes``
    and ``n_unreachable`` (left out: no bounded input holds them there); or ``skipped``
    (why) alone, on a variant of a nonlinear plant that cannot be simulated."""
    variants = model_error_grid(plant) if variants is None else variants
    truths, skipped = _true_plants(plant, variants)
    rules = {name: judged_criterion(plant, truth) for name, truth in truths.items()}
    if scenario is None:
        base = criterion_for(plant)
        steps = max([base.steps] + [r.steps for r in rules.values()])
        scenario = Scenario("nominal", base.y0, base.y_set, steps=steps)
    out: dict[str, dict[str, dict]] = {}
    for v in variants:
        if v.name in skipped:
            out[v.name] = {name: {"skipped": skipped[v.name]} for name in controllers}
            continue
        truth, rule = truths[v.name], rules[v.name]
        sc, dropped = _variant_scenario(scenario, truth)
        out[v.name] = {}
        for name, ctrl in controllers.items():
            if progress is not None:
                progress(f"{v.name}: {name}")
            policy = ctrl(truth) if getattr(ctrl, "on_true_plant", False) else ctrl
            res = run_scenario(sc, policy, truth, criterion_band=criterion_band, **env_kwargs)
            row = {"n_episodes": int(sc.y0.shape[0]), "n_unreachable": dropped}
            out[v.name][name] = {**_row(res, rule, window), **row}
    return out


def _true_plants(plant, variants: list[ModelVariant]) -> tuple[dict, dict]:
    """``({variant: true plant}, {variant: why not})``: the variants of a nonlinear plant
    whose member the fixed-step integrator cannot follow are the second's."""
    truths, skipped = {}, {}
    for v in variants:
        try:
            truths[v.name] = true_plant(plant, v)
        except ValidationError as err:
            if not isinstance(plant, NonlinearPlant):
                raise
            skipped[v.name] = f"not simulated: {err}"
    return truths, skipped


def _row(res: dict, rule, window: int) -> dict:
    """One controller's row on one variant from its scenario run ``res``, judged by the
    variant's ``rule`` (:func:`judged_criterion`)."""
    traj, iae = res["traj"], res["episodes"]["iae"]
    e = tracking_error(traj["y"], traj["y_set"])  # [E, T+1, n_y]
    settled = rule.settled({k: traj[k][:, : rule.steps + 1] for k in ("y", "y_set")})
    return {
        "median_iae": float(iae.median()),
        "worst_iae": float(iae.max()),
        "frac_settled": float(settled.double().mean()),
        "max_offset": float(e[:, -window:].mean(1).abs().max()),
        "limit_cycles": int(limit_cycle(e, window=window).sum()),
    }


def on_true_plant(factory: Callable[[LTIPlant], Callable]) -> Callable[[LTIPlant], Callable]:
    """Mark ``factory`` (``true plant -> controller``) for :func:`run_model_error`: it is
    built anew on each variant's true plant (the oracle), not designed on the model."""
    factory.on_true_plant = True
    return factory
