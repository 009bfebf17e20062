"""What a finished run's directory records, read and written in one place.

A training run (:func:`torchrl_pc.training.train`) or a re-learning
(:func:`torchrl_pc.training.relearn.relearn`) ends by writing, into its run directory:

- ``summary.json`` (:data:`SUMMARY_FILE`): the outcome (``solved``, frames, updates, wall
  time, stop reason, the kept policy's metrics) and what a reader needs to run the
  controller again: the plant's matrices and bounds (``plant``), the observation layout
  (``observation_layout``), the observation and reward options (``eval_env``), the trim
  (``trim``), the family and the criterion's name; a re-learning names the run whose
  policy it deploys (``policy.from``) instead of a plant;
- ``policy.pt2`` and ``policy.onnx`` (:data:`POLICY_FILE`, :data:`ONNX_FILE`): the kept
  actor, through ``torch.export`` and ONNX (a recurrent actor's with its state as a second
  input and output);
- ``controller.onnx`` (:data:`CONTROLLER_FILE`): the deployed controller, trim included,
  for :class:`torchrl_pc.deploy.Controller`.

:func:`write_summary` writes ``summary.json`` (atomically); :class:`RunRecord` reads a
finished run with the checks every reader needs (a missing directory, a file, a run not
finished, no policy: a ``ValueError`` naming the key), and rebuilds the plant, the layout
and the policy from it. Evaluation, sweeps, re-learning and deployment read runs through
it; this module imports nothing above the plants.
"""

from __future__ import annotations

import json
from dataclasses import dataclass
from pathlib import Path

import numpy as np
import torch

from torchrl_pc.atomic import atomic_write_text
from torchrl_pc.plants.lti import LTIPlant
from torchrl_pc.plants.nonlinear import NonlinearPlant
from torchrl_pc.plants.registry import build_plant
from torchrl_pc.validation import ValidationError

__all__ = [
    "RunRecord",
    "write_summary",
    "load_policy",
    "OnnxPolicy",
    "StatefulPolicy",
    "plant_from_summary",
    "plant_record",
    "layout_from_summary",
    "SUMMARY_FILE",
    "POLICY_FILE",
    "ONNX_FILE",
    "CONTROLLER_FILE",
]

#: The run's outcome and what rebuilds its controller ...
SUMMARY_FILE = "summary.json"
#: ... the exported program a run directory holds ...
POLICY_FILE = "policy.pt2"
#: ... and the same policy in ONNX ...
ONNX_FILE = "policy.onnx"
#: ... and the deployed controller, its state in and out.
CONTROLLER_FILE = "controller.onnx"


def write_summary(run_dir: str | Path, summary: dict) -> Path:
    """Write ``summary`` as the run directory's ``summary.json`` (tensors as lists),
    through a temporary file and a rename: a reader sees the old record or the new."""
    path = Path(run_dir) / SUMMARY_FILE
    atomic_write_text(path, json.dumps(summary, indent=2, default=_json))
    return path


def _json(o):
    if isinstance(o, torch.Tensor):
        return o.tolist()
    raise TypeError(f"not JSON serialisable: {type(o).__name__}")


