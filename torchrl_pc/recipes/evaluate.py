"""Evaluate a trained run against PI and MPC: `torchrl-pc evaluate run=<run_dir>` (in a
checkout also `python recipes/evaluate.py run=<run_dir>`).

Writes <run_dir>/report/: one PNG per scenario, metrics.json, learning_curve.png
and report.md (a table per scenario and the figures). Options:
    scenarios='[nominal,output_noise_0.1]'   a subset, or one: scenarios=nominal (default: all
                                             that fit the plant)
    mpc_horizon=10                           MPC prediction horizon (default: from the plant)
    model_error=true                         add the "Model error" table and figure: every
                                             controller on the true plants of
                                             torchrl_pc.evaluation.model_error_grid
    logger.backend=wandb                     also log figures and tables to wandb (offline)
"""

from __future__ import annotations

from pathlib import Path

import hydra
from omegaconf import DictConfig, OmegaConf
from tqdm import tqdm

from torchrl_pc.evaluation.report import evaluate_run
from torchrl_pc.run_record import RunRecord
from torchrl_pc.training.logging import (
    existing_wandb_id,
    finish_logger,
    log_report,
    make_logger,
)
from torchrl_pc.validation import bad_input_exits
from torchrl_pc.validation import ValidationError


@hydra.main(version_base="1.3", config_path="config", config_name="evaluate")
def main(cfg: DictConfig) -> None:
    with bad_input_exits():  # one line and status 2 for bad input
        evaluate(cfg)


def evaluate(cfg: DictConfig) -> None:
    if not cfg.run:
        raise ValidationError("run is not set: torchrl-pc evaluate run=<run_dir>")
    if not isinstance(cfg.model_error, bool):
        raise ValidationError(f"model_error={cfg.model_error!r}: must be true or false")
    run_dir = Path(cfg.run)
    RunRecord.read(run_dir, key="run")  # a missing run, or a file, named before any work
    # With wandb, figures and tables join the training run's own wandb run (same id).
    logger = make_logger(
        OmegaConf.to_container(cfg.logger), run_dir, wandb_id=existing_wandb_id(run_dir)
    )
    given = cfg.scenarios  # one name (scenarios=nominal) or a list of them
    scenarios = None if not given else [given] if isinstance(given, str) else list(given)
    with tqdm(desc="evaluate", unit="item", dynamic_ncols=True) as bar:

        def progress(what: str, done: int, total: int) -> None:  # one bar over the scenarios
            bar.total, bar.n = total, done
            bar.set_postfix_str(what)

        metrics = evaluate_run(
            run_dir,
            scenarios=scenarios,
            mpc_horizon=cfg.mpc_horizon,
            model_error=bool(cfg.model_error),
            progress=progress,
        )
        bar.n = bar.total or 0
        bar.set_postfix_str("done")
    log_report(logger, run_dir / "report", metrics)
    finish_logger(logger)
    grid = metrics.pop("model_error", None)
    for name, per in metrics.items():
        print(f"{name}: " + ", ".join(f"{c} IAE {s['mean_iae']:.3g}" for c, s in per.items()))
    if grid is not None:
        run = {v: row for v, row in grid.items() if "skipped" not in next(iter(row.values()))}
        for c in next(iter(run.values())):
            worst = max(row[c]["worst_iae"] for row in run.values())
            settled = min(row[c]["frac_settled"] for row in run.values())
            cycles = sum(row[c]["limit_cycles"] for row in run.values())
            print(
                f"model error, {c}: worst IAE {worst:.3g}, least settled {settled:.2f}, "
                f"limit cycles {cycles}"
            )
        for v in [v for v in grid if v not in run]:
            print(f"model error, {v}: not run (the report says why)")
    print(f"report: {run_dir / 'report' / 'report.md'}")


if __name__ == "__main__":
    main()
