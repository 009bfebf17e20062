"""Nonlinear plants: the integrator, rest points, linearisation, the env and the linear
baselines designed at one operating point."""

import importlib.util
import math

import control
import numpy as np
import pytest
import scipy.integrate
import torch
from tensordict import TensorDict

from torchrl_pc.baselines import PIController
from torchrl_pc.baselines.operating_point import AtOperatingPoint, design_model, on_plant
from torchrl_pc.envs import ProcessControlEnv
from torchrl_pc.evaluation.criterion import criterion_for
from torchrl_pc.plants import (
    EXOTHERMIC_CSTR,
    PCGYM_CSTR_TASK,
    LTIPlant,
    NonlinearPlant,
    cstr,
    fopdt,
    four_tank,
    four_tank_nmp,
    van_de_vusse,
)
from torchrl_pc.plants.integration import AUTO_SUBSTEPS
from torchrl_pc.validation import ValidationError

F64 = torch.float64


def test_rk4_is_fourth_order_on_a_linear_ode():
    """x' = a x + b u from x0 under a constant u: x(t) = x_ss + (x0 - x_ss) e^{a t}; the
    error over one sample falls 16-fold (order 4) when the substeps double."""
    a, b, u, x0 = -1.5, 2.0, 0.7, 0.3
    exact = -b * u / a + (x0 + b * u / a) * math.exp(a * 1.0)
    errors = []
    for n in (4, 8, 16, 32):
        plant = NonlinearPlant(
            lambda x, v: a * x + b * v, [0], x_op=[0.0], u_op=[0.0], dt=1.0, substeps=50,
            u_bounds=(0.0, 1.0), y_bounds=(0.0, 4.0),
        )  # fmt: skip
        x = plant._advance(torch.tensor([[x0]], dtype=F64), torch.tensor([[u]], dtype=F64), n)
        errors.append(abs(float(x) - exact))
    orders = [math.log2(errors[i] / errors[i + 1]) for i in range(3)]
    assert all(3.9 < q < 4.3 for q in orders), orders


def test_simulation_matches_an_independent_integrator_on_the_cstr():
    """The batched RK4 against scipy's adaptive Radau (tight tolerances), zero-order hold
    on a varying input sequence, through the CSTR's fast, strongly nonlinear kinetics."""
    plant = cstr()
    p = EXOTHERMIC_CSTR
    u = torch.tensor([296.0, 301.5, 299.0, 302.0, 295.0, 300.0] * 4, dtype=F64).unsqueeze(-1)
    x0 = torch.tensor([0.8, 330.0], dtype=F64)  # pc-gym's start, off the rest point
    xs, ys = plant.simulate(u, x0)

    def rhs(t, x, tc):
        k = p["k0"] * math.exp(-p["EoverR"] / x[1]) * x[0]
        return [
            p["q"] / p["V"] * (p["Caf"] - x[0]) - k,
            p["q"] / p["V"] * (p["Tf"] - x[1])
            + p["mdelH"] / (p["rho"] * p["Cp"]) * k
            + p["UA"] / (p["rho"] * p["Cp"] * p["V"]) * (tc - x[1]),
        ]

    x, ref = x0.numpy(), []
    for tc in u[:, 0].tolist():
        ref.append(x)
        x = scipy.integrate.solve_ivp(
            rhs, (0.0, plant.dt), x, args=(tc,), method="Radau", rtol=1e-11, atol=1e-12
        ).y[:, -1]
    ref = np.array(ref)
    np.testing.assert_allclose(xs.numpy(), ref, rtol=1e-6)
    np.testing.assert_allclose(ys[:, 0].numpy(), ref[:, 0], rtol=1e-6)