@dataclass(frozen=True)
class RunRecord:
    """A finished run's directory and its ``summary.json``.

    Examples
    --------
    >>> rec = RunRecord.read("runs/fopdt")  # doctest: +SKIP
    >>> rec.plant.name, rec.trim, rec.summary["solved"]  # doctest: +SKIP
    ('fopdt', {'gain': 0.1, 'window': 0.1, 'hold': 60}, True)
    >>> u = rec.policy()(obs)  # doctest: +SKIP
    """

    path: Path
    """The run directory."""
    summary: dict
    """``summary.json`` as written by :func:`write_summary`."""

    @classmethod
    def read(cls, run_dir: str | Path, *, key: str = "run_dir") -> RunRecord:
        """The record of the finished run in ``run_dir``, or a ``ValueError`` naming
        ``key`` and what the path is instead (missing, a file, a run not finished, no
        policy)."""
        p = Path(run_dir)
        what = f"give the directory of a training run (it holds {SUMMARY_FILE} and {POLICY_FILE})"
        if not p.exists():
            raise ValidationError(f"{key}={p}: no such directory; {what}")
        if not p.is_dir():
            raise ValidationError(f"{key}={p}: is a file, not a run directory; {what}")
        try:
            summary = json.loads((p / SUMMARY_FILE).read_text())
        except FileNotFoundError:
            raise ValidationError(
                f"{key}={p}: has no {SUMMARY_FILE}, so no finished run (a run writes it when "
                f"it stops; resume a killed one with resume={p}); {what}"
            ) from None
        except ValueError as err:
            raise ValidationError(f"{key}={p}: {SUMMARY_FILE} cannot be read ({err})") from None
        if not (p / POLICY_FILE).is_file():
            raise ValidationError(f"{key}={p}: has no {POLICY_FILE}; {what}")
        return cls(p, summary)

    def policy_run(self, *, key: str = "run_dir") -> RunRecord:
        """The record of the run whose actor and plant this one deploys: itself, or for a
        model-based re-learning (no ``plant``, ``policy.from``) its last model run."""
        source = (self.summary.get("policy") or {}).get("from")
        if "plant" in self.summary or not source:
            return self
        return RunRecord.read(source, key=f"{key} (its policy's run)").policy_run(key=key)

    @property
    def plant(self) -> LTIPlant | NonlinearPlant:
        """The run's plant, from what the record holds (:func:`plant_from_summary`)."""
        if "plant" not in self.summary:
            raise ValidationError(
                f"run {self.path}: its {SUMMARY_FILE} records no plant (a re-learning: "
                "read its policy_run())"
            )
        return plant_from_summary(self.summary)

    @property
    def layout(self) -> dict[str, slice]:
        """The observation layout (block name -> slice)."""
        return layout_from_summary(self.summary)

    @property
    def trim(self) -> dict | None:
        """The trim the run was judged inside (``{"gain", "window", "hold"}``), or None."""
        return self.summary.get("trim")

    @property
    def eval_env(self) -> dict:
        """The observation and reward options the run's policy was evaluated with."""
        return dict(self.summary.get("eval_env") or {})

    def policy(self):
        """The exported actor (``policy.pt2``) as a controller: ``[B, obs_dim] -> [B, n_u]``,
        any float dtype in; a recurrent actor's is a :class:`StatefulPolicy` (``reset(n)``
        before each batch of episodes, as :func:`~torchrl_pc.evaluation.run_episodes` does)."""
        policy = load_policy(self.path)
        if isinstance(policy, StatefulPolicy):
            return policy
        return lambda obs: policy(torch.as_tensor(obs, dtype=torch.float32))


def layout_from_summary(summary: dict) -> dict[str, slice]:
    """The run's observation layout (block name -> slice) from ``summary.json``."""
    return {k: slice(*v) for k, v in summary.get("observation_layout", {}).items()}


def plant_record(plant, u_box, y_box) -> dict:
    """What ``summary.json`` records of the run's plant (``u_box``/``y_box`` the env's):
    the matrices of an LTI plant; for a nonlinear one its source (catalogue name or import
    path, and the factory's arguments), its operating point and the matrices of its
    linearisation there (what a torch-free deployment reads), under ``"nonlinear"``."""
    out = {"name": plant.name, "dt": plant.dt, "time_unit": plant.time_unit}
    model = plant.linear if isinstance(plant, NonlinearPlant) else plant
    out.update({k: getattr(model, k).tolist() for k in ("A", "B", "C", "D")})
    out.update(
        input_delay=plant.input_delay,
        u_labels=plant.u_labels,
        y_labels=plant.y_labels,
        u_bounds=[u_box.low.tolist(), u_box.high.tolist()],
        y_bounds=[y_box.low.tolist(), y_box.high.tolist()],
    )
    if isinstance(plant, NonlinearPlant):
        if plant.source is None:
            raise ValidationError(
                f"plant {plant.name!r}: a nonlinear plant a run directory can rebuild comes "
                "from the catalogue (plant.name) or an import path (plant.model)"
            )
        op = plant.operating_point
        out["nonlinear"] = {
            **plant.source,
            "substeps": plant.substeps,
            "x_op": op.x.tolist(),
            "u_op": op.u.tolist(),
            "y_op": op.y.tolist(),
        }
    return out


def plant_from_summary(summary: dict):
    """Rebuild the run's plant from what ``summary.json`` records (:func:`plant_record`)."""
    p = summary["plant"]
    if "nonlinear" in p:
        nl = p["nonlinear"]
        plant = build_plant(nl["factory"], nl.get("kwargs"), key="summary.json plant")
        return plant.replace(
            substeps=nl["substeps"],
            input_delay=p.get("input_delay"),
            u_bounds=tuple(p["u_bounds"]),
            y_bounds=tuple(p["y_bounds"]),
            u_labels=p["u_labels"],
            y_labels=p["y_labels"],
        )
    plant = LTIPlant(
        p["A"],
        p["B"],
        p["C"],
        p["D"],
        dt=p["dt"],
        u_bounds=tuple(p["u_bounds"]),
        y_bounds=tuple(p["y_bounds"]),
        name=p.get("name", "plant"),
        time_unit=p.get("time_unit", "s"),
        u_labels=p.get("u_labels"),  # runs before the labels: u1 [-], ...
        y_labels=p.get("y_labels"),
    )
    plant.input_delay = list(p.get("input_delay", plant.input_delay))  # in A, B: a record
    return plant


