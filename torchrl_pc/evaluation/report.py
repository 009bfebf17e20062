"""The evaluation report of a run: learned policy vs PI vs MPC (vs deadbeat) per scenario.

Every scenario also runs the estimator baselines tuned to its stated noise
(:mod:`torchrl_pc.evaluation.estimators`: offset-free MPC with a noise-tuned Kalman
filter, filtered SIMC PI), and each table ends with the learned controller's IAE
against the best baseline on that scenario, named.

:func:`evaluate_run` loads ``<run_dir>/policy.pt2`` and ``summary.json`` (plant
matrices, bounds, observation layout), runs every scenario that fits the plant
for every controller through the same env and metrics, and writes
``<run_dir>/report/``: one PNG per scenario (outputs with dashed setpoints, and
inputs), ``metrics.json``, ``learning_curve.png`` (from ``history.csv``) and
``report.md`` with a controller x metric table per scenario and the figures.
"""

from __future__ import annotations

import contextlib
import csv
import json
from pathlib import Path

import filelock
import torch
from matplotlib.ticker import FuncFormatter

from torchrl_pc.agents.integral_trim import IntegralTrim, trim_settings
from torchrl_pc.baselines import (
    DeadbeatController,
    MPCController,
    PIController,
)
from torchrl_pc.evaluation.criterion import PAPER_PLANTS, mpc_horizon_for
from torchrl_pc.evaluation.estimators import describe_tuning, estimator_baselines
from torchrl_pc.evaluation.model_error import (
    MODEL_ERROR_METRICS,
    model_error_grid,
    on_true_plant,
    run_model_error,
)
from torchrl_pc.evaluation.plots import new_figure, plot_responses
from torchrl_pc.evaluation.scenarios import run_scenario, scenarios_for
from torchrl_pc.baselines.nmpc import NMPCController
from torchrl_pc.baselines.operating_point import (
    design_model,
    linear_mpc,
    linear_pi,
    on_plant,
    unwrap,
)
from torchrl_pc.plants.lti import LTIPlant
from torchrl_pc.plants.nonlinear import NonlinearPlant
from torchrl_pc.run_record import POLICY_FILE, RunRecord
from torchrl_pc.validation import ValidationError

__all__ = [
    "deployed_controller",
    "evaluate_run",
    "controllers_for",
    "resolve_mpc_horizon",
    "best_baseline",
    "describe_controllers",
    "model_error_controllers",
    "model_error_section",
    "REPORT_METRICS",
]

#: Columns of the report tables: (metric key, header).
REPORT_METRICS = (
    ("mean_iae", "IAE"),
    ("mean_ise", "ISE"),
    ("mean_settling_step", "settle"),
    ("mean_overshoot", "overshoot"),
    ("mean_final_error", "final abs(e)"),
    ("mean_input_tv", "input TV"),
    ("mean_time_at_bounds", "at bounds"),
    ("frac_settled", "settled"),
)


def deployed_controller(run_dir: str | Path, *, key: str = "run_dir"):
    """The controller a run deploys, as its criterion judged it: the exported actor
    (``policy.pt2``) inside the trim ``summary.json`` records, its anti-windup at the
    bounds of the run's own plant (for a model-based re-learning, the last round's model
    run: ``summary["policy"]["from"]``), or the bare actor where the run has no trim.

    Returns a callable mapping an observation ``[B, obs_dim]`` (any float dtype) to the
    input ``[B, n_u]``; with a trim it keeps the trim's state across calls and resets it
    at each new episode, as :class:`~torchrl_pc.agents.IntegralTrim` does.

    Raises ``ValueError`` naming ``key`` when ``run_dir`` is not a finished run.

    Examples
    --------
    >>> ctrl = deployed_controller("runs/fopdt")  # doctest: +SKIP
    >>> u = ctrl(obs)  # doctest: +SKIP
    """
    record = RunRecord.read(run_dir, key=key).policy_run(key=key)
    actor = record.policy()
    if record.trim is None:
        return actor
    return _inside_trim(actor, record.trim, record.layout, record.plant)


