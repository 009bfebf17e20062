"""Load disturbances move the output as computed by hand; the disturbance scenarios and
the plant-scaled criterion hold for the baselines on every catalogue plant."""

import pytest
import torch

from torchrl_pc.baselines import PIController, diagonal_pairing_ok
from torchrl_pc.envs import LoadDisturbance, ProcessControlEnv
from torchrl_pc.evaluation.criterion import criterion_for, mpc_horizon_for, run_episodes
from torchrl_pc.evaluation.scenarios import run_scenario, scenarios_for
from torchrl_pc.baselines.operating_point import design_model, linear_mpc, on_plant
from torchrl_pc.plants import PLANTS, LTIPlant, paper_machine


def _hold(u):
    return lambda obs: torch.full((obs.shape[0], 1), u)


def test_input_and_output_steps_move_the_output_as_computed_by_hand():
    p = paper_machine()  # y[t+1] = 0.6 y[t] + 0.05 u[t]; at rest at y = 5 under u = 40
    y5 = torch.tensor([[5.0]], dtype=torch.float64)
    for where, size, expect in (
        # input: y[t] = 5 + 0.05 * 10 * (1 - 0.6^(t - 10)) / 0.4 for t > 10
        ("input", 10.0, lambda t: 5 + 1.25 * (1 - 0.6 ** (t - 10)) if t > 10 else 5.0),
        # output: y[t] = 5 + 1 from t = 10 on, the plant itself unmoved
        ("output", 1.0, lambda t: 6.0 if t >= 10 else 5.0),
    ):
        d = LoadDisturbance(where, size=[size], at=10)
        env = ProcessControlEnv(p, settle_steps=0, max_steps=40, disturbance=d)
        traj = run_episodes(_hold(40.0), env, y0=y5, y_set=y5, steps=30)
        got = traj["y"][0, :, 0].tolist()
        want = [expect(t) for t in range(31)]
        assert got == pytest.approx(want, abs=1e-12), where
        assert (traj["u"] == 40.0).all()  # the load is not in the commanded input


def test_ramp_and_per_episode_sizes_and_bad_settings():
    p = paper_machine()
    sizes = torch.tensor([[1.0], [-2.0]], dtype=torch.float64)
    d = LoadDisturbance("output", size=sizes, at=2, ramp_steps=4)
    env = ProcessControlEnv(p, batch_size=[2], settle_steps=0, max_steps=10, disturbance=d)
    y = torch.full((2, 1), 5.0, dtype=torch.float64)
    traj = run_episodes(_hold(40.0), env, y0=y, y_set=y, steps=8)
    got = traj["y"][:, :, 0][:, [1, 2, 3, 5, 8]].flatten().tolist()
    assert got == pytest.approx([5.0, 5.25, 5.5, 6.0, 6.0, 5.0, 4.5, 4.0, 3.0, 3.0])
    with pytest.raises(ValueError, match="where='inlet'"):
        LoadDisturbance("inlet", size=[1.0], at=2)
    with pytest.raises(ValueError, match="at=0"):
        LoadDisturbance("input", size=[1.0], at=0)
    with pytest.raises(ValueError, match=r"needs size \[1\] or \[3, 1\]"):
        ProcessControlEnv(
            p, batch_size=[3], disturbance=LoadDisturbance("input", size=[1, 2], at=1)
        )


@pytest.mark.slow
@pytest.mark.parametrize("name", sorted(PLANTS))
def test_scaled_criterion_is_met_by_mpc_and_pi_rejects_loads(name):
    """On every catalogue plant: the MPC with the plant's model (a nonlinear plant's
    linearisation) meets the plant-scaled criterion, and SIMC PI brings the output back
    after both load steps."""
    plant = PLANTS[name]()
    crit = criterion_for(plant)
    horizon = 10 if name in ("paper_machine", "distillation_column") else mpc_horizon_for(plant)
    res = crit.evaluate(linear_mpc(plant, horizon=horizon), plant)
    assert res["solved"], (name, res["summary"])
    assert crit.steps >= crit.band_from + crit.final_window
    sc = scenarios_for(plant)
    for where in ("input", "output"):
        decouple = plant.n_y == 1 or not diagonal_pairing_ok(design_model(plant))
        pi = on_plant(lambda m, d=decouple: PIController(m, tuning="simc", decouple=d), plant)
        s = run_scenario(sc[f"disturbance_step_{where}"], pi, plant)
        m = s["summary"]
        moved = 0.05 if isinstance(plant, LTIPlant) else 0.005 * float(plant.y_bounds.range.max())
        assert m["mean_dist_peak"] > moved, (name, where, m)  # the load moved the output ...
        assert m["mean_dist_recovery"] < sc[f"disturbance_step_{where}"].steps - 20, (name, m)