def test_auto_substeps_are_the_fewest_that_pass_the_step_halving_check():
    """substeps="auto" (the default): the first of AUTO_SUBSTEPS the check passes, so one
    fewer is refused; a plant no listed count integrates is refused naming the key."""
    reactor = cstr()
    assert reactor.substeps == 3  # halving moves the states by 4.9e-7 of their scale
    fewer = AUTO_SUBSTEPS[AUTO_SUBSTEPS.index(reactor.substeps) - 1]
    with pytest.raises(ValidationError, match=rf"plant.substeps={fewer} is too coarse"):
        cstr(substeps=fewer)
    assert reactor.check_substeps() <= 1e-6
    # against a converged integration (40 substeps), over 60 random coolant samples
    u = 295.0 + 7.0 * torch.rand(60, 1, generator=torch.Generator().manual_seed(0), dtype=F64)
    y, ref = reactor.simulate(u)[1], cstr(substeps=40).simulate(u)[1]
    assert float(((y - ref).abs() / ref).max()) < 1e-6
    with pytest.raises(ValidationError, match=r"substeps='auto' found no RK4 step"):
        NonlinearPlant(lambda x, v: -1e5 * x + v, [0], x_op=[0.0], u_op=[0.0], dt=1.0,
                       u_bounds=(0.0, 1.0), y_bounds=(0.0, 1.0))  # fmt: skip


@pytest.mark.slow
def test_a_compiled_step_is_the_eager_step_to_rounding():
    """compile=True: the RK4 step through torch.compile gives the eager step's states to
    rounding, in the env too; a copy of the plant compiles its own step again."""
    import copy

    eager = cstr()
    fast = eager.replace(compile=True)
    x = eager.operating_point.x.expand(64, 2).clone()
    u = 295.0 + 7.0 * torch.rand(64, 1, generator=torch.Generator().manual_seed(1), dtype=F64)
    for _ in range(5):
        x_e, x_c = eager.step(x, u)[0], fast.step(x, u)[0]
        np.testing.assert_allclose(x_c.numpy(), x_e.numpy(), rtol=1e-12)
        x = x_e
    seen = []
    for plant in (eager, fast):
        env = ProcessControlEnv(plant, batch_size=[8], seed=3, settle_steps=0)
        td, ys = env.reset(), []
        for k in range(20):
            td["action"] = torch.full((8, 1), 296.0 + 0.3 * k)
            td = env.step(td)["next"]
            ys.append(td["observation"][:, 0].clone())
        seen.append(torch.stack(ys))
    torch.testing.assert_close(seen[1], seen[0])
    again = copy.deepcopy(fast)
    assert again._compiled is None
    np.testing.assert_allclose(again.step(x, u)[0].numpy(), eager.step(x, u)[0].numpy(),
                               rtol=1e-12)  # fmt: skip
    with pytest.raises(ValidationError, match="compile=1: must be true or false"):
        eager.replace(compile=1)


def test_linearisation_matches_finite_differences_and_the_zero_order_hold():
    plant = cstr()
    op = plant.operating_point
    eps = 1e-6
    fx = np.zeros((2, 2))
    fu = np.zeros((2, 1))
    for i in range(2):
        d = torch.zeros(2, dtype=F64)
        d[i] = eps * float(plant.x_scale[i])
        hi = plant.f((op.x + d).unsqueeze(0), op.u.unsqueeze(0))[0]
        lo = plant.f((op.x - d).unsqueeze(0), op.u.unsqueeze(0))[0]
        fx[:, i] = ((hi - lo) / (2 * d[i])).numpy()
    du = torch.tensor([eps * 300.0], dtype=F64)
    hi = plant.f(op.x.unsqueeze(0), (op.u + du).unsqueeze(0))[0]
    lo = plant.f(op.x.unsqueeze(0), (op.u - du).unsqueeze(0))[0]
    fu[:, 0] = ((hi - lo) / (2 * du)).numpy()
    ref = LTIPlant.from_control(control.ss(fx, fu, [[1.0, 0.0]], [[0.0]]), dt=plant.dt)
    lin = plant.linear
    np.testing.assert_allclose(lin.A.numpy(), ref.A.numpy(), rtol=1e-6, atol=1e-9)
    np.testing.assert_allclose(lin.B.numpy(), ref.B.numpy(), rtol=1e-6, atol=1e-12)
    np.testing.assert_allclose(lin.C.numpy(), [[1.0, 0.0]])
    # deviation variables: the boxes shifted by the operating point
    assert lin.u_bounds.low.tolist() == [295.0 - float(op.u[0])]
    assert torch.allclose(lin.y_bounds.high, plant.y_bounds.high - op.y)