def load_policy(path: str | Path):
    """Load an exported policy: a run directory, a ``policy.pt2`` or a ``policy.onnx``.

    Returns a callable mapping a ``float32`` observation ``[B, obs_dim]`` (a tensor;
    for ONNX also a numpy array) to the action ``[B, n_u]`` in engineering units.
    Raises ``ValueError`` naming the path when there is no policy there or the file
    is not one.
    """
    path = Path(path)
    if path.is_dir():
        path = path / POLICY_FILE
    if not path.is_file():
        raise ValidationError(
            f"policy {path}: no such file (a run directory holds {POLICY_FILE} and {ONNX_FILE})"
        )
    try:
        if path.suffix == ".onnx":
            policy = OnnxPolicy(path)
            shapes = policy.input_shapes
        else:
            program = torch.export.load(str(path))
            shapes = [
                list(n.meta["val"].shape) for n in program.graph.nodes if n.op == "placeholder"
            ][-len(program.graph_signature.user_inputs) :]
            policy = program.module()
    except Exception as err:
        first = str(err).splitlines()[0][:200] if str(err) else ""
        raise ValidationError(
            f"policy {path}: not an exported policy ({type(err).__name__}: {first})"
        ) from err
    if len(shapes) == 3:  # (observation, recurrent_state, is_init): a policy with memory
        return StatefulPolicy(policy, memory_size=int(shapes[1][-1]))
    return policy


class OnnxPolicy:
    """``policy.onnx`` on onnxruntime's CPU provider, called like the torch policy.

    Examples
    --------
    >>> import numpy as np  # doctest: +SKIP
    >>> policy = OnnxPolicy("runs/siso/policy.onnx")  # doctest: +SKIP
    >>> policy(np.array([[3.0, 7.0]], dtype=np.float32))  # doctest: +SKIP
    array([[57.3]], dtype=float32)
    """

    def __init__(self, path: str | Path):
        import onnxruntime

        self.session = onnxruntime.InferenceSession(str(path), providers=["CPUExecutionProvider"])
        inputs = self.session.get_inputs()
        self.input_names = [i.name for i in inputs]
        self.input_shapes = [list(i.shape) for i in inputs]

    def __call__(self, obs, *state):
        if state:  # a recurrent policy's step: (obs, state, is_init) -> (action, state')
            feed = dict(zip(self.input_names, (obs, *state), strict=True))
            out = self.session.run(None, {k: _numpy(v) for k, v in feed.items()})
            return tuple(torch.from_numpy(o) for o in out)
        if isinstance(obs, torch.Tensor):
            out = self.session.run(None, {"observation": obs.detach().float().cpu().numpy()})
            return torch.from_numpy(out[0])
        return self.session.run(None, {"observation": np.asarray(obs, dtype=np.float32)})[0]


def _numpy(v) -> np.ndarray:
    if isinstance(v, torch.Tensor):
        v = v.detach().cpu().numpy()
    v = np.asarray(v)
    return v if v.dtype == np.bool_ else v.astype(np.float32)


class StatefulPolicy:
    """A recurrent step ``step(obs, state, is_init) -> (action, state')`` called as a
    controller is, ``obs -> action``.

    ``step`` is a recurrent actor's
    (:meth:`~torchrl_pc.agents.memory.RecurrentActorNet.action`) or its exported program
    (``policy.pt2`` / ``policy.onnx``); ``state`` is ``[B, 1, memory_size]``. :meth:`reset`
    starts ``n_envs`` loops (the next call marks every row's episode start), and each call
    advances the state by one sample: call it once per sample, as
    :func:`~torchrl_pc.evaluation.run_episodes` and the trim do.

    Examples
    --------
    >>> counter = StatefulPolicy(lambda o, s, i: (s[:, 0, :1], s + 1), memory_size=1)
    >>> counter.reset(2)
    >>> [float(counter(torch.zeros(2, 1))[0, 0]) for _ in range(3)]
    [0.0, 1.0, 2.0]
    """

    def __init__(self, step, *, memory_size: int):
        self.step, self.memory_size = step, int(memory_size)
        self.state: torch.Tensor | None = None
        self._start = True

    def reset(self, n_envs: int) -> None:
        """Start ``n_envs`` loops (zero state)."""
        self.state = torch.zeros(n_envs, 1, self.memory_size)
        self._start = True

    @torch.no_grad()
    def __call__(self, obs) -> torch.Tensor:
        obs = torch.as_tensor(obs, dtype=torch.float32)
        if self.state is None or self.state.shape[0] != obs.shape[0]:
            self.reset(obs.shape[0])
        is_init = torch.full((obs.shape[0], 1), self._start, dtype=torch.bool)
        action, self.state = self.step(obs, self.state, is_init)
        self._start = False
        return torch.as_tensor(action)
