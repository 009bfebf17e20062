"""Online re-learning after a plant change, spending plant time only where it must.

On a running plant compute is cheap and plant time is not: every frame is one sample
time of the one real plant. :func:`relearn` (``relearn.model_based: true`` with
``init_from`` the trained run and ``plant`` the changed plant) spends plant time on
short *probes* only, and the rest on a model identified from them. Each round:

1. **probe**: ``relearn.probe_frames`` steps of the current policy, with the recipe's
   exploration, on one plant (the only plant time the procedure counts);
2. **identify**: a least-squares ARX model from every probe so far
   (:func:`torchrl_pc.plants.identification.fit_arx`; the regressors are the policy's
   own observation, sized to the plant by ``env.observation: auto``);
3. **re-learn on the model**: :func:`~torchrl_pc.training.loop.train` from the current
   policy (``init_from``) on ``env.num_envs`` copies of the model, until the solved
   criterion holds on the model (or ``collector.total_frames``);
4. **check**: the new policy on the changed plant, judged by the plant's solved
   criterion, a simulation as every criterion evaluation in this project (the
   model-free re-learning figures and the journal's count no plant time for it either).

The model runs deploy what a run on the changed plant deploys: its ``eval.trim_gain``
and ``eval.trim_hold`` resolved for that plant (no trim on the paper machine), not the
ones ``auto`` would give the fitted model (any model not named as one of the paper's
plants gets a trim), and the check judges the same controller on the plant.

It stops at the first round whose policy holds the criterion on the plant, and writes
``relearn.json`` (per round: plant seconds so far, the fitted model and its residual,
the model run's frames and wall time, the check's metrics), ``summary.json`` and the
final policy (``policy.pt2``, ``policy.onnx``) into the run directory; the rounds' runs
are under ``round<k>/``. One-output plants only (the ARX model is a transfer function).
"""

from __future__ import annotations

import json
import shutil
import time
from pathlib import Path

import torch

from torchrl_pc.evaluation.criterion import criterion_for
from torchrl_pc.evaluation.report import deployed_controller
from torchrl_pc.plants.identification import fit_arx
from torchrl_pc.training.builders import make_plant_from_config
from torchrl_pc.atomic import atomic_save, atomic_write_text
from torchrl_pc.training.config import TrainConfig, make_config
from torchrl_pc.run_record import ONNX_FILE, POLICY_FILE, write_summary
from torchrl_pc.training.judge import resolve_trim
from torchrl_pc.training.loop import train
from torchrl_pc.training.run import TrainingRun
from torchrl_pc.training.run_dir import RunDirectory
from torchrl_pc.validation import ValidationError

__all__ = ["relearn"]


def relearn(cfg: TrainConfig, run_dir: str | Path) -> dict:
    """Model-based online re-learning (see the module docstring); returns the summary.

    The summary's ``frames`` are plant frames (probes), ``plant_seconds`` the same in the
    plant's time unit, ``wall_time_s`` the compute of all rounds, ``solved`` whether the
    last round's policy holds the criterion on the changed plant.

    Raises
    ------
    ValueError
        No ``init_from``, or a plant with more than one output or input.
    """
    cfg = make_config(cfg)  # refuses relearn.model_based without init_from
    if not cfg.init_from:
        raise ValidationError("relearn: needs init_from=<run_dir>, the trained run that re-learns")
    plant = make_plant_from_config(cfg.plant)
    if plant.n_y != 1 or plant.n_u != 1:
        raise ValidationError(
            f"relearn.model_based: identifies one-output, one-input plants; {plant.name} has "
            f"{plant.n_y} outputs and {plant.n_u} inputs (use model-free re-learning, "
            "init_from without relearn.model_based)"
        )
    run_dir = Path(run_dir)
    claim = RunDirectory(run_dir).claim(new_run=True)  # the rounds' runs are inside it
    try:
        return _relearn(cfg, plant, run_dir)
    finally:
        claim.release()