def test_linearising_a_linear_ode_gives_its_lti_model():
    ac = np.array([[-0.2, 0.1], [0.0, -0.05]])
    bc = np.array([[0.0], [0.3]])
    plant = NonlinearPlant(
        lambda x, u: x @ torch.as_tensor(ac).T + u @ torch.as_tensor(bc).T,
        lambda x: x[:, :1] + 0.5 * x[:, 1:],
        x_op=[0.0, 0.0], u_op=[0.0], dt=2.0, u_bounds=(-1, 1), y_bounds=(-5, 5),
    )  # fmt: skip
    ref = LTIPlant.from_control(control.ss(ac, bc, [[1.0, 0.5]], [[0.0]]), dt=2.0)
    lin = plant.linear
    for m in "ABC":
        np.testing.assert_allclose(getattr(lin, m).numpy(), getattr(ref, m).numpy(), atol=1e-12)
    # and its simulation is the LTI model's, to the integrator's accuracy: substeps="auto"
    # took the fewest whose halving moves the states by under 1e-6 (of a scale of 1 here)
    u = torch.linspace(-1, 1, 30, dtype=F64).unsqueeze(-1)
    assert plant.substeps < 10
    np.testing.assert_allclose(plant.simulate(u)[1], ref.simulate(u)[1], atol=1e-5)
    finer = plant.replace(substeps=20)
    np.testing.assert_allclose(finer.simulate(u)[1], ref.simulate(u)[1], atol=1e-9)


def test_rest_points_and_steady_states_agree():
    plant = cstr()
    y = torch.tensor([[0.84], [0.88], [0.92]], dtype=F64)
    x, u = plant.rest(y)
    assert float(plant.rest_miss(x, u, y).max()) < 1e-10
    torch.testing.assert_close(plant.output(x), y)
    x2, y2 = plant.steady_state(u)
    torch.testing.assert_close(x2, x)
    assert (u[1:] < u[:-1]).all()  # more cooling (lower Tc), less conversion, higher Ca
    lo, hi = plant.output_range()
    assert 0.83 < lo < 0.84 and 0.92 < hi < 0.93  # Tc 302 K and 295 K on the low branch


def test_rest_from_the_table_is_the_rest_by_continuation_on_the_operating_branch():
    """The env's resets start Newton from a table of rest points over the output box: the
    rest points it finds are those that continuation from the operating point finds (the
    cstr's low-conversion branch, also beside the fold at the hot end) and the four-tank's
    over its 2-D box."""
    levels = torch.linspace(4.0, 8.0, 3, dtype=F64)
    for plant, y in (
        (cstr(), torch.linspace(0.832, 0.929, 23, dtype=F64).unsqueeze(-1)),
        (four_tank(), torch.cartesian_prod(levels, levels)),
        (van_de_vusse(), torch.linspace(0.44, 1.25, 12, dtype=F64).unsqueeze(-1)),
    ):
        x, u = plant.rest(y)
        assert float(plant.rest_miss(x, u, y).max()) < 1e-10
        z = plant.rest_points.by_continuation(y)  # the reference: no table
        torch.testing.assert_close(x, z[:, : plant.n_x], rtol=1e-8, atol=1e-8)
        torch.testing.assert_close(u, z[:, plant.n_x :], rtol=1e-8, atol=1e-8)


def test_the_env_starts_a_nonlinear_plant_off_rest_at_a_given_state():
    """``reset_to(x0=...)``: pc-gym's CSTR task starts at [Ca, T] = [0.8, 330], not a rest
    point; the env's outputs then follow the plant's own simulation from that state, the
    input history holds ``u0``; an LTI plant and a wrong shape are refused by name."""
    plant = cstr()
    env = ProcessControlEnv(plant, batch_size=[1], settle_steps=0, max_steps=10, history_u=2)
    td = env.reset_to(x0=list(PCGYM_CSTR_TASK["x0"]), y_set=[0.85], u0=[300.0])
    assert float(td["y"][0, 0]) == 0.8
    assert td["observation"][0, -2:].tolist() == [300.0, 300.0]
    tc = torch.tensor([[296.0], [301.0], [299.0]], dtype=F64)
    ys = []
    for u in tc:
        td = env.step(td.empty().set("action", u.float().unsqueeze(0)))["next"]
        ys.append(float(td["y"][0, 0]))
    _, y = plant.simulate(torch.cat([tc, tc[-1:]]), torch.tensor(PCGYM_CSTR_TASK["x0"]))
    np.testing.assert_allclose(ys, y[1:, 0].numpy(), rtol=1e-6)
    td = env.reset(TensorDict({"x0": torch.tensor([[0.8, 330.0]], dtype=F64)}, batch_size=[1]))
    assert td["observation"][0, -2:].tolist() == [298.5, 298.5]  # no u0: the point's input
    with pytest.raises(ValidationError, match="x0 must end in 2 entries"):
        env.reset_to(x0=[0.8])
    with pytest.raises(ValidationError, match="for a NonlinearPlant"):
        ProcessControlEnv(fopdt(), batch_size=[1]).reset_to(x0=[1.0])


