import dataclasses
import pytest
import torch

from torchrl_pc.baselines import DeadbeatController
from torchrl_pc.evaluation import episode_metrics, run_episodes, siso_criterion
from torchrl_pc.evaluation.report import REPORT_METRICS
from torchrl_pc.evaluation.scenarios import run_scenario, scenarios_for
from torchrl_pc.plants import distillation_column, paper_machine


def test_metrics_hand_computed():
    # y0 = 0, setpoint 2: outputs 1, 2.5 (overshoot 0.5), 2.05, 2, 2
    y = torch.tensor([[[0.0], [1.0], [2.5], [2.05], [2.0], [2.0]]], dtype=torch.float64)
    ys = torch.full_like(y, 2.0)
    u = torch.tensor([[[10.0], [0.0], [5.0], [5.0], [5.0]]], dtype=torch.float64)
    m = episode_metrics(
        y, ys, u, u_low=torch.zeros(1), u_high=torch.full((1,), 10.0), band=0.1, final_window=2
    )
    assert m["iae"].item() == pytest.approx(1.0 + 0.5 + 0.05)
    assert m["ise"].item() == pytest.approx(1.0 + 0.25 + 0.0025)
    assert m["settling_step"].item() == 3  # |e| <= 0.1 from t = 3 on
    assert m["overshoot"].item() == pytest.approx(0.5)
    assert m["final_error"].item() == pytest.approx(0.0)
    assert m["input_tv"].item() == pytest.approx(15.0)
    assert m["time_at_bounds"].item() == pytest.approx(2 / 5)
    never = episode_metrics(
        y[:, :3], ys[:, :3], u[:, :2], u_low=torch.zeros(1), u_high=torch.full((1,), 10.0)
    )
    assert never["settling_step"].item() == 3  # T + 1: never settled within 2 steps


def test_criterion_tells_good_from_bad():
    plant = paper_machine()
    crit = siso_criterion()
    assert crit.y0.shape == (33, 1)
    assert crit.evaluate(DeadbeatController(plant), plant)["solved"]
    hold = lambda obs: torch.full((obs.shape[0], 1), 40.0)  # u = 40 holds y = 5 only
    res = crit.evaluate(hold, plant)
    assert not res["solved"]
    assert res["summary"]["settled_fraction"] == pytest.approx(3 / 33)


@pytest.mark.parametrize(
    "name, key, var",
    [
        ("output_noise_0.1", "output", 0.1),
        ("output_noise_0.3", "output", 0.3),
        ("input_noise_0.1", "input", 0.1),
    ],
)
def test_scenarios_produce_the_noise_they_claim(name, key, var):
    plant = paper_machine()
    sc = scenarios_for(plant)[name]
    env = sc.make_env(plant, seed=0)
    traj = run_episodes(
        lambda o: torch.full((o.shape[0], 1), 40.0), env, y0=sc.y0, y_set=sc.y_set, steps=sc.steps
    )
    if key == "output":
        noise = traj["y_measured"] - traj["y"]
    else:
        noise = traj["u"] - traj["action"].double()
    assert noise.var().item() == pytest.approx(var, rel=0.05)


def test_setpoint_schedules_switch_at_the_right_steps():
    plant = paper_machine()
    sc = scenarios_for(plant)["setpoint_change_out"]
    env = sc.make_env(plant, seed=0)
    traj = run_episodes(DeadbeatController(plant), env, y0=sc.y0, y_set=sc.y_set, steps=sc.steps)
    sp = traj["y_set"][0, :, 0]
    assert sp[:67].unique().tolist() == [2.0]
    assert sp[67:134].unique().tolist() == [8.0]
    assert sp[134:].unique().tolist() == [5.0]


def test_unseen_setpoints_and_mimo_scenarios():
    sc = scenarios_for(paper_machine())["unseen_setpoints"]
    frac = sc.y_set.flatten() % 1.0
    assert (frac != 0).all()
    mimo = scenarios_for(distillation_column())
    assert set(mimo) == {
        "nominal",
        "mimo_output_noise",
        "disturbance_step_input",
        "disturbance_step_output",
        "disturbance_step_input_noisy",
        "process_noise_walk",
    }
    assert mimo["mimo_output_noise"].output_noise_var == 0.01
    plant = paper_machine()
    sc = scenarios_for(plant)["output_noise_0.1"]
    res = run_scenario(sc, DeadbeatController(plant), plant)
    assert res["summary"]["n_seeds"] == 5
    # the seed spread against each seed run on its own, and the mean against all episodes
    per_seed = [
        run_scenario(dataclasses.replace(sc, noise_seeds=[s]), DeadbeatController(plant), plant)
        for s in sc.noise_seeds
    ]
    iaes = [r["summary"]["mean_iae"] for r in per_seed]
    assert res["summary"]["iae_seed_min"] == min(iaes) < max(iaes) == res["summary"]["iae_seed_max"]
    assert res["summary"]["mean_iae"] == pytest.approx(sum(iaes) / len(iaes), rel=1e-12)
    assert res["episodes"]["iae"].numel() == 5 * sc.y0.shape[0]


