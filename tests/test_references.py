"""Independent references: the MPC's QP against scipy's bounded least squares, the
metrics against a trajectory computed by hand, each criterion rule alone, the TD
target's bootstrapping, and the estimator baselines against their stated covariances."""

import numpy as np
import pytest
import scipy.optimize
import torch

from torchrl_pc.agents import AgentConfig, make_agent
from torchrl_pc.agents.ddpg import make_loss
from torchrl_pc.baselines import MPCController, PIController
from torchrl_pc.envs import LoadDisturbance, ProcessControlEnv, RandomWalkLoad
from torchrl_pc.evaluation import mimo_criterion
from torchrl_pc.evaluation.criterion import run_episodes
from torchrl_pc.evaluation.estimators import estimator_baselines
from torchrl_pc.evaluation.metrics import episode_metrics
from torchrl_pc.evaluation.scenarios import run_scenario, scenarios_for
from torchrl_pc.plants import LTIPlant, distillation_column, paper_machine

F64 = torch.float64


# ----------------------------------------------------------------------------- MPC's QP
def _random_plant(rng, n_x, n_u, n_y):
    a = rng.normal(size=(n_x, n_x))
    a *= 0.9 / max(abs(np.linalg.eigvals(a)))  # stable
    b, c = rng.normal(size=(n_x, n_u)), rng.normal(size=(n_y, n_x))
    return LTIPlant(
        a, b, c, np.zeros((n_y, n_u)), dt=1.0, u_bounds=(-1.0, 1.0), y_bounds=(-10.0, 10.0)
    )


def _predict(plant, x0, inputs, d, where):
    """Outputs y_1..y_N by simulating the model step by step (no condensed matrices)."""
    a, b, c = (m.numpy() for m in (plant.A, plant.B, plant.C))
    x, ys = x0.copy(), []
    for u in inputs:
        x = a @ x + b @ (u + d if where == "input" else u)
        ys.append(c @ x + (d if where == "output" else 0.0))
    return np.concatenate(ys)


@pytest.mark.parametrize("where", ["output", "input"])
@pytest.mark.parametrize("seed", [0, 1, 2])
def test_mpc_qp_matches_scipy_bounded_least_squares(seed, where):
    """The QP, written as the bounded least-squares problem it is and solved by scipy's
    ``lsq_linear`` (trust-region reflective, no shared matrices), on random stable plants
    with setpoints far enough that input bounds are active."""
    rng = np.random.default_rng(seed)
    n_x, n_u = 3, 2
    plant = _random_plant(rng, n_x, n_u, n_u)
    horizon, q, r = 6, 1.0, 0.05
    mpc = MPCController(
        plant, horizon=horizon, output_weight=q, move_penalty=r, disturbance_model=where
    )
    x0, d = rng.normal(size=n_x), rng.normal(size=n_u) * 0.3
    y_set, u_prev = rng.normal(size=n_u) * 5.0, rng.uniform(-1, 1, size=n_u)
    # residual(U) = [sqrt(q) (Y(U) - y_set); sqrt(r) (u_k - u_{k-1})], affine in U
    n = horizon * n_u

    def residual(flat):
        inputs = flat.reshape(horizon, n_u)
        track = _predict(plant, x0, inputs, d, where) - np.tile(y_set, horizon)
        moves = np.diff(np.vstack([u_prev, inputs]), axis=0).ravel()
        return np.concatenate([np.sqrt(q) * track, np.sqrt(r) * moves])

    r0 = residual(np.zeros(n))
    jac = np.column_stack([residual(np.eye(n)[i]) - r0 for i in range(n)])
    ref = scipy.optimize.lsq_linear(jac, -r0, bounds=(-1.0, 1.0), tol=1e-12, method="bvls")
    assert ref.success
    assert np.isclose(np.abs(ref.x), 1.0).any(), "the instance should have active bounds"
    got = mpc.solve(0, x0, d, y_set, u_prev)
    np.testing.assert_allclose(got, ref.x, atol=2e-4)