@pytest.mark.slow
def test_the_nmpc_told_the_start_state_tracks_a_start_off_rest_better():
    """Started off rest, the oracle told the state (``reset(x0=...)``) predicts the plant
    exactly and tracks with a lower squared error than one that assumes rest at the first
    measurement (and corrects by an output offset)."""
    from torchrl_pc.baselines.nmpc import NMPCController

    plant = cstr()
    x0 = torch.tensor([PCGYM_CSTR_TASK["x0"]], dtype=F64)
    cost = {}
    for told in (True, False):
        nmpc = NMPCController(plant, horizon=4, max_iter=6)
        env = ProcessControlEnv(plant, batch_size=[1], settle_steps=0, max_steps=8)
        td = env.reset_to(x0=x0, y_set=[0.85])
        nmpc.reset(1, x0=x0 if told else None)
        err = 0.0
        for _ in range(8):
            td = env.step(td.empty().set("action", nmpc(td["observation"]).float()))["next"]
            err += float((td["y"] - 0.85).square().sum())
        cost[told] = err
    assert cost[True] < cost[False]


def test_the_cstr_local_gain_changes_severalfold_over_the_input_box():
    """What makes it a wide-range problem: the local gain at the hot end of the box is
    several times the cold end's."""
    plant = cstr()
    gains = []
    for tc in (295.0, 302.0):
        x, _ = plant.steady_state(torch.tensor([tc], dtype=F64))
        lin = plant.linearize(x, [tc])
        gains.append(abs(float(lin.dc_gain[0, 0])))
    assert gains[1] > 3 * gains[0]


def test_the_van_de_vusse_reactor_has_its_textbook_point_gain_range_and_zero():
    """Bequette's numbers: at D = 4/7 1/min, Ca = 3 and Cb = 1.117 mol/L; the rest Cb
    peaks at 1.266 mol/L at D = 1.29 (two dilution rates for each Cb just below it: input
    multiplicity), the box's local gain falls from above 2 to about 0.12, and the
    linearisation has a right-half-plane zero near +2.8 1/min (inverse response)."""
    plant = van_de_vusse()
    torch.testing.assert_close(
        plant.operating_point.x, torch.tensor([3.0, 1.117], dtype=F64), rtol=0, atol=5e-4
    )
    d = torch.tensor([[1.0], [1.2923], [1.6]], dtype=F64)
    cb = plant.steady_state(d, x_guess=torch.tensor([[4.0, 1.25]] * 3, dtype=F64))[1][:, 0]
    assert abs(float(cb[1]) - 1.266) < 1e-3 and cb[0] < cb[1] and cb[2] < cb[1]
    assert abs(float(cb[0]) - float(cb[2])) < 0.03  # about the same Cb on both sides
    lo, hi = plant.u_bounds.low, plant.u_bounds.high
    h = 1e-5
    gains = [
        float((plant.steady_output(u + h) - plant.steady_output(u - h)) / (2 * h))
        for u in (lo + h, torch.tensor([4.0 / 7.0], dtype=F64), hi - h)
    ]
    assert gains[0] > 2.0 and 0.55 < gains[1] < 0.62 and 0.1 < gains[2] < 0.15
    lin = plant.linearize()
    mats = (m.numpy() for m in (lin.A, lin.B, lin.C, lin.D))
    (zero,) = control.zeros(control.ss(*mats, plant.dt))
    assert abs(zero) > 1  # outside the unit circle: the sampled zero of the RHP one
    assert abs(np.log(complex(zero)).real / plant.dt - 2.82) < 0.15


