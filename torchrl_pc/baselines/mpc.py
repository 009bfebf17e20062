"""Constrained linear MPC with offset-free tracking, solved by OSQP.

At each step, for every plant copy, the controller solves the condensed QP

.. math::

    \\min_{u_0..u_{N-1}} \\sum_{k=1}^{N} \\|\\hat y_k - y_{set}\\|_Q^2
        + \\sum_{k=0}^{N-1} \\|u_k - u_{k-1}\\|_R^2
    \\quad \\text{s.t.}\\quad u_{low} \\le u_k \\le u_{high}

with predictions from the model and a disturbance ``d`` held constant over the
horizon: at the output (``disturbance_model="output"``: ``y_k = C x_k + d``) or at the
input (``"input"``: ``x_{k+1} = A x_k + B (u_k + d)``, the model of an unmeasured load).
``x`` and ``d`` come from a steady-state Kalman filter on the augmented model
``[x; d]`` with ``d`` a random walk (Muske & Badgwell 2002; Pannocchia & Rawlings
2003), which makes tracking offset-free for reachable setpoints under constant
disturbances and model error. Its covariances are the measurement noise variance
``V = meas_noise_var I``, the state noise ``W_x = state_noise_var I + input_noise_var
B B'`` and the disturbance's random-walk variance ``W_d = disturbance_var I``: set
from a scenario's stated noise, the filter trades tracking against noise as the
textbook estimator does.
The QP matrix is built and factorised once; each step computes every copy's linear
term in one product. Where the unconstrained minimiser ``-H^-1 q`` lies inside the
bounds it is the constrained optimum (the QP is convex and no bound is active) and is
taken as it is; every other copy's QP is solved by OSQP (``osqp`` package), updating
the linear term and warm-starting.
"""

from __future__ import annotations

import numpy as np
import osqp
import scipy.linalg
import scipy.sparse as sp
import torch

from torchrl_pc.plants.lti import LTIPlant
from torchrl_pc.validation import ValidationError

__all__ = ["MPCController"]


def _check_options(
    plant, horizon, output_weight, move_penalty, scaled, disturbance_model, meas_noise_var,
    disturbance_var, state_noise_var, input_noise_var,
) -> str:  # fmt: skip
    """The MPC's options checked, each refusal naming its value; returns the disturbance
    model (default: ``input`` on an integrating plant, ``output`` on any other)."""
    if horizon < 1:
        raise ValidationError(f"horizon must be >= 1, got {horizon}")
    if move_penalty < 0 or output_weight <= 0:
        raise ValidationError("need output_weight > 0 and move_penalty >= 0")
    if plant.u_bounds is None:
        raise ValidationError("MPC needs the plant's input bounds")
    if disturbance_model is None:
        disturbance_model = "input" if plant.integrating else "output"
    if disturbance_model not in ("output", "input"):
        raise ValidationError(
            f"disturbance_model={disturbance_model!r}: choose 'output' or 'input'"
        )
    if disturbance_model == "output" and plant.integrating:
        raise ValidationError(
            f"disturbance_model='output' on plant {plant.name!r}, which integrates: an "
            "output disturbance and the integrator are one mode to the filter (not "
            "detectable); use disturbance_model='input' (the default there)"
        )
    if disturbance_model == "input" and plant.n_u != plant.n_y:
        raise ValidationError(
            f"an input disturbance model needs n_u == n_y to stay detectable, got "
            f"n_u={plant.n_u}, n_y={plant.n_y}: use disturbance_model='output'"
        )
    for key, val in (
        ("meas_noise_var", meas_noise_var),
        ("disturbance_var", disturbance_var),
    ):
        if not val > 0:
            raise ValidationError(f"{key}={val!r}: must be > 0 (a variance the filter divides by)")
    for key, val in (
        ("state_noise_var", state_noise_var),
        ("input_noise_var", input_noise_var),
    ):
        if not val >= 0:
            raise ValidationError(f"{key}={val!r}: must be >= 0")
    if np.abs(plant.D.numpy()).sum() > 0:
        raise ValidationError("MPC here assumes a strictly proper plant (D = 0)")
    if scaled and plant.y_bounds is None:
        raise ValidationError("scaled=True needs the plant's output bounds")
    return disturbance_model


