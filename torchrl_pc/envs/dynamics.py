"""The plant as the env steps it: N copies in one tensor operation.

:func:`make_dynamics` picks one of four, each with the same two steps the env needs:
``at_rest(y0, idx, generator) -> (x0, u0, y)`` (the state and input holding rows ``idx``
at rest at the outputs ``y0``, and the output there) and ``step(x, u, tripped) -> (x, y,
diverged)`` (``y[t+1] = C x[t+1] + D u[t]`` under the input ``u`` each copy receives):

- :class:`LinearDynamics`: one LTI plant, every copy the same (``x A^T + u B^T``);
- :class:`FamilyDynamics`: each copy its own member of a :class:`PlantFamily`;
- :class:`NonlinearDynamics`: a :class:`NonlinearPlant`, integrated at the sample time,
  rest points by Newton at each reset;
- :class:`NonlinearFamilyDynamics`: each copy its own member of a nonlinear plant's family.
"""

from __future__ import annotations

import torch

from torchrl_pc.plants.family import PlantFamily
from torchrl_pc.plants.lti import LTIPlant
from torchrl_pc.plants.integration import rk4
from torchrl_pc.plants.nonlinear import NonlinearPlant
from torchrl_pc.plants.nonlinear_family import ScaledModel
from torchrl_pc.validation import ValidationError

__all__ = [
    "LinearDynamics",
    "FamilyDynamics",
    "NonlinearDynamics",
    "NonlinearFamilyDynamics",
    "make_dynamics",
]

_F64 = torch.float64


def make_dynamics(plant, *, n: int, device, family: PlantFamily | None = None, members=None):
    """The dynamics of ``n`` copies of ``plant`` (or of members of ``family``: drawn, or the
    ``members`` given) on ``device``."""
    if isinstance(plant, NonlinearPlant):
        if family is not None:
            return NonlinearFamilyDynamics(family, n, device, fixed=members)
        return NonlinearDynamics(plant, device)
    if family is not None:
        return FamilyDynamics(family, n, device, fixed=members)
    return LinearDynamics(plant, device)


class LinearDynamics:
    """Every copy the same LTI plant; the rest point of ``y = e_i`` precomputed (row ``i``
    of ``y_to_x`` / ``y_to_u``), so a reset is two matrix products."""

    def __init__(self, plant: LTIPlant, device="cpu"):
        self.n_x = plant.n_x
        self.A_T = plant.A.T.contiguous().to(device)
        self.B_T = plant.B.T.contiguous().to(device)
        self.C_T = plant.C.T.contiguous().to(device)
        self.D_T = plant.D.T.contiguous().to(device)
        self.has_d = bool((plant.D != 0).any())
        y_to_x, y_to_u = plant.rest(torch.eye(plant.n_y, dtype=_F64))  # LTIPlant.rest: linear
        self.y_to_x, self.y_to_u = y_to_x.to(device), y_to_u.to(device)

    def at_rest(self, y0: torch.Tensor, idx: torch.Tensor, generator: torch.Generator):
        u0, x0 = y0 @ self.y_to_u, y0 @ self.y_to_x
        return x0, u0, x0 @ self.C_T + u0 @ self.D_T

    def step(self, x: torch.Tensor, u: torch.Tensor, tripped=None):
        x = torch.addmm(u @ self.B_T, x, self.A_T)
        y = x @ self.C_T
        if self.has_d:
            y = y + u @ self.D_T
        return x, y, None

    def params(self) -> dict:
        """Entries the env reports beside the state (none: the nominal plant)."""
        return {}

    def state_tensors(self) -> dict:
        return {}

    def load_state_tensors(self, state: dict) -> None: ...