def test_bad_models_are_refused_with_the_reason():
    box = {"dt": 1.0, "u_bounds": (0.0, 1.0), "y_bounds": (0.0, 4.0)}
    with pytest.raises(ValidationError, match=r"dx/dt of shape \[N, n_x\]"):
        NonlinearPlant(lambda x, u: x[:, :1], [0], x_op=[1.0, 1.0], u_op=[0.0], **box)
    with pytest.raises(ValidationError, match="non-finite derivatives"):
        NonlinearPlant(lambda x, u: x / 0.0, [0], x_op=[1.0], u_op=[0.0], **box)
    with pytest.raises(ValidationError, match=r"not a rest point: f\(x_op, u_op\)"):
        NonlinearPlant(lambda x, u: u - x, [0], x_op=[0.0], u_op=[0.5], **box)
    with pytest.raises(ValidationError, match=r"plant.substeps=1 is too coarse"):
        NonlinearPlant(lambda x, u: -40.0 * x + u, [0], x_op=[0.0], u_op=[0.0], substeps=1,
                       **box)  # fmt: skip
    with pytest.raises(ValidationError, match="state indices"):
        NonlinearPlant(lambda x, u: u - x, [3], x_op=[0.5], u_op=[0.5], **box)
    with pytest.raises(ValidationError, match="cannot linearise"):
        cstr().linearize([0.8, 330.0], [300.0])


def test_at_rest_solves_the_operating_point():
    plant = NonlinearPlant.at_rest(
        lambda x, u: u - 0.5 * torch.sqrt(x), [0], u_op=[0.5], x_guess=[3.0], dt=1.0,
        u_bounds=(0.1, 1.0), y_bounds=(0.0, 4.0),
    )  # fmt: skip
    assert abs(float(plant.operating_point.x[0]) - 1.0) < 1e-10
    with pytest.raises(ValidationError, match="no rest point found"):
        NonlinearPlant.at_rest(
            lambda x, u: 1.0 + x**2 + 0 * u, [0], u_op=[0.5], x_guess=[3.0], dt=1.0,
            u_bounds=(0.1, 1.0), y_bounds=(0.0, 4.0),
        )  # fmt: skip


def test_env_on_the_cstr_starts_at_rest_and_steps_the_plant():
    plant = cstr()
    env = ProcessControlEnv(plant, batch_size=[6], seed=3, settle_steps=0)
    lo, hi = plant.output_range()
    td = env.reset()
    y0 = td["observation"][:, 0].double()
    assert ((y0 > lo - 1e-6) & (y0 < hi + 1e-6)).all()  # started at rest, held by an input
    y_set = td["observation"][:, 1].double()
    assert ((y_set > lo - 1e-6) & (y_set < hi + 1e-6)).all()
    # holding the rest input keeps the output still; another input moves it as simulate does
    _, u_rest = plant.rest(y0.unsqueeze(-1))
    td["action"] = u_rest.float()
    out = env.step(td)["next"]
    torch.testing.assert_close(out["observation"][:, 0].double(), y0, atol=2e-4, rtol=0)
    env.reset_to(y0=torch.full((6, 1), 0.88, dtype=F64))
    u = torch.full((6, 1), 301.0)
    td = env.reset_to(y0=torch.full((6, 1), 0.88, dtype=F64))
    ys = []
    for _ in range(5):
        td["action"] = u
        td = env.step(td)["next"]
        ys.append(float(td["observation"][0, 0]))
    x0 = plant.rest_state(torch.tensor([0.88], dtype=F64))
    ref = plant.simulate(u[:1].double().expand(6, 1), x0)[1][1:, 0]
    np.testing.assert_allclose(ys[:5], ref.numpy()[:5], rtol=1e-6)


def test_env_on_the_four_tank_draws_reachable_targets():
    plant = four_tank()
    env = ProcessControlEnv(plant, batch_size=[16], seed=0)
    td = env.reset()
    y_set = td["observation"][:, 2:4].double()
    x, u = plant.rest(y_set)
    assert float(plant.rest_miss(x, u, y_set).max()) < 1e-8
    assert plant.u_bounds.contains(u, atol=1e-6).all()


def test_another_plants_family_is_refused():
    from torchrl_pc.plants.family import PlantFamily

    fam = PlantFamily(fopdt(), gain=(0.7, 1.4))
    with pytest.raises(ValidationError, match="family must be a PlantFamily of this env's plant"):
        ProcessControlEnv(cstr(), batch_size=[2], family=fam)


