"""A plant family: the nominal model and the plants it may really be, stepped in batch.

A controller meets the plant as it is, not as it was modelled. :class:`PlantFamily`
holds a nominal :class:`~torchrl_pc.plants.LTIPlant` and the ranges its real members
span, each drawn per input (gain, dead time) or per plant (time scale):

================  =====================================================================
``gain``          scale of input ``j``'s steady-state gain: column ``j`` of ``B`` and
                  ``D`` times ``g_j``, drawn log-uniform in ``[lo, hi]`` (input-gain
                  uncertainty, the robust-control model of an actuator or valve)
``time``          every time constant times ``k``: the rational part ``R(s) -> R(k s)``
                  before the zero-order hold, the dead time unchanged; one ``k`` per
                  plant, log-uniform in ``[lo, hi]``
``delay``         integer offset of input ``j``'s dead time in samples, uniform in
                  ``[lo, hi]``, the dead time never below 0
================  =====================================================================

The time scale needs the plant's continuous dynamics. They are recovered from the
sampled ones exactly: the zero-order hold maps ``(A_c, B_c)`` to ``expm([[A_c, B_c],
[0, 0]] dt)``, so ``L = logm([[A, B], [0, I]])`` is ``[[A_c, B_c], [0, 0]] dt`` and the
member of scale ``k`` is ``expm(L / k)``. A plant whose sampled dynamics have a pole on
the negative real axis has no such equivalent; its family refuses ``time``.

The nominal may also be a :class:`~torchrl_pc.plants.NonlinearPlant`: its members scale
the actuator's gain around the operating point and the time constants of the balances
and delay the inputs (:mod:`~torchrl_pc.plants.nonlinear_family`), each a nonlinear
plant of its own.

:meth:`PlantFamily.matrices` builds the members' ``A, B, C, D`` as ``[N, n_x, n_x]``
(and so on) tensors for one batched step; every member has the same padded state:
the nominal plant's own states, then per input a dead-time register as long as the
largest delay the family draws, read where the member's own delay ends.

Examples
--------
>>> import torch
>>> from torchrl_pc.plants import fopdt
>>> fam = PlantFamily(fopdt(), gain=(0.7, 1.4), delay=(-1, 2))
>>> fam.n_x, fam.max_delay  # one lag state, a register of 3 + 2 samples
(6, [5])
>>> p = fam.member(gain=[0.7], time=1.0, delay=[5])  # its own dead time: 5 samples
>>> round(float(p.dc_gain[0, 0]), 6), p.input_delay
(1.4, [5])
>>> params = fam.sample(1000, torch.Generator().manual_seed(0))
>>> sorted(params), params["delay"].unique().tolist()
(['delay', 'gain', 'time'], [2, 3, 4, 5])
"""

from __future__ import annotations

import math
from collections.abc import Sequence

import numpy as np
import scipy.linalg
import torch

from torchrl_pc.plants.lti import LTIPlant
from torchrl_pc.plants.nonlinear import NonlinearPlant
from torchrl_pc.plants.nonlinear_family import member_plant
from torchrl_pc.validation import ValidationError

__all__ = ["PlantFamily", "FAMILY_KEYS"]

#: The ranges a family may set, in the order they are drawn.
FAMILY_KEYS = ("gain", "time", "delay")

_F64 = torch.float64


def _ranges(key: str, value, n: int, *, integer: bool, where: str) -> list[tuple] | None:
    """``value`` as ``n`` ``(lo, hi)`` pairs: one pair for every input, or one per input."""
    if value is None:
        return None
    name = f"{where}.{key}"
    pairs = value
    if (
        isinstance(value, Sequence)
        and len(value) == 2
        and not any(isinstance(v, Sequence) for v in value)
    ):
        pairs = [value] * n
    if not isinstance(pairs, Sequence) or isinstance(pairs, str) or len(pairs) != n:
        allowed = "[lo, hi]" if n == 1 else f"[lo, hi] or {n} such pairs (one per input)"
        raise ValidationError(f"{name}={value!r}: give {allowed}")
    out = []
    for pair in pairs:
        if not isinstance(pair, Sequence) or isinstance(pair, str) or len(pair) != 2:
            raise ValidationError(f"{name}={value!r}: each range is [lo, hi], got {pair!r}")
        lo, hi = pair
        for v in (lo, hi):
            if isinstance(v, bool) or not isinstance(v, (int, float)) or not math.isfinite(v):
                raise ValidationError(f"{name}={value!r}: bounds must be finite numbers, got {v!r}")
            if integer and int(v) != v:
                raise ValidationError(
                    f"{name}={value!r}: delay offsets are whole samples, got {v!r}"
                )
            if not integer and v <= 0:
                raise ValidationError(f"{name}={value!r}: a scale must be > 0, got {v!r}")
        if lo > hi:
            raise ValidationError(f"{name}={value!r}: needs lo <= hi, got lo={lo} > hi={hi}")
        out.append((int(lo), int(hi)) if integer else (float(lo), float(hi)))
    return out


