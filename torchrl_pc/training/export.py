"""Export of the deterministic policy through ``torch.export`` and ONNX (no TorchScript).

:func:`export_policy` writes, atomically, the actor's deterministic policy
(eval-mode batch norm, clipped to the input bounds) as

- ``policy.pt2``: a ``torch.export`` program, loaded with ``torch.export.load``;
- ``policy.onnx``: the same graph in ONNX, run by onnxruntime with numpy alone
  (input ``"observation"`` ``float32 [B, obs_dim]``, output ``"action"`` ``[B, n_u]``).

Both take any batch size. :func:`load_policy` loads either, or a run directory's
``policy.pt2``, as a callable ``obs -> action``.
"""

from __future__ import annotations

import copy
import logging
from pathlib import Path

import numpy as np
import torch

from torchrl_pc.agents.networks import ActorNet, ExportedPolicy
from torchrl_pc.training.checkpoint import atomic_save

__all__ = ["export_policy", "load_policy", "OnnxPolicy", "POLICY_FILE", "ONNX_FILE"]

#: The exported program a run directory holds ...
POLICY_FILE = "policy.pt2"
#: ... and the same policy in ONNX.
ONNX_FILE = "policy.onnx"


def export_policy(actor: ActorNet, directory: str | Path) -> dict[str, Path]:
    """Write ``policy.pt2`` and ``policy.onnx`` for ``actor`` into ``directory``.

    Returns the two paths. Each file is written to a temporary name and renamed, so
    a reader never sees half a policy.
    """
    if not isinstance(actor, ActorNet):
        raise TypeError(f"export_policy needs an ActorNet, got {type(actor).__name__}")
    directory = Path(directory)
    directory.mkdir(parents=True, exist_ok=True)
    policy = ExportedPolicy(copy.deepcopy(actor)).eval()
    example = torch.zeros(2, int(actor.normalize.loc.numel()))
    batch = torch.export.Dim("batch", min=1, max=2**31 - 2)
    program = torch.export.export(policy, (example,), dynamic_shapes={"obs": {0: batch}})
    paths = {"pt2": directory / POLICY_FILE, "onnx": directory / ONNX_FILE}
    atomic_save(program, paths["pt2"], saver=torch.export.save)
    onnx_logger = logging.getLogger("torch.onnx")
    level = onnx_logger.level
    onnx_logger.setLevel(logging.ERROR)  # it reports every optional operator set it skips
    try:
        atomic_save(
            program,
            paths["onnx"],
            saver=lambda prog, tmp: torch.onnx.export(
                prog,
                (example,),
                tmp,
                dynamo=True,
                input_names=["observation"],
                output_names=["action"],
                verbose=False,
            ),
        )
    finally:
        onnx_logger.setLevel(level)
    return paths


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
        raise ValueError(
            f"policy {path}: no such file (a run directory holds {POLICY_FILE} and {ONNX_FILE})"
        )
    try:
        if path.suffix == ".onnx":
            return OnnxPolicy(path)
        return torch.export.load(str(path)).module()
    except Exception as err:
        first = str(err).splitlines()[0][:200] if str(err) else ""
        raise ValueError(
            f"policy {path}: not an exported policy ({type(err).__name__}: {first})"
        ) from err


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

    def __call__(self, obs):
        if isinstance(obs, torch.Tensor):
            out = self.session.run(None, {"observation": obs.detach().float().cpu().numpy()})
            return torch.from_numpy(out[0])
        return self.session.run(None, {"observation": np.asarray(obs, dtype=np.float32)})[0]