@pytest.mark.slow
def test_linear_baselines_at_the_operating_point_settle_the_wide_range_steps():
    """SIMC PI and MPC + Kalman filter designed on the linearisation at Tc = 298.5 K, run
    on the nonlinear CSTR over the whole reachable range (the engineer's deployment)."""
    plant = cstr()
    crit = criterion_for(plant)
    assert crit.name == "wide_range_scaled" and crit.band == pytest.approx(0.003)
    model = design_model(plant)
    assert isinstance(model, LTIPlant) and model.operating_point is not None
    from torchrl_pc.baselines.operating_point import linear_mpc

    mpc = linear_mpc(plant, horizon=10)
    assert mpc.controller.scaled  # weights relative to the boxes: K and mol/L differ by orders
    for ctrl in (on_plant(lambda m: PIController(m, tuning="simc"), plant), mpc):
        assert isinstance(ctrl, AtOperatingPoint)
        res = crit.evaluate(ctrl, plant)
        assert res["summary"]["settled_fraction"] == 1.0, res["summary"]
    assert on_plant(lambda m: PIController(m, tuning="simc"), fopdt()).plant.name == "fopdt"


def test_the_non_minimum_phase_four_tank_has_its_negative_rga():
    g = four_tank_nmp().dc_gain
    rga11 = float(g[0, 0] * g[1, 1] / (g[0, 0] * g[1, 1] - g[0, 1] * g[1, 0]))
    assert rga11 < 0
    g = four_tank().dc_gain
    assert float(g[0, 0] * g[1, 1] / (g[0, 0] * g[1, 1] - g[0, 1] * g[1, 0])) > 1


@pytest.mark.skipif(
    importlib.util.find_spec("pcgym") is None,
    reason="pc-gym is not installed (pip install -e '.[pcgym]'): the agreement with its "
    "cstr env is not checked",
)
def test_the_cstr_agrees_with_pcgym_on_the_same_inputs():
    """pc-gym's own cstr env (CasADi integrator) and this project's plant, driven by the
    same coolant sequence from pc-gym's start, give the same concentrations to 1e-4."""
    from pcgym import make_env

    n = PCGYM_CSTR_TASK["N"]
    low, high = PCGYM_CSTR_TASK["u_bounds"]
    env = make_env(
        {
            "N": n,
            "tsim": PCGYM_CSTR_TASK["tsim"],
            "SP": {"Ca": [0.85] * n},
            "o_space": {"low": np.array([0.0, 250.0, 0.0]), "high": np.array([2.0, 450.0, 2.0])},
            "a_space": {"low": np.array([low]), "high": np.array([high])},
            "x0": np.array([*PCGYM_CSTR_TASK["x0"], 0.85]),
            "model": "cstr",
            "normalise_a": False,
            "normalise_o": False,
            "noise": False,
            "integration_method": "casadi",
        }
    )
    env.reset(seed=0)
    rng = np.random.default_rng(0)
    tc = rng.uniform(low, high, size=n - 1)  # a pc-gym episode: N - 1 steps
    ca_pcgym = []
    for v in tc:
        obs = env.step(np.array([v]))[0]
        ca_pcgym.append(float(obs[0]))
    u = torch.tensor(np.append(tc, tc[-1])).unsqueeze(-1)  # one more: y[t + 1] after u[t]
    _, y = cstr().simulate(u, torch.tensor(PCGYM_CSTR_TASK["x0"]))
    np.testing.assert_allclose(y[1:, 0].numpy(), np.array(ca_pcgym), rtol=1e-4)


@pytest.mark.slow
def test_nmpc_with_the_true_model_beats_the_linearised_mpc_across_the_range():
    """The oracle: on wide steps across the cstr's range (where the local gain differs
    severalfold from the operating point's) the NMPC on the true model tracks with a lower
    IAE than the MPC designed on the linearisation, both settling."""
    from torchrl_pc.baselines.nmpc import NMPCController
    from torchrl_pc.baselines.operating_point import linear_mpc
    from torchrl_pc.evaluation.criterion import run_episodes, trajectory_metrics

    plant = cstr()
    lo, hi = plant.output_range()
    y0 = torch.tensor([[lo + 0.1 * (hi - lo)], [hi - 0.1 * (hi - lo)]], dtype=F64)
    y_set = y0.flip(0)
    iae = {}
    for name, ctrl in (("nmpc", NMPCController(plant, horizon=5, max_iter=8)),
                       ("mpc", linear_mpc(plant, horizon=5))):  # fmt: skip
        env = ProcessControlEnv(plant, batch_size=[2], settle_steps=0, max_steps=25)
        traj = run_episodes(ctrl, env, y0=y0, y_set=y_set, steps=25)
        m = trajectory_metrics(traj, env, band=0.003)
        assert float((traj["y"][:, -5:] - traj["y_set"][:, -5:]).abs().max()) < 1e-3, name
        iae[name] = float(m["iae"].mean())
    assert iae["nmpc"] < iae["mpc"], iae
    with pytest.raises(ValidationError, match="needs a NonlinearPlant"):
        NMPCController(fopdt())