@pytest.mark.parametrize("move_penalty", [0.05, 0.0])
def test_mpc_batch_solve_equals_osqp_copy_by_copy(move_penalty):
    """``solve_all`` takes the unconstrained minimiser where it lies inside the bounds and
    OSQP elsewhere: on a batch with both kinds of rows it equals OSQP row by row, also
    where ``move_penalty = 0`` leaves the QP without a Cholesky factor."""
    rng = np.random.default_rng(7)
    plant = _random_plant(rng, 3, 2, 2)
    mpc = MPCController(plant, horizon=6, move_penalty=move_penalty)
    e = 24
    x0, d = rng.normal(size=(e, 3)) * 0.1, rng.normal(size=(e, 2)) * 0.05
    y_set = rng.normal(size=(e, 2)) * np.where(np.arange(e) % 2, 0.05, 5.0)[:, None]
    u_prev = rng.uniform(-0.2, 0.2, size=(e, 2))
    got = mpc.solve_all(x0, d, y_set, u_prev)
    want = np.stack([mpc.solve(i, x0[i], d[i], y_set[i], u_prev[i]) for i in range(e)])
    q = mpc.linear_terms(x0, d, y_set, u_prev)

    def cost(u):
        return 0.5 * np.einsum("ei,ij,ej->e", u, mpc.H, u) + (q * u).sum(axis=1)

    assert (got >= mpc.lb - 1e-9).all() and (got <= mpc.ub + 1e-9).all()
    np.testing.assert_allclose(cost(got), cost(want), atol=1e-5)
    free = -np.linalg.lstsq(mpc.H, q.T, rcond=None)[0].T
    inside = ((free > mpc.lb) & (free < mpc.ub)).all(axis=1)
    assert 0 < inside.sum() < e, "the batch should hold rows with and without active bounds"
    if move_penalty > 0:  # a unique minimiser: the same inputs, the free rows exactly
        np.testing.assert_allclose(got, want, atol=2e-4)
        np.testing.assert_allclose(got[inside], free[inside], atol=1e-9)


def test_input_disturbance_estimate_converges_to_the_load():
    """Offset-free MPC with the input disturbance model: under a constant unmeasured input
    load the estimate of d converges to the load and the output returns to the setpoint."""
    plant = paper_machine()
    env = ProcessControlEnv(
        plant,
        batch_size=[1],
        settle_steps=0,
        max_steps=120,
        seed=0,
        disturbance=LoadDisturbance("input", size=[8.0], at=5),
    )
    mpc = MPCController(plant, disturbance_model="input", disturbance_var=1.0, meas_noise_var=1e-4)
    y = torch.tensor([[5.0]], dtype=F64)
    traj = run_episodes(mpc, env, y0=y, y_set=y, steps=120)
    assert mpc.disturbance_estimate[0].tolist() == pytest.approx([8.0], abs=1e-3)
    assert abs(float(traj["y"][0, -1, 0]) - 5.0) < 1e-4


# ----------------------------------------------------------------------------- metrics
def test_metrics_on_a_hand_computed_mimo_trajectory():
    """Two outputs, two inputs, a setpoint change of output 0 at t = 2, inputs at bounds.
    Every value below is worked out by hand in the comments."""
    ys = torch.tensor([[[1, 2], [1, 2], [3, 2], [3, 2], [3, 2]]], dtype=F64)
    y = torch.tensor([[[0, 0], [0.5, 1.5], [1.2, 2.05], [2.5, 2.0], [3.02, 2.0]]], dtype=F64)
    u = torch.tensor([[[10, 5], [7, 5], [7, 0], [6, 4]]], dtype=F64)
    m = episode_metrics(
        y,
        ys,
        u,
        u_low=torch.zeros(2, dtype=F64),
        u_high=torch.full((2,), 10.0, dtype=F64),
        band=0.1,
        final_window=2,
    )
    # e[t] = y[t] - ys[t-1]: [-.5,-.5], [.2,.05], [-.5,0], [.02,0]
    assert m["iae"].item() == pytest.approx(0.5 + 0.5 + 0.2 + 0.05 + 0.5 + 0.02)
    assert m["iae_per_output"][0].tolist() == pytest.approx([1.22, 0.55])
    assert m["ise"].item() == pytest.approx(0.25 + 0.25 + 0.04 + 0.0025 + 0.25 + 0.0004)
    assert m["settling_step"].item() == 4  # |e| > 0.1 last at t = 3
    assert m["overshoot"].item() == pytest.approx(0.2)  # output 0 at t = 2, past 1 upwards
    assert m["final_error"].item() == pytest.approx((0.5 + 0 + 0.02 + 0) / 4)  # t = 3, 4
    assert m["input_tv"].item() == pytest.approx(3 + 0 + 0 + 5 + 1 + 4)
    assert m["time_at_bounds"].item() == pytest.approx(0.5)  # steps 0 (10) and 2 (0)


