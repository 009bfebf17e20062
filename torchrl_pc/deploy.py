"""The learned controller on a plant PC: numpy and onnxruntime, no torch.

``Controller.load(run_dir)`` reads the run's ``controller.onnx`` (the deployed
controller exported by training: the actor, the observation's histories, a recurrent
actor's state and, where the run has one, its load-rejecting trim) and ``summary.json``
(the input bounds and the model, for the input at rest). Each sample: measure, call
:meth:`Controller.step`, apply the input it returns. It runs exactly the controller the
run's report evaluated, one loop or a batch of them::

    from torchrl_pc.deploy import Controller

    ctrl = Controller.load("runs/fopdt")
    ctrl.reset(y0=[4.0])                   # at rest at y = 4 (the model's input for it)
    while True:
        u = ctrl.step(read_transmitter(), y_set=[6.0])
        write_valve(u)

``import torchrl_pc.deploy`` imports neither torch nor the rest of the package.
"""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
from torchrl_pc.validation import ValidationError

__all__ = ["Controller", "CONTROLLER_FILE"]

#: The exported controller a run directory holds (``torchrl_pc.training.export``).
CONTROLLER_FILE = "controller.onnx"


class Controller:
    """One or a batch of control loops running a run's deployed controller.

    Use :meth:`load` to build one from a run directory.

    Parameters
    ----------
    model_path : path
        A ``controller.onnx``.
    summary : dict
        The run's ``summary.json``.
    """

    def __init__(self, model_path: str | Path, summary: dict):
        import onnxruntime

        self.session = onnxruntime.InferenceSession(
            str(model_path), providers=["CPUExecutionProvider"]
        )
        self.inputs = [i.name for i in self.session.get_inputs()]
        self.state_names = self.inputs[2:]
        shapes = {i.name: i.shape for i in self.session.get_inputs()}
        # a policy with memory (agent.memory): its state's width
        self.memory_size = int(shapes["recurrent_state"][-1]) if "recurrent_state" in shapes else 0
        p = summary["plant"]
        self.u_low = np.asarray(p["u_bounds"][0], dtype=np.float64)
        self.u_high = np.asarray(p["u_bounds"][1], dtype=np.float64)
        A, B = np.asarray(p["A"], dtype=np.float64), np.asarray(p["B"], dtype=np.float64)
        C, D = np.asarray(p["C"], dtype=np.float64), np.asarray(p["D"], dtype=np.float64)
        gain = C @ np.linalg.solve(np.eye(A.shape[0]) - A, B) + D  # the model's G(1)
        self._y_to_u = np.linalg.pinv(gain)
        self.n_y, self.n_u = C.shape[0], B.shape[1]
        # a nonlinear plant records its linearisation at an operating point: deviations
        op = p.get("nonlinear") or {}
        self._y_op = np.asarray(op.get("y_op", np.zeros(self.n_y)), dtype=np.float64)
        self._u_op = np.asarray(op.get("u_op", np.zeros(self.n_u)), dtype=np.float64)
        env = summary.get("eval_env", {})
        self.history_y, self.history_u = int(env.get("history_y", 0)), int(env.get("history_u", 0))
        self.state: dict[str, np.ndarray] | None = None

    @classmethod
    def load(cls, run_dir: str | Path) -> "Controller":
        """The deployed controller of a run directory (``controller.onnx`` and
        ``summary.json``); raises ``ValueError`` naming a missing file."""
        run_dir = Path(run_dir)
        summary_file = run_dir / "summary.json"
        if summary_file.is_file() and not (run_dir / CONTROLLER_FILE).is_file():
            policy = json.loads(summary_file.read_text()).get("policy") or {}
            if "controller" in policy and policy["controller"] is None:
                raise ValidationError(
                    f"{run_dir / CONTROLLER_FILE}: not written, the run was trained with "
                    "export.onnx=false; train it again with export.onnx=true and its "
                    "config.yaml otherwise unchanged (the same seed gives the same policy)"
                )
        for name in (CONTROLLER_FILE, "summary.json"):
            if not (run_dir / name).is_file():
                raise ValidationError(
                    f"{run_dir / name}: no such file; a trained run directory holds "
                    f"{CONTROLLER_FILE} and summary.json (runs of older releases: retrain, or "
                    "resume the run to export it)"
                )
        summary = json.loads((run_dir / "summary.json").read_text())
        return cls(run_dir / CONTROLLER_FILE, summary)

    def _rows(self, v, n: int, name: str) -> np.ndarray:
        a = np.asarray(v, dtype=np.float64)
        a = a.reshape(1, -1) if a.ndim <= 1 else a
        if a.shape[-1] != n or not np.isfinite(a).all():
            raise ValidationError(
                f"{name} must be finite, one row of {n} per loop ([{n}] or [B, {n}]), got "
                f"shape {list(np.shape(v))}"
            )
        return a

    def reset(self, y0, u0=None) -> None:
        """Start the loops at rest: output ``y0`` under input ``u0`` (default: the model's
        input that holds ``y0``, clipped to the bounds; on a nonlinear plant its
        linearisation's estimate, so pass the input at rest where it is known).
        ``y0 [n_y]`` or ``[B, n_y]``."""
        y0 = self._rows(y0, self.n_y, "y0")
        b = y0.shape[0]
        if u0 is None:  # the model's rest input (a nonlinear plant's: its linearisation's)
            u0 = self._u_op + (y0 - self._y_op) @ self._y_to_u.T
        else:
            u0 = self._rows(u0, self.n_u, "u0")
        u0 = np.clip(np.broadcast_to(u0, (b, self.n_u)), self.u_low, self.u_high)
        f32 = np.float32
        state = {
            "y_hist": np.repeat(y0[:, None, :], self.history_y, 1).astype(f32),
            "u_hist": np.repeat(u0[:, None, :], self.history_u, 1).astype(f32),
            "recurrent_state": np.zeros((b, 1, self.memory_size), f32),
            "z": np.zeros((b, self.n_y), f32),
            "prev": np.zeros((b, self.n_y), f32),
            "age": np.zeros((b, 1), f32),
            "start": np.ones((b, 1), bool),
        }
        self.state = {k: state[k] for k in self.state_names}

    def step(self, y_measured, y_set) -> np.ndarray:
        """The input to apply now, ``[B, n_u]`` (float64, inside the bounds), from the
        measured output and the setpoint (``[n_y]`` or ``[B, n_y]``)."""
        if self.state is None:
            raise RuntimeError("call reset(y0) before the first step")
        b = next(iter(self.state.values())).shape[0] if self.state else None
        y = self._rows(y_measured, self.n_y, "y_measured").astype(np.float32)
        ys = self._rows(y_set, self.n_y, "y_set").astype(np.float32)
        if b is not None and (y.shape[0] != b or ys.shape[0] not in (1, b)):
            raise ValidationError(f"the controller runs {b} loops, got {y.shape[0]} measurements")
        ys = np.broadcast_to(ys, y.shape).copy()
        out = self.session.run(None, {"y": y, "y_set": ys, **self.state})
        names = [n for n in self.state_names if n != "start"]
        self.state = dict(zip(names, out[1:], strict=True))
        if "start" in self.state_names:
            self.state["start"] = np.zeros((y.shape[0], 1), bool)
        return out[0].astype(np.float64)