class NonlinearDynamics:
    """A :class:`NonlinearPlant`'s copies: ``plant.step`` (fixed-step integration) and
    ``plant.rest`` (Newton). A copy whose integration turns non-finite (a runaway faster
    than the fixed step follows) is held at its last state and reported ``diverged``;
    with ``tripped`` None (no interlock) that is an error naming the plant.

    With dead time (``plant.input_delay``, or a family's) the state is the balances'
    states, then per input a register of the ``max_delay[j]`` inputs given before (newest
    first); the input entering the balances is read where the copy's own delay ends."""

    def __init__(self, plant: NonlinearPlant, device="cpu", max_delay=None):
        if str(device) != "cpu":
            raise ValidationError(
                f"device={device}: a nonlinear plant's env runs on the CPU (its model and "
                "rest-point solver are plain torch functions on CPU tensors)"
            )
        self.plant, self.c, self.substeps = plant, plant.n_x, plant.substeps
        self.max_delay = list(plant.input_delay if max_delay is None else max_delay)
        self.n_x = self.c + sum(self.max_delay)

    def _with_registers(self, x0: torch.Tensor, u0: torch.Tensor) -> torch.Tensor:
        """The balances' states ``x0`` with every register holding ``u0`` (at rest)."""
        regs = [u0[:, j : j + 1].expand(-1, d) for j, d in enumerate(self.max_delay) if d]
        return torch.cat([x0, *regs], 1) if regs else x0

    def at_rest(self, y0: torch.Tensor, idx: torch.Tensor, generator: torch.Generator):
        x0, u0 = self.plant.rest(y0)
        return self._with_registers(x0, u0), u0, self.plant.output(x0)

    def off_rest(self, x0: torch.Tensor, u0: torch.Tensor | None):
        """A start off rest in the state ``x0`` (the balances') with the input ``u0`` held
        before it (default the operating point's): ``(x0, u0, y)``."""
        if u0 is None:
            u0 = self.plant.operating_point.u.expand(x0.shape[0], self.plant.n_u)
        return self._with_registers(x0, u0), u0, self.plant.output(x0)

    def _entering(self, past: torch.Tensor, j: int) -> torch.Tensor:
        """Of input ``j``'s ``past [N, 1 + max_delay[j]]`` (now first), what enters now."""
        d = self.plant.input_delay[j]
        return past[:, d : d + 1]

    def _split(self, x: torch.Tensor, u: torch.Tensor):
        """``(the balances' states, the inputs entering them, the registers after the step)``."""
        if not any(self.max_delay):
            return x, u, []
        now, regs, base = [], [], self.c
        for j, dmax in enumerate(self.max_delay):
            past = torch.cat([u[:, j : j + 1], x[:, base : base + dmax]], 1)
            now.append(self._entering(past, j))
            regs.append(past[:, :dmax])
            base += dmax
        return x[:, : self.c], torch.cat(now, 1), regs

    def _advance(self, x: torch.Tensor, u: torch.Tensor) -> torch.Tensor:
        return self.plant.step(x, u)[0]

    def step(self, x: torch.Tensor, u: torch.Tensor, tripped=None):
        xc, u_in, regs = self._split(x, u)
        x_new = self._advance(xc, u_in)
        y = self.plant.output(x_new)
        x_new = torch.cat([x_new, *regs], 1) if regs else x_new
        diverged = None
        if not bool(torch.isfinite(x_new).all()):
            bad = ~torch.isfinite(x_new).all(-1, keepdim=True)
            if tripped is None:
                rows = bad.squeeze(-1)
                raise ValidationError(
                    f"plant {self.plant.name!r}: the integrator diverged (non-finite states) "
                    f"from {x[rows][:2].tolist()} under the inputs {u[rows][:2].tolist()}: the "
                    f"plant ran away faster than plant.substeps={self.substeps} can "
                    "follow; keep env.trip on (the interlock stops such a copy) or raise "
                    "plant.substeps"
                )
            diverged = bad & ~tripped
            x_new = torch.where(diverged | tripped, x, x_new)
            y = self.plant.output(x_new[:, : self.c])
        return x_new, y, diverged

    def params(self) -> dict:
        return {}

    def state_tensors(self) -> dict:
        return {}

    def load_state_tensors(self, state: dict) -> None: ...


class _DrawnMembers:
    """What both family dynamics keep of their rows' members: each row's drawn (or fixed)
    parameters, given to the env as tensordict entries, and the tensors ``KEYS`` a
    checkpoint holds. Needs ``family``, ``fixed``, ``device`` and ``KEYS``."""

    def _drawn(self, idx: torch.Tensor, generator: torch.Generator) -> dict:
        """The parameters of rows ``idx``'s new members: the fixed ones, or drawn."""
        if self.fixed is not None:
            return {k: v[idx.cpu()] for k, v in self.fixed.items()}
        return self.family.sample(idx.numel(), generator)

    def params(self) -> dict:
        """The drawn parameters, entries of the env's tensordict (never observed)."""
        return {"plant_gain": self.gain, "plant_time": self.time, "plant_delay": self.delay}

    def state_tensors(self) -> dict:
        return {f"member_{k}": getattr(self, k).clone() for k in self.KEYS}

    def load_state_tensors(self, state: dict) -> None:
        for k in self.KEYS:
            setattr(self, k, state[f"member_{k}"].clone().to(self.device))