def test_mimo_criterion_band_start_alone_fails_an_episode():
    crit = mimo_criterion(distillation_column())
    t_len = crit.steps
    base = torch.full((1, t_len + 1, 2), 2.0, dtype=F64)

    def traj(err_from):
        y = base.clone()
        y[0, :err_from, 0] += 0.5  # out of band before ``err_from``
        return {"y": y, "y_set": base.clone()}

    assert crit.settled(traj(crit.band_from)).item()
    assert not crit.settled(traj(crit.band_from + 1)).item()


# ----------------------------------------------------------------------------- TD target
def test_td_target_bootstraps_on_truncation_but_not_on_termination():
    """DDPGLoss's TD(0) target is ``r + gamma Q'(s', pi'(s'))`` unless the step
    *terminated*; a step cut by the time limit (truncated) still bootstraps."""
    plant = paper_machine()
    env = ProcessControlEnv(plant, batch_size=[4], seed=0)
    agent = make_agent(env, AgentConfig())
    gamma = 0.9
    loss = make_loss(agent, gamma=gamma, loss_function="l2", implementation="direct")
    with torch.no_grad():
        td = env.rollout(1, agent.actor, break_when_any_done=False)[:, 0]
    term = torch.tensor([[True], [False], [False], [True]])
    trunc = torch.tensor([[False], [True], [False], [False]])
    td["next", "terminated"], td["next", "truncated"] = term, trunc
    td["next", "done"] = term | trunc
    agent.actor.eval(), agent.critic.eval()
    with torch.no_grad():
        q = agent.critic(td.clone())["state_action_value"]
        nxt = td["next"].clone()
        q_next = agent.critic(agent.actor(nxt))["state_action_value"]
        out = loss(td.clone())
    r = td["next", "reward"]
    target = r + gamma * q_next * (~term)
    # loss_value is the mean squared TD error with l2: compare through td_error
    expected = (q - target).pow(2).mean()
    assert out["loss_value"].item() == pytest.approx(expected.item(), rel=1e-5)
    wrong = (q - (r + gamma * q_next * ~(term | trunc))).pow(2).mean()
    assert abs(wrong.item() - expected.item()) > 1e-6  # the test can tell the two apart


# ----------------------------------------------------------------------------- estimators
def test_noise_tuned_mpc_reads_the_scenarios_stated_covariances():
    plant = paper_machine()
    sc = scenarios_for(plant)
    walk = estimator_baselines(plant, sc["process_noise_walk"], horizon=10)
    mpc = walk["MPC + KF (input d)"]
    assert mpc.meas_noise_var == 0.1 and mpc.disturbance_var == pytest.approx(0.25)


def test_noise_tuned_estimator_filters_output_noise():
    """The issue's point, measured: with its covariances set from the stated measurement
    noise, the offset-free MPC's IAE under output noise 0.1 comes back near its nominal
    one, far below the fixed-gain filter's."""
    plant = paper_machine()
    sc = scenarios_for(plant)["output_noise_0.1"]
    sc.noise_seeds = [0]
    tuned = estimator_baselines(plant, sc, horizon=10)["MPC + KF (output d)"]
    plain = MPCController(plant, horizon=10)
    iae_tuned = run_scenario(sc, tuned, plant)["summary"]["mean_iae"]
    iae_plain = run_scenario(sc, plain, plant)["summary"]["mean_iae"]
    assert iae_tuned < 4.0 < 15.0 < iae_plain


def test_pi_measurement_filter_is_first_order():
    plant = paper_machine()
    pi = PIController(plant, tuning="simc", filter_tau=2.0)
    a = np.exp(-1.0 / 2.0)
    obs = torch.tensor([[4.0, 5.0]], dtype=F64)
    pi(obs)  # starts the filter at the first sample
    pi(torch.tensor([[6.0, 5.0]], dtype=F64))
    assert pi.filtered_output.item() == pytest.approx(a * 4.0 + (1 - a) * 6.0)