class PlantFamily:
    """The nominal plant and the ranges of its real members (see the module docstring).

    Parameters
    ----------
    nominal : LTIPlant or NonlinearPlant
        The model; its dead time (:meth:`~torchrl_pc.plants.LTIPlant.with_input_delay`)
        is the nominal delay the ``delay`` offsets move.

    Keyword Arguments
    -----------------
    gain : [lo, hi] or one pair per input, optional
        Gain scales (> 0), log-uniform.
    time : [lo, hi], optional
        Time-constant scale (> 0), log-uniform, one per plant.
    delay : [lo, hi] or one pair per input, optional
        Integer dead-time offsets in samples, uniform; a member's delay is
        ``max(0, nominal + offset)``.
    where : str
        The config key the ranges came from, for error messages (``plant.family``).

    Raises
    ------
    ValueError
        For a range with ``lo > hi``, a scale ``<= 0``, a non-integer delay offset, a
        list of ranges of the wrong length, or ``time`` on a plant without a
        continuous-time equivalent; each names the key.
    """

    def __init__(self, nominal: LTIPlant, *, gain=None, time=None, delay=None, where="family"):
        if not isinstance(nominal, (LTIPlant, NonlinearPlant)):
            raise TypeError(
                f"nominal must be an LTIPlant or a NonlinearPlant, got {type(nominal).__name__}"
            )
        n_u = nominal.n_u
        self.nominal, self.where = nominal, where
        self.nonlinear = isinstance(nominal, NonlinearPlant)
        self.gain = _ranges("gain", gain, n_u, integer=False, where=where)
        self.delay = _ranges("delay", delay, n_u, integer=True, where=where)
        t = _ranges("time", time, 1, integer=False, where=where)
        self.time = None if t is None else t[0]
        d0 = list(nominal.input_delay)
        self.nominal_delay = d0
        hi = [0] * n_u if self.delay is None else [h for _, h in self.delay]
        self.max_delay = [max(0, a + b) for a, b in zip(d0, hi, strict=True)]
        self.n_core = nominal.n_x - sum(d0)
        self.n_x = self.n_core + sum(self.max_delay)
        self._core, self._log, self._substeps = None, None, None
        if not self.nonlinear:  # a nonlinear member is its own NonlinearPlant (member_plant)
            self._core = _core_matrices(nominal)
            if self.time is not None:
                self._log = _zoh_log(*self._core[:2], nominal.dt, where=f"{where}.time")

    @property
    def is_nominal(self) -> bool:
        """No range set: every member is the nominal plant."""
        return self.gain is None and self.time is None and self.delay is None

    @property
    def n_u(self) -> int:
        return self.nominal.n_u

    @property
    def n_y(self) -> int:
        return self.nominal.n_y

    def describe(self) -> dict:
        """The ranges as plain lists (``summary.json``), ``None`` where unset."""
        return {
            "gain": None if self.gain is None else [list(p) for p in self.gain],
            "time": None if self.time is None else list(self.time),
            "delay": None if self.delay is None else [list(p) for p in self.delay],
        }

    # ------------------------------------------------------------------ members
    def nominal_params(self, n: int = 1) -> dict[str, torch.Tensor]:
        """The nominal member's parameters, ``n`` rows."""
        return {
            "gain": torch.ones(n, self.n_u, dtype=_F64),
            "time": torch.ones(n, 1, dtype=_F64),
            "delay": torch.tensor(self.nominal_delay, dtype=torch.int64).expand(n, -1).clone(),
        }

    def sample(self, n: int, generator: torch.Generator) -> dict[str, torch.Tensor]:
        """``n`` members' parameters: ``gain [n, n_u]``, ``time [n, 1]`` (float64) and
        ``delay [n, n_u]`` (int64, the member's dead time in samples), drawn from
        ``generator`` in the order gain, time, delay (unset ranges draw nothing)."""
        out = self.nominal_params(n)
        dev = generator.device
        if self.gain is not None:
            lo = torch.tensor([math.log(a) for a, _ in self.gain], dtype=_F64)
            hi = torch.tensor([math.log(b) for _, b in self.gain], dtype=_F64)
            r = torch.rand(n, self.n_u, generator=generator, dtype=_F64, device=dev).cpu()
            out["gain"] = torch.exp(lo + (hi - lo) * r)
        if self.time is not None:
            lo, hi = math.log(self.time[0]), math.log(self.time[1])
            r = torch.rand(n, 1, generator=generator, dtype=_F64, device=dev).cpu()
            out["time"] = torch.exp(lo + (hi - lo) * r)
        if self.delay is not None:
            cols = []
            for j, (lo, hi) in enumerate(self.delay):
                off = torch.randint(lo, hi + 1, (n,), generator=generator, device=dev).cpu()
                cols.append((self.nominal_delay[j] + off).clamp(min=0))
            out["delay"] = torch.stack(cols, -1).to(torch.int64)
        return out

    def check_params(self, gain, time, delay, *, padded: bool = True) -> dict[str, torch.Tensor]:
        """Parameters of given members as ``[n, ...]`` tensors; with ``padded`` checked
        against the padded state (a delay beyond the family's register cannot be stepped
        by :meth:`matrices`)."""
        g = torch.as_tensor(gain, dtype=_F64).reshape(-1, self.n_u)
        k = torch.as_tensor(time, dtype=_F64).reshape(-1, 1)
        d = torch.as_tensor(delay, dtype=torch.int64).reshape(-1, self.n_u)
        n = max(g.shape[0], k.shape[0], d.shape[0])
        g, k, d = g.expand(n, -1), k.expand(n, -1), d.expand(n, -1)
        if not (torch.isfinite(g).all() and (g > 0).all()):
            raise ValidationError(f"gain scales must be finite and > 0, got {g.tolist()}")
        if not (torch.isfinite(k).all() and (k > 0).all()):
            raise ValidationError(f"time scales must be finite and > 0, got {k.tolist()}")
        cap = torch.tensor(self.max_delay)
        if (d < 0).any() or (padded and (d > cap).any()):
            raise ValidationError(
                f"delays {d.tolist()} samples: must be >= 0, and this family steps 0 to "
                f"{self.max_delay} (its nominal dead time plus the delay range's upper end)"
            )
        return {"gain": g.clone(), "time": k.clone(), "delay": d.clone()}

    def member(self, *, gain=None, time=1.0, delay=None) -> LTIPlant:
        """One member as a plant of its own, e.g. the true plant of a model-error study: an
        :class:`LTIPlant` (minimal: its own dead time, no padding), or on a nonlinear
        nominal a :class:`~torchrl_pc.plants.NonlinearPlant`
        (:func:`~torchrl_pc.plants.nonlinear_family.member_plant`).

        ``gain`` per input (default 1), ``time`` the time scale, ``delay`` the member's
        dead time in samples per input (default the nominal's).
        """
        g = [1.0] * self.n_u if gain is None else gain
        d = self.nominal_delay if delay is None else delay
        p = self.check_params(g, time, d, padded=False)
        if self.nonlinear:
            return member_plant(self.nominal, gain=p["gain"][0], time=float(p["time"][0]),
                                delay=p["delay"][0].tolist())  # fmt: skip
        A, B, C, D = (m[0].numpy() for m in self.core_matrices(p["gain"], p["time"]))
        base = self.nominal
        box = lambda b: None if b is None else (b.low.tolist(), b.high.tolist())  # noqa: E731
        plant = LTIPlant(
            A,
            B,
            C,
            D,
            dt=base.dt,
            u_bounds=box(base.u_bounds),
            y_bounds=box(base.y_bounds),
            name=base.name,
            time_unit=base.time_unit,
        )
        delays = [int(v) for v in p["delay"][0]]
        return plant.with_input_delay(delays) if any(delays) else plant

    @property
    def substeps(self) -> int:
        """A nonlinear family's RK4 substeps per sample, one count for every member of a
        batched env: those of the member with the highest gains and the shortest time
        constants (the fastest, widest-ranging one), at least the nominal's."""
        if self._substeps is None:
            try:
                fastest = self.member(
                    gain=[1.0] * self.n_u if self.gain is None else [hi for _, hi in self.gain],
                    time=1.0 if self.time is None else self.time[0],
                )
            except ValidationError as err:
                raise ValidationError(
                    f"{self.where}={self.describe()}: {err}; narrow {self.where}.gain or "
                    f"{self.where}.time to members the fixed-step integrator follows"
                ) from err
            self._substeps = max(int(self.nominal.substeps), int(fastest.substeps))
        return self._substeps

    @property
    def has_feedthrough(self) -> bool:
        """Whether the plant's own dynamics pass the input straight to the output (``D``)."""
        return self._core is not None and bool((self._core[3] != 0).any())

    def core_matrices(self, gain: torch.Tensor, time: torch.Tensor):
        """The members' own dynamics (no dead time): ``A [n, c, c]``, ``B [n, c, n_u]``,
        ``C [n, n_y, c]``, ``D [n, n_y, n_u]``, for gain scales ``[n, n_u]`` and time
        scales ``[n, 1]``."""
        if self._core is None:
            raise ValidationError(
                f"the family of the nonlinear plant {self.nominal.name!r} has no matrices: "
                "its members are nonlinear plants (member())"
            )
        A, B, C, D = self._core
        n, c = gain.shape[0], self.n_core
        if (time != 1).any():
            if self._log is None:  # a member off the time range (member(), true_plant)
                self._log = _zoh_log(A, B, self.nominal.dt, where=f"{self.where}.time")
            m = torch.linalg.matrix_exp(self._log.unsqueeze(0) / time.reshape(n, 1, 1))
            A_n, B_n = m[:, :c, :c], m[:, :c, c:]
        else:
            A_n, B_n = A.expand(n, c, c), B.expand(n, c, self.n_u)
        g = gain.reshape(n, 1, self.n_u)
        return A_n.clone(), B_n * g, C.expand(n, -1, -1).clone(), D.unsqueeze(0) * g

    def matrices(self, params: dict[str, torch.Tensor]):
        """``A [n, n_x, n_x]``, ``B [n, n_x, n_u]``, ``C [n, n_y, n_x]``, ``D [n, n_y, n_u]``
        of members ``params`` (from :meth:`sample`), on the family's padded state."""
        gain, time, delay = params["gain"], params["time"], params["delay"]
        n, c, n_u, n_y, n_x = gain.shape[0], self.n_core, self.n_u, self.n_y, self.n_x
        Ac, Bc, Cc, Dc = self.core_matrices(gain, time)
        A = torch.zeros(n, n_x, n_x, dtype=_F64)
        B = torch.zeros(n, n_x, n_u, dtype=_F64)
        C = torch.zeros(n, n_y, n_x, dtype=_F64)
        D = torch.zeros(n, n_y, n_u, dtype=_F64)
        A[:, :c, :c], C[:, :, :c] = Ac, Cc
        rows = torch.arange(n)
        base = c
        for j, dmax in enumerate(self.max_delay):
            if dmax:  # register base .. base+dmax-1 holds u_j(t-1) .. u_j(t-dmax)
                B[:, base, j] = 1.0
                for s in range(dmax - 1):
                    A[:, base + s + 1, base + s] = 1.0
            dj = delay[:, j]
            late = dj > 0
            r, col = rows[late], base + dj[late] - 1
            A[r, :c, col] = Bc[r, :, j]
            C[r, :, col] = Dc[r, :, j]
            r = rows[~late]
            B[r, :c, j] = Bc[r, :, j]
            D[r, :, j] = Dc[r, :, j]
            base += dmax
        return A, B, C, D

    def __repr__(self) -> str:
        return f"PlantFamily({self.nominal.name!r}, {self.describe()})"