class NonlinearFamilyDynamics(_DrawnMembers, NonlinearDynamics):
    """The N copies' own members of a nonlinear plant's family, one row each (drawn again
    at each reset of a row): one batched RK4 step of the balances with each row's input
    gain ``gain [N, n_u]`` and time scale ``time [N, 1]``
    (:class:`~torchrl_pc.plants.nonlinear_family.ScaledModel`), at the family's
    ``substeps`` (its fastest member's), and each its own dead time ``delay [N, n_u]`` read
    from registers as long as the family's longest. A member's rest point at ``y`` is the
    model's state there, under the input that acts as the model's rest input through its
    gain."""

    #: The tensors a checkpoint keeps, all of them the env's outputs (replaced, never
    #: written in place).
    KEYS = ("gain", "time", "delay")

    def __init__(self, family: PlantFamily, n: int, device="cpu", fixed=None):
        super().__init__(family.nominal, device, max_delay=family.max_delay)
        self.family, self.fixed, self.device = family, fixed, device
        self.substeps = family.substeps
        self.u_op = family.nominal.operating_point.u
        for k, v in (family.nominal_params(n) if fixed is None else fixed).items():
            setattr(self, k, v.clone())

    def at_rest(self, y0: torch.Tensor, idx: torch.Tensor, generator: torch.Generator):
        """New members for rows ``idx``, each at rest at its own ``y0``."""
        self.redraw(idx, generator)
        x0, u_model = self.plant.rest(y0)
        u0 = self.u_op + (u_model - self.u_op) / self.gain[idx]
        return self._with_registers(x0, u0), u0, self.plant.output(x0)

    def _entering(self, past: torch.Tensor, j: int) -> torch.Tensor:
        return past.gather(1, self.delay[:, j : j + 1])

    def redraw(self, idx: torch.Tensor, generator: torch.Generator) -> None:
        """New members for rows ``idx``."""
        params = self._drawn(idx, generator)
        for k in self.KEYS:
            t = getattr(self, k).clone()
            t[idx] = params[k]
            setattr(self, k, t)

    def _advance(self, x: torch.Tensor, u: torch.Tensor) -> torch.Tensor:
        f = ScaledModel(self.plant.f, self.u_op, self.gain, self.time)
        return rk4(f, x, u, self.plant.dt, self.substeps)


def _rowmul(v: torch.Tensor, m: torch.Tensor) -> torch.Tensor:
    """Row ``i`` of ``v [N, a]`` times its own matrix ``m[i] [a, b]``: ``[N, b]``."""
    return torch.bmm(v.unsqueeze(1), m).squeeze(1)