def _inside_trim(actor, trim: dict, layout: dict, plant: LTIPlant) -> IntegralTrim:
    """``actor`` inside the recorded ``trim``, its anti-windup at ``plant``'s bounds: the
    controller a trimmed run is judged as."""
    return IntegralTrim(actor, layout, **trim_settings(trim, plant.y_bounds, plant=plant))


def resolve_mpc_horizon(plant: LTIPlant, mpc_horizon: int | None) -> int:
    """``mpc_horizon``, or where it is ``None`` the paper's 10 steps (paper plants) or what
    the plant's time scale needs (:func:`~torchrl_pc.evaluation.criterion.mpc_horizon_for`)."""
    if mpc_horizon is None:
        return 10 if plant.name in PAPER_PLANTS else mpc_horizon_for(plant)
    if isinstance(mpc_horizon, bool) or not isinstance(mpc_horizon, int) or mpc_horizon < 1:
        raise ValidationError(f"mpc_horizon={mpc_horizon!r}: must be an integer >= 1 (or null)")
    return mpc_horizon


def best_baseline(per_controller: dict[str, dict], key: str = "mean_iae") -> tuple[str, float]:
    """The classical controller (any name not starting with ``ddpg``) with the lowest
    ``key`` on one scenario, and that value."""
    base = {c: s[key] for c, s in per_controller.items() if not c.startswith("ddpg")}
    if not base:
        raise ValidationError("no baseline among the controllers: " + ", ".join(per_controller))
    name = min(base, key=base.get)
    return name, base[name]


def controllers_for(
    plant: LTIPlant,
    policy,
    *,
    mpc_horizon: int | None = None,
    pi_lambda: float | None = None,
    trim: dict | None = None,
    layout: dict[str, slice] | None = None,
):
    """Learned policy, SIMC PI, constrained MPC, the paper's IMC PI on the paper's plants,
    and the deadbeat law where it applies.

    SIMC PI (Skogestad 2003, ``tau_c = theta``) is decentralised on the diagonal pairing
    where the RGA allows it (:func:`~torchrl_pc.baselines.pi.diagonal_pairing_ok`), else
    on the static decoupler, as the IMC PI always is. The IMC PI, ``lambda`` one sample
    (five on the column), is the paper machine's and the column's comparison; on other
    plants it is left out unless ``pi_lambda`` asks for it: a fixed ``lambda`` ignores dead
    time (on ``fopdt`` it oscillates where SIMC settles), and SIMC is the rule an engineer
    tunes such a loop with.

    With ``trim`` (``{"gain", "window"}``, as a run's summary records it) and the
    observation ``layout``, the learned policy also appears inside its
    :class:`~torchrl_pc.agents.IntegralTrim` as ``"ddpg + trim"``, the controller
    that run was judged as; ``"ddpg"`` stays the bare actor.
    """
    lam = pi_lambda if pi_lambda is not None else plant.dt * (1.0 if plant.n_y == 1 else 5.0)
    mpc_horizon = resolve_mpc_horizon(plant, mpc_horizon)
    ctrls = {"ddpg": policy}
    if trim is not None:
        if layout is None:
            raise ValidationError("a trimmed policy needs the observation layout")
        ctrls["ddpg + trim"] = _inside_trim(policy, trim, layout, plant)
    if plant.name in PAPER_PLANTS or pi_lambda is not None:
        ctrls[f"PI (IMC, lambda={lam:g})"] = on_plant(lambda m: PIController(m, lam), plant)
    ctrls.update(
        {
            "PI (SIMC)": linear_pi(plant),
            f"MPC (N={mpc_horizon})": linear_mpc(plant, horizon=mpc_horizon),
        }
    )
    if isinstance(plant, LTIPlant) and (plant.n_x, plant.n_u, plant.n_y) == (1, 1, 1):
        ctrls["deadbeat"] = DeadbeatController(plant)
    return ctrls


#: L-BFGS-B iterations per sample of the NMPC oracle in a report's model-error table (the
#: setting of ``benchmarks/nonlinear.py``; more moves its IAE by well under 1 %).
NMPC_ITER = 10