def test_random_walk_load_has_the_stated_increment_variance():
    w = RandomWalkLoad("input", var=[0.25], seed=3)
    n, t_len = 400, 50
    t = torch.full((n, 1), t_len)
    d = w.value(t, n_envs=n)  # d(50) sums 50 increments (steps 1..50)
    assert d.var().item() == pytest.approx(0.25 * t_len, rel=0.2)
    assert torch.equal(w.value(torch.zeros(n, 1, dtype=torch.long), n_envs=n), torch.zeros(n, 1))


# ----------------------------------------------------------------------------- edges
def test_in_band_is_every_output_within_epsilon_inclusive():
    from torchrl_pc.envs.rewards import in_band

    e = torch.tensor([[0.25, -0.25], [0.25, 0.5], [0.0, 0.0]], dtype=F64)
    got = in_band(e, 0.25)
    assert got.shape == (3, 1) and got.flatten().tolist() == [True, False, True]


def test_reward_dtype_and_polar_tie_is_not_closer():
    from torchrl_pc.envs.rewards import compute_reward

    prev = torch.tensor([[1.0], [1.0]], dtype=F64)
    now = torch.tensor([[1.0], [-1.0]], dtype=F64)  # the same |e|: not closer
    r = compute_reward("polar", now, prev, c=5.0, epsilon=0.01)
    assert r.dtype == F64 and r.flatten().tolist() == [-1.0, -1.0]


def _m(y, ys, u, low, high, **kw):
    return episode_metrics(
        torch.tensor(y, dtype=F64),
        torch.tensor(ys, dtype=F64),
        torch.tensor(u, dtype=F64),
        u_low=torch.tensor(low, dtype=F64),
        u_high=torch.tensor(high, dtype=F64),
        **kw,
    )


def test_metrics_edges_band_start_direction_and_bound_tolerance():
    # |e| exactly at the band is in it; never out of band settles at t = 0
    m = _m(
        [[[1.0], [1.25], [1.0]]],
        [[[1.0], [1.0], [1.0]]],
        [[[0.0], [0.0]]],
        [-10.0],
        [10.0],
        band=0.25,
    )
    assert m["settling_step"].tolist() == [0.0] and m["settling_step"].dtype == F64
    # e[0] is against the setpoint shown at t = 0, e[t] against the one at t - 1
    m = _m([[[0.0], [2.0]]], [[[1.0], [2.0]]], [[[0.0]]], [-10.0], [10.0], band=0.1)
    assert m["iae"].item() == 1.0 and m["settling_step"].item() == 2.0
    m = _m([[[1.0], [1.0]]], [[[1.0], [2.0]]], [[[0.0]]], [-10.0], [10.0], band=0.1)
    assert m["settling_step"].item() == 0.0  # e[0] = 1 - 1, not 1 - 2
    # a downward step from 2 to 1 that dips to 0.7: overshoot 0.3; two episodes, one
    # starting at its setpoint (no step: no overshoot, and no division by the direction)
    y = [[[2.0], [0.7], [1.0]], [[1.0], [1.4], [1.0]]]
    ys = [[[1.0], [1.0], [1.0]], [[1.0], [1.0], [1.0]]]
    m = _m(y, ys, [[[0.0], [0.0]], [[0.0], [0.0]]], [-10.0], [10.0])
    assert m["overshoot"].tolist() == pytest.approx([0.3, 0.0])
    # inputs within 1e-6 of the range from a bound count as at it, not further
    low, high = [-10.0], [10.0]  # range 20: tolerance 2e-5
    u = [[[-10.0 + 1e-5], [10.0 - 1e-5], [10.0 - 1e-4], [0.0]]]
    m = _m([[[0.0]] * 5], [[[0.0]] * 5], u, low, high)
    assert m["time_at_bounds"].item() == pytest.approx(0.5)