class FamilyDynamics(_DrawnMembers):
    """The N copies' own plants of a family env, one row each (``PlantFamily`` members,
    drawn again at each reset of a row).

    The state is the family's padded one: the plant's own states, then per input a
    dead-time register as long as the family's largest delay. A step moves the
    registers and reads each copy's input where its own delay ends (a gather), and
    only the plant's own dynamics are per-copy matrices: ``Ac_T [N, c, c]``, ``Bc_T
    [N, n_u, c]``, ``Cc_T [N, c, n_y]``, ``Dc_T [N, n_u, n_y]`` (transposed). The same
    step as :meth:`~torchrl_pc.plants.family.PlantFamily.matrices` gives, in far fewer
    operations. ``y_to_u [N, n_y, n_u]`` / ``y_to_x [N, n_y, n_x]`` are the rest maps
    (row ``i``: the input and state holding the copy at ``y = e_i``).
    """

    #: The tensors a checkpoint keeps (:meth:`state_tensors`).
    KEYS = ("gain", "time", "delay", "Ac_T", "Bc_T", "Cc_T", "Dc_T", "y_to_u", "y_to_x")
    #: The ones the env's outputs alias (replaced, never written in place).
    PARAMS = ("gain", "time", "delay")

    def __init__(self, family: PlantFamily, n: int, device="cpu", fixed=None):
        self.family, self.device, self.fixed = family, device, fixed
        for k, v in self._build(family.nominal_params(n) if fixed is None else fixed).items():
            setattr(self, k, v.contiguous())
        self.has_d = family.has_feedthrough
        self.c, self.n_x = family.n_core, family.n_x
        self.blocks, base = [], self.c
        for dmax in family.max_delay:
            self.blocks.append((base, dmax))
            base += dmax

    def _build(self, params) -> dict[str, torch.Tensor]:
        fam, dev = self.family, self.device
        Ac, Bc, Cc, Dc = (t.to(dev) for t in fam.core_matrices(params["gain"], params["time"]))
        eye = torch.eye(Ac.shape[-1], dtype=_F64, device=dev)
        if fam.nominal.integrating:  # each member's target equations (LTIPlant.rest)
            c = Ac.shape[-1]
            target = torch.cat([torch.cat([eye - Ac, -Bc], 2), torch.cat([Cc, Dc], 2)], 1)
            xu = torch.linalg.pinv(target)[:, :, c:]  # [m, c + n_u, n_y]: rest per unit y
            xc_per_y, u_per_y = xu[:, :c], xu[:, c:]
        else:
            xc_per_u = torch.linalg.solve(eye - Ac, Bc)  # [m, c, n_u]
            u_per_y = torch.linalg.pinv(Cc @ xc_per_u + Dc)  # [m, n_u, n_y]: each G(1)^+
            xc_per_y = xc_per_u @ u_per_y
        # At rest every dead-time register holds the rest input.
        regs = [u_per_y[:, j : j + 1].expand(-1, dmax, -1) for j, dmax in enumerate(fam.max_delay)]
        x_per_y = torch.cat([xc_per_y, *regs], 1)  # [m, n_x, n_y]
        return {
            "gain": params["gain"].to(dev),
            "time": params["time"].to(dev),
            "delay": params["delay"].to(dev),
            "Ac_T": Ac.transpose(1, 2),
            "Bc_T": Bc.transpose(1, 2),
            "Cc_T": Cc.transpose(1, 2),
            "Dc_T": Dc.transpose(1, 2),
            "y_to_u": u_per_y.transpose(1, 2),
            "y_to_x": x_per_y.transpose(1, 2),
        }

    def at_rest(self, y0: torch.Tensor, idx: torch.Tensor, generator: torch.Generator):
        """New members for rows ``idx``, each at rest at its own ``y0``."""
        self.redraw(idx, generator)
        u0 = _rowmul(y0, self.y_to_u[idx])
        x0 = _rowmul(y0, self.y_to_x[idx])
        y = _rowmul(x0[:, : self.c], self.Cc_T[idx])
        if self.has_d:  # at rest every register holds u0
            y = y + _rowmul(u0, self.Dc_T[idx])
        return x0, u0, y

    def redraw(self, idx: torch.Tensor, generator: torch.Generator) -> None:
        """New members for rows ``idx`` (the parameters replaced, the matrices written)."""
        new = self._build(self._drawn(idx, generator))
        for k in self.KEYS:
            t = getattr(self, k)
            if k in self.PARAMS:
                t = t.clone()
                setattr(self, k, t)
            t[idx] = new[k]

    def step(self, x: torch.Tensor, u: torch.Tensor, tripped=None):
        """``(x[t+1], y[t+1], None)`` of every copy under the input ``u [N, n_u]`` it
        receives."""
        c, d = self.c, self.delay
        xc, regs, now, nxt = x[:, :c], [], [], []
        for j, (base, dmax) in enumerate(self.blocks):
            full = torch.cat([u[:, j : j + 1], x[:, base : base + dmax]], 1)  # u(t), u(t-1)..
            now.append(full.gather(1, d[:, j : j + 1]))  # u_j(t - d_j): enters the dynamics
            regs.append(full[:, :dmax])
        u_in = torch.cat(now, 1)
        xc = _rowmul(xc, self.Ac_T) + _rowmul(u_in, self.Bc_T)
        y = _rowmul(xc, self.Cc_T)
        if self.has_d:  # the output's own feedthrough of u_j(t + 1 - d_j)
            for j in range(len(self.blocks)):
                full = torch.cat([u[:, j : j + 1], regs[j]], 1)
                nxt.append(full.gather(1, d[:, j : j + 1]))
            y = y + _rowmul(torch.cat(nxt, 1), self.Dc_T)
        return torch.cat([xc, *regs], 1), y, None