def model_error_controllers(ctrls: dict, plant: LTIPlant, *, mpc_horizon: int) -> dict:
    """The columns of the model-error table, from :func:`controllers_for`'s controllers:
    the deployed learned controller (inside its trim where the run has one), SIMC PI and
    the MPC with its Kalman filter designed on the model, and the oracle, an MPC given
    each true plant (on a nonlinear plant the NMPC given it)."""
    deployed = "ddpg + trim" if "ddpg + trim" in ctrls else "ddpg"
    keep = [deployed, "PI (SIMC)", f"MPC (N={mpc_horizon})"]
    out = {name: ctrls[name] for name in keep}
    if isinstance(plant, NonlinearPlant):  # the oracle of a nonlinear plant: NMPC (its cost)
        out["NMPC, true plant (oracle)"] = on_true_plant(
            lambda truth: NMPCController(truth, horizon=mpc_horizon, max_iter=NMPC_ITER)
        )
        return out
    out["MPC, true plant (oracle)"] = on_true_plant(
        lambda truth: MPCController(truth, horizon=mpc_horizon)
    )
    return out


def model_error_section(results: dict, out: Path, *, title: str) -> list[str]:
    """The report's "Model error" markdown (a table per metric: variant x controller)
    and its figure ``model_error.png`` (median and worst IAE per variant)."""
    skipped = {v: next(iter(r.values()))["skipped"] for v, r in results.items()
               if "skipped" in next(iter(r.values()))}  # fmt: skip
    variants = [v for v in results if v not in skipped]
    names = list(results[variants[0]])
    md = [
        "## Model error",
        "",
        "Every controller designed on the model (the learned one trained as the run was) "
        "runs on the true plant of each variant, the nominal episodes (those a bounded "
        "input cannot hold on a variant are left out and counted). The oracle (an MPC, "
        "on a nonlinear plant an NMPC) is given each true plant. Limit cycles: episodes "
        "whose error sustains an oscillation over the last 100 steps "
        "(`torchrl_pc.evaluation.model_error.limit_cycle`).",
        "",
    ]
    for key, header in MODEL_ERROR_METRICS:
        md += [
            f"**{header}**",
            "",
            "| variant | " + " | ".join(names) + " | left out |",
            "|---" * (len(names) + 2) + "|",
        ]
        for v in variants:
            row = results[v]
            cells = [f"{row[c][key]:.3g}" for c in names]
            md.append(f"| {v} | " + " | ".join(cells) + f" | {row[names[0]]['n_unreachable']} |")
        md.append("")
    worst = {c: max(results[v][c]["worst_iae"] for v in variants) for c in names}
    md += ["Worst IAE over the whole grid: " + ", ".join(
        f"`{c}` {w:.3g}" for c, w in worst.items()) + ".", ""]  # fmt: skip
    md += [f"Not run, **{v}**: {why}" for v, why in skipped.items()] + ([""] if skipped else [])
    fig, ax = new_figure(1, 1, figsize=(11, 4.2))
    ax = ax[0, 0]
    x = torch.arange(len(variants), dtype=torch.float64)
    width = 0.8 / len(names)
    for i, c in enumerate(names):
        med = [results[v][c]["median_iae"] for v in variants]
        wst = [results[v][c]["worst_iae"] for v in variants]
        pos = (x - 0.4 + (i + 0.5) * width).tolist()
        ax.bar(pos, med, width, color=f"C{i}", label=f"{c}: median")
        ax.plot(pos, wst, "v", color=f"C{i}", markeredgecolor="k", label=f"{c}: worst")
    ax.set_xticks(x.tolist(), variants, rotation=30, ha="right")
    ax.set(xlabel="true plant (a variant of the model)", ylabel="IAE per episode [-]",
           yscale="log", title=title)  # fmt: skip
    ax.grid(alpha=0.3, axis="y")
    ax.legend(fontsize=7, ncols=2, loc="upper left", bbox_to_anchor=(1.0, 1.0))
    fig.tight_layout()
    fig.savefig(out / "model_error.png", dpi=90)
    md += ["![model error](model_error.png)", ""]
    return md