def test_aggregate_names_and_means():
    from torchrl_pc.evaluation.metrics import aggregate

    out = aggregate(
        {
            "settled": torch.tensor([True, False, True, True]),
            "iae": torch.tensor([1.0, 2.0, 3.0, 6.0]),
            "iae_per_output": torch.tensor([[1.0, 0.0], [3.0, 2.0], [2.0, 4.0], [2.0, 2.0]]),
            "settling_step": torch.tensor([3.0, 9.0, 4.0, 1.0]),
        }
    )
    assert out == {
        "frac_settled": 0.75,
        "mean_iae": 3.0,
        "mean_iae_per_output_0": 2.0,
        "mean_iae_per_output_1": 2.0,
        "mean_settling_step": 4.25,
        "max_settling_step": 9.0,
    }


def test_the_paper_criteria_episodes_and_rules():
    from torchrl_pc.evaluation import siso_criterion

    c = siso_criterion()
    assert (c.steps, c.band, c.band_from, c.final_window, c.final_tol) == (200, 0.1, 20, 100, 0.02)
    pairs = {
        (a, b) for a, b in zip(c.y0.flatten().tolist(), c.y_set.flatten().tolist(), strict=True)
    }
    assert pairs == {(a, float(b)) for a in (0.0, 5.0, 10.0) for b in range(11)}
    assert len(c.y0) == 33 and c.y0.dtype == F64
    c2 = siso_criterion((2.0, 6.0))
    assert sorted(set(c2.y0.flatten().tolist())) == [2.0, 4.0, 6.0]
    assert sorted(set(c2.y_set.flatten().tolist())) == [2.0, 3.0, 4.0, 5.0, 6.0]
    plant = distillation_column()
    m = mimo_criterion(plant)
    assert (m.steps, m.band, m.band_from, m.final_window, m.final_tol) == (200, 0.1, 150, 50, None)
    assert m.y0.shape == m.y_set.shape == (36, 2)
    assert len({tuple(r) for r in m.y_set.tolist()}) == 12
    assert len({tuple(r) for r in m.y0.tolist()}) == 3
    assert ((m.y_set[:, 0] - m.y_set[:, 1]).abs() <= 0.5).all()
    u = plant.input_for_output(m.y_set)
    assert ((u >= plant.u_bounds.low) & (u <= plant.u_bounds.high)).all()  # reachable
    again = mimo_criterion(plant, seed=2017)  # the default seed
    assert torch.equal(again.y_set, m.y_set) and torch.equal(again.y0, m.y0)
    assert m.name == "mimo" and c.name == "siso"
    assert not torch.equal(mimo_criterion(plant, seed=1).y_set, m.y_set)


def test_plant_scaled_criterion_and_mpc_horizon_on_a_slow_lag():
    """A lag of 8 s (no dead time): the MPC horizon covers 3 time constants (24 steps),
    and the scaled criterion's band starts at 1.2x the worst settling step that MPC
    reaches on the reachable episodes, the episodes lengthened to keep the final window.
    (``scaled_criterion`` directly: ``criterion_for`` caches it per plant.)"""
    import math

    import control

    from torchrl_pc.evaluation.criterion import (
        criterion_for,
        mpc_horizon_for,
        scaled_criterion,
        siso_criterion,
        trajectory_metrics,
    )

    def lag(tau, name, dt=1.0):
        return LTIPlant.from_control(
            control.tf([1.0], [tau, 1.0]),
            dt=dt,
            u_bounds=(0.0, 8.0),
            y_bounds=(0.0, 10.0),
            name=name,
        )

    assert mpc_horizon_for(lag(8.0, "lag8")) == 24
    assert mpc_horizon_for(lag(4.0, "lag4", dt=0.5)) == 24  # 3 x 4 s in steps of 0.5 s
    assert mpc_horizon_for(lag(1.0, "lag1")) == 10 and mpc_horizon_for(lag(30.0, "lag30")) == 40
    plant = lag(8.0, "lag8")
    crit = scaled_criterion(plant, siso_criterion((0.0, 10.0)))
    assert criterion_for(plant) is criterion_for(plant)  # cached
    assert criterion_for(plant).band_from == crit.band_from
    assert crit.y_set.max().item() == 8.0 and crit.y_set.min().item() == 0.0  # 9, 10 dropped
    assert crit.y0.shape == crit.y_set.shape == (27, 1) and crit.name == "siso_scaled"
    env = ProcessControlEnv(plant, batch_size=[27], settle_steps=0, max_steps=600)
    traj = run_episodes(
        MPCController(plant, horizon=24), env, y0=crit.y0, y_set=crit.y_set, steps=600
    )
    settle = int(trajectory_metrics(traj, env, band=0.1)["settling_step"].max())
    assert settle > 20 and crit.band_from == math.ceil(1.2 * settle)
    assert crit.steps == max(200, crit.band_from + 100)
    assert (crit.band, crit.final_window, crit.final_tol) == (0.1, 100, 0.02)
    res = crit.evaluate(MPCController(plant, horizon=24), plant)
    assert res["solved"] and res["summary"]["solved"] is True
    assert res["settled"].all() and res["episodes"]["iae"].shape == (27,)
    noisy = crit.evaluate(MPCController(plant, horizon=24), plant, output_noise_var=0.5)
    assert not noisy["solved"] and noisy["summary"]["solved"] is False  # kwargs reach the env
    assert criterion_for(paper_machine()).band_from == 20  # the paper's plants: unchanged