def test_reports_tune_pi_as_an_engineer_would():
    """The paper's IMC PI (lambda one sample) is in the paper machine's and the column's
    reports; on a plant with dead time only SIMC is (the fixed lambda oscillates there), unless
    a lambda is asked for."""
    from torchrl_pc.evaluation.report import controllers_for
    from torchrl_pc.plants import fopdt

    policy = lambda obs: obs[:, :1]  # noqa: E731
    assert "PI (IMC, lambda=1)" in controllers_for(paper_machine(), policy)
    assert "PI (IMC, lambda=50)" in controllers_for(distillation_column(), policy)
    names = set(controllers_for(fopdt(), policy))
    assert "PI (SIMC)" in names and not any(n.startswith("PI (IMC") for n in names), names
    assert "PI (IMC, lambda=4)" in controllers_for(fopdt(), policy, pi_lambda=4.0)
    sc = scenarios_for(fopdt())["nominal"]
    simc = controllers_for(fopdt(), policy)["PI (SIMC)"]
    imc = controllers_for(fopdt(), policy, pi_lambda=1.0)["PI (IMC, lambda=1)"]
    iae = lambda c: float(run_scenario(sc, c, fopdt())["episodes"]["iae"].mean())  # noqa: E731
    assert iae(imc) > 5 * iae(simc)  # why the fixed-lambda row left the reports


def test_one_function_tells_the_loggers_apart_and_the_report_logs_to_wandb(tmp_path, monkeypatch):
    """``logger_kind`` decides for every caller; ``log_report`` puts a report's figures and
    tables into a wandb run (offline here) and leaves csv loggers with the report's files."""
    pytest.importorskip("wandb")
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    from torchrl_pc.training.config import LoggerConfig
    from torchrl_pc.training.logging import finish_logger, log_report, logger_kind, make_logger

    monkeypatch.chdir(tmp_path)
    report = tmp_path / "report"
    report.mkdir()
    fig, ax = plt.subplots()
    ax.plot([0, 1])
    fig.savefig(report / "nominal.png")
    plt.close(fig)
    metrics = {"nominal": {"PI (SIMC)": {k: 1.0 for k, _ in REPORT_METRICS}}}
    assert logger_kind(None) == "none"
    csv = make_logger(LoggerConfig(backend="csv"), tmp_path)
    assert logger_kind(csv) == "csv"
    log_report(csv, report, metrics)  # nothing to send: the files are the report
    wb = make_logger(LoggerConfig(backend="wandb"), tmp_path)
    assert logger_kind(wb) == "wandb"
    log_report(wb, report, metrics)
    finish_logger(wb)
    assert list((tmp_path / "wandb").glob("offline-run-*"))
    with pytest.raises(ValueError, match="logger object: not one of"):
        logger_kind(object())


def test_response_figure_names_its_lines_and_draws_the_input_bounds():
    """The legend names each controller by its colour, the setpoint and the input bounds;
    the bounds are drawn on every input panel, one column per episode (tests/test_figures.py
    checks every figure of the report further)."""
    from torchrl_pc.baselines import MPCController, PIController
    from torchrl_pc.evaluation.plots import plot_responses

    plant = paper_machine()
    crit = siso_criterion()
    trajs = {
        name: run_episodes(ctrl, crit.make_env(plant), y0=crit.y0, y_set=crit.y_set, steps=40)
        for name, ctrl in {"PI": PIController(plant, 1.0), "MPC": MPCController(plant)}.items()
    }
    fig = plot_responses(trajs, plant=plant, title="a title " * 20, max_episodes=3)
    (legend,) = fig.legends
    labels = [t.get_text() for t in legend.get_texts()]
    assert labels == ["PI", "MPC", "setpoint", "input bounds"]
    colours = [h.get_color() for h in legend.legend_handles[:2]]
    assert colours[0] != colours[1]
    assert len(fig.axes) == 2 * 3  # output and input rows, three episodes
    for u_axis in fig.axes[3:]:
        flat = [ln.get_ydata() for ln in u_axis.get_lines() if len(set(ln.get_ydata())) == 1]
        assert {float(y[0]) for y in flat} >= {0.0, 100.0}
    assert "\n" in fig.get_suptitle()  # a long title wraps instead of being cut off