#: Tick labels in thousands (frames: ``50k``).
_THOUSANDS = FuncFormatter(lambda v, _: f"{v / 1000:g}k" if v else "0")


def _learning_curve(run_dir: Path, out: Path) -> bool:
    hist = run_dir / "history.csv"
    if not hist.exists():
        return False
    rows = list(csv.DictReader(hist.open()))
    if not rows:
        return False
    frames = [float(r["frames"]) for r in rows]
    fig, ax = new_figure(1, 2, figsize=(11, 4.2))
    ax = ax[0]
    ax[0].plot(frames, [float(r["train_reward"]) for r in rows], color="C0")
    ax[0].set(xlabel="frames", ylabel="mean reward per step [-]", title="training reward")
    ev = [
        (float(r["frames"]), float(r["eval_settled_fraction"]), float(r["eval_mean_iae"]))
        for r in rows
        if r.get("eval_mean_iae") not in (None, "")
    ]
    ax[1].set(xlabel="frames", title="evaluations on the solved criterion")
    if ev:  # two quantities, two y axes: each axis is coloured as its line, and both named
        left = ax[1].plot([e[0] for e in ev], [e[1] for e in ev], "o-", color="C0",
                          label="settled fraction (left axis)")  # fmt: skip
        ax[1].set_ylim(-0.05, 1.05)
        ax[1].set_ylabel("settled fraction [-]", color="C0")
        ax2 = ax[1].twinx()
        right = ax2.semilogy([e[0] for e in ev], [e[2] for e in ev], "s--", color="C1",
                             label="mean IAE (right axis)")  # fmt: skip
        ax2.set_ylabel("mean IAE per episode [-]", color="C1")
        ax[1].legend(handles=left + right, fontsize=8, loc="upper center",
                     bbox_to_anchor=(0.5, -0.18), ncols=2, frameon=False)  # fmt: skip
    for a in ax:
        a.grid(alpha=0.3)
        a.xaxis.set_major_formatter(_THOUSANDS)  # 200k, not 200000 run into its neighbour
    fig.tight_layout()
    fig.savefig(out, dpi=100)
    return True


def _check_policy_fits(policy, summary: dict, plant, run_dir: Path) -> None:
    """The exported policy must map this run's observation layout to this plant's inputs."""
    obs_dim = max(stop for _, stop in summary["observation_layout"].values())
    try:
        out = policy(torch.zeros(1, obs_dim))
    except Exception as err:
        raise ValidationError(
            f"{run_dir / POLICY_FILE} does not take this run's observations ({obs_dim} "
            f"entries, summary.json's observation_layout): it was exported for another plant "
            f"or observation ({type(err).__name__})"
        ) from err
    if tuple(out.shape) != (1, plant.n_u):
        raise ValidationError(
            f"{run_dir / POLICY_FILE} gives {tuple(out.shape)[1:]} inputs, this run's plant "
            f"{plant.name!r} has n_u={plant.n_u}: it was exported for another plant"
        )


def _fit_text(m: dict) -> str:
    """One loop fit (:func:`~torchrl_pc.baselines.pi.loop_fits`) for a tuning row."""
    if m["kind"] == "integrating":
        return f"integrating fit k' {m['k']:.3g} theta {m['theta']:.3g}"
    name = "FOPDT" if m["kind"] == "fopdt" else "unstable first-order"
    return f"{name} fit k {m['k']:.3g} tau {m['tau']:.3g} theta {m['theta']:.3g}"