def _core_matrices(plant: LTIPlant):
    """The plant's own dynamics without its dead-time register: ``A, B, C, D`` with the
    inputs entering where the register of :meth:`LTIPlant.with_input_delay` hands them on."""
    d0 = plant.input_delay
    c = plant.n_x - sum(d0)
    A, B, C, D = plant.A, plant.B, plant.C, plant.D
    Bc, Dc = B[:c].clone(), D.clone()
    i = c
    for j, dj in enumerate(d0):
        if dj:
            last = i + dj - 1
            Bc[:, j], Dc[:, j] = A[:c, last], C[:, last]
            i += dj
    return A[:c, :c].clone(), Bc, C[:, :c].clone(), Dc


def _zoh_log(A: torch.Tensor, B: torch.Tensor, dt: float, *, where: str) -> torch.Tensor:
    """``logm([[A, B], [0, I]])``: the zero-order hold's continuous generator times dt."""
    c, n_u = B.shape
    m = np.eye(c + n_u)
    m[:c, :c], m[:c, c:] = A.numpy(), B.numpy()
    eig = np.linalg.eigvals(A.numpy()) if c else np.zeros(0)
    if np.any((np.abs(eig.imag) < 1e-12) & (eig.real <= 0)):
        raise ValidationError(
            f"{where}: scaling time constants needs the plant's continuous-time dynamics, and "
            f"its sampled poles {np.round(eig, 6).tolist()} include one on the negative real "
            "axis (or at 0), which no continuous system sampled by zero-order hold has; "
            "leave the time range unset for this plant"
        )
    log = scipy.linalg.logm(m)
    if np.abs(np.imag(log)).max() > 1e-9 or np.abs(log[c:]).max() > 1e-8:
        raise ValidationError(
            f"{where}: the plant's sampled dynamics have no real continuous-time equivalent "
            "under zero-order hold; leave the time range unset for this plant"
        )
    return torch.as_tensor(np.real(log), dtype=_F64)
