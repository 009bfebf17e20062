import numpy as np
import pytest
import torch

from torchrl_pc.baselines import DeadbeatController, MPCController, PIController, imc_pi_tuning
from torchrl_pc.envs import ProcessControlEnv
from torchrl_pc.evaluation import mimo_criterion, run_episodes, siso_criterion
from torchrl_pc.plants import LTIPlant, distillation_column, paper_machine


def test_imc_pi_tuning_paper_machine():
    kc, ti = imc_pi_tuning(paper_machine(), 1.0)
    tau = 1 / np.log(1 / 0.6)  # the discrete step response reaches 63.2 % at t = tau
    theta = 0.5
    assert ti[0] == pytest.approx(tau + theta / 2, rel=1e-2)  # 63 % time interpolated
    assert kc[0] == pytest.approx((tau + theta / 2) / (0.125 * (1.0 + theta / 2)), rel=1e-2)
    with pytest.raises(ValueError, match="lambda"):
        imc_pi_tuning(paper_machine(), 0.0)


@pytest.mark.parametrize(
    "make", [lambda p: PIController(p, 1.0), lambda p: MPCController(p), DeadbeatController]
)
def test_siso_baselines_settle_inside_bounds(make):
    plant = paper_machine()
    res = siso_criterion().evaluate(make(plant), plant)
    u = res["traj"]["u"]
    assert (u >= 0).all() and (u <= 100).all()
    assert res["solved"], res["summary"]


@pytest.mark.parametrize("make", [lambda p: PIController(p, 50.0), lambda p: MPCController(p)])
def test_mimo_baselines_settle_inside_bounds(make):
    plant = distillation_column()
    res = mimo_criterion(plant).evaluate(make(plant), plant)
    u = res["traj"]["u"]
    assert (u >= -1e-9).all() and (u <= 50 + 1e-9).all()
    assert res["solved"], res["summary"]


def test_deadbeat_is_time_optimal_reference():
    plant = paper_machine()
    s = siso_criterion().evaluate(DeadbeatController(plant), plant)["summary"]
    assert s["mean_iae"] == pytest.approx(2.10, abs=0.02)
    assert s["max_settling_step"] == 10  # 10 * 0.6^t <= 0.1 first at t = 10 with u = 0
    with pytest.raises(ValueError, match="first-order SISO"):
        DeadbeatController(distillation_column())


@pytest.mark.parametrize("plant", [paper_machine(), distillation_column()])
def test_mpc_equals_unconstrained_lq_when_bounds_inactive(plant):
    mpc = MPCController(plant, horizon=8, move_penalty=1.0)
    n_y = plant.n_y
    y_now = np.full(n_y, 2.0) if n_y == 1 else np.array([2.0, 2.0])
    u_rest = plant.input_for_output(torch.as_tensor(y_now)).numpy()
    x0 = plant.steady_state(torch.as_tensor(u_rest))[0].numpy()
    y_set = y_now + (0.2 if n_y == 1 else np.array([0.05, 0.04]))
    d = np.zeros(n_y)
    free = mpc.unconstrained_solution(x0, d, y_set, u_rest)
    assert (free > mpc.lb + 1e-3).all() and (free < mpc.ub - 1e-3).all()
    constrained = mpc.solve(0, x0, d, y_set, u_rest)
    np.testing.assert_allclose(constrained, free, atol=1e-4)


def test_mpc_respects_bounds_when_active():
    plant = paper_machine()
    mpc = MPCController(plant)
    u = mpc.solve(0, np.array([0.0]), np.zeros(1), np.array([10.0]), np.array([0.0]))
    assert (u <= 100 + 1e-9).all() and u[0] == pytest.approx(100.0, abs=1e-4)


def test_mpc_offset_free_under_model_error():
    """The disturbance estimator removes the offset of a 20 % gain error."""
    model = paper_machine()
    true = LTIPlant([[0.6]], [[0.06]], [[1.0]], dt=1.0, u_bounds=(0, 100), y_bounds=(0, 10))
    crit = siso_criterion()
    env = crit.make_env(true)
    traj = run_episodes(MPCController(model), env, y0=crit.y0, y_set=crit.y_set, steps=200)
    final = (traj["y"][:, -1] - traj["y_set"][:, -1]).abs()
    assert final.max() < 1e-3


def test_simc_tuning_matches_hand_computed_values():
    """Skogestad's SIMC rules on two plants, computed by hand from their exact models."""
    import control

    from torchrl_pc.baselines import fopdt_fit, simc_pi_tuning

    # FOPDT k=2, tau=10, theta=3 samples (dt=1): theta_e = 3 + 0.5 (ZOH), tau_c = theta_e:
    # Kc = 10 / (2 * 7) = 0.714, Ti = min(10, 4 * 7) = 10.
    p = LTIPlant.from_control(control.tf([2.0], [10.0, 1.0]), dt=1.0).with_input_delay(3)
    m = fopdt_fit(p)[0]
    assert m["k"] == pytest.approx(2.0) and m["tau"] == pytest.approx(10.0, rel=0.01)
    assert m["theta"] == pytest.approx(3.0, abs=0.02)
    kc, ti = simc_pi_tuning(p)
    assert kc[0] == pytest.approx(10 / (2 * 7), rel=0.01) and ti[0] == pytest.approx(10, rel=0.01)
    # Paper machine: a ZOH lag with e^(-1/tau) = 0.6, tau = 1.958 s, no delay; the two-point
    # fit on samples (linear between them) gives tau 1.889, theta 0.078, so theta_e = 0.578,
    # Kc = 1.889 / (0.125 * 2 * 0.578) = 13.07, Ti = min(1.889, 4 * 1.156) = 1.889.
    kc, ti = simc_pi_tuning(paper_machine(), decouple=False)
    assert kc[0] == pytest.approx(13.07, rel=0.005) and ti[0] == pytest.approx(1.889, rel=0.005)
    kc, _ = simc_pi_tuning(paper_machine(), tau_c=2.0, decouple=False)
    assert kc[0] == pytest.approx(1.889 / (0.125 * (2.0 + 0.578)), rel=0.005)
    with pytest.raises(ValueError, match="tau_c must be a positive time"):
        simc_pi_tuning(paper_machine(), tau_c=0.0)
    with pytest.raises(ValueError, match="tuning='pid'"):
        PIController(paper_machine(), tuning="pid")


def test_simc_pi_tracks_a_delayed_plant_without_offset():
    import control

    p = LTIPlant.from_control(
        control.tf([2.0], [10.0, 1.0]), dt=1.0, u_bounds=(0, 10), y_bounds=(0, 10)
    ).with_input_delay(3)
    env = ProcessControlEnv(p, batch_size=[3], settle_steps=0, max_steps=150)
    y0 = torch.tensor([[0.0], [5.0], [10.0]], dtype=torch.float64)
    ys = torch.tensor([[6.0], [2.0], [8.0]], dtype=torch.float64)
    traj = run_episodes(PIController(p, tuning="simc"), env, y0=y0, y_set=ys, steps=150)
    e = (traj["y"][:, -20:] - ys.unsqueeze(1)).abs()
    assert e.max() < 1e-3  # integral action: no offset, through the dead time
    u = traj["u"]
    assert (u >= 0).all() and (u <= 10).all()