def describe_controllers(ctrls: dict, plant: LTIPlant) -> list[str]:
    """A markdown table: each controller of the report and how it is tuned.

    PI: the rule, ``Kc`` and ``tau_I`` per loop (on the decoupler's unit-gain loops, or
    per diagonal pairing), the FOPDT fit SIMC reads; MPC: horizon, weights, the model's
    states (the dead time included as shift states), the disturbance model; the trim:
    gain, window, hold. Controllers of other kinds are listed by class.

    Examples
    --------
    >>> from torchrl_pc.plants import fopdt
    >>> rows = describe_controllers({"PI (SIMC)": PIController(fopdt(), tuning="simc")}, fopdt())
    >>> rows[2].split(": Kc ")[0]
    '| PI (SIMC) | SIMC (tau_c = theta)'
    """
    rows = ["| controller | tuning |", "|---|---|"]
    for name, c in ctrls.items():
        linearised = c is not unwrap(c)
        c = unwrap(c)
        if isinstance(c, PIController):
            text = _pi_tuning(c, plant)
        elif isinstance(c, MPCController):
            text = _mpc_tuning(c)
        elif isinstance(c, IntegralTrim):
            gate = (
                f"once the setpoint held {c.hold} samples"
                if c.hold is not None
                else f"while |e| <= {c.window:g}"
            )
            text = f"the learned policy inside a setpoint trim: gain {c.gain:g}, integrating {gate}"
        elif isinstance(c, DeadbeatController):
            text = "the model's one-step inverse, clipped to the input bounds (no tuning)"
        else:
            text = "the learned policy (exported actor), bare"
        if linearised:
            op = design_model(plant).operating_point
            text += (
                f"; designed on the linearisation at u = {_vec(op.u)}, y = {_vec(op.y)} "
                "(deviation variables)"
            )
        rows.append(f"| {name} | {text} |")
    return rows


def _pi_tuning(c: PIController, plant) -> str:
    """A PI controller's rule, ``Kc`` and ``tau_I`` per loop, and the fit SIMC reads."""
    from torchrl_pc.baselines.pi import loop_fits

    unit = plant.time_unit
    rule = "SIMC (tau_c = theta)" if c.tuning == "simc" else f"IMC (lambda = {c.lam:g})"
    ti = ", ".join(f"{v:.3g}" for v in c.ti.tolist())
    if plant.n_y == 1 or not c.decoupled:  # per loop in the plant's own units
        kc = ", ".join(f"{v:.3g}" for v in (c.kc * torch.diagonal(c.dec)).tolist())
        text = f"{rule}: Kc {kc} (input per output unit), tau_I {ti} {unit}"
    else:
        kc = ", ".join(f"{v:.3g}" for v in c.kc.tolist())
        text = f"{rule}: Kc {kc} on the decoupled unit-gain loops, tau_I {ti} {unit}"
    if c.tuning == "simc":
        fits = loop_fits(plant, decouple=c.decoupled and plant.n_y > 1)
        text += "; " + ", ".join(_fit_text(m) for m in fits)
    if c.filter_tau > 0:
        text += f"; measurement filter T_f {c.filter_tau:g} {unit}"
    if plant.n_y > 1:
        text += "; static decoupler G(1)^-1" if c.decoupled else "; diagonal pairing"
    return text


def _mpc_tuning(c: MPCController) -> str:
    """An MPC's horizon, weights, model and disturbance model."""
    weights = (
        f"Q = {c.Qb[0, 0]:.3g}, R = {c.Rb[0, 0]:.3g} on moves (1 and 0.001 over the "
        "squared box ranges)"
        if c.scaled
        else f"Q = {c.Qb[0, 0]:g} I, R = {c.Rb[0, 0]:g} I on moves"
    )
    return (
        f"N = {c.N}, {weights}, input "
        f"bounds; the plant's model ({c.n_x} state{'s' if c.n_x > 1 else ''}, any dead "
        f"time included); "
        f"{c.disturbance_model} disturbance in a Kalman filter, V = "
        f"{c.meas_noise_var:.3g}, W_d = {c.disturbance_var:.3g}"
    )


def _vec(v: torch.Tensor) -> str:
    return ", ".join(f"{x:.4g}" for x in v.tolist())