def _augmented(A, B, C, gamma, N: int, disturbance_model: str):
    """The filter's model of ``[x; d]`` with ``d+ = d``: ``(Aa, Ca, Gd)``, ``Gd`` the
    disturbance's effect on the predictions ``Y``. At the output ``x+ = A x + B u,
    y = C x + d``; at the input ``x+ = A x + B (u + d), y = C x``."""
    n_x, n_u, n_y = A.shape[0], B.shape[1], C.shape[0]
    if disturbance_model == "output":
        n_d, a_xd, c_d = n_y, np.zeros((n_x, n_y)), np.eye(n_y)
        gd = np.tile(np.eye(n_y), (N, 1))
    else:
        n_d, a_xd, c_d = n_u, B, np.zeros((n_y, n_u))
        gd = gamma @ np.tile(np.eye(n_u), (N, 1))
    Aa = np.block([[A, a_xd], [np.zeros((n_d, n_x)), np.eye(n_d)]])
    return Aa, np.hstack([C, c_d]), gd


def _predictions(A, B, C, N: int):
    """The condensed predictions ``Phi [N n_y, n_x]`` and ``Gamma [N n_y, N n_u]`` of
    ``Y = Phi x0 + Gamma U`` over ``k = 1..N``, and the moves ``Delta U = S U - E u_prev``."""
    n_u, n_y = B.shape[1], C.shape[0]
    phi = np.vstack([C @ np.linalg.matrix_power(A, k) for k in range(1, N + 1)])
    gamma = np.zeros((N * n_y, N * n_u))
    for k in range(1, N + 1):
        for j in range(k):
            gamma[(k - 1) * n_y : k * n_y, j * n_u : (j + 1) * n_u] = (
                C @ np.linalg.matrix_power(A, k - 1 - j) @ B
            )
    S = np.eye(N * n_u) - np.eye(N * n_u, k=-n_u)
    E = np.zeros((N * n_u, n_u))
    E[:n_u] = np.eye(n_u)
    return phi, gamma, S, E


def _kalman_gain(Aa, Ca, W, V):
    """The steady-state Kalman filter's measurement-update gain of ``(Aa, Ca)`` under
    process noise ``W`` and measurement noise ``V``."""
    P = scipy.linalg.solve_discrete_are(Aa.T, Ca.T, W, V)
    return P @ Ca.T @ np.linalg.inv(Ca @ P @ Ca.T + V)