def test_metrics_defaults_direction_from_the_first_setpoint_and_shape_errors():
    from torchrl_pc.evaluation.criterion import trajectory_metrics
    from torchrl_pc.evaluation.metrics import tracking_error

    t_len = 200
    y = torch.zeros(1, t_len + 1, 1, dtype=F64)
    y[0, 100, 0] = 1.0  # outside the last 100 output steps (101..200)
    m = episode_metrics(
        y,
        torch.zeros_like(y),
        torch.zeros(1, t_len, 1, dtype=F64),
        u_low=torch.full((1,), -1.0, dtype=F64),
        u_high=torch.ones(1, dtype=F64),
    )
    assert m["final_error"].item() == 0.0  # the default window is the last 100 steps
    # the step's direction is the first setpoint's: up from 0 to 1, then the setpoint
    # moves to -1 at t = 1; the output's 1.5 at t = 1 overshoots the first setpoint by 0.5
    y = torch.tensor([[[0.0], [1.5], [-1.0]]], dtype=F64)
    ys = torch.tensor([[[1.0], [-1.0], [-1.0]]], dtype=F64)
    m = episode_metrics(
        y,
        ys,
        torch.zeros(1, 2, 1, dtype=F64),
        u_low=torch.full((1,), -1.0, dtype=F64),
        u_high=torch.ones(1, dtype=F64),
    )
    assert m["overshoot"].item() == pytest.approx(0.5)
    with pytest.raises(ValueError, match=r"same shape, got \(1, 2, 1\) and \(1, 3, 1\)"):
        tracking_error(torch.zeros(1, 2, 1), torch.zeros(1, 3, 1))
    # trajectory_metrics passes its band and window on
    env = ProcessControlEnv(paper_machine(), batch_size=[1], settle_steps=0, max_steps=3)
    traj = {
        "y": torch.tensor([[[0.0], [4.7], [5.0], [5.0]]], dtype=F64),
        "y_set": torch.full((1, 4, 1), 5.0, dtype=F64),
        "u": torch.full((1, 3, 1), 40.0, dtype=F64),
    }
    assert trajectory_metrics(traj, env, band=0.1)["settling_step"].item() == 2.0
    assert trajectory_metrics(traj, env, band=0.5)["settling_step"].item() == 1.0
    m = trajectory_metrics(traj, env, band=0.1, final_window=3)
    assert m["final_error"].item() == pytest.approx(0.3 / 3)


def test_criterion_rules_at_their_exact_edges():
    """Binary-exact values: |e| equal to the band is in it, a final mean equal to the
    tolerance passes, and the final window is the last ``final_window`` steps only."""
    from torchrl_pc.evaluation.criterion import SolvedCriterion

    crit = SolvedCriterion(
        torch.zeros(1, 1, dtype=F64),
        torch.zeros(1, 1, dtype=F64),
        steps=8,
        band=0.5,
        band_from=2,
        final_window=4,
        final_tol=0.25,
    )
    y = torch.tensor([[[3.0], [2.0], [0.25], [0.25], [0.5], [0.25], [0.25], [0.25], [0.25]]])
    traj = {"y": y.to(F64), "y_set": torch.zeros(1, 9, 1, dtype=F64)}
    assert crit.settled(traj).item()  # band edge at t = 4, final mean exactly 0.25
    traj["y"][0, 6, 0] = 0.5  # the final mean rises to 0.3125
    assert not crit.settled(traj).item()