def _relearn(cfg: TrainConfig, plant, run_dir: Path) -> dict:
    """The rounds of :func:`relearn` in a claimed ``run_dir``."""
    criterion = criterion_for(plant)
    trim = resolve_trim(cfg.eval, plant, band_from=criterion.band_from)  # the plant's own run's
    t0 = time.perf_counter()
    source, probes, rounds, check_env = str(cfg.init_from), [], [], None
    for k in range(1, cfg.relearn.max_rounds + 1):
        batch, options, layout = _probe(cfg, source, run_dir / f"round{k}" / "probe", k)
        probes.append(batch)
        data = torch.cat(probes)
        fit = fit_arx(
            data["observation"], data["action"], data["next", "observation"], layout, dt=plant.dt
        )
        model_dir = run_dir / f"round{k}" / "model"
        model_cfg = _model_config(cfg, plant, fit, options, source, model_dir, trim)
        summary = train(model_cfg, model_dir, progress=False)
        source = str(model_dir)
        check_env = check_env or criterion.make_env(plant, **options)  # same every round
        controller = deployed_controller(model_dir)  # its trim, anti-windup on its model
        check = criterion.evaluate(controller, plant, env=check_env)
        rounds.append(
            {
                "round": k,
                "plant_frames": int(data.numel()),
                "plant_seconds": float(data.numel() * plant.dt),
                "model": fit,
                "model_solved": summary["solved"],
                "model_frames": summary["total_frames"],
                "model_wall_s": summary["total_wall_time_s"],
                "solved": bool(check["solved"]),
                "check": check["summary"],
            }
        )
        print(
            f"round {k}: {data.numel()} plant frames, model {fit['num']} / {fit['den']} "
            f"(residual {fit['rms_residual']:.2g}), {summary['total_frames']} model frames, "
            f"on the plant: settled {check['summary']['settled_fraction']:.2f}, "
            f"IAE {check['summary']['mean_iae']:.3g}"
        )
        if check["solved"]:
            break
    onnx = _copy_policy(Path(source), run_dir)
    last = rounds[-1]
    result = {
        "solved": last["solved"],
        "frames": last["plant_frames"],
        "plant_seconds": last["plant_seconds"],
        "time_unit": plant.time_unit,
        "wall_time_s": time.perf_counter() - t0,
        "updates": None,
        "rounds": rounds,
        "stop_reason": "solved" if last["solved"] else "max_rounds",
        "policy": {"path": POLICY_FILE, "onnx": onnx, "from": source},
        "trim": trim,
    }
    atomic_write_text(run_dir / "relearn.json", json.dumps(result, indent=1))
    write_summary(run_dir, result)
    return result


def _probe(cfg: TrainConfig, source: str, probe_dir: Path, k: int):
    """``probe_frames`` steps of the policy from ``source`` with exploration on one plant."""
    d = _started_from(cfg, source, probe_dir)
    d["seed"] = cfg.seed + 1000 * k
    d["env"]["num_envs"] = 1
    d["collector"]["frames_per_batch"] = cfg.relearn.probe_frames
    d["logger"]["backend"] = "none"
    run = TrainingRun(make_config(d), probe_dir)
    try:
        batch = run.collect().reshape(-1)
    finally:
        run.close()
    return batch, run.env.observation_options, run.env.observation_layout


def _model_config(cfg, plant, fit, options, source, model_dir, trim) -> dict:
    """The recipe's config on the fitted model, observing what the policy observes and
    deploying ``trim`` (the changed plant's, resolved; None: no trim)."""
    d = _started_from(cfg, source, model_dir)
    d["eval"].update(trim_gain=None if trim is None else trim["gain"],
                     trim_hold=None if trim is None else trim["hold"])  # fmt: skip
    lo, hi = plant.u_bounds.low.tolist(), plant.u_bounds.high.tolist()
    ylo, yhi = plant.y_bounds.low.tolist(), plant.y_bounds.high.tolist()
    d["plant"] = {
        "tf": {"num": fit["num"], "den": fit["den"], "dt": fit["dt"]},
        "u_bounds": [lo[0], hi[0]],
        "y_bounds": [ylo[0], yhi[0]],
    }
    d["env"].update(observation="manual", history_y=options["history_y"],
                    history_u=options["history_u"])  # fmt: skip
    return d


def _started_from(cfg: TrainConfig, source: str, run_dir: Path) -> dict:
    """The recipe's config as a plain run from the policy at ``source`` into ``run_dir``:
    no resume, no random prefill (a running plant allows none), no re-learning inside."""
    d = cfg.to_dict()
    d.update(init_from=source, run_dir=str(run_dir), resume=None)
    d["collector"]["init_random_frames"] = 0
    d["relearn"]["model_based"] = False
    return d


def _copy_policy(source: Path, run_dir: Path) -> str | None:
    """Copy the last round's ``policy.pt2`` and, where it wrote one (``export.onnx``), its
    ``policy.onnx`` into ``run_dir``; the ONNX file's name, or None (then an older
    ``policy.onnx`` in ``run_dir`` is removed: it would be another policy)."""
    onnx = (source / ONNX_FILE).is_file()
    for name in (POLICY_FILE, ONNX_FILE) if onnx else (POLICY_FILE,):
        atomic_save(source / name, run_dir / name, saver=shutil.copyfile)
    if not onnx:
        (run_dir / ONNX_FILE).unlink(missing_ok=True)
    return ONNX_FILE if onnx else None