def test_a_recipe_builds_a_nonlinear_plant_by_name_or_import_path_and_a_run_rebuilds_it():
    from torchrl_pc.envs import ProcessControlEnv as Env
    from torchrl_pc.run_record import plant_from_summary, plant_record
    from torchrl_pc.training import make_plant_from_config

    by_name = make_plant_from_config({"name": "cstr", "y_bounds": [0.75, 0.98]})
    by_path = make_plant_from_config({"model": "torchrl_pc.plants.nonlinear_catalogue:cstr",
                                      "kwargs": {"tc_op": 300.0}})  # fmt: skip
    assert by_name.y_bounds.low.tolist() == [0.75] and by_name.source["factory"] == "cstr"
    assert float(by_path.operating_point.u[0]) == 300.0
    env = Env(by_path, batch_size=[2])
    record = plant_record(by_path, env.u_box, env.y_box)
    assert record["nonlinear"]["kwargs"] == {"tc_op": 300.0}
    again = plant_from_summary({"plant": record})
    assert isinstance(again, NonlinearPlant)
    torch.testing.assert_close(again.operating_point.x, by_path.operating_point.x)
    late = make_plant_from_config({"name": "cstr", "delay": 2})  # dead time: the inputs late
    assert late.input_delay == [2] and late.linear.input_delay == [2]
    record = plant_record(late, late.u_bounds, late.y_bounds)
    assert plant_from_summary({"plant": record}).input_delay == [2]
    for cfg, key in (
        ({"model": "no_such_module:f"}, "plant.model='no_such_module:f' does not import"),
        ({"model": "torchrl_pc.plants"}, "plant.model='torchrl_pc.plants': give"),
        ({"model": "torchrl_pc.plants:PLANTS"}, "is a dict, not a factory"),
        ({"name": "cstr", "gain_scale": 2.0}, "plant.gain_scale: not supported"),
    ):
        with pytest.raises(ValidationError, match=key.replace("(", r"\(")):
            make_plant_from_config(cfg)


def test_an_ignition_trips_the_interlock_instead_of_a_nan():
    """An input load past the fold (coolant 302 + 6 K) ignites the CSTR: the runaway is
    faster than the fixed RK4 step follows, and the interlock (on by default on a nonlinear
    plant) stops the copy with a finite observation and the penalty of staying there."""
    from torchrl_pc.envs import LoadDisturbance

    plant = cstr()
    env = ProcessControlEnv(
        plant, batch_size=[2], settle_steps=0, max_steps=200,
        disturbance=LoadDisturbance("input", size=[6.0], at=1),
    )  # fmt: skip
    assert env.trip == 1.0
    td = env.reset_to(y0=torch.full((2, 1), 0.86, dtype=F64))
    done, rewards = False, []
    for _ in range(200):
        td["action"] = torch.full((2, 1), 302.0)
        out = env.step(td)["next"]
        assert torch.isfinite(out["observation"]).all()
        rewards.append(float(out["reward"].min()))
        td = out
        if bool(out["terminated"].all()):
            done = True
            break
    assert done and min(rewards) < -1.0  # tripped, with the penalty of the runaway
    with pytest.raises(ValidationError, match="integrator diverged"):
        env = ProcessControlEnv(plant, batch_size=[1], settle_steps=0, trip=None,
                                disturbance=LoadDisturbance("input", size=[6.0], at=1))  # fmt: skip
        td = env.reset_to(y0=torch.full((1, 1), 0.86, dtype=F64))
        for _ in range(200):
            td["action"] = torch.full((1, 1), 302.0)
            td = env.step(td)["next"]