def _render_scenario(
    name: str, sc, res: dict, metrics: dict, tuned: dict, plant: LTIPlant, out: Path
):
    """One scenario's part of the report from its computed results ``res`` (controller ->
    ``run_scenario``'s output) and their ``metrics`` (controller -> summary): the response
    figure ``<out>/<name>.png`` and the markdown lines (description, the controller x
    metric table, the learned controller against the best baseline)."""
    zoom = None if (sc.noisy or sc.schedule_steps is not None) else min(sc.steps, 40)
    fig = plot_responses(
        {c: r["traj"] for c, r in res.items()},
        plant=plant,
        steps=zoom,
        title=f"{name}: {sc.description}",
    )
    fig.savefig(out / f"{name}.png", dpi=90)
    md = [
        f"## {name}",
        "",
        sc.description + f" ({sc.y0.shape[0]} episodes x "
        f"{len(sc.noise_seeds)} seeds, {sc.steps} steps)",
        "",
        "Estimator baselines tuned to this scenario's stated noise: "
        + describe_tuning(tuned)
        + ".",
        "",
        "| controller | " + " | ".join(h for _, h in REPORT_METRICS) + " | IAE range |",
        "|---" * (len(REPORT_METRICS) + 2) + "|",
    ]
    for c, s in metrics.items():
        cells = [f"{s[k]:.3g}" for k, _ in REPORT_METRICS]
        spread = f"{s['iae_seed_min']:.3g}-{s['iae_seed_max']:.3g}"
        md.append(f"| {c} | " + " | ".join(cells) + f" | {spread} |")
    best, best_iae = best_baseline(metrics)
    md += [""] + [
        f"`{c}` IAE {s['mean_iae']:.3g} = {s['mean_iae'] / best_iae:.2f}x the best "
        f"baseline on this scenario, `{best}` ({best_iae:.3g})."
        for c, s in metrics.items()
        if c.startswith("ddpg")
    ]
    return md + ["", f"![{name}]({name}.png)", ""]


@contextlib.contextmanager
def _report_lock(out: Path, run_dir: Path):
    """The report directory's lock: one evaluation writes a run's ``report/`` at a time
    (an OS lock, dropped when its process dies); a second is refused naming the run."""
    lock = filelock.FileLock(str(out / ".lock"), timeout=0)
    try:
        lock.acquire()
    except filelock.Timeout:
        raise ValidationError(
            f"run={run_dir}: another evaluation is writing its report ({out}); wait for it "
            "to end, or evaluate a copy of the run directory"
        ) from None
    try:
        yield
    finally:
        lock.release()


def evaluate_run(
    run_dir: str | Path,
    *,
    scenarios: list[str] | None = None,
    mpc_horizon: int | None = None,
    model_error: bool = False,
    progress=None,
) -> dict:
    """Evaluate a run directory and write its ``report/``; returns the metrics.

    Logging the report to an experiment logger is the caller's
    (:func:`torchrl_pc.training.logging.log_report`, as ``torchrl-pc evaluate`` does).

    With ``model_error`` the report gains the "Model error" section
    (:func:`~torchrl_pc.evaluation.model_error.run_model_error` on
    :func:`~torchrl_pc.evaluation.model_error.model_error_grid`) and ``metrics.json``
    its results under ``"model_error"``. ``progress(what, done, total)`` hears of each
    scenario (and each controller on each variant) as it starts, with how many of the
    ``total`` are done.
    """
    run_dir = Path(run_dir)
    record, ctrls, all_sc, names = _report_inputs(run_dir, scenarios, mpc_horizon, model_error)
    plant = record.plant
    out = run_dir / "report"
    out.mkdir(exist_ok=True)
    with _report_lock(out, run_dir):
        results, grid = _compute(
            record, ctrls, {n: all_sc[n] for n in names}, mpc_horizon, model_error, progress
        )
        metrics, md = {}, _report_header(run_dir, record, ctrls, out)
        for name, (res, tuned) in results.items():
            metrics[name] = {c: r["summary"] for c, r in res.items()}
            md += _render_scenario(name, all_sc[name], res, metrics[name], tuned, plant, out)
        if grid is not None:
            metrics["model_error"] = grid
            md += model_error_section(grid, out, title=f"{plant.name}: model error")
        (out / "metrics.json").write_text(json.dumps(metrics, indent=2))
        (out / "report.md").write_text("\n".join(md) + "\n")
        return metrics