class MPCController:
    """Constrained, offset-free linear MPC over a batch of plant copies.

    Parameters
    ----------
    plant : LTIPlant
        The model (also the plant, in the nominal case), with input bounds.

    Keyword Arguments
    -----------------
    horizon : int
        Prediction and control horizon ``N`` (default 10).
    output_weight : float
        ``Q = output_weight * I``.
    move_penalty : float
        ``R = move_penalty * I`` on input moves (default 1e-3).
    scaled : bool
        Weigh each output error and input move relative to its box,
        ``Q = output_weight diag(1 / y_range^2)``, ``R = move_penalty diag(1 / u_range^2)``
        (default False: in engineering units, as the LTI catalogue's boxes of similar size
        allow); for plants whose units differ by orders (a reactor's K and mol/L).
    disturbance_model : {"output", "input"}, optional
        Where the estimator's disturbance state enters. Default ``"output"``, and
        ``"input"`` on an integrating plant: there an output disturbance and the
        integrator are one mode to the filter (not detectable), while an input load
        is what a level loop meets.
    meas_noise_var, disturbance_var, state_noise_var, input_noise_var : float
        Covariances that set the Kalman gain of the ``[x; d]`` estimator (see above).
    eps : float
        OSQP tolerances.

    Acts on observations in the env's default layout ``[y, y_set, ...]``; call
    :meth:`reset` before each batch of episodes.
    """

    def __init__(
        self,
        plant: LTIPlant,
        *,
        horizon: int = 10,
        output_weight: float = 1.0,
        move_penalty: float = 1e-3,
        scaled: bool = False,
        meas_noise_var: float = 1e-2,
        disturbance_var: float = 1e-3,
        state_noise_var: float = 1e-6,
        input_noise_var: float = 0.0,
        disturbance_model: str | None = None,
        eps: float = 1e-7,
    ):
        disturbance_model = _check_options(
            plant, horizon, output_weight, move_penalty, scaled, disturbance_model,
            meas_noise_var, disturbance_var, state_noise_var, input_noise_var,
        )  # fmt: skip
        self.disturbance_model = disturbance_model
        self.meas_noise_var, self.disturbance_var = meas_noise_var, disturbance_var
        self.state_noise_var, self.input_noise_var = state_noise_var, input_noise_var
        self.plant = plant
        A, B, C = (plant.A.numpy(), plant.B.numpy(), plant.C.numpy())
        n_x, n_u, n_y, N = A.shape[0], B.shape[1], C.shape[0], horizon
        self.n_x, self.n_u, self.n_y, self.N = n_x, n_u, n_y, N
        self.A, self.B, self.C = A, B, C
        phi, gamma, S, E = _predictions(A, B, C, N)
        q_w, r_w = np.ones(n_y), np.ones(n_u)
        if scaled:  # checked: the plant has output bounds
            q_w = 1.0 / plant.y_bounds.range.numpy() ** 2
            r_w = 1.0 / plant.u_bounds.range.numpy() ** 2
        self.scaled = bool(scaled)
        Qb = output_weight * np.diag(np.tile(q_w, N))
        Rb = move_penalty * np.diag(np.tile(r_w, N))
        self.phi, self.gamma, self.S, self.E, self.Qb, self.Rb = phi, gamma, S, E, Qb, Rb
        self.H = 2 * (gamma.T @ Qb @ gamma + S.T @ Rb @ S)
        self.H = (self.H + self.H.T) / 2
        self.lb = np.tile(plant.u_bounds.low.numpy(), N)
        self.ub = np.tile(plant.u_bounds.high.numpy(), N)
        self.eps = eps
        try:  # positive definite unless move_penalty = 0 leaves some input without effect
            self._h_cho = scipy.linalg.cho_factor(self.H)
        except np.linalg.LinAlgError:
            self._h_cho = None
        # Steady-state Kalman filter on [x; d], d+ = d (+ noise)
        Aa, Ca, self.gd = _augmented(A, B, C, gamma, N, disturbance_model)
        n_d = Aa.shape[0] - n_x
        wx = state_noise_var * np.eye(n_x) + input_noise_var * (B @ B.T)
        W = scipy.linalg.block_diag(wx, disturbance_var * np.eye(n_d))
        self.L = _kalman_gain(Aa, Ca, W, meas_noise_var * np.eye(n_y))
        self.Aa, self.Ca, self.n_d = Aa, Ca, n_d
        # q of every copy at once: rows [x0, d, y_set, u_prev] times these (linear_terms)
        gq = 2 * gamma.T @ Qb
        ysp = np.tile(np.eye(n_y), (N, 1))
        self._q_map = (gq @ phi, gq @ self.gd, -gq @ ysp, -2 * S.T @ Rb @ E)
        self._ba = np.vstack([B, np.zeros((n_d, n_u))])
        self.reset()

    # -------------------------------------------------------------------- QP
    def linear_terms(self, x0, d, y_set, u_prev) -> np.ndarray:
        """``q`` of the QP ``1/2 U'HU + q'U`` for every plant copy: rows ``[E, N n_u]``
        from rows of ``x0``, ``d``, ``y_set`` and ``u_prev``."""
        q_x, q_d, q_y, q_u = self._q_map
        return x0 @ q_x.T + d @ q_d.T + y_set @ q_y.T + u_prev @ q_u.T

    def linear_term(
        self, x0: np.ndarray, d: np.ndarray, y_set: np.ndarray, u_prev: np.ndarray
    ) -> np.ndarray:
        """``q`` of the QP ``1/2 U'HU + q'U`` for one plant copy."""
        rows = (np.atleast_2d(np.asarray(v, dtype=float)) for v in (x0, d, y_set, u_prev))
        return self.linear_terms(*rows)[0]

    def unconstrained_solution(self, x0, d, y_set, u_prev) -> np.ndarray:
        """The LQ minimiser ``-H^-1 q`` of the same cost without the bounds."""
        return -np.linalg.solve(self.H, self.linear_term(x0, d, y_set, u_prev))

    def _solver(self):
        s = osqp.OSQP()
        s.setup(
            P=sp.csc_matrix(np.triu(self.H)),
            q=np.zeros(self.H.shape[0]),
            A=sp.identity(self.H.shape[0], format="csc"),
            l=self.lb,
            u=self.ub,
            eps_abs=self.eps,
            eps_rel=self.eps,
            polishing=False,
            verbose=False,
            max_iter=20000,
        )
        return s

    def solve(self, i: int, x0, d, y_set, u_prev) -> np.ndarray:
        """The constrained QP's minimiser ``U`` for plant copy ``i``, by OSQP."""
        return self._osqp(i, self.linear_term(x0, d, y_set, u_prev))

    def solve_all(self, x0, d, y_set, u_prev) -> np.ndarray:
        """The constrained QP's minimiser for every copy ``[E, N n_u]`` (rows as in
        :meth:`linear_terms`): the unconstrained one where it lies inside the bounds, OSQP
        for the others."""
        q = self.linear_terms(x0, d, y_set, u_prev)
        if self._h_cho is None:
            return np.stack([self._osqp(i, q[i]) for i in range(len(q))])
        out = -scipy.linalg.cho_solve(self._h_cho, q.T).T
        inside = ((out >= self.lb) & (out <= self.ub)).all(axis=1)
        for i in np.flatnonzero(~inside):
            out[i] = self._osqp(i, q[i])
        return out

    def _osqp(self, i: int, q: np.ndarray) -> np.ndarray:
        while len(self._solvers) <= i:
            self._solvers.append(self._solver())
        s = self._solvers[i]
        s.update(q=q)
        res = s.solve(raise_error=False)  # the status is checked below, with the plant index
        if res.info.status_val not in (1, 2):  # solved, solved inaccurate
            raise RuntimeError(f"OSQP failed on plant {i}: {res.info.status}")
        return np.clip(res.x, self.lb, self.ub)

    # -------------------------------------------------------------------- control
    def reset(self, n_envs: int | None = None) -> None:
        self._xa = None
        self._u_prev = None
        self._solvers = getattr(self, "_solvers", [])

    @property
    def disturbance_estimate(self) -> np.ndarray | None:
        """The filter's current estimate of ``d`` per plant copy ``[E, n_d]`` (None
        before the first step)."""
        return None if self._xa is None else self._xa[:, self.n_x :].copy()

    def __call__(self, obs: torch.Tensor) -> torch.Tensor:
        n_y = self.n_y
        y = obs[:, :n_y].double().numpy()
        y_set = obs[:, n_y : 2 * n_y].double().numpy()
        n = y.shape[0]
        if self._xa is None:  # start at rest at the measured output, d = 0
            x_rest, u_rest = (v.numpy() for v in self.plant.rest(torch.as_tensor(y)))
            self._xa = np.hstack([x_rest, np.zeros((n, self.n_d))])
            self._u_prev = np.clip(u_rest, self.lb[: self.n_u], self.ub[: self.n_u])
        else:  # predict with the applied input
            self._xa = self._xa @ self.Aa.T + self._u_prev @ self._ba.T
        innov = y - self._xa @ self.Ca.T
        self._xa = self._xa + innov @ self.L.T
        x0, d = self._xa[:, : self.n_x], self._xa[:, self.n_x :]
        out = self.solve_all(x0, d, y_set, self._u_prev)[:, : self.n_u].copy()
        self._u_prev = out
        return torch.as_tensor(out)
