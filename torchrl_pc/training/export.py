"""Export of the deterministic policy through ``torch.export`` and ONNX (no TorchScript).

:func:`export_policy` writes, atomically, the actor's deterministic policy
(eval-mode batch norm, clipped to the input bounds) as

- ``policy.pt2``: a ``torch.export`` program, loaded with ``torch.export.load``;
- ``policy.onnx``: the same graph in ONNX, run by onnxruntime with numpy alone
  (input ``"observation"`` ``float32 [B, obs_dim]``, output ``"action"`` ``[B, n_u]``; a
  recurrent actor's also takes ``"recurrent_state"`` ``[B, 1, memory_size]`` and
  ``"is_init"`` ``bool [B, 1]`` and returns ``"recurrent_state_next"``);
- with ``controller=``, ``controller.onnx``: the whole deployed controller, the
  observation's histories and the trim included, its state as explicit inputs and
  outputs (:class:`~torchrl_pc.agents.deployed.DeployedController`), which
  :class:`torchrl_pc.deploy.Controller` runs without torch.

Every ONNX file holds its weights itself (no external data file beside it).

Both take any batch size. :func:`torchrl_pc.run_record.load_policy` loads either, or a
run directory's ``policy.pt2``, as a callable ``obs -> action``; the file names are the
run record's (:mod:`torchrl_pc.run_record`).
"""

from __future__ import annotations

import copy
import logging
import warnings
from pathlib import Path

import torch

from torchrl_pc.agents.deployed import DeployedController
from torchrl_pc.agents.memory import STATE_KEY, ExportedRecurrentPolicy, RecurrentActorNet
from torchrl_pc.agents.networks import ActorNet, ExportedPolicy
from torchrl_pc.atomic import atomic_save
from torchrl_pc.run_record import CONTROLLER_FILE, ONNX_FILE, POLICY_FILE

__all__ = ["export_policy", "export_controller"]


def export_policy(
    actor: ActorNet, directory: str | Path, *, controller: dict | None = None, onnx: bool = True
) -> dict[str, Path]:
    """Write ``policy.pt2`` and ``policy.onnx`` for ``actor`` into ``directory``, and with
    ``controller`` (:func:`export_controller`'s keywords) ``controller.onnx``.

    With ``onnx=False``, ``policy.pt2`` alone (the config's ``export.onnx``), and any
    ONNX file an earlier export left in ``directory`` is removed: it would be another
    policy. Returns the paths written. Each file is written to a temporary name and
    renamed, so a reader never sees half a policy.
    """
    if not isinstance(actor, ActorNet | RecurrentActorNet):
        raise TypeError(
            f"export_policy needs an ActorNet or a RecurrentActorNet, got {type(actor).__name__}"
        )
    directory = Path(directory)
    directory.mkdir(parents=True, exist_ok=True)
    policy = _exported(actor)
    args = (torch.zeros(2, int(actor.normalize.loc.numel())),)
    inputs, outputs = ["observation"], ["action"]
    if isinstance(actor, RecurrentActorNet):
        args += (actor.initial_state(2), torch.ones(2, 1, dtype=torch.bool))
        inputs, outputs = inputs + [STATE_KEY, "is_init"], outputs + [f"{STATE_KEY}_next"]
    batch = torch.export.Dim("batch", min=1, max=2**31 - 2)
    program = _export(policy, args, tuple({0: batch} for _ in args))
    paths = {"pt2": directory / POLICY_FILE}
    atomic_save(program, paths["pt2"], saver=torch.export.save)
    if not onnx:
        for name in (ONNX_FILE, CONTROLLER_FILE):
            (directory / name).unlink(missing_ok=True)
        return paths
    paths["onnx"] = directory / ONNX_FILE
    _save_onnx(program, args, paths["onnx"], inputs=inputs, outputs=outputs)
    if controller is not None:
        paths["controller"] = export_controller(actor, directory, **controller)
    return paths


def export_controller(
    actor: ActorNet, directory: str | Path, *, layout: dict, u_low, u_high, trim_kwargs=None
) -> Path:
    """Write ``controller.onnx``: the deployed controller of ``actor`` (see the module).

    ``layout`` is the observation layout, ``u_low``/``u_high`` the input bounds and
    ``trim_kwargs`` the trim's (:func:`~torchrl_pc.agents.integral_trim.trim_settings`)
    or None. Inputs ``y``, ``y_set`` and the state (``y_hist``, ``u_hist``, ``z``,
    ``prev``, ``age``, ``start`` as the layout and the trim have them); outputs ``u``
    and the next state, each ``<name>_next``.
    """
    module = DeployedController(
        _exported(actor),
        layout,
        u_low=u_low,
        u_high=u_high,
        trim_kwargs=trim_kwargs,
    ).eval()
    b = 2
    shapes = {
        "y_hist": (b, module.d_y, module.n_y),
        "u_hist": (b, module.d_u, module.n_u),
        "z": (b, module.n_y),
        "prev": (b, module.n_y),
        "age": (b, 1),
        STATE_KEY: (b, 1, getattr(actor, "memory_size", 0)),
    }
    args = [torch.zeros(b, module.n_y), torch.zeros(b, module.n_y)]
    for name in module.names:
        if name == "start":
            args.append(torch.ones(b, 1, dtype=torch.bool))
        else:
            args.append(torch.zeros(shapes[name]))
    batch = torch.export.Dim("batch", min=1, max=2**31 - 2)
    dyn = ({0: batch}, {0: batch})
    if module.names:  # the *state of forward
        dyn += (tuple({0: batch} for _ in module.names),)
    program = _export(module, tuple(args), dyn)
    path = Path(directory) / CONTROLLER_FILE
    _save_onnx(
        program,
        tuple(args),
        path,
        inputs=["y", "y_set", *module.names],
        outputs=["u"] + [f"{n}_next" for n in module.names if n != "start"],
    )
    return path


def _export(module, args: tuple, dynamic_shapes):
    """``torch.export.export``, without its warning about ``nn.GRU``'s cached weight list
    (``_flat_weights``, rebuilt from the parameters it exports; harmless)."""
    with warnings.catch_warnings():
        warnings.filterwarnings("ignore", message=r"The tensor attributes .*_flat_weights")
        return torch.export.export(module, args, dynamic_shapes=dynamic_shapes)


def _exported(actor):
    """The deployment module of ``actor`` (a copy, eval mode)."""
    if isinstance(actor, RecurrentActorNet):
        return ExportedRecurrentPolicy(copy.deepcopy(actor)).eval()
    return ExportedPolicy(copy.deepcopy(actor)).eval()


def _save_onnx(program, args: tuple, path: Path, *, inputs: list, outputs: list) -> None:
    """``program`` as ONNX at ``path``, atomically, its weights inside the file."""
    onnx_logger = logging.getLogger("torch.onnx")
    level = onnx_logger.level
    onnx_logger.setLevel(logging.ERROR)  # it reports every optional operator set it skips
    try:
        atomic_save(
            program,
            path,
            saver=lambda prog, tmp: torch.onnx.export(
                prog,
                args,
                tmp,
                dynamo=True,
                input_names=inputs,
                output_names=outputs,
                verbose=False,
                external_data=False,
            ),
        )
    finally:
        onnx_logger.setLevel(level)