def _compute(record, ctrls: dict, scenarios: dict, mpc_horizon, model_error: bool, progress):
    """The report's numbers, before anything is rendered: per scenario ``(results,
    tuned)`` (controller -> :func:`run_scenario`'s output, and the estimator baselines
    tuned to it), and the model-error grid (None without ``model_error``)."""
    plant, env_kwargs = record.plant, record.eval_env
    horizon = resolve_mpc_horizon(plant, mpc_horizon)
    if model_error:
        me_ctrls = model_error_controllers(ctrls, plant, mpc_horizon=horizon)
        variants = model_error_grid(plant)
    total = len(scenarios) + (len(variants) * len(me_ctrls) if model_error else 0)
    tick = _Progress(progress, total)
    results = {}
    for name, sc in scenarios.items():
        tick(f"scenario {name}")
        tuned = estimator_baselines(plant, sc, horizon=horizon)
        sc_ctrls = {**ctrls, **tuned}
        results[name] = (
            {c: run_scenario(sc, f, plant, **env_kwargs) for c, f in sc_ctrls.items()},
            tuned,
        )
    grid = None
    if model_error:
        grid = run_model_error(
            me_ctrls,
            plant,
            variants=variants,
            progress=lambda s: tick(f"model error, {s}"),
            **env_kwargs,
        )
    return results, grid


class _Progress:
    """``progress(what, done, total)`` (or nothing) as each work item starts."""

    def __init__(self, progress, total: int):
        self.progress, self.total, self.done = progress, total, 0

    def __call__(self, what: str) -> None:  # a work item starts: `done` of `total` are behind it
        if self.progress is not None:
            self.progress(what, self.done, self.total)
        self.done += 1


def _report_inputs(run_dir: Path, scenarios, mpc_horizon, model_error: bool):
    """``(record, controllers, the plant's scenarios, the names asked for)`` of a report,
    checked: a policy that fits the run, the setpoint observed and known scenario names."""
    record = RunRecord.read(run_dir)
    if isinstance(scenarios, str):
        scenarios = [scenarios]
    plant = record.plant
    policy = record.policy()
    _check_policy_fits(policy, record.summary, plant, run_dir)
    ctrls = controllers_for(plant, policy, mpc_horizon=mpc_horizon, trim=record.trim,
                            layout=record.layout)  # fmt: skip
    if record.eval_env.get("include_setpoint", True) is False:
        raise ValidationError(
            "the baselines read [y, y_set] from the observation: the run must include the setpoint"
        )
    all_sc = scenarios_for(plant)
    names = scenarios or list(all_sc)
    unknown = [n for n in names if n not in all_sc]
    if unknown:
        raise ValidationError(
            f"scenarios={names}: {unknown} are not scenarios of this plant; choose from "
            f"{list(all_sc)}"
        )
    return record, ctrls, all_sc, names


def _report_header(run_dir: Path, record, ctrls: dict, out: Path) -> list[str]:
    """The report's title, its controllers and their tuning, and the learning curve."""
    plant, policy = record.plant, record.summary["policy"]
    md = [
        f"# Evaluation report: {run_dir.name}",
        "",
        f"Plant `{plant.name}` (n_u={plant.n_u}, n_y={plant.n_y}, dt={plant.dt}). "
        f"Learned policy: `{POLICY_FILE}` (from frame {policy.get('frames')},"
        f" solved={policy.get('solved')}). Controllers share the env, the "
        "episodes and the metrics; noise scenarios average every episode over "
        "several noise seeds (IAE range = min-max of the per-seed means).",
        "",
        "## Controllers and their tuning",
        "",
        *describe_controllers(ctrls, plant),
        "",
    ]
    if _learning_curve(run_dir, out / "learning_curve.png"):
        md += ["## Learning curve", "", "![learning curve](learning_curve.png)", ""]
    return md
